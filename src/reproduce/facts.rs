//! One paper run traced and measured: its branch, the linear modes of its model, the harmonic
//! shares the claims ask of it (recomputed from every point's checkpoint, as the fold labels
//! are), and a mode's Floquet crossing where one is asked.

use super::PaperRun;
use crate::job::build;
use crate::job::crossings::{Crossing, crossings, mode_ratios};
use crate::job::history::replay;
use crate::modal::{Mode, linear_modes};
use crate::nnm::harmonics::{ModalRecorder, harmonic_energies};
use crate::nnm::{BranchPoint, Collect, SpecialKind};
use crate::store::rows::{PointRow, ProbeValue};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The share of the orbit's modal energy that linear mode `mode` holds at `harmonic` of the
/// orbit's frequency; `mode: None` takes the mode with the largest share at that harmonic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Query {
    pub mode: Option<usize>,
    pub harmonic: usize,
}

/// Where mode `mode`'s Floquet ratio passes `harmonic` on the points with a frequency in
/// `[min_hz, max_hz]` ([`crate::job::crossings`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrossingQuery {
    pub mode: usize,
    pub harmonic: i64,
    pub min_hz: f64,
    pub max_hz: f64,
}

/// At most this many points of the window get a Floquet ratio (a full period with every
/// sensitivity column each); the crossing is interpolated between two of them.
const CROSSING_SAMPLES: usize = 40;

/// What a run gave.
pub struct RunFacts {
    pub name: &'static str,
    /// spec name (the scene, NNM and model in words)
    pub title: String,
    pub model_kind: String,
    pub elements: usize,
    pub steps: usize,
    pub mode: usize,
    pub points: Vec<PointRow>,
    pub stop: String,
    pub seconds: f64,
    /// the model's linear modes (on the run's mesh)
    pub modes: Vec<Mode>,
    /// per query, per point: (share, mode)
    pub shares: Vec<(Query, Vec<(f64, usize)>)>,
    /// the asked crossing, if the branch passes it
    pub crossing: Option<(CrossingQuery, Option<Crossing>)>,
}

/// A run's line of the report's run table.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunSummary {
    pub name: String,
    pub model: String,
    pub elements: usize,
    pub steps: usize,
    pub points: usize,
    pub stop: String,
    pub seconds: f64,
    pub first_hz: f64,
    pub last_hz: f64,
    pub max_probe: f64,
}

impl RunFacts {
    pub fn summary(&self) -> RunSummary {
        let f = |p: Option<&PointRow>| p.map_or(f64::NAN, |p| p.frequency_hz);
        RunSummary {
            name: self.name.into(),
            model: self.model_kind.clone(),
            elements: self.elements,
            steps: self.steps,
            points: self.points.len(),
            stop: self.stop.clone(),
            seconds: self.seconds,
            first_hz: f(self.points.first()),
            last_hz: f(self.points.last()),
            max_probe: self.points.iter().map(probe).fold(0.0, f64::max),
        }
    }

    /// The linear frequency of the branch's mode.
    pub fn f0(&self) -> f64 {
        self.modes.get(self.mode - 1).map_or(f64::NAN, |m| m.frequency_hz)
    }

    /// The shares of a query asked of this run.
    pub fn shares_of(&self, q: Query) -> Option<&[(f64, usize)]> {
        self.shares.iter().find(|(k, _)| *k == q).map(|(_, v)| v.as_slice())
    }
}

/// The first probe's largest transverse amplitude, in thicknesses.
pub fn probe(p: &PointRow) -> f64 {
    p.probes.first().map_or(0.0, |v| v.transverse)
}

/// The stored row of a branch point, as `lienm points` shows it.
fn row(p: &BranchPoint) -> PointRow {
    PointRow {
        seq: p.seq as i64,
        frequency_hz: p.frequency_hz,
        period_s: p.period_s,
        energy_j: p.energy_j,
        probes: p.probes.iter().map(|v| ProbeValue { transverse: v[0], axial: v[1] }).collect(),
        stable: p.stable,
        fold: p.is_fold(),
        interaction: p.fold_label(),
        skipped: p.special(SpecialKind::TongueJump).map(|_| p.jump_label().unwrap_or_default()),
        iterations: p.iterations as i64,
        residual: p.residual,
        step: p.step,
    }
}

/// Traces and measures one run on one core.
pub fn measure(run: &PaperRun, progress: &(dyn Fn(&str) + Sync)) -> Result<RunFacts, String> {
    let spec = &run.spec;
    let model = build::model(spec).map_err(|e| e.to_string())?;
    let m = model.as_ref();
    let modes = linear_modes(m).map_err(|e| e.to_string())?;
    let started = Instant::now();
    let mut sink = Collect(Vec::new());
    let stop = build::continuation(spec, m, 1).run(None, 0, &mut sink).map_err(|e| format!("{}: {e}", run.name))?;
    let seconds = started.elapsed().as_secs_f64();
    let points = sink.0;
    progress(&format!("{}: {} points in {seconds:.0} s, {}", run.name, points.len(), stop.as_str()));
    let mut shares: Vec<(Query, Vec<(f64, usize)>)> = run.queries.iter().map(|q| (*q, Vec::with_capacity(points.len()))).collect();
    if !shares.is_empty() {
        let mut rec = ModalRecorder::new(m, &modes);
        for p in &points {
            replay(m, spec, &p.checkpoint, &mut rec).map_err(|e| format!("{}: point {}: {e}", run.name, p.seq))?;
            let e = harmonic_energies(&rec.samples(), &modes);
            let total: f64 = e.iter().flatten().sum();
            for (q, out) in &mut shares {
                let at = |k: usize| e.get(k).and_then(|row| row.get(q.harmonic)).copied().unwrap_or(0.0) / total;
                out.push(match q.mode {
                    Some(k) => (at(k - 1), k),
                    None => (0..modes.len()).map(|k| (at(k), k + 1)).fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a }),
                });
            }
        }
        progress(&format!("{}: harmonic shares of {} points", run.name, points.len()));
    }
    let crossing = match run.crossing {
        Some(cq) => {
            let window: Vec<&BranchPoint> = points.iter().filter(|p| p.frequency_hz >= cq.min_hz && p.frequency_hz <= cq.max_hz).collect();
            let every = window.len().div_ceil(CROSSING_SAMPLES).max(1);
            let sample: Vec<(u64, f64, crate::nnm::Checkpoint)> = window.iter().step_by(every).map(|p| (p.seq, p.energy_j, p.checkpoint.clone())).collect();
            let found = if cq.mode <= modes.len() && sample.len() >= 2 {
                let ratios = mode_ratios(spec, m, &sample, cq.mode, &mut |_| {})?;
                crossings(cq.mode, &ratios).into_iter().find(|c| c.harmonic == cq.harmonic)
            } else {
                None
            };
            progress(&format!("{}: NNM{}'s Floquet ratio at {} points", run.name, cq.mode, sample.len()));
            Some((cq, found))
        }
        None => None,
    };
    Ok(RunFacts {
        name: run.name,
        title: spec.name.clone(),
        model_kind: super::claims::model_label_of(run.name).into(),
        elements: spec.beam.elements,
        steps: spec.integration.steps_per_period,
        mode: spec.nnm.mode,
        points: points.iter().map(row).collect(),
        stop: stop.as_str().to_string(),
        seconds,
        modes,
        shares,
        crossing,
    })
}

/// Measures every run, `parallel` at a time on one core each, in the order given.
pub fn measure_all(runs: &[PaperRun], parallel: usize, progress: &(dyn Fn(&str) + Sync)) -> Result<Vec<RunFacts>, String> {
    crate::parallel::each(runs.len(), parallel, |i| measure(&runs[i], progress), |_, _| {}).into_iter().collect()
}
