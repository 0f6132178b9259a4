//! Linear normal modes about the reference state: `K_0 φ = ω² M φ` (formulation.md §5.2), with
//! `K_0` the tangent stiffness at the stress-free reference (symmetric there).

use crate::linalg::BandMatrix;
use crate::linalg::dense::{DenseError, generalized_symmetric_eigen};
use crate::model::{DofRole, Model};
use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeKind {
    Bending,
    Axial,
    Mixed,
}

#[derive(Clone, Debug, Serialize)]
pub struct Mode {
    /// 1-based, in increasing frequency
    pub index: usize,
    pub frequency_hz: f64,
    pub kind: ModeKind,
    /// share of the translational kinetic energy along the reference tangent
    pub axial_fraction: f64,
    /// M-orthonormal shape over the free dofs
    #[serde(skip)]
    pub shape: Vec<f64>,
    #[serde(skip)]
    pub omega: f64,
}

/// Translational kinetic energy share along the axis; the label uses 10 % / 90 % thresholds.
fn classify(model: &dyn Model, roles: &[DofRole], phi: &[f64]) -> (ModeKind, f64) {
    let m = model.mass();
    let (mut ax, mut tr) = (0.0, 0.0);
    for (i, r) in roles.iter().enumerate() {
        let e = m.get(i, i) * phi[i] * phi[i];
        match r {
            DofRole::Axial => ax += e,
            DofRole::Transverse => tr += e,
            DofRole::Rotation => {}
        }
    }
    let f = if ax + tr > 0.0 { ax / (ax + tr) } else { 0.0 };
    let kind = if f > 0.9 {
        ModeKind::Axial
    } else if f < 0.1 {
        ModeKind::Bending
    } else {
        ModeKind::Mixed
    };
    (kind, f)
}

/// All linear modes, lowest first.
pub fn linear_modes(model: &dyn Model) -> Result<Vec<Mode>, DenseError> {
    let n = model.ndof();
    let w = model.half_bandwidth();
    let mut k = BandMatrix::zeros(n, w, w);
    let mut g = vec![0.0; n];
    model.internal(model.reference(), &mut g, Some(&mut k));
    let (vals, vecs) = generalized_symmetric_eigen(&k.to_dense(), &model.mass().to_dense(), n)?;
    let roles = model.dof_roles();
    Ok(vals
        .iter()
        .enumerate()
        .map(|(j, &lam)| {
            let omega = lam.max(0.0).sqrt();
            let shape = vecs[j * n..(j + 1) * n].to_vec();
            let (kind, axial_fraction) = classify(model, &roles, &shape);
            Mode { index: j + 1, frequency_hz: omega / (2.0 * std::f64::consts::PI), kind, axial_fraction, shape, omega }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::{JobSpec, build};

    fn modes_of(spec_text: &str, mass: Option<&str>) -> Vec<Mode> {
        let mut spec = JobSpec::from_json(spec_text).unwrap();
        if let Some(m) = mass {
            spec.model.mass = serde_json::from_str(&format!("\"{m}\"")).unwrap();
        }
        linear_modes(build::model(&spec).unwrap().as_ref()).unwrap()
    }

    fn within(got: f64, want: f64, rel: f64, what: &str) {
        assert!(((got - want) / want).abs() < rel, "{what}: {got:.3} Hz vs {want} Hz ({:.3}%)", 100.0 * (got - want) / want);
    }

    /// Timoshenko continuum frequencies (ν = 0.3, k_s = 5/6) against the
    /// 30-element SE(2) beam with the default lumped mass: within 1 %.
    #[test]
    fn low_modes_match_the_timoshenko_continuum() {
        let cc = modes_of(include_str!("../jobs/cc-nnm1-se2.json"), None);
        for (m, f) in cc.iter().zip([53.13, 146.32, 286.49]) {
            within(m.frequency_hz, f, 0.01, &format!("clamped-clamped mode {}", m.index));
            assert_eq!(m.kind, ModeKind::Bending);
        }
        let cant = modes_of(include_str!("../jobs/cantilever-nnm1-se2.json"), None);
        for (m, f) in cant.iter().zip([8.35, 52.33, 146.42]) {
            within(m.frequency_hz, f, 0.01, &format!("cantilever mode {}", m.index));
        }
        // mode 8 of the cantilever is its first axial mode: EA/ρ continuum f = c/(4L)
        within(cant[7].frequency_hz, 1293.05, 0.001, "cantilever mode 8 (axial)");
        assert_eq!(cant[7].kind, ModeKind::Axial);
        assert!(cant[..7].iter().all(|m| m.kind == ModeKind::Bending));
        let arch = modes_of(include_str!("../jobs/arch-nnm1-se2.json"), None);
        within(arch[0].frequency_hz, 76.1, 0.01, "arch mode 1");
    }

    /// Clamped-clamped mode 13 for each mass discretisation (formulation.md §7); the paper
    /// quotes 3928 Hz for its SE(2) model. Only the lumped and frozen-exact masses come near.
    #[test]
    fn clamped_clamped_mode_13_depends_on_the_mass_discretisation() {
        let spec = include_str!("../jobs/cc-nnm1-se2.json");
        let lumped = modes_of(spec, Some("lumped"))[12].frequency_hz;
        let frozen = modes_of(spec, Some("frozen_exact"))[12].frequency_hz;
        let linear = modes_of(spec, Some("consistent_linear"))[12].frequency_hz;
        within(lumped, 3894.8, 1e-3, "lumped");
        within(frozen, 3874.7, 1e-3, "frozen exact");
        within(linear, 4454.0, 1e-3, "consistent linear");
        within(lumped, 3928.0, 0.015, "lumped vs the paper");
    }
}

#[cfg(test)]
mod vk_tests {
    use super::*;
    use crate::job::{JobSpec, build};

    /// The von Karman model's linear frequencies are the classical Hermite Euler-Bernoulli FE
    /// (consistent mass, no rotary inertia): clamped-clamped, 30 elements, mode 1 53.17 Hz and
    /// mode 13 3671.7 Hz (the paper quotes 3672 Hz); mode 10 is the first axial mode.
    #[test]
    fn von_karman_frequencies_are_the_hermite_fe_ones() {
        let spec = JobSpec::from_json(include_str!("../jobs/cc-nnm1-vk.json")).unwrap();
        let m = linear_modes(build::model(&spec).unwrap().as_ref()).unwrap();
        assert!((m[0].frequency_hz - 53.17).abs() < 0.01, "{}", m[0].frequency_hz);
        assert!((m[12].frequency_hz - 3671.7).abs() < 0.1, "{}", m[12].frequency_hz);
        assert_eq!(m[9].kind, ModeKind::Axial);
        let cant = JobSpec::from_json(include_str!("../jobs/cantilever-nnm1-vk.json")).unwrap();
        let c = linear_modes(build::model(&cant).unwrap().as_ref()).unwrap();
        assert_eq!(c[7].kind, ModeKind::Axial, "cantilever mode 8 is axial in both models");
        assert!((c[0].frequency_hz - 8.36).abs() < 0.01);
    }
}
