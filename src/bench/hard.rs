//! The hard-case suite (`lienm bench --hard`): the scenes a user meets off the paper's runs
//! (many steps per period, fine meshes, slender, stocky and long beams, extreme but legal
//! numbers, a beam rolled twice round), each run as a job runs it, with what it reached, what
//! it cost and how well its orbits hold. Timings are reported, never asserted.

use super::spec_of;
use crate::integrate::{Observer, State, integrate};
use crate::job::{JobSpec, build};
use crate::nnm::Collect;
use crate::nnm::{BranchPoint, Sink, StopReason};
use std::fmt::Write as _;
use std::sync::mpsc::Sender;
use std::time::Instant;

const CANTILEVER: &str = include_str!("../../jobs/cantilever-nnm1-se2.json");
const CLAMPED: &str = include_str!("../../jobs/cc-nnm1-se2.json");
const ROLLUP: &str = include_str!("../../jobs/static-rollup.json");

/// Point caps of the full suite where the whole branch would take longer than the suite's
/// budget; the row says so and gives the cost per point to extrapolate.
const CAP_CANTILEVER_1024: usize = 250;
const CAP_CANTILEVER_4096: usize = 30;
const CAP_CC_120: usize = 6;
/// points of each extreme-number row: enough to see the backbone leave the linear frequency
const CAP_EXTREME: usize = 40;
/// every continuation row of `--quick`
const QUICK_POINTS: usize = 3;
/// stored orbits integrated again for the energy column, evenly spread, first and last included
const ENERGY_SAMPLES: usize = 16;

/// One continuation row: a bundled spec changed.
struct Case {
    name: String,
    spec: JobSpec,
    /// the suite's point cap, when it is below the spec's own `max_points`
    cap: Option<usize>,
}

/// What one continuation row measured.
struct Row {
    name: String,
    target: Option<f64>,
    cap: Option<usize>,
    /// the stop reason, or the engine's error
    stop: Result<StopReason, String>,
    points: usize,
    seconds: f64,
    worst_residual: f64,
    max_probe: f64,
    linear_hz: f64,
    last_hz: f64,
    /// largest `|E(t) - E(0)| / E(0)` over one period of the sampled stored orbits, and how
    /// many were sampled
    energy: Result<(f64, usize), String>,
    /// points holding NaN or an infinity (the store would refuse them)
    non_finite: usize,
}

fn case(name: &str, text: &str, change: impl FnOnce(&mut JobSpec), cap: Option<usize>) -> Case {
    let mut spec = spec_of(text);
    change(&mut spec);
    if let Some(c) = cap {
        spec.continuation.max_points = spec.continuation.max_points.min(c);
    }
    Case { name: name.to_string(), spec, cap }
}

/// A square section of side `h`, in place of the bundled 10 mm one.
fn square(spec: &mut JobSpec, h: f64) {
    let s = &mut spec.beam.section;
    s.area_m2 = h * h;
    s.second_moment_m4 = h.powi(4) / 12.0;
    s.thickness_m = h;
}

/// All lengths of the beam times `k` (section with them): the same beam in other units of
/// length, whose backbone against thicknesses is the same.
fn scaled(spec: &mut JobSpec, k: f64) {
    spec.beam.length_m *= k;
    let s = &mut spec.beam.section;
    s.area_m2 *= k * k;
    s.second_moment_m4 *= k.powi(4);
    s.thickness_m *= k;
}

/// A change of a bundled spec.
type Change = fn(&mut JobSpec);

/// The rows, the most expensive first ([`run`] starts from the cheapest).
fn cases() -> Vec<Case> {
    let steps = |n: usize| move |s: &mut JobSpec| s.integration.steps_per_period = n;
    let mut v = vec![
        case("cantilever NNM1, 256 steps", CANTILEVER, steps(256), None),
        case("cantilever NNM1, 1024 steps", CANTILEVER, steps(1024), Some(CAP_CANTILEVER_1024)),
        case("cantilever NNM1, 4096 steps", CANTILEVER, steps(4096), Some(CAP_CANTILEVER_4096)),
        case(
            "clamped-clamped NNM1, 120 elements, 1024 steps",
            CLAMPED,
            |s| {
                s.beam.elements = 120;
                s.integration.steps_per_period = 1024;
            },
            Some(CAP_CC_120),
        ),
        case("clamped-clamped NNM1, slender 1 mm square", CLAMPED, |s| square(s, 1e-3), None),
        case("clamped-clamped NNM1, stocky 50 mm square", CLAMPED, |s| square(s, 5e-2), None),
        case("clamped-clamped NNM1, 10 m long", CLAMPED, |s| s.beam.length_m = 10.0, None),
    ];
    let extreme: [(&str, Change); 8] = [
        ("E x 1e150 (2.1e161 Pa)", |s| s.beam.material.youngs_modulus_pa *= 1e150),
        ("E x 1e-150 (2.1e-139 Pa)", |s| s.beam.material.youngs_modulus_pa *= 1e-150),
        ("rho x 1e150", |s| s.beam.material.density_kg_m3 *= 1e150),
        ("rho x 1e-150", |s| s.beam.material.density_kg_m3 *= 1e-150),
        ("largest legal E (f64::MAX Pa)", |s| s.beam.material.youngs_modulus_pa = f64::MAX),
        ("lengths x 1e-6 (L = 1 um)", |s| scaled(s, 1e-6)),
        ("lengths x 1e6 (L = 1000 km)", |s| scaled(s, 1e6)),
        ("L = 1e-300 m, section as given", |s| s.beam.length_m = 1e-300),
    ];
    for (name, change) in extreme {
        v.push(case(&format!("clamped-clamped NNM1, {name}"), CLAMPED, change, Some(CAP_EXTREME)));
    }
    v
}

/// The smoke version: every row, on at most 10 elements and 512 steps, for a few points.
fn quick(mut c: Case) -> Case {
    c.spec.beam.elements = c.spec.beam.elements.min(10);
    c.spec.integration.steps_per_period = c.spec.integration.steps_per_period.min(512);
    c.spec.continuation.max_points = QUICK_POINTS;
    c.cap = Some(QUICK_POINTS);
    c
}

/// Largest relative energy deviation along one period of each of up to [`ENERGY_SAMPLES`]
/// stored orbits, integrated again from their checkpoints with the job's stepper and steps.
fn energy_deviation(spec: &JobSpec, model: &dyn crate::model::Model, pts: &[BranchPoint]) -> Result<(f64, usize), String> {
    struct Energy<'a> {
        model: &'a dyn crate::model::Model,
        e0: f64,
        max_dev: f64,
    }
    impl Observer for Energy<'_> {
        fn observe(&mut self, step: usize, _t: f64, s: &State) {
            let e = crate::integrate::energy(self.model, s);
            if step == 0 {
                self.e0 = e;
            }
            self.max_dev = self.max_dev.max(((e - self.e0) / self.e0).abs());
        }
    }
    if pts.is_empty() {
        return Err("no orbit".into());
    }
    let take = ENERGY_SAMPLES.min(pts.len());
    let picks: Vec<usize> = if take == 1 { vec![0] } else { (0..take).map(|k| k * (pts.len() - 1) / (take - 1)).collect() };
    let mut shooter = build::shooter(spec, model, 1);
    let steps = spec.integration.steps_per_period;
    let mut worst = 0.0f64;
    for &i in &picks {
        let cp = &pts[i].checkpoint;
        let v0 = if cp.v_base.is_empty() { vec![0.0; model.ndof()] } else { cp.v_base.clone() };
        let mut obs = Energy { model, e0: 0.0, max_dev: 0.0 };
        integrate(&mut shooter.stepper, &cp.q_base, &v0, cp.period_s, steps, None, &mut obs).map_err(|e| format!("orbit {i}: {e}"))?;
        worst = worst.max(obs.max_dev);
    }
    Ok((worst, picks.len()))
}

/// Forwards each point to the collection and a progress line every 50 points.
struct Watch<'a> {
    all: Collect,
    name: &'a str,
    tx: &'a Sender<Msg>,
}

impl Sink for Watch<'_> {
    fn accept(&mut self, p: &BranchPoint) -> Result<(), String> {
        if p.seq > 0 && p.seq.is_multiple_of(50) {
            let _ = self.tx.send(Msg::Line(format!("{}: point {} at {:.3} thicknesses, {:.4} Hz", self.name, p.seq, p.probes[0][0], p.frequency_hz)));
        }
        self.all.accept(p)
    }
}

enum Msg {
    Line(String),
    Done(usize, Row),
}

fn run_case(c: &Case, tx: &Sender<Msg>) -> Row {
    let mut row = Row {
        name: c.name.clone(),
        target: c.spec.continuation.max_probe_amplitude,
        cap: c.cap,
        stop: Err(String::new()),
        points: 0,
        seconds: 0.0,
        worst_residual: f64::NAN,
        max_probe: f64::NAN,
        linear_hz: f64::NAN,
        last_hz: f64::NAN,
        energy: Err("no orbit".into()),
        non_finite: 0,
    };
    // what `lienm run` and the service would refuse (job/scales.rs), the row says so
    if let Err(e) = c.spec.validate() {
        row.stop = Err(format!("refused: {e}"));
        return row;
    }
    let model = match build::model(&c.spec) {
        Ok(m) => m,
        Err(e) => {
            row.stop = Err(e.to_string());
            return row;
        }
    };
    if let Ok(modes) = crate::modal::linear_modes(model.as_ref()) {
        let k = c.spec.nnm.mode.saturating_sub(1);
        row.linear_hz = modes.get(k).map_or(f64::NAN, |m| m.frequency_hz);
    }
    let started = Instant::now();
    let mut sink = Watch { all: Collect(Vec::new()), name: &c.name, tx };
    row.stop = build::continuation(&c.spec, model.as_ref(), 1).run(None, 0, &mut sink).map_err(|e| e.to_string());
    row.seconds = started.elapsed().as_secs_f64();
    let pts = &sink.all.0;
    row.points = pts.len();
    row.non_finite = pts.iter().filter(|p| crate::store::rows::non_finite(p).is_some()).count();
    if let Some(last) = pts.last() {
        row.worst_residual = pts.iter().map(|p| p.residual).fold(0.0, f64::max);
        row.max_probe = pts.iter().map(|p| p.probes[0][0]).fold(0.0, f64::max);
        row.last_hz = last.frequency_hz;
        row.energy = energy_deviation(&c.spec, model.as_ref(), pts);
    }
    row
}

/// What a row that did not reach its target would need.
fn advice(r: &Row) -> String {
    match &r.stop {
        Ok(StopReason::MaxProbeAmplitude) => String::new(),
        Ok(StopReason::MaxPoints) if r.cap.is_some_and(|c| r.points >= c) => {
            format!("the suite's point cap ({} s/point): run the spec without it", fmt_num(r.seconds / r.points.max(1) as f64))
        }
        Ok(StopReason::MaxPoints) => "raise continuation.max_points".into(),
        Ok(StopReason::MinStep) => "more steps per period or a smaller continuation.max_step (docs/time-step.md)".into(),
        Ok(StopReason::ResidualFloor) => "start higher (nnm.start_amplitude_m) or loosen continuation.tolerance".into(),
        Ok(StopReason::BackToRest) => "the branch came back to rest: a tongue loop (skip_tongues_from_harmonic)".into(),
        Ok(s) => format!("stopped at {}", s.as_str()),
        Err(e) if e.starts_with("refused: ") => "give the spec in other units (docs/spec.md, \"Units\")".into(),
        Err(_) => "rescale the units (the numbers leave the range the solver's tolerances are set for)".into(),
    }
}

fn fmt_num(x: f64) -> String {
    if !x.is_finite() {
        "-".into()
    } else if x == 0.0 {
        "0".into()
    } else if (1e-2..1e4).contains(&x.abs()) {
        format!("{x:.3}")
    } else {
        format!("{x:.2e}")
    }
}

/// The cantilever rolled twice round by an end moment 4 pi EI/L, on `elements`: the fewest
/// load steps of 1, 2, 4, ... 64 that converge, the tip's distance from the root and its
/// rotation's error there, and the same with the bundled spec's load steps.
struct Rollup {
    elements: usize,
    /// (load steps, Newton iterations in all, tip distance m, rotation - 4 pi, seconds)
    fewest: Result<(usize, usize, f64, f64, f64), String>,
    given: Result<(usize, usize, f64, f64, f64), String>,
}

fn rollup(elements: usize) -> Rollup {
    let mut spec = spec_of(ROLLUP);
    spec.beam.elements = elements;
    let b = &spec.beam;
    let ei = b.material.youngs_modulus_pa * b.section.second_moment_m4;
    let moment = 4.0 * std::f64::consts::PI * ei / b.length_m;
    let beam = build::se2_beam(&spec);
    let solve = |steps: usize| {
        let t = Instant::now();
        let sol = crate::statics::solve_end_load(&beam, crate::statics::EndLoad { force_n: [0.0; 2], moment_nm: moment }, steps).map_err(|e| e.to_string())?;
        let f = sol.frames(&beam);
        let (root, tip) = (f[0], f[f.len() - 1]);
        let distance = (tip[0] - root[0]).hypot(tip[1] - root[1]);
        Ok::<_, String>((steps, sol.iterations.iter().sum(), distance, tip[2] - root[2] - 4.0 * std::f64::consts::PI, t.elapsed().as_secs_f64()))
    };
    let fewest = [1, 2, 4, 8, 16, 32, 64].into_iter().map(solve).find(Result::is_ok).unwrap_or_else(|| Err("no load-step count up to 64 converged".into()));
    Rollup { elements, fewest, given: solve(spec.load_steps) }
}

/// Runs the suite, `parallel` rows at a time on one core each, and hands `write` its
/// Markdown section (headed `## Hard cases`) after each finished row, the rows still running
/// marked so: a run stopped early leaves a section that says how far it got.
pub fn run(quick_run: bool, parallel: usize, progress: &mut dyn FnMut(&str), write: &mut dyn FnMut(&str)) {
    let mut list = cases();
    if quick_run {
        list = list.into_iter().map(quick).collect();
    }
    let header = Header { quick: quick_run, parallel: parallel.max(1), load_before: load_average(), started: Instant::now() };
    let rolls: Vec<Rollup> = [1, 10, 30].into_iter().map(rollup).collect();
    progress("rolled twice round: measured");
    let next = std::sync::atomic::AtomicUsize::new(0);
    let (tx, rx) = std::sync::mpsc::channel();
    let mut rows: Vec<Option<Row>> = list.iter().map(|_| None).collect();
    write(&section(&header, &list, &rows, &rolls));
    std::thread::scope(|scope| {
        for _ in 0..header.parallel {
            let (tx, next, list) = (tx.clone(), &next, &list);
            scope.spawn(move || {
                loop {
                    // the cheapest rows (listed last) first: a run stopped early has the most rows
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(i) = list.len().checked_sub(k + 1) else { break };
                    let _ = tx.send(Msg::Done(i, run_case(&list[i], &tx)));
                }
            });
        }
        drop(tx);
        for m in rx.iter() {
            match m {
                Msg::Line(l) => progress(&l),
                Msg::Done(i, r) => {
                    progress(&format!("{}: {} points in {:.0} s, {}", r.name, r.points, r.seconds, stop_text(&r)));
                    rows[i] = Some(r);
                    write(&section(&header, &list, &rows, &rolls));
                }
            }
        }
    });
}

struct Header {
    quick: bool,
    parallel: usize,
    load_before: String,
    started: Instant,
}

/// The section as it stands: the finished rows, and the others marked unfinished.
fn section(h: &Header, list: &[Case], rows: &[Option<Row>], rolls: &[Rollup]) -> String {
    let done = rows.iter().filter(|r| r.is_some()).count();
    let mut md = String::new();
    let _ = writeln!(md, "## Hard cases\n");
    let _ = writeln!(
        md,
        "Generated by `nice {} bench --hard{}` (this section alone; the rest of the file is kept) in {:.0} s{}, {} at a \
         time on one core each, load average {} at the start and {} at the end on {} cores: the machine was shared, so wall \
         times are upper bounds for one quiet core. Each row is a bundled spec changed as its name says, run as a job runs \
         it (`lienm run` without the store). *Reached*: the spec's `max_probe_amplitude` (thicknesses, first probe). \
         *Cap*: a point cap of this suite where the whole branch would take too long, so the row reaches only as far as \
         the cap lets it. *Residual*: the worst relative shooting residual of the stored points. *Energy*: the largest \
         |E(t) - E(0)| / E(0) over one period of up to {ENERGY_SAMPLES} stored orbits (evenly spread along the branch, first \
         and last included), each integrated again from its checkpoint with the job's stepper and steps: the trapezoidal \
         rule's bounded O(h²) error, not a drift. *Non-finite*: points holding NaN or an infinity (the store refuses them).\n",
        if cfg!(debug_assertions) { "target/debug/lienm" } else { "target/release/lienm" },
        if h.quick { " --quick" } else { "" },
        h.started.elapsed().as_secs_f64(),
        if done < rows.len() { format!(" (so far: {done} of {} rows finished)", rows.len()) } else { String::new() },
        h.parallel,
        h.load_before,
        load_average(),
        std::thread::available_parallelism().map_or(0, |n| n.get()),
    );
    let _ = writeln!(
        md,
        "| case | target | reached | stop | points | cap | wall s | s/point | worst residual | max probe | f lin → last Hz | energy | non-finite | to go further |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (c, r) in list.iter().zip(rows) {
        let Some(r) = r else {
            let _ = writeln!(md, "| {} | | not finished when this section was written | | | | | | | | | | | |", c.name);
            continue;
        };
        let reached = matches!(r.stop, Ok(StopReason::MaxProbeAmplitude));
        let energy = match &r.energy {
            Ok((e, n)) => format!("{e:.2e} ({n} orbits)"),
            Err(_) if r.points == 0 => "-".into(),
            Err(e) => format!("failed: {e}"),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {:.1} | {} | {} | {} | {} → {} | {} | {} | {} |",
            r.name,
            r.target.map_or("-".into(), fmt_num),
            if reached { "yes" } else { "no" },
            stop_text(r).replace('|', "/"),
            r.points,
            r.cap.map_or("-".into(), |c| c.to_string()),
            r.seconds,
            if r.points > 0 { fmt_num(r.seconds / r.points as f64) } else { "-".into() },
            if r.points > 0 { format!("{:.1e}", r.worst_residual) } else { "-".into() },
            fmt_num(r.max_probe),
            fmt_num(r.linear_hz),
            fmt_num(r.last_hz),
            energy,
            r.non_finite,
            advice(r).replace('|', "/"),
        );
    }
    let _ = writeln!(md, "\n### Cantilever statics rolled twice round\n");
    let _ = writeln!(
        md,
        "`jobs/static-rollup.json` with the end moment 4 pi EI/L (`lienm static`): the exact solution is a circle of \
         radius L/(4 pi) traversed twice, with the tip back on the root and turned by 4 pi. *Fewest load steps*: the \
         smallest of 1, 2, 4, ... 64 that converges; *distance*: |tip - root| (m); *rotation error*: tip rotation - 4 pi \
         (rad). The spec's own {} load steps beside it.\n",
        spec_of(ROLLUP).load_steps
    );
    let _ = writeln!(
        md,
        "| elements | fewest load steps | Newton iterations | distance m | rotation error rad | s | spec's steps: distance m | rotation error rad |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    for r in rolls {
        let given = match &r.given {
            Ok((_, _, d, rot, _)) => format!("{d:.1e} | {rot:.1e}"),
            Err(e) => format!("failed: {e} | "),
        };
        match &r.fewest {
            Ok((steps, it, d, rot, s)) => {
                let _ = writeln!(md, "| {} | {steps} | {it} | {d:.1e} | {rot:.1e} | {s:.4} | {given} |", r.elements);
            }
            Err(e) => {
                let _ = writeln!(md, "| {} | failed: {e} | | | | | {given} |", r.elements);
            }
        }
    }
    md
}

fn stop_text(r: &Row) -> String {
    match &r.stop {
        Ok(s) => s.as_str().to_string(),
        Err(e) => format!("error: {e}"),
    }
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg").ok().and_then(|s| s.split_whitespace().next().map(str::to_string)).unwrap_or_else(|| "?".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rolled twice round, the tip closes on the root and has turned by 4 pi, on one element
    /// as on thirty.
    #[test]
    fn a_cantilever_rolled_twice_round_closes() {
        for elements in [1, 30] {
            let r = rollup(elements);
            let (_, _, distance, rotation, _) = r.fewest.unwrap();
            assert!(distance < 1e-9 && rotation.abs() < 1e-9, "{elements} elements: distance {distance:e}, rotation error {rotation:e}");
        }
    }

    /// Every row but the extreme ones is a legal spec; of the extreme ones, those whose
    /// numbers leave f64's room (job/scales.rs) are refused by the validation, naming an input
    /// of the beam, and the rest are legal (the suite measures what the engine does with them).
    #[test]
    fn every_case_is_legal_or_refused_naming_its_input() {
        let mut refused = Vec::new();
        for c in cases() {
            match c.spec.validate() {
                Ok(()) => {}
                Err(e) if c.name.contains(" x 1e") || c.name.contains("legal E") || c.name.contains("1e-300") => {
                    assert!(e.field.starts_with("beam."), "{}: {e}", c.name);
                    refused.push(c.name);
                }
                Err(e) => panic!("{}: {e}", c.name),
            }
        }
        assert_eq!(refused.len(), 4, "{refused:?}");
        assert!(refused.iter().all(|n| n.contains(" E") || n.contains("1e-300")), "{refused:?}");
    }
}
