//! Initial states for free vibration (`lienm simulate --release`): where a beam is let go from
//! at rest, and what that puts in it.
//!
//! A linear mode scaled to a large amplitude is no state of the nonlinear beam: on a
//! cantilever its straight-line translations stretch the reference line, and the axial strain
//! energy of that stretch dwarfs the bending energy of the motion meant (at one thickness the
//! scaled mode holds about three times the energy of the NNM orbit of that amplitude). The
//! static release instead loads the beam quasi-statically with the mode's inertia pattern
//! `λ M φ` (dead nodal forces and couples) until its largest transverse displacement is A, and
//! lets it go from that equilibrium: the shape an experimenter gets by pulling the beam into its
//! mode and releasing it.

use crate::beam::SeBeam;
use crate::lie::se2::rot;
use crate::modal::Mode;
use crate::model::Model;
use crate::statics::{self, NodeLoad, StaticError};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// How a free vibration starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Release {
    /// at rest in the static equilibrium under `λ M φ` whose largest transverse displacement is A
    #[default]
    Static,
    /// at rest in the linear mode scaled so that its largest transverse component is A
    Mode,
}

/// Strain energy by what it strains: `(l/2) EA ε²`, `(l/2) k_s GA γ²`, `(l/2) EI κ²` summed
/// over the elements.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct EnergyParts {
    pub axial_j: f64,
    pub shear_j: f64,
    pub bending_j: f64,
}

impl EnergyParts {
    pub fn of(beam: &SeBeam, q: &[f64]) -> EnergyParts {
        let k = beam.stiffness;
        let mut parts = EnergyParts::default();
        for (e, strain) in beam.elements.iter().zip(beam.strains(q)) {
            parts.axial_j += 0.5 * e.l * k.ea * strain[0] * strain[0];
            parts.shear_j += 0.5 * e.l * k.gas * strain[1] * strain[1];
            parts.bending_j += 0.5 * e.l * k.ei * strain[2] * strain[2];
        }
        parts
    }
}

/// A static release: the configuration and the load that holds it.
#[derive(Clone, Debug)]
pub struct StaticRelease {
    pub q: Vec<f64>,
    /// the load factor λ of `λ M φ`, over the one whose linear response has amplitude A
    /// (`A ω² / max|φ_transverse|`): above 1 the beam stiffens under the pattern, below it softens
    pub load_ratio: f64,
    /// the largest transverse displacement reached, m
    pub amplitude_m: f64,
}

/// Largest displacement of the nodes normal to the reference line, m.
pub fn transverse_amplitude(beam: &SeBeam, q: &[f64]) -> f64 {
    let now = beam.node_positions(q);
    beam.geometry.nodes.iter().zip(now).map(|(r, p)| (-r.theta.sin() * (p[0] - r.x) + r.theta.cos() * (p[1] - r.y)).abs()).fold(0.0, f64::max)
}

/// Load increments from rest to the linear estimate of the load, and secant steps allowed.
const LOAD_STEPS: usize = 20;
const SECANT_STEPS: usize = 30;

/// The equilibrium of `beam` under `λ M φ` (φ: `mode`) whose largest transverse displacement
/// is `amplitude_m`: load-stepped to the linear estimate of λ, then secant steps on λ (each a
/// Newton solve from the last equilibrium) until the amplitude matches to 1e-10.
pub fn static_release(beam: &SeBeam, mode: &Mode, amplitude_m: f64) -> Result<StaticRelease, StaticError> {
    let n = beam.ndof();
    let mut mphi = vec![0.0; n];
    beam.mass().mul_t_vec_add(1.0, &mode.shape, &mut mphi);
    // K⁻¹ M φ = φ/ω²: the load whose linear response is the mode at amplitude A
    let phi_max = crate::simulate::transverse_scale(beam, &mode.shape, 1.0).recip();
    let lambda_lin = amplitude_m * mode.omega * mode.omega / phi_max;
    let loads = pattern_loads(beam, &mphi, lambda_lin);
    let (mut q, _) = statics::march_loads(beam, loads.clone(), beam.reference(), 0.0, 1.0, LOAD_STEPS)?;
    let (mut s0, mut a0) = (0.0, 0.0);
    let (mut s1, mut a1) = (1.0, transverse_amplitude(beam, &q));
    for _ in 0..SECANT_STEPS {
        if ((a1 - amplitude_m) / amplitude_m).abs() < 1e-10 {
            break;
        }
        // a secant step of at most half the load so far, so that Newton starts close
        let s = s1 + ((amplitude_m - a1) * (s1 - s0) / (a1 - a0)).clamp(-0.5 * s1, 0.5 * s1);
        let (qn, _) = statics::march_loads(beam, loads.clone(), &q, s1, s, 1)?;
        q = qn;
        (s0, a0, s1, a1) = (s1, a1, s, transverse_amplitude(beam, &q));
    }
    Ok(StaticRelease { q, load_ratio: s1, amplitude_m: a1 })
}

/// Dead nodal loads `λ M φ`: the translational part of each node's share turned from its
/// reference frame to the global one, the rotational part a couple.
fn pattern_loads(beam: &SeBeam, mphi: &[f64], lambda: f64) -> Vec<NodeLoad> {
    let part = |i: Option<usize>| i.map_or(0.0, |i| lambda * mphi[i]);
    beam.dofs
        .node_dofs
        .iter()
        .enumerate()
        .filter(|(_, d)| d.iter().any(Option::is_some))
        .map(|(node, d)| {
            let f = rot(beam.geometry.nodes[node].theta) * Vector2::new(part(d[0]), part(d[1]));
            NodeLoad { node, force_n: [f.x, f.y], moment_nm: part(d[2]) }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::{JobSpec, build};

    /// Released statically at 5 thicknesses, the cantilever holds almost all of its energy in
    /// bending; the scaled linear mode of the same amplitude holds more, most of it in the axial
    /// stretch. The static state is an equilibrium of the pattern load at the amplitude asked for.
    #[test]
    fn a_static_release_bends_the_cantilever_without_stretching_it() {
        let spec = JobSpec::from_json(include_str!("../jobs/cantilever-nnm1-se2.json")).unwrap();
        let beam = build::se2_beam(&spec);
        let modes = crate::modal::linear_modes(&beam).unwrap();
        let a = 5.0 * spec.beam.section.thickness_m;
        let r = static_release(&beam, &modes[0], a).unwrap();
        assert!((r.amplitude_m - a).abs() < 1e-10 * a, "amplitude {}", r.amplitude_m);
        let s = EnergyParts::of(&beam, &r.q);
        let scaled = beam.displaced(&modes[0].shape, crate::simulate::transverse_scale(&beam, &modes[0].shape, a));
        let m = EnergyParts::of(&beam, &scaled);
        let total = |p: &EnergyParts| p.axial_j + p.shear_j + p.bending_j;
        eprintln!("static {s:?} (λ ratio {:.4}); mode {m:?}", r.load_ratio);
        assert!(s.bending_j > 0.99 * total(&s), "{s:?}");
        assert!(m.axial_j > s.axial_j * 100.0 && total(&m) > total(&s), "mode {m:?} against static {s:?}");
        assert!((total(&s) - beam.strain_energy(&r.q)).abs() < 1e-12 * total(&s));
    }
}

#[cfg(test)]
mod acceptance {
    use super::*;
    use crate::job::{JobSpec, build};
    use crate::nnm::{BranchPoint, Sink};

    struct Collect(Vec<BranchPoint>);

    impl Sink for Collect {
        fn accept(&mut self, p: &BranchPoint) -> Result<(), String> {
            self.0.push(p.clone());
            Ok(())
        }
    }

    /// The cantilever (10 elements, 512 steps per period) released statically at 20 thicknesses
    /// vibrates at the frequency of its NNM1 orbit of that tip amplitude: the hardening shift
    /// f/f_h - 1 (f_h: the step's linear frequency) of the free motion, measured over 6 periods,
    /// is within 2 % of the branch's, and the energy stays within 1e-4 of its initial value.
    #[test]
    fn a_static_release_vibrates_on_the_nnm_branch() {
        let mut spec = JobSpec::from_json(include_str!("../jobs/cantilever-nnm1-se2.json")).unwrap();
        spec.beam.elements = 10;
        spec.integration.steps_per_period = 512;
        spec.nnm.start_amplitude_m = Some(0.1 * spec.beam.section.thickness_m);
        spec.continuation.max_probe_amplitude = Some(20.5);
        spec.continuation.max_step = 1.0;
        let (a, h) = (20.0, spec.beam.section.thickness_m);
        let beam = build::se2_beam(&spec);
        let modes = crate::modal::linear_modes(&beam).unwrap();
        let r = static_release(&beam, &modes[0], a * h).unwrap();
        let run = crate::simulate::Run::new(6, 512, 1.0);
        let free = crate::simulate::free_vibration_from(&beam, &r.q, &modes[0], &run, &[1.0]).unwrap();
        let shift_free = free.discrete_linear_period_s / free.period_s - 1.0;
        let mut sink = Collect(Vec::new());
        build::continuation(&spec, &beam, 1).run(None, 0, &mut sink).unwrap();
        let amp = |p: &BranchPoint| p.probes[0][0];
        let w = sink.0.windows(2).find(|w| amp(&w[0]) <= a && a <= amp(&w[1])).expect("the branch passes 20 thicknesses");
        let f = w[0].frequency_hz + (a - amp(&w[0])) / (amp(&w[1]) - amp(&w[0])) * (w[1].frequency_hz - w[0].frequency_hz);
        let shift_nnm = f * free.discrete_linear_period_s - 1.0;
        eprintln!("shift: free {shift_free:.6e}, NNM {shift_nnm:.6e}; energy deviation {:.2e}; {} points", free.max_energy_deviation_rel, sink.0.len());
        assert!((shift_free - shift_nnm).abs() < 0.02 * shift_nnm, "free {shift_free:e} against NNM {shift_nnm:e}");
        assert!(free.max_energy_deviation_rel < 1e-4, "energy deviation {:e}", free.max_energy_deviation_rel);
        assert_eq!(free.subdivided_steps, 0);
    }
}
