//! Where a stored branch crosses the K:1 resonances with one linear mode (`lienm crossings`,
//! docs/tongues.md). Per point, the mode's frequency on the orbit as a multiple
//! of the orbit's ([`crate::floquet::mode_multiplier`]), recomputed from the checkpoint; a K:1
//! tongue branches where that ratio passes the integer K, however narrow the tongue, so a
//! crossing is found even where the branch stepped past the tongue's neck.

use super::JobSpec;
use crate::floquet;
use crate::integrate::{Columns, Silent};
use crate::modal::Mode;
use crate::model::Model;
use crate::nnm::Checkpoint;
use crate::nnm::harmonics::discrete_frequency;
use crate::nnm::shooting::Shooter;
use serde::Serialize;

/// A pick of the mode's multiplier farther than this from the monodromy block's eigenvalue is
/// doubtful: the other multipliers lie about 2π/2n apart (0.035 for the 30-element cantilever),
/// and on the cantilever's NNM2 the pick for NNM11 is 2e-3 at its 41:1 crossing but 0.2-0.7 at
/// 10 thicknesses, where the orbit's modes are no longer the linear ones.
pub const SURE_DISTANCE: f64 = 1e-2;

/// One point's ratio.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ModeRatio {
    pub seq: u64,
    pub frequency_hz: f64,
    pub energy_j: f64,
    /// the mode's frequency on the orbit over the orbit's, `K + θ/2π`
    pub ratio: f64,
    /// distance of the picked multiplier from the block's eigenvalue ([`SURE_DISTANCE`])
    pub pick_distance: f64,
    /// |μ| of the picked multiplier: above 1 where the orbit loses stability in that mode
    pub modulus: f64,
}

/// The ratio passes the integer `harmonic` between points `after_seq` and `before_seq`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Crossing {
    pub harmonic: i64,
    /// e.g. "41:1 with NNM11"
    pub label: String,
    /// interpolated linearly in the ratio between the two points
    pub frequency_hz: f64,
    pub after_seq: u64,
    pub before_seq: u64,
    /// both picks within [`SURE_DISTANCE`] and the ratio moved by less than 1/2 between them
    pub sure: bool,
}

/// The ratio of linear mode `mode` (1-based) at each of `points` (seq, energy, checkpoint) of a
/// branch of `spec` on its model `m`, calling `progress` with the count done.
pub fn mode_ratios(
    spec: &JobSpec,
    m: &dyn Model,
    points: &[(u64, f64, Checkpoint)],
    mode: usize,
    progress: &mut dyn FnMut(usize),
) -> Result<Vec<ModeRatio>, String> {
    let modes = crate::modal::linear_modes(m).map_err(|e| e.to_string())?;
    let md = modes.get(mode.wrapping_sub(1)).ok_or_else(|| format!("mode {mode} does not exist (the model has {})", modes.len()))?;
    let mut shooter = super::build::shooter(spec, m, 1);
    let mut out = Vec::with_capacity(points.len());
    for (i, (seq, energy_j, cp)) in points.iter().enumerate() {
        let r = mode_multiplier_at(&mut shooter, md, cp).map_err(|e| format!("point {seq}: {e}"))?;
        out.push(ModeRatio {
            seq: *seq,
            frequency_hz: 1.0 / cp.period_s,
            energy_j: *energy_j,
            ratio: r.ratio,
            pick_distance: r.distance(),
            modulus: r.multiplier.0.hypot(r.multiplier.1),
        });
        progress(i + 1);
    }
    Ok(out)
}

/// Linear mode `md`'s multiplier on the orbit of checkpoint `cp`: one period from it with all
/// sensitivity columns, the monodromy, its multipliers, and [`floquet::mode_multiplier`] with
/// the mode's discrete linear frequency ratio as the guess of K.
pub fn mode_multiplier_at(shooter: &mut Shooter, md: &Mode, cp: &Checkpoint) -> Result<floquet::ModeMultiplier, String> {
    let m = shooter.model;
    let adopted = cp.adopted(m);
    let cp = adopted.as_ref();
    if cp.q_base.len() != m.config_len() || cp.v_base.len() != if shooter.moving_start() { m.ndof() } else { 0 } {
        return Err("checkpoint does not fit the spec's model".into());
    }
    let ev =
        shooter.evaluate(&cp.q_base, &cp.v_base, &vec![0.0; shooter.unknowns()], cp.period_s, Some(Columns::ALL), &mut Silent).map_err(|e| e.to_string())?;
    let phi = shooter.monodromy(&ev).ok_or("no monodromy")?;
    let mu = floquet::multipliers(m, &phi).map_err(|e| e.to_string())?;
    let f = 1.0 / cp.period_s;
    let expected = discrete_frequency(md.frequency_hz, f, shooter.options.steps_per_period) / f;
    Ok(floquet::mode_multiplier(&phi, &mu, &md.shape, m.mass(), md.omega, expected))
}

/// Every integer the ratio passes between consecutive entries of `ratios` (in branch order).
pub fn crossings(mode: usize, ratios: &[ModeRatio]) -> Vec<Crossing> {
    let mut out = Vec::new();
    for w in ratios.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let (lo, hi) = (a.ratio.min(b.ratio), a.ratio.max(b.ratio));
        let sure = a.pick_distance <= SURE_DISTANCE && b.pick_distance <= SURE_DISTANCE && hi - lo < 0.5;
        // integers K with lo < K <= hi: passed, or reached, going either way
        for k in (lo.floor() as i64 + 1)..=(hi.floor() as i64) {
            let t = (k as f64 - a.ratio) / (b.ratio - a.ratio);
            out.push(Crossing {
                harmonic: k,
                label: format!("{k}:1 with NNM{mode}"),
                frequency_hz: a.frequency_hz + t * (b.frequency_hz - a.frequency_hz),
                after_seq: a.seq,
                before_seq: b.seq,
                sure,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(seq: u64, f: f64, ratio: f64, d: f64) -> ModeRatio {
        ModeRatio { seq, frequency_hz: f, energy_j: 0.0, ratio, pick_distance: d, modulus: 1.0 }
    }

    #[test]
    fn a_crossing_is_found_between_the_points_the_ratio_passes_an_integer() {
        let rs = [r(0, 51.0, 40.95, 1e-3), r(1, 50.9, 41.05, 2e-3), r(2, 50.8, 41.15, 3e-2), r(3, 50.7, 42.9, 1e-3)];
        let c = crossings(11, &rs);
        assert_eq!(c.len(), 2, "{c:?}");
        assert_eq!((c[0].harmonic, c[0].after_seq, c[0].before_seq, c[0].sure), (41, 0, 1, true));
        assert_eq!(c[0].label, "41:1 with NNM11");
        assert!((c[0].frequency_hz - 50.95).abs() < 1e-12);
        // a doubtful pick and a jump of the ratio by more than 1/2 are flagged
        assert_eq!((c[1].harmonic, c[1].after_seq, c[1].sure), (42, 2, false));
        // back across the same integer counts again (a fold)
        let back = crossings(11, &[r(0, 51.0, 40.9, 0.0), r(1, 51.1, 41.1, 0.0), r(2, 51.0, 40.9, 0.0)]);
        assert_eq!(back.iter().map(|c| c.harmonic).collect::<Vec<_>>(), [41, 41]);
    }

    /// The 10 mm x 5 mm cantilever's out-of-plane NNM1 (10 elements, 128 steps, half periods)
    /// against the in-plane NNM1 at twice its frequency (docs/method.md, "The 1:2 ratio of a
    /// 10 mm x 5 mm section"): the in-plane mode's Floquet ratio on a small orbit is the
    /// trapezoidal rule's linear estimate, below 2; as the orbit grows it moves away from 2 as
    /// the square of the amplitude (the planes couple at cubic order), its multiplier stays on
    /// the unit circle, and the orbit stays in its plane to round-off.
    #[test]
    fn the_in_plane_mode_moves_away_from_its_1_2_resonance_on_the_out_of_plane_nnm1() {
        let mut spec = JobSpec::from_json(include_str!("../../jobs/rect-cantilever-nnm1-oop-se3.json")).unwrap();
        (spec.beam.elements, spec.integration.steps_per_period) = (10, 128);
        let m = super::super::build::model(&spec).unwrap();
        let modes = crate::modal::linear_modes(m.as_ref()).unwrap();
        let in_plane = &modes[1];
        assert!((in_plane.frequency_hz / modes[0].frequency_hz - 2.0).abs() < 2e-3, "{} / {} Hz", in_plane.frequency_hz, modes[0].frequency_hz);
        let mut shooter = super::super::build::shooter(&spec, m.as_ref(), 1);
        (spec.continuation.max_step, spec.continuation.max_probe_amplitude) = (3.0, Some(8.0));
        let mut branch = crate::nnm::Collect(vec![]);
        super::super::build::continuation(&spec, m.as_ref(), 1).run(None, 0, &mut branch).unwrap();
        let tip = |p: &crate::nnm::BranchPoint| p.probes[0][0];
        let middle = branch.0.iter().min_by(|a, b| (tip(a) - 4.0).abs().total_cmp(&(tip(b) - 4.0).abs())).unwrap();
        let mut at = |p: &crate::nnm::BranchPoint| {
            let r = mode_multiplier_at(&mut shooter, in_plane, &p.checkpoint).unwrap();
            let (y, z) = m.node_positions3(&p.checkpoint.q_base).iter().fold((0.0f64, 0.0f64), |(y, z), x| (y.max(x[1].abs()), z.max(x[2].abs())));
            eprintln!(
                "{:.3} thicknesses: {} Hz, in-plane ratio {:.9}, |mu| - 1 = {:.1e}, in-plane/out-of-plane {:.1e}",
                tip(p),
                p.frequency_hz,
                r.ratio,
                r.multiplier.0.hypot(r.multiplier.1) - 1.0,
                y / z
            );
            assert!((r.multiplier.0.hypot(r.multiplier.1) - 1.0).abs() < 1e-9 && r.distance() < 1e-4, "{r:?}");
            assert!(y <= 1e-14 * z, "in-plane {y:e} m against {z:e} m out of it");
            (tip(p), p.frequency_hz, r.ratio)
        };
        let (a0, f0, r0) = at(&branch.0[0]);
        let (a1, _, r1) = at(middle);
        let (a2, _, r2) = at(branch.0.last().unwrap());
        assert!(a0 < 0.02 && (3.0..5.0).contains(&a1) && a2 >= 8.0, "{a0} {a1} {a2}");
        let estimate = discrete_frequency(in_plane.frequency_hz, f0, spec.integration.steps_per_period) / f0;
        assert!((r0 - estimate).abs() < 2e-6 && r0 < 2.0 - 1e-4, "ratio {r0} against {estimate}");
        // the shift from the small orbit's ratio, per squared tip amplitude
        let (c1, c2) = ((r1 - r0) / (a1 * a1), (r2 - r0) / (a2 * a2));
        assert!(c1 < 0.0 && (c2 / c1 - 1.0).abs() < 0.1, "shifts {c1:e} and {c2:e} per squared thickness");
    }
}
