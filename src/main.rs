//! The `lienm` command line (interface.md §CLI). Every command reads a job spec (a file, or
//! `-` for stdin), prints a human summary or, with `--json`, one JSON document; errors go to
//! stderr with a non-zero exit code.

use clap::{Parser, Subcommand};
use lienm::job::{JobSpec, build};
use lienm::nnm::SpecialKind;
use lienm::store::{JobState, Location, Store};
use serde_json::json;
use std::io::Read;
use std::io::Write as _;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// `println!` and `print!` that end the process quietly when stdout is a pipe whose reader has
/// gone (`lienm points JOB | head`), as Unix tools do, instead of panicking; any other write
/// error still panics. They shadow the standard macros for this file.
macro_rules! println {
    ($($t:tt)*) => { stdout_or_exit(|w| writeln!(w, $($t)*)) };
}
macro_rules! print {
    ($($t:tt)*) => { stdout_or_exit(|w| write!(w, $($t)*)) };
}

fn stdout_or_exit(f: impl FnOnce(&mut std::io::StdoutLock<'static>) -> std::io::Result<()>) {
    if let Err(e) = f(&mut std::io::stdout().lock()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        panic!("failed printing to stdout: {e}");
    }
}

#[derive(Parser)]
#[command(
    name = "lienm",
    version,
    about = "Nonlinear normal modes of highly flexible beams on SE(2) and SE(3)",
    after_help = "Example: lienm run jobs/cc-nnm1-se2.json, then lienm plot JOB --out fep.svg; lienm serve for the HTTP service"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Linear modes about the reference state
    #[command(after_help = "Example: lienm modes jobs/cc-nnm1-se2.json --count 5")]
    Modes {
        /// job spec file (JSON, docs/spec.md), or - for stdin
        spec: String,
        /// number of modes to print
        #[arg(long, default_value_t = 10)]
        count: usize,
        /// print one JSON document instead of the human summary
        #[arg(long)]
        json: bool,
    },
    /// Free vibration in linear mode `nnm.mode`'s shape, released at rest with its largest
    /// transverse displacement equal to --amplitude (m)
    #[command(after_help = "Example: lienm simulate jobs/cantilever-nnm1-se2.json --amplitude 0.2 --periods 6")]
    Simulate {
        /// job spec file (JSON, docs/spec.md), or - for stdin
        spec: String,
        /// largest transverse displacement at the release, m
        #[arg(long)]
        amplitude: f64,
        /// periods to integrate (1 to 10000)
        #[arg(long, default_value_t = 10)]
        periods: usize,
        /// `static`: at rest in the equilibrium under the mode's inertia pattern λ M φ whose
        /// largest transverse displacement is the amplitude (SE(2) beams; the default there);
        /// `mode`: at rest in the linear mode scaled to the amplitude (the default elsewhere)
        #[arg(long, value_enum)]
        release: Option<ReleaseArg>,
        /// largest change of the total energy in one step, relative to the energy at the
        /// release: a step that makes more is split into halves (up to 64 substeps); 0 splits
        /// only steps the integrator cannot solve
        #[arg(long, value_name = "TOL", default_value_t = lienm::simulate::Run::STEP_ENERGY_TOL)]
        step_energy_tol: f64,
        /// print one JSON document instead of the human summary
        #[arg(long)]
        json: bool,
    },
    /// Runs one continuation job locally (the same code path as a service worker); every
    /// converged point is stored in the database --db before the next is computed
    #[command(after_help = "Example: lienm run jobs/cc-nnm1-se2.json --db lienm.db")]
    Run {
        /// job spec file (JSON, docs/spec.md), or - for stdin
        spec: String,
        /// database: a SQLite file (a path or sqlite://PATH) or postgres://USER@HOST/DB
        #[arg(long, default_value = "lienm.db")]
        db: String,
        /// seconds the job stays this run's without a heartbeat (beats come every sixth of
        /// it); after that a worker's reaper may take it over
        #[arg(long, default_value_t = 60)]
        lease_s: u64,
        /// print one JSON document instead of the human summary
        #[arg(long)]
        json: bool,
    },
    /// Continues a stored job from its last checkpoint, optionally with larger stopping limits
    #[command(after_help = "Example: lienm resume JOB --db lienm.db --max-points 800")]
    Resume {
        /// job id (as `lienm run` printed it, or from `lienm jobs`)
        job: String,
        /// database: a SQLite file (a path or sqlite://PATH) or postgres://USER@HOST/DB
        #[arg(long, default_value = "lienm.db")]
        db: String,
        /// raise continuation.max_points to this
        #[arg(long)]
        max_points: Option<usize>,
        /// seconds the job stays this run's without a heartbeat (as for run)
        #[arg(long, default_value_t = 60)]
        lease_s: u64,
        /// raise continuation.max_energy_j to this (J)
        #[arg(long)]
        max_energy_j: Option<f64>,
        /// print one JSON document instead of the human summary
        #[arg(long)]
        json: bool,
    },
    /// Queues a campaign: a base job spec and the axes to vary (mode, elements,
    /// steps_per_period, model, scene), one job per combination, every one validated before
    /// any is queued; `lienm worker` or `lienm serve` runs them (docs/interface.md "Campaigns")
    #[command(after_help = "Example: lienm campaign jobs/campaign-cc-mesh-steps.json --db lienm.db, then lienm worker --db lienm.db --exit-when-idle")]
    Campaign {
        /// campaign file (JSON), or - for stdin
        file: String,
        /// database: a SQLite file (a path or sqlite://PATH) or postgres://USER@HOST/DB
        #[arg(long, env = "LIENM_DB", default_value = "lienm.db")]
        db: String,
        /// print one JSON document instead of the human summary
        #[arg(long)]
        json: bool,
    },
    /// A campaign's results as one table: a row per job with its axis values, state, points,
    /// newest frequency, energy and probe amplitude, and stop reason
    #[command(after_help = "Example: lienm campaign-results CAMPAIGN --db lienm.db --format csv > results.csv")]
    CampaignResults {
        /// campaign id (as `lienm campaign` printed it)
        campaign: String,
        /// database: a SQLite file (a path or sqlite://PATH) or postgres://USER@HOST/DB
        #[arg(long, env = "LIENM_DB", default_value = "lienm.db")]
        db: String,
        /// csv or json
        #[arg(long, default_value = "csv")]
        format: String,
    },
    /// The jobs of a database, newest first (e.g. `lienm jobs --state failed`)
    #[command(after_help = "Example: lienm jobs --db lienm.db --state failed")]
    Jobs {
        /// database: a SQLite file (a path or sqlite://PATH) or postgres://USER@HOST/DB
        #[arg(long, default_value = "lienm.db")]
        db: String,
        /// only jobs in this state (queued, running, cancelling, cancelled, interrupted,
        /// succeeded, failed)
        #[arg(long)]
        state: Option<String>,
        /// print one JSON document instead of the human summary
        #[arg(long)]
        json: bool,
    },
    /// Stored branch points of a job
    #[command(after_help = "Example: lienm points JOB --db lienm.db --json")]
    Points {
        /// job id (as `lienm run` printed it, or from `lienm jobs`)
        job: String,
        /// database: a SQLite file (a path or sqlite://PATH) or postgres://USER@HOST/DB
        #[arg(long, default_value = "lienm.db")]
        db: String,
        /// print one JSON document instead of the human summary
        #[arg(long)]
        json: bool,
    },
    /// Where a stored branch crosses the K:1 resonances with linear mode --mode, however narrow
    /// their tongues: the mode's Floquet ratio at each point (recomputed from its checkpoint)
    /// and the integers it passes (docs/tongues.md)
    #[command(after_help = "Example: lienm crossings JOB --mode 3 --every 5")]
    Crossings {
        /// job id (as `lienm run` printed it, or from `lienm jobs`)
        job: String,
        /// the linear mode whose resonances are looked for (1-based)
        #[arg(long)]
        mode: usize,
        /// every how many stored points (1: all; each costs one full period with sensitivities)
        #[arg(long, default_value_t = 1)]
        every: usize,
        /// database: a SQLite file (a path or sqlite://PATH) or postgres://USER@HOST/DB
        #[arg(long, default_value = "lienm.db")]
        db: String,
        /// print one JSON document instead of the human summary
        #[arg(long)]
        json: bool,
    },
    /// SVG figures of stored branches: fep, amplitude, history, phase, spectrum, shape, section
    #[command(after_help = "Example: lienm plot JOB --kind history --seq 120 --out orbit.svg")]
    Plot {
        /// job ids, overlaid on one figure
        #[arg(required = true)]
        jobs: Vec<String>,
        /// fep (frequency-energy), amplitude, history, phase, spectrum, shape (SE(3): two
        /// projections) or section (SE(3): the probe's path in the cross-section plane)
        #[arg(long, default_value = "fep")]
        kind: String,
        /// point of the orbit plots (history, phase, spectrum, shape, section); default: the last point
        #[arg(long)]
        seq: Option<i64>,
        /// SVG file to write
        #[arg(long)]
        out: String,
        /// database: a SQLite file (a path or sqlite://PATH) or postgres://USER@HOST/DB
        #[arg(long, default_value = "lienm.db")]
        db: String,
        /// fep only: another job's branch with its frequency divided by K, as JOB:K (repeatable)
        #[arg(long)]
        divided: Vec<String>,
    },
    /// The HTTP service: queue, workers, checkpoints in SQLite or PostgreSQL (docs/service.md)
    #[command(after_help = "Example: LIENM_TOKEN=s3cret lienm serve --bind 0.0.0.0:8080 --workers 2")]
    Serve {
        /// database: a SQLite file (a path or sqlite://PATH) or postgres://USER@HOST/DB
        #[arg(long, env = "LIENM_DB", default_value = "lienm.db")]
        db: String,
        /// address to listen on; beyond loopback it needs a token or --insecure
        #[arg(long, default_value = "127.0.0.1:8080")]
        bind: String,
        /// worker threads (each runs one job); 0 serves the API only, with `lienm worker`
        /// processes running the jobs
        #[arg(long, default_value_t = 1)]
        workers: usize,
        /// require `Authorization: Bearer TOKEN`
        #[arg(long, env = "LIENM_TOKEN")]
        token: Option<String>,
        /// how many times a job may be started before a crash (kill -9, power loss) fails it:
        /// with 3, the third crash in a row fails the job; a shutdown by SIGTERM or Ctrl-C
        /// spends nothing, and a resume starts the count again
        #[arg(long, default_value_t = 3)]
        max_attempts: i64,
        /// cap the database file at this many pages (4 KiB each): a quota
        #[arg(long)]
        max_db_pages: Option<u64>,
        /// listen beyond loopback without a bearer token (anyone who reaches the port can
        /// submit, cancel and resume jobs)
        #[arg(long)]
        insecure: bool,
        /// seconds a claimed job stays its worker's without a heartbeat (beats come every
        /// sixth of it); after that another worker may take it over
        #[arg(long, default_value_t = 60)]
        lease_s: u64,
    },
    /// Runs queued jobs without serving HTTP, until SIGTERM or Ctrl-C: start any number, on
    /// any hosts, against one PostgreSQL database (docs/service.md "Many hosts")
    #[command(after_help = "Example: lienm worker --db postgres://lienm@db.example/lienm --concurrency 2")]
    Worker {
        /// database: a SQLite file (a path or sqlite://PATH) or postgres://USER@HOST/DB
        #[arg(long, env = "LIENM_DB", default_value = "lienm.db")]
        db: String,
        /// jobs run at once, one thread each
        #[arg(long, default_value_t = 1)]
        concurrency: usize,
        /// how many times a job may be started before a crash fails it (as for serve)
        #[arg(long, default_value_t = 3)]
        max_attempts: i64,
        /// seconds a claimed job stays this worker's without a heartbeat (as for serve)
        #[arg(long, default_value_t = 60)]
        lease_s: u64,
        /// threads for each job's sensitivity columns (default: cores / concurrency, 1 or 2);
        /// give 1 where several workers share a host's cores. Same results either way
        #[arg(long)]
        job_threads: Option<usize>,
        /// exit (status 0) once nothing is left to claim, each thread after its last job: for
        /// a Slurm array or a Kubernetes Job in the work-queue pattern
        #[arg(long)]
        exit_when_idle: bool,
    },
    /// Speed against error (release build): cost per period and per shooting Newton iteration
    /// against elements and steps, and frequency error at a fixed amplitude against wall time,
    /// both models; writes Markdown tables with the machine and this command
    #[command(after_help = "Example: cargo run --release -- bench --quick")]
    Bench {
        /// smoke run: small meshes (15, 30, 60 elements) and few repetitions (a minute or two)
        #[arg(long)]
        quick: bool,
        /// also trace the whole branch of each of the twelve `jobs/` runs, this many at a time
        /// on one core each (15 to 20 minutes at 2)
        #[arg(long, value_name = "PARALLEL")]
        branches: Option<usize>,
        /// leave out the cost, LU, Exudyn and work-precision studies (with --branches)
        #[arg(long)]
        no_studies: bool,
        /// of the studies, run only the cost of a period and of a Newton iteration (SE(2),
        /// von Karman and SE(3) rows)
        #[arg(long)]
        cost_only: bool,
        /// only the direct against the matrix-free (Krylov) linear solver against the mesh
        /// (30 to 480 elements; with --quick 30 and 60), then the cc NNM1 branch at 120
        /// elements by both, side by side on two cores (about 12 minutes in all; with --quick
        /// 40 points of 20 elements)
        #[arg(long)]
        krylov: bool,
        /// the hard-case suite alone (many steps, fine meshes, slender, stocky and long beams,
        /// extreme legal numbers, a beam rolled twice round), two rows at a time; rewrites only
        /// its section of the output, after each finished row (several minutes on two quiet
        /// cores; with --quick, a smoke run of seconds)
        #[arg(long, conflicts_with_all = ["branches", "no_studies", "cost_only", "krylov"])]
        hard: bool,
        /// Markdown output file
        #[arg(long, default_value = "BENCHMARKS.md")]
        out: String,
    },
    /// The paper's §4 reproduced: every bundled paper run with both models, in parallel up to
    /// the cores; writes REPRODUCTION.md (each number the paper states beside lienm's) and its
    /// figures as SVG under reproduction/
    #[command(after_help = "Example: cargo run --release -- reproduce --quick --out /tmp/repro")]
    Reproduce {
        /// coarse meshes and short branches: every row and figure in minutes, not the paper's numbers
        #[arg(long)]
        quick: bool,
        /// directory for REPRODUCTION.md (the figures and measured.json go to DIR/reproduction)
        #[arg(long, value_name = "DIR", default_value = ".")]
        out: String,
        /// branches at a time, one core each (default: the cores)
        #[arg(long)]
        parallel: Option<usize>,
        /// re-render REPRODUCTION.md from DIR/reproduction/measured.json without running
        #[arg(long)]
        render_only: bool,
    },
    /// Static equilibrium under the spec's end `loads`
    #[command(after_help = "Example: lienm static jobs/static-rollup.json --json")]
    Static {
        /// job spec file (JSON, docs/spec.md), or - for stdin
        spec: String,
        /// print one JSON document instead of the human summary
        #[arg(long)]
        json: bool,
    },
}

/// A failure reported to the user: message on stderr, exit code 2 for bad input, 1 otherwise.
struct Failure {
    message: String,
    code: u8,
}

impl Failure {
    fn input(message: impl Into<String>) -> Self {
        Failure { message: message.into(), code: 2 }
    }

    fn run(message: impl Into<String>) -> Self {
        Failure { message: message.into(), code: 1 }
    }
}

fn read_spec(path: &str) -> Result<JobSpec, Failure> {
    let text = if path == "-" {
        let mut s = String::new();
        std::io::stdin().read_to_string(&mut s).map_err(|e| Failure::input(format!("reading stdin: {e}")))?;
        s
    } else {
        std::fs::read_to_string(path).map_err(|e| Failure::input(format!("{path}: {e}")))?
    };
    JobSpec::from_json(&text).map_err(|e| Failure::input(format!("{path}: invalid spec: {e}")))
}

/// The spec as it runs for `purpose` (`model.kind = "auto"` resolved) and the choice.
fn chosen(spec: &JobSpec, purpose: build::Purpose) -> Result<(JobSpec, build::Choice), Failure> {
    build::resolve(spec, purpose).map_err(|e| Failure::input(e.to_string()))
}

/// `se2 (reason)`.
fn shown_choice(c: &build::Choice) -> String {
    format!("{} ({})", lienm::job::auto::kind_name(c.kind), c.reason)
}

fn print_json(v: &serde_json::Value) {
    println!("{}", serde_json::to_string_pretty(v).expect("JSON values always serialise"));
}

fn modes(path: &str, count: usize, as_json: bool) -> Result<(), Failure> {
    let spec = read_spec(path)?;
    let (spec, choice) = chosen(&spec, build::Purpose::Modes)?;
    let model = build::model(&spec).map_err(|e| Failure::input(e.to_string()))?;
    let modes = lienm::modal::linear_modes(model.as_ref()).map_err(|e| Failure::run(e.to_string()))?;
    let shown = &modes[..count.min(modes.len())];
    let planes: Vec<Option<(lienm::modal::Plane, f64)>> = shown.iter().map(|m| lienm::modal::plane_of(model.as_ref(), m)).collect();
    let label = |v: serde_json::Value| v.as_str().map(str::to_string).unwrap_or_default();
    if as_json {
        let rows: Vec<serde_json::Value> = shown
            .iter()
            .zip(&planes)
            .map(|(m, p)| {
                let mut row = serde_json::to_value(m).unwrap_or(json!({}));
                if let (Some((plane, share)), Some(obj)) = (p, row.as_object_mut()) {
                    obj.insert("plane".into(), json!(plane));
                    obj.insert("out_of_plane_share".into(), json!(share));
                }
                row
            })
            .collect();
        print_json(&json!({ "modes": rows, "model": choice }));
    } else {
        println!("{} ({} free dofs)", spec.name, model.ndof());
        println!("model: {}", shown_choice(&choice));
        let spatial = planes.iter().any(Option::is_some);
        let plane_head = if spatial { format!(" {:>12}", "plane") } else { String::new() };
        println!("{:>5} {:>14} {:>8} {:>10}{plane_head}", "mode", "frequency_hz", "kind", "axial");
        for (m, p) in shown.iter().zip(&planes) {
            let plane = p.map(|(plane, _)| format!(" {:>12}", label(json!(plane)))).unwrap_or_default();
            println!("{:>5} {:>14.3} {:>8} {:>10.4}{plane}", m.index, m.frequency_hz, label(json!(m.kind)), m.axial_fraction);
        }
    }
    Ok(())
}

fn statics(path: &str, as_json: bool) -> Result<(), Failure> {
    let spec = read_spec(path)?;
    if spec.loads.is_empty() {
        return Err(Failure::input("loads: `lienm static` needs at least one end load"));
    }
    let (spec, choice) = chosen(&spec, build::Purpose::Static)?;
    match choice.kind {
        lienm::job::spec::ModelKind::Se2 => statics_se2(&spec, &choice, as_json),
        lienm::job::spec::ModelKind::Se3 => statics_se3(&spec, &choice, as_json),
        _ => Err(Failure::input("model.kind: `lienm static` runs the se2 and se3 models")),
    }
}

fn statics_se2(spec: &JobSpec, choice: &build::Choice, as_json: bool) -> Result<(), Failure> {
    let beam = build::se2_beam(spec);
    let (mut f, mut m) = ([0.0; 2], 0.0);
    for l in &spec.loads {
        let (lf, lm) = (l.force3(), l.moment3());
        f[0] += lf[0];
        f[1] += lf[1];
        m += lm[2];
    }
    let sol = lienm::statics::solve_end_load(&beam, lienm::statics::EndLoad { force_n: f, moment_nm: m }, spec.load_steps)
        .map_err(|e| Failure::run(e.to_string()))?;
    let nodes: Vec<_> = sol.frames(&beam).into_iter().map(|c| json!({"x_m": c[0], "y_m": c[1], "rotation_rad": c[2]})).collect();
    let tip = nodes.last().cloned().unwrap_or(json!(null));
    if as_json {
        print_json(&json!({ "tip": tip, "nodes": nodes, "newton_iterations": sol.iterations, "model": choice }));
    } else {
        println!("{}", spec.name);
        println!("model: {}", shown_choice(choice));
        println!("tip: x = {:.9} m, y = {:.9} m, rotation = {:.9} rad", tip["x_m"], tip["y_m"], tip["rotation_rad"]);
        println!("load steps: {}, Newton iterations: {:?}", sol.iterations.len(), sol.iterations);
    }
    Ok(())
}

fn statics_se3(spec: &JobSpec, choice: &build::Choice, as_json: bool) -> Result<(), Failure> {
    use lienm::statics::se3;
    let beam = build::se3_beam(spec).map_err(|e| Failure::input(e.to_string()))?;
    let sol = se3::solve(&beam, &build::se3_end_loads(spec, &beam), spec.load_steps).map_err(|e| Failure::run(e.to_string()))?;
    let nodes: Vec<_> = (0..beam.nodes())
        .map(|k| {
            let (x, w, r) = se3::pose(&beam, &sol.q, k);
            json!({"x_m": x[0], "y_m": x[1], "z_m": x[2], "rotation_vector_rad": w, "rotation_matrix": r})
        })
        .collect();
    let tip = nodes.last().cloned().unwrap_or(json!(null));
    let iterations: Vec<usize> = sol.steps.iter().map(|s| s.newton_iterations).collect();
    if as_json {
        print_json(&json!({
            "tip": tip, "nodes": nodes, "newton_iterations": iterations, "steps": sol.steps,
            "eigenvalue_normalisation": sol.normalisation, "stability_loss": sol.crossing, "model": choice,
        }));
        return Ok(());
    }
    println!("{}", spec.name);
    println!("model: {}", shown_choice(choice));
    println!("tip: x = {:.9} m, y = {:.9} m, z = {:.9} m, rotation vector = {} rad", tip["x_m"], tip["y_m"], tip["z_m"], tip["rotation_vector_rad"]);
    println!("{:>5} {:>12} {:>10} {:>18}", "step", "load_factor", "newton", "lowest_eigenvalue");
    for (i, s) in sol.steps.iter().enumerate() {
        println!("{:>5} {:>12.6} {:>10} {:>18.6e}", i + 1, s.load_factor, s.newton_iterations, s.lowest_eigenvalue);
    }
    match &sol.crossing {
        Some(c) => println!(
            "stability lost: the lowest eigenvalue changes sign at load factor {:.9} (between steps {} and {}): the path beyond is unstable",
            c.load_factor, c.after_step, c.before_step
        ),
        None => println!("the lowest eigenvalue stays positive: stable at every step"),
    }
    Ok(())
}

/// The state `lienm simulate` starts from at rest, its strain energy by part (SE(2) beams) and,
/// for a static release, its load ratio.
type Released = (Vec<f64>, Option<lienm::release::EnergyParts>, Option<f64>);

/// The state a free vibration starts from ([`Released`]).
fn released(
    spec: &JobSpec,
    model: &dyn lienm::model::Model,
    mode: &lienm::modal::Mode,
    release: lienm::release::Release,
    amplitude: f64,
) -> Result<Released, Failure> {
    use lienm::release::{EnergyParts, Release, static_release};
    let se2 = spec.model.kind == lienm::job::spec::ModelKind::Se2;
    match release {
        Release::Static => {
            let beam = build::se2_beam(spec);
            let r = static_release(&beam, mode, amplitude).map_err(|e| Failure::run(format!("static release: {e}; try --release mode")))?;
            let parts = EnergyParts::of(&beam, &r.q);
            Ok((r.q, Some(parts), Some(r.load_ratio)))
        }
        Release::Mode => {
            let q0 = model.displaced(&mode.shape, lienm::simulate::transverse_scale(model, &mode.shape, amplitude));
            let parts = se2.then(|| EnergyParts::of(&build::se2_beam(spec), &q0));
            Ok((q0, parts, None))
        }
    }
}

/// `--release` of `lienm simulate`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum ReleaseArg {
    Static,
    Mode,
}

fn simulate(path: &str, amplitude: f64, periods: usize, release: Option<ReleaseArg>, step_energy_tol: f64, as_json: bool) -> Result<(), Failure> {
    use lienm::release::Release;
    let spec = read_spec(path)?;
    if !(amplitude.is_finite() && amplitude > 0.0) {
        return Err(Failure::input(format!("--amplitude: must be a finite number > 0, got {amplitude}")));
    }
    if !(1..=10_000).contains(&periods) {
        return Err(Failure::input(format!("--periods: must be between 1 and 10000, got {periods}")));
    }
    if !(step_energy_tol.is_finite() && step_energy_tol >= 0.0) {
        return Err(Failure::input(format!("--step-energy-tol: must be a finite number >= 0, got {step_energy_tol}")));
    }
    let (spec, choice) = chosen(&spec, build::Purpose::Orbit)?;
    let se2 = choice.kind == lienm::job::spec::ModelKind::Se2;
    let release = match release {
        Some(ReleaseArg::Static) if !se2 => return Err(Failure::input("--release static: needs model.kind = \"se2\" (use --release mode)")),
        Some(ReleaseArg::Static) => Release::Static,
        Some(ReleaseArg::Mode) => Release::Mode,
        None if se2 => Release::Static,
        None => Release::Mode,
    };
    let model = build::model(&spec).map_err(|e| Failure::input(e.to_string()))?;
    let modes = lienm::modal::linear_modes(model.as_ref()).map_err(|e| Failure::run(e.to_string()))?;
    let mode = modes.get(spec.nnm.mode - 1).ok_or_else(|| Failure::input(format!("nnm.mode: the model has {} modes", modes.len())))?;
    let started = std::time::Instant::now();
    let (q0, parts, load_ratio) = released(&spec, model.as_ref(), mode, release, amplitude)?;
    let stations: Vec<f64> = spec.probes.iter().map(|p| p.x_over_length).collect();
    let integrator = build::params(&spec, 1).integrator;
    let run = lienm::simulate::Run {
        step_energy_tol: (step_energy_tol > 0.0).then_some(step_energy_tol),
        ..lienm::simulate::Run::new(periods, integrator.steps_per_period, integrator.rho_inf)
    };
    let r = lienm::simulate::free_vibration_from(model.as_ref(), &q0, mode, &run, &stations).map_err(|e| Failure::run(e.to_string()))?;
    let seconds = started.elapsed().as_secs_f64();
    if as_json {
        let mut v = serde_json::to_value(&r).expect("plain struct");
        v["release"] = json!(release);
        v["initial_strain_energy"] = json!(parts);
        v["load_ratio"] = json!(load_ratio);
        v["wall_time_s"] = json!(seconds);
        v["model"] = json!(choice);
        print_json(&v);
        return Ok(());
    }
    println!("model: {}", shown_choice(&choice));
    println!("{}: mode {} released {release:?} at {amplitude} m, {periods} periods x {} steps", spec.name, mode.index, r.steps_per_period);
    if let Some(p) = parts {
        println!("initial strain energy: axial {:.4e} J, shear {:.4e} J, bending {:.4e} J", p.axial_j, p.shear_j, p.bending_j);
    }
    println!("period {:.9e} s (linear {:.9e} s, trapezoidal-linear {:.9e} s)", r.period_s, r.linear_period_s, r.discrete_linear_period_s);
    println!("energy {:.6e} J, drift {:.3e}, max deviation {:.3e}", r.energy_j, r.energy_drift_rel, r.max_energy_deviation_rel);
    for p in &r.probes {
        println!("probe x/L = {}: max |transverse| {:.6e} m, max |axial| {:.6e} m", p.x_over_length, p.transverse_m, p.axial_m);
    }
    println!("{:.2} Newton iterations per step, {seconds:.3} s", r.newton_iterations_per_step);
    if r.subdivided_steps > 0 {
        println!(
            "{} steps split into {} substeps; {} converged (sub)steps were rejected for changing the energy by more than {step_energy_tol:e} of it",
            r.subdivided_steps, r.substeps, r.energy_rejected_steps
        );
    }
    if r.unresolved_substeps > 0 {
        println!(
            "{} substeps of 1/{} step still broke that bound: the release excites waves this time step does not resolve \
             (use more steps per period or a gentler release: --release static)",
            r.unresolved_substeps,
            1u32 << lienm::integrate::MAX_SUBDIVISION
        );
    }
    Ok(())
}

fn runtime() -> Result<tokio::runtime::Runtime, Failure> {
    tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().map_err(|e| Failure::run(format!("tokio runtime: {e}")))
}

/// What `--db` names, checked before anything connects: a bad URL is bad input.
fn location(db: &str) -> Result<Location, Failure> {
    Location::parse(db).map_err(|e| Failure::input(e.to_string()))
}

/// `db` as error messages show it (without a password).
fn shown(db: &str) -> String {
    lienm::store::postgres::redact(db)
}

fn store_failure(db: &str, e: lienm::store::StoreError) -> Failure {
    match e {
        lienm::store::StoreError::Url(m) => Failure::input(m),
        e => Failure::run(format!("{}: {e}", shown(db))),
    }
}

fn open_store(rt: &tokio::runtime::Runtime, db: &str) -> Result<Store, Failure> {
    location(db)?;
    rt.block_on(Store::open(db)).map_err(|e| store_failure(db, e))
}

/// The store of the commands that read or continue stored jobs: a missing file is a mistake
/// (a wrong --db), not a reason to create an empty database.
fn existing_store(rt: &tokio::runtime::Runtime, db: &str) -> Result<Store, Failure> {
    if let Some(file) = location(db)?.file()
        && !std::path::Path::new(file).exists()
    {
        return Err(Failure::input(format!("--db {db}: no such database")));
    }
    rt.block_on(Store::open_existing(db)).map_err(|e| store_failure(db, e))
}

/// The job's progress as the service reports it, in one line under the point's.
fn progress_line(rt: &tokio::runtime::Runtime, store: &Store, job: &str) {
    let Ok(row) = rt.block_on(store.job(job)) else { return };
    if let Ok(p) = rt.block_on(lienm::server::progress::of_job(store, &row)) {
        eprintln!("             {}", lienm::server::progress::summary(&p));
    }
}

/// Drives a claimed job to its end on this thread, holding its lease as a worker does, and
/// records the outcome.
fn drive(rt: &tokio::runtime::Runtime, store: &Store, db: &str, job: &str, fence: i64, lease_ms: i64, as_json: bool) -> Result<(), Failure> {
    // the model the runner will choose (`model.kind = "auto"`), said before the first point
    let stored = rt.block_on(store.job(job)).map_err(|e| Failure::run(e.to_string()))?;
    let spec = JobSpec::from_json(&stored.spec).map_err(|e| Failure::run(format!("stored spec: {e}")))?;
    let (_, choice) = build::resolve(&spec, build::Purpose::Orbit).map_err(|e| Failure::run(format!("stored spec: {e}")))?;
    eprintln!("model: {}", shown_choice(&choice));
    let cancel = Arc::new(AtomicBool::new(false));
    let flag = cancel.clone();
    rt.spawn(async move {
        if tokio::signal::ctrl_c().await.is_ok() {
            flag.store(true, Ordering::Relaxed);
        }
    });
    let started = std::time::Instant::now();
    let mut on_point = |p: &lienm::nnm::BranchPoint| {
        let probe = p.probes.first().map(|v| v[0]).unwrap_or(f64::NAN);
        eprintln!(
            "[{:7.1} s] point {:4}: f = {:9.4} Hz  E = {:.4e} J  probe = {:.4} thick  iterations {}  step {:.4}{}{}",
            started.elapsed().as_secs_f64(),
            p.seq,
            p.frequency_hz,
            p.energy_j,
            probe,
            p.iterations,
            p.step,
            if p.stable { "" } else { "  unstable" },
            if p.is_fold() { "  fold" } else { "" }
        );
        if let Some(fold) = p.special(SpecialKind::Fold)
            && let (Some(label), Some(i)) = (fold.label(), &fold.interaction)
        {
            eprintln!("             interaction: {label} ({:.1} % of the energy)", 100.0 * i.share);
        }
        if let Some(t) = p.jump_label() {
            eprintln!("             jumped over the {t} tongue (step {:.3})", p.step);
        }
        progress_line(rt, store, job);
    };
    let beat = lienm::job::lease::Heartbeat::start(store, rt.handle(), job, fence, lease_ms, cancel.clone());
    let outcome = lienm::job::runner::run_job(store, rt.handle(), job, fence, lienm::job::runner::sensitivity_threads(cores(), 1), cancel, &mut on_point);
    drop(beat);
    // Ctrl-C here is the user's cancel: the job ends cancelled, to be resumed by `lienm resume`
    if let Some(end) = lienm::job::runner::outcome(&outcome, false) {
        rt.block_on(store.finish(job, fence, end.state, end.stop_reason, end.error.as_deref())).map_err(|e| Failure::run(e.to_string()))?;
    }
    let row = rt.block_on(store.job(job)).map_err(|e| Failure::run(e.to_string()))?;
    if as_json {
        print_json(&json!({ "job_id": job, "points": row.points, "stop_reason": row.stop_reason, "state": row.state, "error": row.error, "model": choice }));
    } else {
        println!("job {job}: {} points, {} ({})", row.points, row.state, row.stop_reason.as_deref().or(row.error.as_deref()).unwrap_or(""));
    }
    if row.points > 0 {
        // next to a SQLite file, so that runs in one folder keep their figures together
        let file = Location::parse(db).ok().and_then(|l| l.file().map(std::path::PathBuf::from));
        let dir = file.as_deref().and_then(std::path::Path::parent).filter(|p| !p.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
        let out = dir.join(format!("lienm-{job}-fep.svg")).to_string_lossy().into_owned();
        match rt.block_on(lienm::plot::render(store, &[job.to_string()], "fep", None)) {
            Ok(svg) => match std::fs::write(&out, svg) {
                Ok(()) => eprintln!("frequency-energy plot: {out}"),
                Err(e) => eprintln!("lienm: {out}: {e}"),
            },
            Err(e) => eprintln!("lienm: plot: {}", e.message),
        }
    }
    match outcome {
        Ok(_) => Ok(()),
        Err(e) => Err(Failure::run(format!("job {job} failed: {e}"))),
    }
}

/// Cores of this machine (1 when unknown).
fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn run(path: &str, db: &str, lease_ms: i64, as_json: bool) -> Result<(), Failure> {
    let spec = read_spec(path)?;
    lienm::server::admission::admit_alone(&spec).map_err(|p| Failure::input(format!("{path}: invalid spec: {}", p.detail())))?;
    let rt = runtime()?;
    let store = open_store(&rt, db)?;
    let id = lienm::store::sqlite::new_job_id();
    let spec_json = serde_json::to_string(&spec).expect("specs serialise");
    rt.block_on(store.create_job(&id, &spec.name, &spec_json, JobState::Queued, None)).map_err(|e| Failure::run(e.to_string()))?;
    let fence =
        rt.block_on(store.claim(&id, &lienm::job::lease::owner("cli"), lease_ms)).map_err(|e| Failure::run(e.to_string()))?.expect("a new job is claimable");
    eprintln!("job {id} ({}) in {}", spec.name, shown(db));
    drive(&rt, &store, db, &id, fence, lease_ms, as_json)
}

fn resume(job: &str, db: &str, max_points: Option<usize>, max_energy_j: Option<f64>, lease_ms: i64, as_json: bool) -> Result<(), Failure> {
    let rt = runtime()?;
    let store = existing_store(&rt, db)?;
    let row = rt.block_on(store.job(job)).map_err(|e| Failure::input(e.to_string()))?;
    if let Some(mp) = max_points
        && !(1..=lienm::job::spec::caps::MAX_POINTS).contains(&mp)
    {
        return Err(Failure::input(format!("--max-points: must be between 1 and {}", lienm::job::spec::caps::MAX_POINTS)));
    }
    if let Some(e) = max_energy_j
        && !(e.is_finite() && e > 0.0)
    {
        return Err(Failure::input("--max-energy-j: must be a finite number > 0"));
    }
    rt.block_on(store.raise_limits(job, max_points.map(|v| v as i64), max_energy_j)).map_err(|e| Failure::run(e.to_string()))?;
    // a job whose process died is taken back (a live holder keeps it: its lease is renewed),
    // and one that ended becomes claimable again
    rt.block_on(store.recover(i64::MAX)).map_err(|e| Failure::run(e.to_string()))?;
    rt.block_on(store.transition(job, &[JobState::Succeeded, JobState::Cancelled, JobState::Failed], JobState::Interrupted, None, None))
        .map_err(|e| Failure::run(e.to_string()))?;
    let Some(fence) = rt.block_on(store.claim(job, &lienm::job::lease::owner("cli"), lease_ms)).map_err(|e| Failure::run(e.to_string()))? else {
        return Err(Failure::input(format!("job {job} is {} and cannot be resumed", row.state)));
    };
    drive(&rt, &store, db, job, fence, lease_ms, as_json)
}

fn campaign(path: &str, db: &str, as_json: bool) -> Result<(), Failure> {
    let text = if path == "-" {
        let mut s = String::new();
        std::io::stdin().read_to_string(&mut s).map_err(|e| Failure::input(format!("reading stdin: {e}")))?;
        s
    } else {
        std::fs::read_to_string(path).map_err(|e| Failure::input(format!("{path}: {e}")))?
    };
    let c = lienm::job::campaign::CampaignSpec::from_json(&text).map_err(|e| Failure::input(format!("{path}: invalid campaign: {e}")))?;
    let rt = runtime()?;
    let store = open_store(&rt, db)?;
    let row = rt.block_on(lienm::server::campaigns::create(&store, &c, None)).map_err(|p| {
        // the detail names the field (and the combination) already
        let m = format!("{path}: invalid campaign: {}", p.detail());
        if p.status().is_client_error() { Failure::input(m) } else { Failure::run(m) }
    })?;
    let jobs = rt.block_on(store.campaign_jobs(&row.id)).map_err(|e| Failure::run(e.to_string()))?;
    if as_json {
        print_json(&lienm::server::campaigns::view(&row, &jobs));
    } else {
        println!("campaign {} ({}): {} jobs queued in {}", row.id, row.name, jobs.len(), shown(db));
        for j in &jobs {
            println!("  {}  {}", j.job.id, lienm::job::campaign::label(&serde_json::from_str(&j.axes).unwrap_or_default()));
        }
        println!("run them with `lienm worker --db {}` (or `lienm serve`); results: `lienm campaign-results {} --db {}`", shown(db), row.id, shown(db));
    }
    Ok(())
}

fn campaign_results(id: &str, db: &str, format: &str) -> Result<(), Failure> {
    if !["csv", "json"].contains(&format) {
        return Err(Failure::input(format!("--format: csv or json, not {format:?}")));
    }
    let rt = runtime()?;
    let store = existing_store(&rt, db)?;
    let c = rt.block_on(store.campaign(id)).map_err(|e| Failure::input(e.to_string()))?;
    let jobs = rt.block_on(store.campaign_jobs(id)).map_err(|e| Failure::run(e.to_string()))?;
    let (columns, rows) = lienm::server::campaigns::table(&c, &jobs);
    if format == "json" {
        print_json(&lienm::server::campaigns::json_rows(&c, &columns, &rows));
    } else {
        print!("{}", lienm::server::campaigns::csv(&columns, &rows));
    }
    Ok(())
}

fn jobs(db: &str, state: Option<&str>, as_json: bool) -> Result<(), Failure> {
    let state = state.map(|s| s.parse::<JobState>().map_err(|e| Failure::input(format!("--state: {e}")))).transpose()?;
    let rt = runtime()?;
    let store = existing_store(&rt, db)?;
    let mut rows = Vec::new();
    let mut cursor = 0;
    loop {
        let page = rt.block_on(store.list_jobs(state, cursor, 1000, true)).map_err(|e| Failure::run(e.to_string()))?;
        let full = page.len() == 1000;
        cursor = page.last().map_or(cursor, |r| r.0);
        rows.extend(page.into_iter().map(|r| r.1));
        if !full {
            break;
        }
    }
    if as_json {
        print_json(&json!({ "jobs": rows }));
        return Ok(());
    }
    println!("{:<16} {:<11} {:>6}  {:<10} {:<24}  name (stop reason or error)", "id", "state", "points", "model", "updated_at");
    for j in &rows {
        let why = j.stop_reason.as_deref().or(j.error.as_deref()).map(|w| format!(" ({w})")).unwrap_or_default();
        let model = j.model.as_deref().unwrap_or("-");
        println!("{:<16} {:<11} {:>6}  {model:<10} {:<24}  {}{why}", j.id, j.state, j.points, j.updated_at, j.name);
    }
    Ok(())
}

fn points(job: &str, db: &str, as_json: bool) -> Result<(), Failure> {
    let rt = runtime()?;
    let store = existing_store(&rt, db)?;
    rt.block_on(store.job(job)).map_err(|e| Failure::input(e.to_string()))?;
    let pts = rt.block_on(store.points(job, -1, i64::MAX)).map_err(|e| Failure::run(e.to_string()))?;
    if as_json {
        print_json(&json!({ "points": pts }));
    } else {
        println!("{:>5} {:>12} {:>12} {:>12} {:>10} {:>6} {:>5}", "seq", "frequency_hz", "period_s", "energy_j", "probe[0]", "stable", "fold");
        for p in &pts {
            let pr = p.probes.first().map(|v| v.transverse).unwrap_or(f64::NAN);
            println!("{:>5} {:>12.5} {:>12.6e} {:>12.5e} {:>10.5} {:>6} {:>5}", p.seq, p.frequency_hz, p.period_s, p.energy_j, pr, p.stable, p.fold);
        }
    }
    Ok(())
}

fn crossings(job: &str, mode: usize, every: usize, db: &str, as_json: bool) -> Result<(), Failure> {
    use lienm::job::crossings;
    if every == 0 {
        return Err(Failure::input("--every: must be at least 1"));
    }
    let rt = runtime()?;
    let store = existing_store(&rt, db)?;
    let row = rt.block_on(store.job(job)).map_err(|e| Failure::input(e.to_string()))?;
    let spec = JobSpec::from_json(&row.spec).map_err(|e| Failure::run(format!("stored spec: {e}")))?;
    let model = build::model(&spec).map_err(|e| Failure::run(e.to_string()))?;
    // one linear mode per free dof
    let count = model.ndof();
    if !(1..=count).contains(&mode) {
        return Err(Failure::input(format!("--mode: must be between 1 and {count} (the model's modes)")));
    }
    let pts = rt.block_on(store.points(job, -1, i64::MAX)).map_err(|e| Failure::run(e.to_string()))?;
    let blobs = rt.block_on(store.checkpoints(job)).map_err(|e| Failure::run(e.to_string()))?;
    let mut chosen = Vec::new();
    for (p, blob) in pts.iter().zip(&blobs).step_by(every) {
        let cp = lienm::store::checkpoint::decode(blob).map_err(|e| Failure::run(format!("point {}: {e}", p.seq)))?;
        chosen.push((p.seq as u64, p.energy_j, cp));
    }
    let started = std::time::Instant::now();
    let total = chosen.len();
    let ratios = crossings::mode_ratios(&spec, model.as_ref(), &chosen, mode, &mut |done| {
        if done % 50 == 0 || done == total {
            eprintln!("[{:7.1} s] {done} of {total} points", started.elapsed().as_secs_f64());
        }
    })
    .map_err(Failure::run)?;
    let found = crossings::crossings(mode, &ratios);
    if as_json {
        print_json(&json!({ "job_id": job, "mode": mode, "sure_distance": crossings::SURE_DISTANCE, "ratios": ratios, "crossings": found }));
    } else {
        println!("{} crossings of NNM{mode}'s Floquet ratio on job {job} ({total} points)", found.len());
        println!("{:>16} {:>12} {:>10} {:>10} {:>5}", "resonance", "frequency_hz", "after_seq", "before_seq", "sure");
        for c in &found {
            println!("{:>16} {:>12.4} {:>10} {:>10} {:>5}", c.label, c.frequency_hz, c.after_seq, c.before_seq, c.sure);
        }
    }
    Ok(())
}

fn plot(jobs: &[String], kind: &str, seq: Option<i64>, out: &str, db: &str, divided: &[String]) -> Result<(), Failure> {
    let mut div = Vec::new();
    for d in divided {
        let parsed = d.rsplit_once(':').and_then(|(j, k)| k.parse::<u32>().ok().map(|k| (j.to_string(), k)));
        div.push(parsed.ok_or_else(|| Failure::input(format!("--divided: expected JOB:K, got {d:?}")))?);
    }
    let rt = runtime()?;
    let store = existing_store(&rt, db)?;
    let svg = rt
        .block_on(lienm::plot::render_with(&store, jobs, kind, seq, &div))
        .map_err(|e| if e.input { Failure::input(e.message) } else { Failure::run(e.message) })?;
    std::fs::write(out, svg).map_err(|e| Failure::run(format!("{out}: {e}")))?;
    eprintln!("wrote {out}");
    Ok(())
}

/// `--lease-s` in ms: between 1 s and a day.
fn lease_ms(lease_s: u64) -> Result<i64, Failure> {
    if !(1..=86_400).contains(&lease_s) {
        return Err(Failure::input("--lease-s: must be between 1 and 86400"));
    }
    Ok(lease_s as i64 * 1000)
}

fn serve(cfg: lienm::server::Config) -> Result<(), Failure> {
    if cfg.workers > 64 {
        return Err(Failure::input("--workers: must be between 0 and 64"));
    }
    if cfg.max_attempts < 1 {
        return Err(Failure::input("--max-attempts: must be at least 1"));
    }
    if matches!(location(&cfg.db)?, Location::Postgres(_)) && cfg.max_db_pages.is_some() {
        return Err(Failure::input("--max-db-pages caps a SQLite file; set quotas in PostgreSQL itself"));
    }
    let addrs: Vec<std::net::SocketAddr> =
        std::net::ToSocketAddrs::to_socket_addrs(&cfg.bind).map_err(|e| Failure::input(format!("--bind {}: {e}", cfg.bind)))?.collect();
    lienm::server::check_exposure(&addrs, cfg.token.as_deref(), cfg.insecure).map_err(Failure::input)?;
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().map_err(|e| Failure::run(e.to_string()))?;
    rt.block_on(async {
        let stop = shutdown_signal();
        let state = lienm::server::AppState::open(&cfg).await.map_err(Failure::run)?;
        let listener = tokio::net::TcpListener::bind(&addrs[..]).await.map_err(|e| Failure::run(format!("bind {}: {e}", cfg.bind)))?;
        let addr = listener.local_addr().map_err(|e| Failure::run(e.to_string()))?;
        // the line tests and scripts wait for
        println!("lienm: listening on http://{addr}");
        tracing::info!(%addr, workers = cfg.workers, "serving");
        lienm::server::serve(listener, state, cfg.workers, stop).await.map_err(Failure::run)
    })
}

fn worker(exit_when_idle: bool, cfg: lienm::server::Config) -> Result<(), Failure> {
    if !(1..=64).contains(&cfg.workers) {
        return Err(Failure::input("--concurrency: must be between 1 and 64"));
    }
    if cfg.max_attempts < 1 {
        return Err(Failure::input("--max-attempts: must be at least 1"));
    }
    if cfg.job_threads.is_some_and(|n| !(1..=64).contains(&n)) {
        return Err(Failure::input("--job-threads: must be between 1 and 64"));
    }
    location(&cfg.db)?;
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().map_err(|e| Failure::run(e.to_string()))?;
    rt.block_on(async {
        let stop = shutdown_signal();
        let state = lienm::server::AppState::open(&cfg).await.map_err(Failure::run)?;
        state.exit_when_idle.store(exit_when_idle, Ordering::Relaxed);
        // the line scripts wait for
        println!("lienm: worker running {} jobs at a time on {}", cfg.workers, shown(&cfg.db));
        tracing::info!(workers = cfg.workers, "working");
        lienm::server::work(state, cfg.workers, stop).await;
        Ok(())
    })
}

/// Ctrl-C or SIGTERM: the service's planned stop. The handlers are installed here, before the
/// socket is announced, so that a signal sent right after start-up is a planned stop too and
/// not the default death. Must be called inside the runtime.
#[cfg(unix)]
fn shutdown_signal() -> impl std::future::Future<Output = ()> + Send + 'static {
    use tokio::signal::unix::{SignalKind, signal};
    let (term, int) = (signal(SignalKind::terminate()), signal(SignalKind::interrupt()));
    async move {
        let wait = |s: std::io::Result<tokio::signal::unix::Signal>| async move {
            match s {
                Ok(mut s) => drop(s.recv().await),
                Err(e) => {
                    tracing::warn!(error = %e, "a stop signal cannot be handled");
                    std::future::pending::<()>().await
                }
            }
        };
        tokio::select! { _ = wait(term) => {}, _ = wait(int) => {} }
    }
}

#[cfg(not(unix))]
fn shutdown_signal() -> impl std::future::Future<Output = ()> + Send + 'static {
    async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await
        }
    }
}

/// `lienm bench --hard`: the hard-case suite, written over its own section of `out` (the
/// rest of the file kept).
fn bench_hard(quick: bool, out: &str) -> Result<(), Failure> {
    let started = std::time::Instant::now();
    let parallel = if quick { 1 } else { std::thread::available_parallelism().map_or(1, |n| n.get().min(2)) };
    let mut failed = None;
    lienm::bench::hard::run(quick, parallel, &mut |line| eprintln!("[{:7.1} s] {line}", started.elapsed().as_secs_f64()), &mut |section| {
        let old = std::fs::read_to_string(out).unwrap_or_default();
        if let Err(e) = std::fs::write(out, lienm::bench::splice(&old, lienm::bench::HARD, section, THROUGHPUT)) {
            failed = Some(Failure::run(format!("{out}: {e}")));
        }
    });
    if let Some(f) = failed {
        return Err(f);
    }
    eprintln!("lienm bench: wrote the hard cases to {out}");
    Ok(())
}

/// The heading of BENCHMARKS.md's section written by benches/campaign-throughput.sh.
const THROUGHPUT: &str = "## Campaign throughput";

fn bench(opts: lienm::bench::Options, out: &str) -> Result<(), Failure> {
    let quick = opts.quick;
    if cfg!(debug_assertions) {
        eprintln!("lienm bench: this is a debug build; timings are meaningless (cargo run --release -- bench)");
    }
    let started = std::time::Instant::now();
    let body = lienm::bench::run(opts, &mut |line| eprintln!("[{:7.1} s] {line}", started.elapsed().as_secs_f64())).map_err(Failure::run)?;
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| c.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string()))
        .unwrap_or_else(|| "unknown".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    // the command as it was run: a debug build's timings are not the release tables
    let mut command = String::from(if cfg!(debug_assertions) { "target/debug/lienm bench" } else { "cargo run --release -- bench" });
    if quick {
        command.push_str(" --quick");
    }
    if opts.branches > 0 {
        command.push_str(&format!(" --branches {}", opts.branches));
    }
    if !opts.studies {
        command.push_str(" --no-studies");
    }
    if opts.cost_only {
        command.push_str(" --cost-only");
    }
    if opts.krylov {
        command.push_str(" --krylov");
    }
    let text = format!(
        "# lienm benchmarks ({})\n\nGenerated by `{command}` in {:.0} s on {cpu}, {cores} cores (one used per measurement), lienm {}. \
         Timings are wall-clock best-of-N on a possibly shared machine; docs/speed.md explains the numbers.\n\n{body}",
        if !opts.studies {
            "whole branches"
        } else if quick {
            "quick"
        } else {
            "full"
        },
        started.elapsed().as_secs_f64(),
        env!("CARGO_PKG_VERSION"),
    );
    // the campaign throughput table is measured by benches/campaign-throughput.sh (processes
    // and a PostgreSQL server), not here: a regenerated file keeps it
    // nor the hard-case section (`--hard`), which comes before it
    let kept = std::fs::read_to_string(out)
        .ok()
        .and_then(|old| {
            [lienm::bench::HARD, THROUGHPUT].iter().filter_map(|h| old.find(&format!("\n{h}")).map(|at| at + 1)).min().map(|at| old[at..].to_string())
        })
        .unwrap_or_default();
    let text = if kept.is_empty() { text } else { format!("{}\n\n{kept}", text.trim_end()) };
    std::fs::write(out, text).map_err(|e| Failure::run(format!("{out}: {e}")))?;
    eprintln!("lienm bench: wrote {out}");
    Ok(())
}

fn reproduce(quick: bool, out: &str, parallel: Option<usize>, render_only: bool) -> Result<(), Failure> {
    let out = std::path::PathBuf::from(out);
    let measured = if render_only {
        lienm::reproduce::render_only(&out).map_err(Failure::input)?
    } else {
        if cfg!(debug_assertions) && !quick {
            eprintln!("lienm reproduce: this is a debug build; the full run takes far longer (cargo run --release -- reproduce)");
        }
        std::fs::create_dir_all(&out).map_err(|e| Failure::input(format!("{}: {e}", out.display())))?;
        let parallel = parallel.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
        let started = std::time::Instant::now();
        let opts = lienm::reproduce::Options { quick, out: out.clone(), parallel };
        lienm::reproduce::run(&opts, &|line| eprintln!("[{:7.1} s] {line}", started.elapsed().as_secs_f64())).map_err(Failure::run)?
    };
    let differ = measured.rows.iter().filter(|r| r.agrees == Some(false)).count();
    eprintln!(
        "lienm reproduce: wrote {} ({} rows, {} statements lienm's branches do not show)",
        out.join("REPRODUCTION.md").display(),
        measured.rows.len(),
        differ
    );
    Ok(())
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")))
        .with_writer(std::io::stderr)
        // colour codes only for a person at a terminal, not in files, pipes or journald
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Modes { spec, count, json } => modes(&spec, count, json),
        Command::Static { spec, json } => statics(&spec, json),
        Command::Simulate { spec, amplitude, periods, release, step_energy_tol, json } => simulate(&spec, amplitude, periods, release, step_energy_tol, json),
        Command::Run { spec, db, json, lease_s } => lease_ms(lease_s).and_then(|lease| run(&spec, &db, lease, json)),
        Command::Resume { job, db, max_points, max_energy_j, json, lease_s } => {
            lease_ms(lease_s).and_then(|lease| resume(&job, &db, max_points, max_energy_j, lease, json))
        }
        Command::Campaign { file, db, json } => campaign(&file, &db, json),
        Command::CampaignResults { campaign, db, format } => campaign_results(&campaign, &db, &format),
        Command::Jobs { db, state, json } => jobs(&db, state.as_deref(), json),
        Command::Points { job, db, json } => points(&job, &db, json),
        Command::Crossings { job, mode, every, db, json } => crossings(&job, mode, every, &db, json),
        Command::Plot { jobs, kind, seq, out, db, divided } => plot(&jobs, &kind, seq, &out, &db, &divided),
        Command::Reproduce { quick, out, parallel, render_only } => reproduce(quick, &out, parallel, render_only),
        Command::Bench { quick, hard: true, out, .. } => bench_hard(quick, &out),
        Command::Bench { quick, out, branches, no_studies, cost_only, krylov, .. } => {
            bench(lienm::bench::Options { quick, studies: !no_studies, branches: branches.unwrap_or(0), cost_only, krylov }, &out)
        }
        Command::Serve { db, bind, workers, token, max_attempts, max_db_pages, insecure, lease_s } => lease_ms(lease_s)
            .and_then(|lease_ms| serve(lienm::server::Config { db, bind, workers, token, max_attempts, max_db_pages, insecure, lease_ms, job_threads: None })),
        Command::Worker { db, concurrency, max_attempts, lease_s, exit_when_idle, job_threads } => lease_ms(lease_s).and_then(|lease_ms| {
            worker(
                exit_when_idle,
                lienm::server::Config {
                    db,
                    bind: String::new(),
                    workers: concurrency,
                    token: None,
                    max_attempts,
                    max_db_pages: None,
                    insecure: false,
                    lease_ms,
                    job_threads,
                },
            )
        }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("lienm: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}
