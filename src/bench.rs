//! Speed against error (`lienm bench`): what one shooting Newton iteration and one
//! plain period cost against the mesh and the step count, and how the frequency error at a
//! fixed amplitude falls with that cost, for both models. Timings are measured and reported,
//! never asserted (tests assert numbers that do not depend on the machine's load).
//!
//! Everything here runs the engine exactly as a job does (job spec → model → shooting /
//! continuation); the tables are returned as Markdown for `BENCHMARKS.md`. The hard-case
//! suite (`hard`, `lienm bench --hard`) writes a section of its own.

pub mod hard;

use crate::integrate::{Columns, Silent, integrate};
use crate::job::{JobSpec, build};
use crate::model::Model;
use crate::nnm::{BranchPoint, Checkpoint, Collect, IntegratorOptions, Shooter, SpecialKind, Step, StopReason};
use std::fmt::Write as _;
use std::time::Instant;

/// What to measure.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// a smoke run: small meshes, few repetitions, the coarse end of every study
    pub quick: bool,
    /// the cost, LU, Exudyn and work-precision studies
    pub studies: bool,
    /// whole branches of the twelve paper runs (`jobs/`), this many at a time (0: none)
    pub branches: usize,
    /// of the studies, only the cost of a period and of a Newton iteration
    pub cost_only: bool,
    /// only the direct against the matrix-free (Krylov) solver, against the mesh
    pub krylov: bool,
}

/// The paper's twelve runs, as bundled in `jobs/`.
const PAPER_RUNS: [(&str, &str); 12] = [
    ("cc-nnm1-se2", include_str!("../jobs/cc-nnm1-se2.json")),
    ("cc-nnm1-vk", include_str!("../jobs/cc-nnm1-vk.json")),
    ("cc-nnm2-se2", include_str!("../jobs/cc-nnm2-se2.json")),
    ("cc-nnm2-vk", include_str!("../jobs/cc-nnm2-vk.json")),
    ("arch-nnm1-se2", include_str!("../jobs/arch-nnm1-se2.json")),
    ("arch-nnm1-vk", include_str!("../jobs/arch-nnm1-vk.json")),
    ("arch-nnm2-se2", include_str!("../jobs/arch-nnm2-se2.json")),
    ("arch-nnm2-vk", include_str!("../jobs/arch-nnm2-vk.json")),
    ("cantilever-nnm1-se2", include_str!("../jobs/cantilever-nnm1-se2.json")),
    ("cantilever-nnm1-vk", include_str!("../jobs/cantilever-nnm1-vk.json")),
    ("cantilever-nnm2-se2", include_str!("../jobs/cantilever-nnm2-se2.json")),
    ("cantilever-nnm2-vk", include_str!("../jobs/cantilever-nnm2-vk.json")),
];

/// One whole branch as the job spec defines it, on one core.
struct BranchRun {
    name: &'static str,
    points: usize,
    seconds: f64,
    iterations_per_point: f64,
    stop: String,
    first_hz: f64,
    last_hz: f64,
    max_probe: f64,
    folds: usize,
    jumps: usize,
}

fn run_branch(name: &'static str, text: &str) -> Result<BranchRun, String> {
    let spec = spec_of(text);
    let model = build::model(&spec).map_err(|e| e.to_string())?;
    let started = Instant::now();
    let mut sink = Collect(Vec::new());
    let stop = build::continuation(&spec, model.as_ref(), 1).run(None, 0, &mut sink).map_err(|e| e.to_string())?;
    let seconds = started.elapsed().as_secs_f64();
    let pts = &sink.0;
    let (first, last) = (pts.first().ok_or("no point")?, pts.last().ok_or("no point")?);
    Ok(BranchRun {
        name,
        points: pts.len(),
        seconds,
        iterations_per_point: pts.iter().skip(1).map(|p| p.iterations as f64).sum::<f64>() / (pts.len().max(2) - 1) as f64,
        stop: stop.as_str().to_string(),
        first_hz: first.frequency_hz,
        last_hz: last.frequency_hz,
        max_probe: pts.iter().map(|p| p.probes[0][0]).fold(0.0, f64::max),
        folds: pts.iter().filter(|p| p.is_fold()).count(),
        jumps: pts.iter().filter(|p| p.special(SpecialKind::TongueJump).is_some()).count(),
    })
}

/// Whole branches of the paper's runs, `parallel` at a time on one core each, as Markdown.
fn branches(parallel: usize, progress: &mut dyn FnMut(&str)) -> String {
    // report each branch as it finishes
    let results = crate::parallel::each(
        PAPER_RUNS.len(),
        parallel,
        |i| run_branch(PAPER_RUNS[i].0, PAPER_RUNS[i].1),
        |i, r| match r {
            Ok(b) => progress(&format!("{}: {} points in {:.0} s, {}", b.name, b.points, b.seconds, b.stop)),
            Err(e) => progress(&format!("{}: failed: {e}", PAPER_RUNS[i].0)),
        },
    );
    let mut md = String::new();
    let _ = writeln!(
        md,
        "## Whole branches of the paper's runs
"
    );
    let _ = writeln!(
        md,
        "Each `jobs/` spec run as it is (`lienm run` without the store), {} at a time on one core each, so a \
         branch's wall time is an upper bound for one core of a quiet machine. Iterations: corrector \
         iterations per point after the first. Reach: largest first-probe amplitude (thicknesses) and last frequency.\n",
        parallel.max(1)
    );
    let _ = writeln!(md, "| run | points | wall s | s/point | iterations | stop | first Hz | last Hz | max probe | folds | tongue jumps |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|");
    for (i, r) in results.into_iter().enumerate() {
        match r {
            Ok(b) => {
                let _ = writeln!(
                    md,
                    "| {} | {} | {:.0} | {:.3} | {:.2} | {} | {:.3} | {:.3} | {:.3} | {} | {} |",
                    b.name,
                    b.points,
                    b.seconds,
                    b.seconds / b.points as f64,
                    b.iterations_per_point,
                    b.stop,
                    b.first_hz,
                    b.last_hz,
                    b.max_probe,
                    b.folds,
                    b.jumps
                );
            }
            Err(e) => {
                let _ = writeln!(md, "| {} | failed: {e} | | | | | | | | | |", PAPER_RUNS[i].0);
            }
        }
    }
    md
}

/// Best wall time of `reps` runs of `f`, in seconds (the best is the least disturbed by the
/// other processes of a shared machine).
fn best_of(reps: usize, mut f: impl FnMut()) -> f64 {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Cost of one period on `spec` with `elements` and `steps`, released from mode 1 at rest at
/// one thickness (the corrector's situation at mid-branch).
pub struct Cost {
    pub elements: usize,
    pub ndof: usize,
    pub steps: usize,
    /// one period without sensitivities, ms
    pub plain_ms: f64,
    /// one shooting Newton iteration: the period with the n + 1 corrector columns and the
    /// assembled Jacobian, ms
    pub newton_ms: f64,
    /// the same on two threads (sensitivity chunks split; identical bits)
    pub newton_2t_ms: f64,
    /// the full evaluation of a converged point (2n + 1 columns), ms
    pub full_ms: f64,
    /// one Newton iteration of half-period shooting (N/2 steps, n + 1 columns), ms
    pub half_newton_ms: f64,
    pub newton_per_step: f64,
    /// flops of the sensitivity recursion of one Newton iteration (from the nonzeros of the
    /// matrices it applies)
    pub recursion_flops: f64,
}

/// `spec` with another mesh and step count.
fn with_mesh(spec: &JobSpec, elements: usize, steps: usize) -> JobSpec {
    let mut spec = spec.clone();
    spec.beam.elements = elements;
    spec.integration.steps_per_period = steps;
    spec
}

/// A scene of the cost tables: the spec, its model, q(0) and the linear period.
type Released = (JobSpec, Box<dyn Model>, Vec<f64>, f64);

/// The scene of the cost tables: `spec`'s model on another mesh, released at rest from mode 1
/// with its largest transverse displacement one thickness.
fn released(spec: &JobSpec, elements: usize, steps: usize) -> Result<Released, String> {
    let spec = with_mesh(spec, elements, steps);
    let model = build::model(&spec).map_err(|e| e.to_string())?;
    let modes = crate::modal::linear_modes(model.as_ref()).map_err(|e| e.to_string())?;
    let scale = crate::simulate::transverse_scale(model.as_ref(), &modes[0].shape, spec.beam.section.thickness_m);
    let q0 = model.displaced(&modes[0].shape, scale);
    let period = 2.0 * std::f64::consts::PI / modes[0].omega;
    Ok((spec, model, q0, period))
}

/// A stepper left holding the linearisation (`K_t`, `C_t`, factored `S_t`) of one converged
/// step of size `h` from `q` at rest.
fn converged_step<'m>(m: &'m dyn Model, q: &[f64], h: f64) -> Result<crate::integrate::Stepper<'m>, String> {
    let mut st = crate::integrate::Stepper::new(m, 1.0);
    let mut s = st.initial_state(q, &vec![0.0; m.ndof()]).map_err(|e| e.to_string())?;
    st.keep_linearisation = true;
    st.step(&mut s, h).map_err(|e| e.to_string())?;
    Ok(st)
}

pub fn cost(spec: &JobSpec, elements: usize, steps: usize, reps: usize) -> Result<Cost, String> {
    let (spec, model, q0, period) = released(spec, elements, steps)?;
    let m = model.as_ref();
    let n = m.ndof();
    let v0 = vec![0.0; n];
    // full-period shooting first; the half-period iteration is measured last
    let options = IntegratorOptions { half_period: false, ..build::params(&spec, 1).integrator };
    let mut shooter = Shooter::new(m, &options);
    let zero = vec![0.0; n];
    let mut newton = 0;
    let plain_ms = 1e3
        * best_of(reps, || {
            let o = integrate(&mut shooter.stepper, &q0, &v0, period, steps, None, &mut Silent).expect("plain period");
            newton = o.newton_iterations;
        });
    let newton_ms =
        1e3 * best_of(reps, || drop(shooter.evaluate(&q0, &[], &zero, period, Some(Columns::CORRECTOR), &mut Silent).expect("corrector evaluation")));
    shooter.stepper.threads = 2;
    let newton_2t_ms =
        1e3 * best_of(reps, || drop(shooter.evaluate(&q0, &[], &zero, period, Some(Columns::CORRECTOR), &mut Silent).expect("corrector evaluation")));
    shooter.stepper.threads = 1;
    let full_ms =
        1e3 * best_of(reps.div_ceil(2), || drop(shooter.evaluate(&q0, &[], &zero, period, Some(Columns::ALL), &mut Silent).expect("full evaluation")));
    shooter.options.half_period = true;
    let half_newton_ms = 1e3
        * best_of(reps, || drop(shooter.evaluate(&q0, &[], &zero, period, Some(Columns::CORRECTOR), &mut Silent).expect("half-period corrector evaluation")));
    Ok(Cost {
        elements,
        ndof: n,
        steps,
        plain_ms,
        newton_ms,
        newton_2t_ms,
        full_ms,
        half_newton_ms,
        newton_per_step: newton as f64 / steps as f64,
        recursion_flops: recursion_flops(m, &q0)? * (n + 1) as f64 * steps as f64,
    })
}

/// Flops of one column of the sensitivity recursion over one step, counted from the nonzeros
/// of what it applies at `q`: `K_t` and `C_t` products, the two triangular solves of `S_t`,
/// the nodal `Ad` and two `T` products, and 17 flops per dof of vector updates.
fn recursion_flops(m: &dyn Model, q: &[f64]) -> Result<f64, String> {
    let st = converged_step(m, q, 1e-4)?;
    let (kt, ct, lu) = (st.kt.nonzeros(), if st.has_gyroscopic { st.ct.nonzeros() } else { 0 }, st.lu.nonzeros());
    let nodal: usize = if m.is_vector_space() { 0 } else { m.nodal_layout().nonzeros() };
    Ok(2.0 * (kt + ct + lu) as f64 + 2.0 * 3.0 * nodal as f64 + 17.0 * m.ndof() as f64)
}

/// Times factor + solve of one step's `S_t` for n + 1 columns, banded (chunked) and dense;
/// returns (band µs, dense µs, n, largest difference of the solutions relative to their size).
fn lu_comparison(spec: &JobSpec, elements: usize, reps: usize) -> Result<(f64, f64, usize, f64), String> {
    use crate::linalg::band::{LANES, Lanes};
    let (_, model, q0, period) = released(spec, elements, 256)?;
    let m = model.as_ref();
    let n = m.ndof();
    let a = converged_step(m, &q0, period / 256.0)?.st;
    let cols = n + 1;
    let rhs: Vec<f64> = (0..n * cols).map(|k| ((k * 7919) % 1000) as f64 / 500.0 - 1.0).collect();
    let chunks = cols.div_ceil(LANES);
    let mut lu = crate::linalg::BandLu::new(n, a.kl(), a.ku());
    let mut x_band = vec![0.0; n * cols];
    let mut b: Vec<Lanes> = vec![[0.0; LANES]; n];
    let band = best_of(reps, || {
        lu.factor(&a).expect("S_t is regular");
        for c in 0..chunks {
            for (i, row) in b.iter_mut().enumerate() {
                *row = std::array::from_fn(|l| if c * LANES + l < cols { rhs[(c * LANES + l) * n + i] } else { 0.0 });
            }
            lu.solve_lanes_in_place(&mut b);
            for l in 0..LANES.min(cols - c * LANES) {
                for i in 0..n {
                    x_band[(c * LANES + l) * n + i] = b[i][l];
                }
            }
        }
    });
    let dense_a = a.to_dense();
    let mut x_dense = Vec::new();
    let dense = best_of(reps, || x_dense = crate::linalg::dense::solve_square_many(&dense_a, n, &rhs, cols));
    let size = x_dense.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = x_band.iter().zip(&x_dense).fold(0.0f64, |m, (p, q)| m.max((p - q).abs())) / size;
    Ok((1e6 * band, 1e6 * dense, n, diff))
}

/// A dense product's rate on one core (faer, n = 512): what "at the machine's attainable
/// rate" means in the lower bound.
pub fn gemm_gflops() -> f64 {
    let n = 512;
    let secs = best_of(5, || {
        std::hint::black_box(crate::linalg::dense::gemm_square(n));
    });
    2.0 * (n * n * n) as f64 / secs / 1e9
}

/// Runs `benches/exudyn/cc_period.py` (needs `pip install exudyn==1.13.6`) and returns its
/// JSON summary line.
fn exudyn_period() -> Result<serde_json::Value, String> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/exudyn/cc_period.py");
    let out = std::process::Command::new("python3").args([script, "--reps", "5"]).output().map_err(|e| format!("python3: {e}"))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(format!("the script failed ({}); pip install exudyn==1.13.6", err.lines().last().unwrap_or("no output")));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let last = text.lines().rev().find(|l| l.starts_with('{')).ok_or("no JSON line in the script's output")?;
    serde_json::from_str(last).map_err(|e| e.to_string())
}

/// The NNM orbit at a fixed probe amplitude: the branch is traced (max_step 1) until the
/// probe passes `amplitude` (thicknesses), then the last step is redone by secant on its
/// length until the probe amplitude is `amplitude` to 1e-9 relative.
#[derive(Clone, Debug)]
pub struct AtAmplitude {
    pub frequency_hz: f64,
    /// probe amplitude reached, thicknesses
    pub amplitude: f64,
    pub points: usize,
    pub seconds: f64,
    /// mean wall time of one converged orbit along the way, s
    pub seconds_per_orbit: f64,
}

pub fn at_amplitude(spec: &JobSpec, elements: usize, steps: usize, amplitude: f64) -> Result<AtAmplitude, String> {
    let mut spec = with_mesh(spec, elements, steps);
    spec.continuation.max_step = 1.0;
    spec.continuation.max_points = 400;
    spec.continuation.max_probe_amplitude = Some(amplitude);
    // start at 0.1 thickness: from 1 %, many-step orbits meet the residual's round-off floor
    spec.nnm.start_amplitude_m = Some(0.1 * spec.beam.section.thickness_m);
    let model = build::model(&spec).map_err(|e| e.to_string())?;
    let started = Instant::now();
    let mut sink = Collect(Vec::new());
    let mut cont = build::continuation(&spec, model.as_ref(), 1);
    let stop = cont.run(None, 0, &mut sink).map_err(|e| e.to_string())?;
    let pts = &sink.0;
    if stop != StopReason::MaxProbeAmplitude || pts.len() < 2 {
        return Err(format!("stopped ({}) after {} points at {:.3} thicknesses", stop.as_str(), pts.len(), pts.last().map_or(0.0, |p| p.probes[0][0])));
    }
    let amp_of = |p: &BranchPoint| p.probes[0][0];
    let below = pts[pts.len() - 2].clone();
    let above = pts[pts.len() - 1].clone();
    // secant on the step length from the last point below the amplitude
    let (mut z0, mut a0) = (0.0, amp_of(&below));
    let (mut z1, mut a1) = (above.step, amp_of(&above));
    let mut best = above;
    for _ in 0..8 {
        if ((a1 - amplitude) / amplitude).abs() < 1e-9 {
            break;
        }
        let z = z1 + (amplitude - a1) * (z1 - z0) / (a1 - a0);
        let cp = Checkpoint { step: z, ..below.checkpoint.clone() };
        let p = match cont.step_from(&cp, &mut sink).map_err(|e| e.to_string())? {
            Step::Point(p) => *p,
            Step::Stop(stop) => return Err(format!("secant step failed: {}", stop.as_str())),
        };
        (z0, a0, z1, a1) = (z1, a1, z, amp_of(&p));
        best = p;
    }
    let seconds = started.elapsed().as_secs_f64();
    Ok(AtAmplitude {
        frequency_hz: best.frequency_hz,
        amplitude: amp_of(&best),
        points: sink.0.len(),
        seconds,
        seconds_per_orbit: seconds / sink.0.len() as f64,
    })
}

/// The heading of the section `lienm bench --hard` writes ([`hard::run`]).
pub const HARD: &str = "## Hard cases";

/// `old` with its section headed `heading` (up to the next `## ` heading) replaced by
/// `section`; without one, `section` goes before the section headed `before`, or at the end.
pub fn splice(old: &str, heading: &str, section: &str, before: &str) -> String {
    let section = format!("{}\n\n", section.trim_end());
    let at = |h: &str| old.match_indices(h).map(|(i, _)| i).find(|&i| i == 0 || old[..i].ends_with('\n'));
    let text = if let Some(start) = at(heading) {
        let body = start + heading.len();
        let end = old[body..].find("\n## ").map_or(old.len(), |k| body + k + 1);
        format!("{}{section}{}", &old[..start], &old[end..])
    } else if let Some(b) = at(before) {
        format!("{}{section}{}", &old[..b], &old[b..])
    } else if old.trim().is_empty() {
        section
    } else {
        format!("{}\n\n{section}", old.trim_end())
    };
    format!("{}\n", text.trim_end())
}

fn spec_of(text: &str) -> JobSpec {
    JobSpec::from_json(text).expect("bundled job spec")
}

/// Runs the studies and returns the Markdown report; `progress` sees one line per measurement.
pub fn run(opts: Options, progress: &mut dyn FnMut(&str)) -> Result<String, String> {
    let mut md = String::new();
    if opts.krylov {
        // the 480-element row last: it takes as long as all the others
        let meshes: &[usize] = if opts.quick { &[30, 60] } else { &[30, 60, 120, 240] };
        let (se3, finest): (&[usize], &[usize]) = if opts.quick { (&[], &[]) } else { (&[30, 60], &[480]) };
        krylov_section(&mut md, meshes, se3, finest, progress)?;
        // the whole branch: 120 elements to 3 thicknesses, or a short stretch of a coarse one
        let (elements, max_points) = if opts.quick { (20, 40) } else { (120, 1500) };
        krylov_branch_section(&mut md, elements, max_points, progress)?;
        return Ok(md);
    }
    if opts.studies {
        let scenes = Scenes {
            cc: spec_of(include_str!("../jobs/cc-nnm1-se2.json")),
            cc_vk: spec_of(include_str!("../jobs/cc-nnm1-vk.json")),
            cant: spec_of(include_str!("../jobs/cantilever-nnm1-se2.json")),
            cant_vk: spec_of(include_str!("../jobs/cantilever-nnm1-vk.json")),
            cc_se3: se3_twin(&spec_of(include_str!("../jobs/cc-nnm1-se2.json"))),
            reps: if opts.quick { 2 } else { 5 },
            quick: opts.quick,
        };
        let rate = gemm_gflops();
        progress(&format!("dense GEMM on one core: {rate:.1} GFLOP/s"));
        cost_section(&mut md, &scenes, rate, progress)?;
        if opts.cost_only {
            return Ok(md);
        }
        lu_section(&mut md, &scenes, progress)?;
        exudyn_section(&mut md, &scenes, progress)?;
        work_precision_section(&mut md, &scenes, progress);
    }
    if opts.branches > 0 {
        md.push_str(&branches(opts.branches, progress));
    }
    Ok(md)
}

/// The planar scene `spec` on SE(3) with the same in-plane physics: its 10 mm square section's
/// torsion constant, and twice the in-plane second moment out of the plane, so that mode 1
/// (the released shape) is the in-plane one and not a mix of a degenerate pair.
fn se3_twin(spec: &JobSpec) -> JobSpec {
    let mut s = spec.clone();
    s.model.kind = crate::job::spec::ModelKind::Se3;
    let c = &mut s.beam.section;
    let side = c.area_m2.sqrt();
    c.second_moment_out_m4 = Some(2.0 * c.second_moment_m4);
    c.torsion_constant_m4 = Some(crate::beam::section::rectangle_torsion_constant(side, side));
    s
}

/// The specs the studies measure, and how hard they measure.
struct Scenes {
    cc: JobSpec,
    cc_vk: JobSpec,
    cant: JobSpec,
    cant_vk: JobSpec,
    /// the clamped-clamped beam on SE(3) ([`se3_twin`])
    cc_se3: JobSpec,
    /// best of this many runs
    reps: usize,
    quick: bool,
}

impl Scenes {
    fn meshes(&self) -> &'static [usize] {
        if self.quick { &[15, 30, 60] } else { &[15, 30, 60, 120, 240] }
    }
}

/// Cost of a period and of a Newton iteration against the mesh and the step count.
fn cost_section(md: &mut String, sc: &Scenes, rate: f64, progress: &mut dyn FnMut(&str)) -> Result<(), String> {
    let (reps, meshes) = (sc.reps, sc.meshes());
    let (cc, cc_vk, cc_se3) = (&sc.cc, &sc.cc_vk, &sc.cc_se3);
    let _ = writeln!(md, "## Cost of one period and of one shooting Newton iteration\n");
    let _ = writeln!(
        md,
        "Clamped-clamped beam (`jobs/cc-nnm1-se2.json`; on SE(3) the same beam with a section twice as stiff \
         out of the plane, so that mode 1 is the in-plane one), released at rest from mode 1 at one thickness; \
         best of {reps} runs, one thread. *Newton iteration* = one period with the n + 1 corrector \
         sensitivity columns and the assembled shooting Jacobian; *full* = the 2n + 1 columns a \
         converged point needs (tangent, monodromy); *2 threads* splits the sensitivity chunks over \
         both cores (same bits). *Bound* = the sensitivity recursion's flops \
         (counted from the nonzeros it applies) at the dense-GEMM rate of this core, {rate:.1} GFLOP/s \
         (faer, n = 512): no implementation of this recursion can beat it. *Half period* = one Newton \
         iteration of half-period shooting (`integration.half_period`: N/2 steps, the same orbits; \
         docs/method.md), whose bound is half the one given.\n"
    );
    let _ = writeln!(
        md,
        "| model | elements | n | steps | plain period ms | Newton iteration ms | same, 2 threads | full ms | bound ms | half period ms | Newton it/step |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    for (name, spec) in [("SE(2)", cc), ("von Karman", cc_vk), ("SE(3)", cc_se3)] {
        for &ne in meshes {
            let c = cost(spec, ne, 256, if ne >= 120 { 2 } else { reps })?;
            progress(&format!("{name} {ne} elements 256 steps: plain {:.2} ms, Newton {:.2} ms", c.plain_ms, c.newton_ms));
            rows.push((name, c));
        }
        let steps: &[usize] = if sc.quick { &[64] } else { &[64, 128, 512, 1024] };
        for &ns in steps {
            let c = cost(spec, 30, ns, reps)?;
            progress(&format!("{name} 30 elements {ns} steps: plain {:.2} ms, Newton {:.2} ms", c.plain_ms, c.newton_ms));
            rows.push((name, c));
        }
    }
    for (name, c) in &rows {
        let _ = writeln!(
            md,
            "| {name} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            c.elements,
            c.ndof,
            c.steps,
            c.plain_ms,
            c.newton_ms,
            c.newton_2t_ms,
            c.full_ms,
            1e3 * c.recursion_flops / (rate * 1e9),
            c.half_newton_ms,
            c.newton_per_step
        );
    }

    Ok(())
}

/// One mesh of the solver comparison ([`krylov_section`]).
struct SolverRow {
    ndof: usize,
    plain_ms: f64,
    /// half-period evaluations: with the n + 1 columns, taped, and with all 2n + 1 columns
    direct_eval_ms: f64,
    taped_ms: f64,
    full_ms: f64,
    /// one directional derivative over the taped half period
    direction_ms: f64,
    /// the direct solver's dense bordered solve (SVD) of one iteration
    dense_solve_ms: f64,
    /// one continuation step from the same checkpoint, each solver: wall ms and iterations
    point_direct_ms: f64,
    point_krylov_ms: f64,
    iterations: (usize, usize),
    /// GMRES directions per solve in the Krylov step
    directions_per_solve: f64,
    /// relative frequency difference of the two steps' points
    frequency_difference: f64,
    /// the two steps' stability labels agree
    labels_agree: bool,
    /// the next matrix-free points: their mean wall ms, how many were finished with a full
    /// evaluation (a renewed preconditioner), and per point the tangent's GMRES directions,
    /// the Arnoldi perturbations and the multipliers found
    next_krylov_ms: f64,
    next_points: usize,
    renewed: usize,
    /// points whose Arnoldi reading was left unresolved and finished in full
    fallbacks: usize,
    /// points whose Arnoldi ran on the half-period map (orbits that are their own half turn)
    half_maps: usize,
    tangent_directions: f64,
    arnoldi_perturbations: f64,
    multipliers: f64,
}

/// Matrix-free points after the measured step, for the per-point mean of the Krylov section.
const NEXT_POINTS: usize = 3;

/// The clamped-clamped NNM1 job (half-period shooting, 256 steps) on `elements`: both solvers
/// take the same continuation step (the third point, about 0.05 thickness on from the start),
/// and the parts of a Newton iteration are timed alone.
fn solver_row(spec: &JobSpec, elements: usize) -> Result<SolverRow, String> {
    use crate::nnm::LinearSolver;
    let mut spec = with_mesh(spec, elements, spec.integration.steps_per_period);
    spec.integration.linear_solver = crate::job::spec::LinearSolverSpec::Krylov;
    let model = build::model(&spec).map_err(|e| e.to_string())?;
    let m = model.as_ref();
    let n = m.ndof();
    let mut sink = Collect(Vec::new());
    let mut krylov = build::continuation(&spec, m, 1);
    let p0 = krylov.start(&mut sink).map_err(|e| e.to_string())?.ok_or("cancelled")?;
    let p1 = match krylov.step_from(&p0.checkpoint, &mut sink).map_err(|e| e.to_string())? {
        Step::Point(p) => *p,
        Step::Stop(s) => return Err(format!("second point: {}", s.as_str())),
    };
    let (s0, d0, _) = krylov.krylov_counts();
    let (renewed0, fallbacks0, tangent0, arnoldi0, half0) = {
        let k = krylov.krylov_state();
        (k.renewed, k.fallbacks, k.tangent_directions, k.arnoldi_perturbations, k.half_maps)
    };
    let t = Instant::now();
    let pk = match krylov.step_from(&p1.checkpoint, &mut sink).map_err(|e| e.to_string())? {
        Step::Point(p) => *p,
        Step::Stop(s) => return Err(format!("third point (krylov): {}", s.as_str())),
    };
    let point_krylov_ms = 1e3 * t.elapsed().as_secs_f64();
    let (s1, d1, _) = krylov.krylov_counts();
    let (mut cp_next, mut found) = (pk.checkpoint.clone(), pk.multipliers.len());
    let t = Instant::now();
    for i in 0..NEXT_POINTS {
        match krylov.step_from(&cp_next, &mut sink).map_err(|e| e.to_string())? {
            Step::Point(p) => {
                found += p.multipliers.len();
                cp_next = p.checkpoint;
            }
            Step::Stop(s) => return Err(format!("point {} (krylov): {}", i + 3, s.as_str())),
        }
    }
    let next_krylov_ms = 1e3 * t.elapsed().as_secs_f64() / NEXT_POINTS as f64;
    let k = krylov.krylov_state();
    let per = |x: usize| x as f64 / (NEXT_POINTS + 1) as f64;
    let (renewed, fallbacks, tangent_directions, arnoldi_perturbations, half_maps) =
        (k.renewed - renewed0, k.fallbacks - fallbacks0, per(k.tangent_directions - tangent0), per(k.arnoldi_perturbations - arnoldi0), k.half_maps - half0);
    let mut params = build::params(&spec, 1);
    params.integrator.linear_solver = LinearSolver::Direct;
    let mut direct = crate::nnm::Continuation::with_params(m, params.clone());
    let t = Instant::now();
    let pd = match direct.step_from(&p1.checkpoint, &mut sink).map_err(|e| e.to_string())? {
        Step::Point(p) => *p,
        Step::Stop(s) => return Err(format!("third point (direct): {}", s.as_str())),
    };
    let point_direct_ms = 1e3 * t.elapsed().as_secs_f64();
    // the parts, at the second point's orbit (q̄ = 0 on its base)
    let cp = &p1.checkpoint;
    let mut shooter = Shooter::new(m, &params.integrator);
    let zero = vec![0.0; n];
    let reps = if elements >= 240 { 1 } else { 3 };
    let steps = params.integrator.steps_per_period;
    let plain_ms = 1e3
        * best_of(reps, || {
            let s = shooter.stepper.initial_state(&cp.q_base, &zero).expect("start");
            drop(integrate(&mut shooter.stepper, &s.q, &zero, cp.period_s, steps, None, &mut Silent).expect("plain period"));
        });
    let mut jac = Vec::new();
    let direct_eval_ms = 1e3
        * best_of(reps, || {
            jac = shooter.evaluate(&cp.q_base, &[], &zero, cp.period_s, Some(Columns::CORRECTOR), &mut Silent).expect("evaluation").jacobian.expect("columns")
        });
    let full_ms = 1e3 * best_of(1, || drop(shooter.evaluate(&cp.q_base, &[], &zero, cp.period_s, Some(Columns::ALL), &mut Silent).expect("full evaluation")));
    let mut ev = None;
    let taped_ms = 1e3
        * best_of(reps, || {
            ev = Some(shooter.evaluate_taped(&cp.q_base, &zero, cp.period_s, crate::nnm::TapeSpan::Shooting, &mut Silent).expect("taped evaluation"))
        });
    let ev = ev.expect("evaluated");
    let mut op = shooter.operator(&ev, &zero);
    let dir: Vec<f64> = (0..n).map(|i| ((i * 7919) % 1000) as f64 / 500.0 - 1.0).collect();
    drop(shooter.jvp(&mut op, &dir, 0.0));
    let direction_ms = 1e3 * best_of(3 * reps, || drop(shooter.jvp(&mut op, &dir, 0.0)));
    let rows = jac.len() / (n + 1);
    let dense_solve_ms = 1e3
        * best_of(reps, || {
            drop(crate::linalg::dense::lstsq_min_norm(&jac, rows, n + 1, &vec![1.0; rows], 1e-13));
        });
    Ok(SolverRow {
        ndof: n,
        plain_ms,
        direct_eval_ms,
        taped_ms,
        full_ms,
        direction_ms,
        dense_solve_ms,
        point_direct_ms,
        point_krylov_ms,
        iterations: (pd.iterations, pk.iterations),
        directions_per_solve: (d1 - d0) as f64 / (s1 - s0).max(1) as f64,
        frequency_difference: (pk.frequency_hz - pd.frequency_hz).abs() / pd.frequency_hz,
        labels_agree: pk.stable == pd.stable,
        next_krylov_ms,
        next_points: NEXT_POINTS,
        renewed,
        fallbacks,
        half_maps,
        tangent_directions,
        arnoldi_perturbations,
        multipliers: per(found),
    })
}

/// Direct against matrix-free shooting against the mesh: the parts of a Newton iteration, in
/// plain periods, and one continuation step by each solver from the same checkpoint.
fn krylov_section(md: &mut String, meshes: &[usize], se3_meshes: &[usize], finest: &[usize], progress: &mut dyn FnMut(&str)) -> Result<(), String> {
    let cc = spec_of(include_str!("../jobs/cc-nnm1-se2.json"));
    let _ = writeln!(
        md,
        "## Newton-Krylov shooting against the mesh
"
    );
    let _ = writeln!(
        md,
        "The clamped-clamped NNM1 job (`jobs/cc-nnm1-se2.json`: half-period shooting, 256 steps per period) on each mesh; one thread. The parts are timed at the second branch point's orbit (best of 1-3): *plain* = one full period without sensitivities; *direct eval* = the half period with the n + 1 corrector columns; *dense solve* = the direct solver's SVD of its bordered system; *taped* = the half period with each step's linearisation recorded; *direction* = one directional derivative over the taped steps. *Krylov iteration* = taped + directions × direction, with the directions per GMRES solve of the step below; *direct iteration* = direct eval + dense solve. *Step* = one whole continuation step (corrector, tangent, multipliers; the direct solver's from the full 2n + 1-column evaluation) from the second point's checkpoint, each solver; iterations direct/Krylov, the relative difference of the two points' frequencies and whether their stability labels agree. The Krylov step finishes its point matrix-free (tangent by GMRES, multipliers by block Arnoldi) unless it renews its preconditioner; *next Krylov* = the mean of the {NEXT_POINTS} matrix-free steps after it, and over those four points: renewed preconditioners, fallbacks (points whose Arnoldi reading left the stability unresolved, finished with the full evaluation), points whose Arnoldi ran on the half-period map (an orbit that is its own half turn at T/2: each perturbation half a period), tangent directions, Arnoldi perturbations and multipliers found per point. Ratios are in plain periods.\n"
    );
    let _ = writeln!(
        md,
        "| model | elements | n | plain ms | direct eval ms | dense solve ms | full ms | taped ms | direction ms | directions/solve | direct iteration (periods) | Krylov iteration (periods) | step direct ms | step Krylov ms | step Krylov (periods) | iterations | Δf/f | labels | next Krylov (periods) | renewed | fallbacks | half maps | tangent directions | Arnoldi perturbations | multipliers |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let se3 = se3_twin(&cc);
    for (name, spec, list) in [("SE(2)", &cc, meshes), ("SE(3)", &se3, se3_meshes), ("SE(2)", &cc, finest)] {
        for &ne in list {
            let r = solver_row(spec, ne)?;
            let krylov_it = r.taped_ms + r.directions_per_solve * r.direction_ms;
            let direct_it = r.direct_eval_ms + r.dense_solve_ms;
            let row = format!(
                "| {name} | {ne} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2} | {:.1} | {:.1} | {:.1} | {:.0} | {:.0} | {:.1} | {}/{} | {:.1e} | {} | {:.1} | {}/{} | {}/{} | {}/{} | {:.1} | {:.0} | {:.0} |",
                r.ndof,
                r.plain_ms,
                r.direct_eval_ms,
                r.dense_solve_ms,
                r.full_ms,
                r.taped_ms,
                r.direction_ms,
                r.directions_per_solve,
                direct_it / r.plain_ms,
                krylov_it / r.plain_ms,
                r.point_direct_ms,
                r.point_krylov_ms,
                r.point_krylov_ms / r.plain_ms,
                r.iterations.0,
                r.iterations.1,
                r.frequency_difference,
                if r.labels_agree { "agree" } else { "differ" },
                r.next_krylov_ms / r.plain_ms,
                r.renewed,
                r.next_points + 1,
                r.fallbacks,
                r.next_points + 1,
                r.half_maps,
                r.next_points + 1,
                r.tangent_directions,
                r.arnoldi_perturbations,
                r.multipliers
            );
            // the row as measured: a long run stopped early keeps what it has
            progress(&row);
            let _ = writeln!(md, "{row}");
        }
    }
    Ok(())
}

/// One solver's whole branch: each point and the wall time at which it was stored.
struct SolverBranch {
    points: Vec<(f64, BranchPoint)>,
    stop: String,
}

/// A sink that keeps every point with its wall time since `started`.
struct Timed {
    started: Instant,
    points: Vec<(f64, BranchPoint)>,
}

impl crate::nnm::Sink for Timed {
    fn accept(&mut self, p: &BranchPoint) -> Result<(), String> {
        self.points.push((self.started.elapsed().as_secs_f64(), p.clone()));
        Ok(())
    }
}

/// The cc NNM1 job on `elements` to its end (3 thicknesses, or `max_points`) by `solver`, on
/// one thread.
fn solver_branch(elements: usize, max_points: usize, solver: crate::job::spec::LinearSolverSpec) -> Result<SolverBranch, String> {
    let mut spec = spec_of(include_str!("../jobs/cc-nnm1-se2.json"));
    spec.beam.elements = elements;
    spec.integration.linear_solver = solver;
    spec.continuation.max_points = max_points;
    let model = build::model(&spec).map_err(|e| e.to_string())?;
    let mut sink = Timed { started: Instant::now(), points: Vec::new() };
    let stop = build::continuation(&spec, model.as_ref(), 1).run(None, 0, &mut sink).map_err(|e| e.to_string())?;
    Ok(SolverBranch { points: sink.points, stop: stop.as_str().to_string() })
}

/// The cc NNM1 branch on `elements` traced by each solver, the two side by side on one thread
/// each: wall times to 1 and 2.5 thicknesses and to the end, and how far the two branches are
/// the same orbits with the same stability labels.
fn krylov_branch_section(md: &mut String, elements: usize, max_points: usize, progress: &mut dyn FnMut(&str)) -> Result<(), String> {
    use crate::job::spec::LinearSolverSpec;
    let solvers = [LinearSolverSpec::Direct, LinearSolverSpec::Krylov];
    let name = |s: LinearSolverSpec| if s == LinearSolverSpec::Direct { "direct" } else { "krylov" };
    let runs = crate::parallel::each(
        solvers.len(),
        solvers.len(),
        |i| solver_branch(elements, max_points, solvers[i]),
        |i, r| match r {
            Ok(b) => progress(&format!(
                "{elements}-element branch, {}: {} points in {:.0} s, {}",
                name(solvers[i]),
                b.points.len(),
                b.points.last().map_or(0.0, |p| p.0),
                b.stop
            )),
            Err(e) => progress(&format!("{elements}-element branch, {}: failed: {e}", name(solvers[i]))),
        },
    );
    let runs: Vec<SolverBranch> = runs.into_iter().collect::<Result<_, _>>()?;
    let _ = writeln!(md, "\n### The cc NNM1 branch at {elements} elements, both solvers\n");
    let _ = writeln!(
        md,
        "`jobs/cc-nnm1-se2.json` with `beam.elements = {elements}` (at most {max_points} points), traced by each \
         `integration.linear_solver`, the two runs side by side on one thread each. *To A thicknesses*: the wall \
         time at which the first point whose first probe reaches A was stored (its seq in brackets). *Same orbits*: \
         the points, from the start, whose frequencies the two runs share to 1e-8 relative (the steps of the two \
         runs differ once a corrector takes another count of iterations); *labels*: of those, the points whose \
         stability labels agree, and how many are unstable.\n"
    );
    let _ = writeln!(md, "| solver | to 1 thickness s | to 2.5 thicknesses s | to the end s | points | stop | last point | unstable |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    let reach = |b: &SolverBranch, a: f64| {
        b.points.iter().find(|(_, p)| p.probes.first().is_some_and(|pr| pr[0] >= a)).map_or("-".to_string(), |(t, p)| format!("{t:.1} ({})", p.seq))
    };
    for (s, b) in solvers.iter().zip(&runs) {
        let (t_end, last) = b.points.last().map(|(t, p)| (*t, p)).ok_or("no point")?;
        let _ = writeln!(
            md,
            "| {} | {} | {} | {t_end:.1} | {} | {} | {:.4} Hz, {:.4} thicknesses | {} |",
            name(*s),
            reach(b, 1.0),
            reach(b, 2.5),
            b.points.len(),
            b.stop,
            last.frequency_hz,
            last.probes.first().map_or(f64::NAN, |pr| pr[0]),
            b.points.iter().filter(|(_, p)| !p.stable).count()
        );
    }
    let (direct, krylov) = (&runs[0].points, &runs[1].points);
    // (direct point, krylov point, relative difference of their frequencies) while they agree
    let same: Vec<(&BranchPoint, &BranchPoint, f64)> = direct
        .iter()
        .zip(krylov)
        .map(|((_, d), (_, k))| (d, k, ((d.frequency_hz - k.frequency_hz) / d.frequency_hz).abs()))
        .take_while(|(_, _, rel)| *rel <= 1e-8)
        .collect();
    let worst = same.iter().map(|(_, _, rel)| *rel).fold(0.0, f64::max);
    let agree = same.iter().filter(|(d, k, _)| d.stable == k.stable).count();
    let unstable = same.iter().filter(|(d, _, _)| !d.stable).count();
    let _ = writeln!(
        md,
        "\nSame orbits: points 0-{} of {} and {} ({} points, frequencies within {worst:.1e} relative); labels: {agree} of them \
         agree, {unstable} unstable by the direct solver.",
        same.len().saturating_sub(1),
        direct.len(),
        krylov.len(),
        same.len()
    );
    Ok(())
}

/// Banded against dense LU for the iteration matrix and its n + 1 right-hand sides.
fn lu_section(md: &mut String, sc: &Scenes, progress: &mut dyn FnMut(&str)) -> Result<(), String> {
    let (reps, meshes, cc) = (sc.reps, sc.meshes(), &sc.cc);
    let _ = writeln!(md, "\n## Banded against dense LU: the iteration matrix and n + 1 right-hand sides\n");
    let _ = writeln!(
        md,
        "One step's work on S_t at a converged state of the clamped-clamped beam (one thickness): factor it \
         and solve for n + 1 columns. *Band* is lienm's banded LU (kl = ku = 5, partial pivoting) with its \
         chunked 8-column solve (the recursion solves with the same factors packed to their nonzeros, \
         `linalg/packed.rs`, with the same bits); *dense* is faer's partial-pivoting LU with blocked \
         (BLAS-3) solves on the same matrix. Best of {reps}, one thread.\n"
    );
    let _ = writeln!(md, "| elements | n | band µs | dense µs | dense / band | max difference |");
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for &ne in meshes {
        let (band_us, dense_us, n, diff) = lu_comparison(cc, ne, reps)?;
        progress(&format!("LU {ne} elements: band {band_us:.1} us, dense {dense_us:.1} us"));
        let _ = writeln!(md, "| {ne} | {n} | {band_us:.1} | {dense_us:.1} | {:.1} | {diff:.1e} |", dense_us / band_us);
    }

    Ok(())
}

/// The same plain period in Exudyn, side by side in this run.
fn exudyn_section(md: &mut String, sc: &Scenes, progress: &mut dyn FnMut(&str)) -> Result<(), String> {
    let (reps, cc) = (sc.reps, &sc.cc);
    let _ = writeln!(md, "\n## One plain period against Exudyn\n");
    let mut consistent = cc.clone();
    consistent.model.mass = crate::beam::MassKind::ConsistentLinear;
    let lumped = cost(cc, 30, 256, reps)?;
    let cons = cost(&consistent, 30, 256, reps)?;
    progress(&format!("consistent mass 30 elements: plain {:.2} ms", cons.plain_ms));
    let _ = writeln!(
        md,
        "The same clamped-clamped beam (30 elements, 256 trapezoidal steps per linear period, released at rest from \
         mode 1 at one thickness, one thread) in [Exudyn](https://github.com/jgerstmayr/EXUDYN)'s 2D geometrically \
         exact beam (`benches/exudyn/cc_period.py`, run by this command). Exudyn's element has a consistent mass \
         and solves 6 Lagrange multipliers for the clamps; lienm's `consistent_linear` mass is the like-for-like row \
         (same linear frequency to 6 digits). Exudyn's Newton stops on the force residual (relative 1e-10 of the \
         predictor's), lienm's on the increment (1e-12 of |x|); both are converged far below the step's error.\n"
    );
    let _ = writeln!(md, "| code | mass | Newton | best ms/period | Newton it/step | lienm ratio |");
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    let _ = writeln!(md, "| lienm | lumped (default) | simplified, S_t reused across steps | {:.2} | {:.2} | |", lumped.plain_ms, lumped.newton_per_step);
    let _ = writeln!(md, "| lienm | consistent_linear | simplified, S_t reused across steps | {:.2} | {:.2} | 1 |", cons.plain_ms, cons.newton_per_step);
    match exudyn_period() {
        Ok(x) => {
            for (label, key, it) in [
                ("modified Newton (its default), sparse LU", "modified_newton_sparse_best_s_per_period", "modified_newton_sparse_newton_iterations_per_step"),
                ("full Newton, sparse LU", "best_s_per_period", "newton_iterations_per_step"),
                ("all its defaults (modified, dense LU, relTol 1e-8)", "exudyn_defaults_best_s_per_period", "exudyn_defaults_newton_iterations_per_step"),
            ] {
                let (ms, its) = (1e3 * x[key].as_f64().unwrap_or(f64::NAN), x[it].as_f64().unwrap_or(f64::NAN));
                let _ = writeln!(
                    md,
                    "| Exudyn {} | consistent | {label} | {ms:.2} | {its:.2} | {:.1}x faster |",
                    x["exudyn_version"].as_str().unwrap_or("?"),
                    ms / cons.plain_ms
                );
            }
            progress("exudyn: measured");
        }
        Err(e) => {
            progress(&format!("exudyn: {e}"));
            let _ = writeln!(md, "| Exudyn | | not measured: {e} | | | |");
        }
    }

    Ok(())
}

/// Work-precision: the frequency at a fixed amplitude against mesh, step and model. A failed
/// measurement is reported in its table, not fatal.
fn work_precision_section(md: &mut String, sc: &Scenes, progress: &mut dyn FnMut(&str)) {
    let (cc, cc_vk, cant, cant_vk) = (&sc.cc, &sc.cc_vk, &sc.cant, &sc.cant_vk);
    let _ = writeln!(md, "\n## Work-precision: frequency at a fixed amplitude\n");
    // 0.5 thickness keeps the clamped-clamped orbit below its 5:1 tongue (near 1 thickness the 10-element
    // branch has two orbits of the same amplitude, one in the tongue)
    let (cc_amp, cant_amp) = (0.5, 5.0);
    let _ = writeln!(
        md,
        "The NNM1 orbit whose probe amplitude is exactly A (mid-span A = {cc_amp} thickness on the \
         clamped-clamped beam, tip A = {cant_amp} thicknesses on the cantilever): the branch is traced \
         from 0.1 thickness with max_step 1, and the last step redone by secant until the amplitude \
         matches to 1e-9. *Error* is against the SE(2) reference of the same scene: the finest mesh \
         of the table, Richardson-extrapolated in the step (error ∝ h², from the two finest step \
         counts). The von Karman rows therefore include the model's own error, which no step or \
         mesh removes. *s/orbit* is the mean wall time of one converged orbit along the branch.\n"
    );
    let (meshes, steps): (&[usize], &[usize]) = if sc.quick { (&[10], &[64, 128]) } else { (&[10, 20, 40], &[64, 128, 256, 512, 1024]) };
    for (scene, se, vk, amp) in [("clamped-clamped NNM1", cc, cc_vk, cc_amp), ("cantilever NNM1", cant, cant_vk, cant_amp)] {
        let fine = *meshes.last().unwrap();
        let (na, nb) = (steps[steps.len() - 2], steps[steps.len() - 1]);
        // a failed reference is reported in the table, not fatal: the rest stays measured
        let (fa, fb) = match (at_amplitude(se, fine, na, amp), at_amplitude(se, fine, nb, amp)) {
            (Ok(a), Ok(b)) => (a, b),
            (Err(e), _) | (_, Err(e)) => {
                progress(&format!("{scene}: reference failed: {e}"));
                let _ = writeln!(md, "### {scene}, A = {amp}: the SE(2) reference ({fine} elements, {na} and {nb} steps) failed: {e}\n");
                continue;
            }
        };
        let reference = fb.frequency_hz + (fb.frequency_hz - fa.frequency_hz) / (((nb * nb) as f64 / (na * na) as f64) - 1.0);
        progress(&format!("{scene}: reference {reference:.9} Hz"));
        let _ =
            writeln!(md, "### {scene}, A = {amp} thickness(es): reference f = {reference:.7} Hz (SE(2), {fine} elements, Richardson of {na} and {nb} steps)\n");
        let _ = writeln!(md, "| model | elements | steps/period | f Hz | relative error | s/orbit | points to A | s to A |");
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
        for (name, spec) in [("SE(2)", se), ("von Karman", vk)] {
            for &ne in meshes {
                for &ns in steps {
                    let r = if name == "SE(2)" && ne == fine && ns == na {
                        Ok(fa.clone())
                    } else if name == "SE(2)" && ne == fine && ns == nb {
                        Ok(fb.clone())
                    } else {
                        at_amplitude(spec, ne, ns, amp)
                    };
                    match r {
                        Ok(r) => {
                            let err = (r.frequency_hz - reference) / reference;
                            progress(&format!("{scene} {name} {ne} el {ns} steps: {:.9} Hz, error {err:.2e}", r.frequency_hz));
                            let _ = writeln!(
                                md,
                                "| {name} | {ne} | {ns} | {:.7} | {err:.2e} | {:.3} | {} | {:.1} |",
                                r.frequency_hz, r.seconds_per_orbit, r.points, r.seconds
                            );
                        }
                        Err(e) => {
                            progress(&format!("{scene} {name} {ne} el {ns} steps: {e}"));
                            let _ = writeln!(md, "| {name} | {ne} | {ns} | failed: {e} | | | | |");
                        }
                    }
                }
            }
        }
        let _ = writeln!(md);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A section is replaced in place, inserted before another, or appended; the rest of the
    /// file stays as it was.
    #[test]
    fn splice_replaces_only_its_section() {
        let old = "# B\n\n## A\n\nx\n\n## Hard cases\n\nold\n\n### sub\n\nold\n\n## Campaign throughput\n\nkept\n";
        let new = splice(old, HARD, "## Hard cases\n\nnew\n", "## Campaign throughput");
        assert_eq!(new, "# B\n\n## A\n\nx\n\n## Hard cases\n\nnew\n\n## Campaign throughput\n\nkept\n");
        let without = "# B\n\n## A\n\nx\n\n## Campaign throughput\n\nkept\n";
        assert_eq!(splice(without, HARD, "## Hard cases\n\nnew", "## Campaign throughput"), new);
        assert_eq!(splice("# B\n", HARD, "## Hard cases\n\nnew", "## C"), "# B\n\n## Hard cases\n\nnew\n");
        // the last section of a file is replaced to the end
        assert_eq!(splice("# B\n\n## Hard cases\n\nold\n", HARD, "## Hard cases\n\nnew", "## C"), "# B\n\n## Hard cases\n\nnew\n");
    }

    /// The whole-branch table of `--krylov` runs both solvers to the same end and reads their
    /// first points as the same orbits with the same labels (10 elements, 12 points).
    #[test]
    fn both_solvers_branch_table_reads_the_same_orbits() {
        let mut md = String::new();
        let mut lines = Vec::new();
        krylov_branch_section(&mut md, 10, 12, &mut |l| lines.push(l.to_string())).unwrap();
        assert_eq!(lines.len(), 2, "{lines:?}");
        let rows: Vec<&str> = md.lines().filter(|l| l.starts_with("| direct |") || l.starts_with("| krylov |")).collect();
        assert_eq!(rows.len(), 2, "{md}");
        assert!(rows.iter().all(|r| r.contains("| 12 | max_points |")), "{md}");
        assert!(md.contains("Same orbits: points 0-11 of 12 and 12 (12 points"), "{md}");
        assert!(md.contains("labels: 12 of them agree"), "{md}");
    }

    /// The fixed-amplitude orbit of the work-precision study lands on the amplitude asked for,
    /// and its frequency lies between those of the branch points around it (a hardening
    /// cantilever NNM1, 6 elements, 64 steps).
    #[test]
    fn orbit_at_a_fixed_amplitude_hits_it() {
        let spec = spec_of(include_str!("../jobs/cantilever-nnm1-se2.json"));
        let r = at_amplitude(&spec, 6, 64, 3.0).unwrap();
        assert!((r.amplitude - 3.0).abs() < 3e-9, "amplitude {}", r.amplitude);
        let lin = at_amplitude(&spec, 6, 64, 0.2).unwrap();
        assert!(r.frequency_hz > lin.frequency_hz, "hardening: {} vs {}", r.frequency_hz, lin.frequency_hz);
    }
}
