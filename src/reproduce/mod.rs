//! The paper reproduced by one command (`lienm reproduce`): every bundled paper run with both
//! models, the quantities the paper states measured on the branches, and `REPRODUCTION.md`
//! with the figures as SVG.
//!
//! The data go one way: a job spec → its branch ([`facts`], one run per core) → the paper's
//! claims measured on the branches ([`claims`]) → the report and figures ([`report`]). The
//! measured rows are also saved as JSON, so the report's wording can be re-rendered without
//! rerunning the branches (`--render-only`).

pub mod claims;
pub mod facts;
pub mod report;

use crate::job::JobSpec;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What to run and where to write it.
#[derive(Clone, Debug)]
pub struct Options {
    /// coarse meshes and short branches: every row and figure, in minutes, numbers not the paper's
    pub quick: bool,
    /// `REPRODUCTION.md` goes here, the figures and `measured.json` into `reproduction/` below it
    pub out: PathBuf,
    /// branches run at a time (one core each)
    pub parallel: usize,
}

/// One run of the reproduction: a bundled job, or one derived from it.
#[derive(Clone, Debug)]
pub struct PaperRun {
    pub name: &'static str,
    pub spec: JobSpec,
    /// the harmonic shares the claims ask of this branch
    pub queries: Vec<facts::Query>,
    /// the Floquet crossing the claims ask of this branch
    pub crossing: Option<facts::CrossingQuery>,
}

/// Quick mode's mesh and branch length: enough for every row to be computed, not for the
/// numbers to be the paper's (linear frequencies are always computed on the paper's mesh).
const QUICK_ELEMENTS: usize = 10;
const QUICK_STEPS: usize = 64;
const QUICK_POINTS: usize = 40;

fn spec_of(text: &str) -> JobSpec {
    JobSpec::from_json(text).expect("bundled job spec")
}

/// The paper's runs: the twelve bundled scene × NNM × model jobs, and the arch's NNM1 with its
/// 4:1 tongue jumped (the hardening past the tongue) for both models.
pub fn paper_runs(quick: bool) -> Vec<PaperRun> {
    use facts::{CrossingQuery, Query};
    let q = |mode, harmonic| Query { mode: Some(mode), harmonic };
    let any = |harmonic| Query { mode: None, harmonic };
    let mut arch_backbone_vk = spec_of(include_str!("../../jobs/arch-nnm1-vk.json"));
    arch_backbone_vk.name = "shallow arch, NNM1 backbone, 4:1 tongue jumped, von Karman (paper §4.3, Fig. 5)".into();
    arch_backbone_vk.continuation.skip_tongues_from_harmonic = Some(4);
    let run = |name, spec: JobSpec, queries, crossing| PaperRun { name, spec, queries, crossing };
    let cc2_crossing = Some(CrossingQuery { mode: 13, harmonic: 17, min_hz: 200.0, max_hz: f64::INFINITY });
    let cant2_crossing = Some(CrossingQuery { mode: 11, harmonic: 41, min_hz: 49.0, max_hz: 53.0 });
    let mut runs = vec![
        run("cc-nnm1-se2", spec_of(include_str!("../../jobs/cc-nnm1-se2.json")), vec![q(3, 5)], None),
        run("cc-nnm1-vk", spec_of(include_str!("../../jobs/cc-nnm1-vk.json")), vec![q(3, 5)], None),
        run("cc-nnm2-se2", spec_of(include_str!("../../jobs/cc-nnm2-se2.json")), vec![q(4, 3), q(6, 5), q(13, 17)], cc2_crossing),
        run("cc-nnm2-vk", spec_of(include_str!("../../jobs/cc-nnm2-vk.json")), vec![q(4, 3), q(6, 5), q(13, 17)], cc2_crossing),
        run("arch-nnm1-se2", spec_of(include_str!("../../jobs/arch-nnm1-se2.json")), vec![q(3, 4)], None),
        run("arch-nnm1-vk", spec_of(include_str!("../../jobs/arch-nnm1-vk.json")), vec![q(3, 4)], None),
        run("arch-nnm1-backbone-se2", spec_of(include_str!("../../jobs/arch-nnm1-backbone-se2.json")), vec![], None),
        run("arch-nnm1-backbone-vk", arch_backbone_vk, vec![], None),
        run("arch-nnm2-se2", spec_of(include_str!("../../jobs/arch-nnm2-se2.json")), vec![q(4, 3), q(7, 8), q(9, 12), any(24)], None),
        run("arch-nnm2-vk", spec_of(include_str!("../../jobs/arch-nnm2-vk.json")), vec![q(4, 3), q(7, 8), q(9, 12), any(24)], None),
        run("cantilever-nnm1-se2", spec_of(include_str!("../../jobs/cantilever-nnm1-se2.json")), vec![], None),
        run("cantilever-nnm1-vk", spec_of(include_str!("../../jobs/cantilever-nnm1-vk.json")), vec![], None),
        run("cantilever-nnm2-se2", spec_of(include_str!("../../jobs/cantilever-nnm2-se2.json")), vec![], cant2_crossing),
        run("cantilever-nnm2-vk", spec_of(include_str!("../../jobs/cantilever-nnm2-vk.json")), vec![], cant2_crossing),
    ];
    if quick {
        for r in &mut runs {
            r.spec.beam.elements = QUICK_ELEMENTS;
            r.spec.integration.steps_per_period = QUICK_STEPS;
            r.spec.continuation.max_points = r.spec.continuation.max_points.min(QUICK_POINTS);
            // the quick branch is short: let it take the job's largest steps from the start
            r.spec.continuation.initial_step = r.spec.continuation.max_step;
        }
    }
    runs
}

/// Everything one reproduction measured: what `REPRODUCTION.md` is rendered from.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Measured {
    pub quick: bool,
    /// UTC date of the run
    pub date: String,
    pub wall_s: f64,
    pub machine: String,
    pub parallel: usize,
    pub runs: Vec<facts::RunSummary>,
    pub rows: Vec<claims::Row>,
}

/// Where `measured.json` and the figures go.
pub fn figures_dir(out: &Path) -> PathBuf {
    out.join("reproduction")
}

/// Runs every branch, measures the claims, writes the figures, `measured.json` and
/// `REPRODUCTION.md`; `progress` sees a line per branch and per analysis.
pub fn run(opts: &Options, progress: &(dyn Fn(&str) + Sync)) -> Result<Measured, String> {
    let started = std::time::Instant::now();
    let runs = paper_runs(opts.quick);
    let facts = facts::measure_all(&runs, opts.parallel, progress)?;
    let rows = claims::rows(&facts, progress)?;
    let dir = figures_dir(&opts.out);
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for (file, svg) in report::figures(&facts) {
        let path = dir.join(file);
        std::fs::write(&path, svg).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    let measured = Measured {
        quick: opts.quick,
        date: crate::store::rows::now_rfc3339()[..10].to_string(),
        wall_s: started.elapsed().as_secs_f64(),
        machine: machine(),
        parallel: opts.parallel,
        runs: facts.iter().map(facts::RunFacts::summary).collect(),
        rows,
    };
    let json = serde_json::to_string_pretty(&measured).map_err(|e| e.to_string())?;
    let path = dir.join("measured.json");
    std::fs::write(&path, json).map_err(|e| format!("{}: {e}", path.display()))?;
    write_report(&measured, &opts.out)?;
    Ok(measured)
}

/// Re-renders `REPRODUCTION.md` from a saved `measured.json` under `out`.
pub fn render_only(out: &Path) -> Result<Measured, String> {
    let path = figures_dir(out).join("measured.json");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e} (run `lienm reproduce` first)", path.display()))?;
    let measured: Measured = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    write_report(&measured, out)?;
    Ok(measured)
}

fn write_report(m: &Measured, out: &Path) -> Result<(), String> {
    let path = out.join("REPRODUCTION.md");
    std::fs::write(&path, report::markdown(m)).map_err(|e| format!("{}: {e}", path.display()))
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| c.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string()))
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{cpu}, {cores} cores")
}
