//! Linear normal modes about the reference state: `K_0 φ = ω² M φ` (formulation.md §5.2), with
//! `K_0` the tangent stiffness at the stress-free reference (symmetric there).

use crate::linalg::BandMatrix;
use crate::linalg::dense::{DenseError, generalized_symmetric_eigen};
use crate::model::{DofRole, Model};
use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeKind {
    /// bending in the reference plane (the only bending of a planar model)
    Bending,
    /// bending out of the reference plane (SE(3))
    BendingOutOfPlane,
    Axial,
    /// twist about the reference tangent (SE(3))
    Torsion,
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

/// Whether a spatial mode moves in or out of the plane of a planar reference line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Plane {
    InPlane,
    OutOfPlane,
}

/// The plane label of a mode and its out-of-plane kinetic energy share
/// ([`Model::out_of_plane_share`]): out of plane when that share exceeds one half. None for a
/// planar model or a non-planar reference.
pub fn plane_of(model: &dyn Model, mode: &Mode) -> Option<(Plane, f64)> {
    let share = model.out_of_plane_share(&mode.shape)?;
    Some((if share > 0.5 { Plane::OutOfPlane } else { Plane::InPlane }, share))
}

/// Kinetic energy shares (diagonal of M) of axial, in-plane and out-of-plane transverse
/// motion and twist: a mode whose twist exceeds its translations is torsion; otherwise the
/// axial share of the translational energy labels it with 10 % / 90 % thresholds, bending in
/// the plane that holds more of it.
fn classify(model: &dyn Model, roles: &[DofRole], phi: &[f64]) -> (ModeKind, f64) {
    let m = model.mass();
    let (mut ax, mut tr, mut lat, mut tw) = (0.0, 0.0, 0.0, 0.0);
    for (i, r) in roles.iter().enumerate() {
        let e = m.get(i, i) * phi[i] * phi[i];
        match r {
            DofRole::Axial => ax += e,
            DofRole::Transverse => tr += e,
            DofRole::Lateral => lat += e,
            DofRole::Twist => tw += e,
            DofRole::Rotation => {}
        }
    }
    let translation = ax + tr + lat;
    let f = if translation > 0.0 { ax / translation } else { 0.0 };
    let kind = if tw > translation {
        ModeKind::Torsion
    } else if f > 0.9 {
        ModeKind::Axial
    } else if f < 0.1 {
        if lat > tr { ModeKind::BendingOutOfPlane } else { ModeKind::Bending }
    } else {
        ModeKind::Mixed
    };
    (kind, f)
}

/// Eigenpairs of `K φ = λ M φ` (λ ascending, φ M-orthonormal, column j at `j*n..`) from the
/// inverted problem `M φ = μ (K + σM) φ`, `μ = 1/(λ + σ)`: the low modes are the largest μ,
/// resolved to `n ε` of themselves rather than of the top of the spectrum. σ = 0 when K is
/// positive definite (supported structures); rigid modes need a shift, taken at 1e-8 of the
/// largest diagonal ratio `K_ii/M_ii` (above the low modes, far below the top).
pub fn inverted_eigen(k: &[f64], m: &[f64], n: usize) -> Result<(Vec<f64>, Vec<f64>), DenseError> {
    let shifted = |sigma: f64| -> Vec<f64> { k.iter().zip(m).map(|(k, m)| k + sigma * m).collect() };
    let (sigma, (mu, vecs)) = match generalized_symmetric_eigen(m, &shifted(0.0), n) {
        Ok(r) => (0.0, r),
        Err(DenseError::NotPositiveDefinite) => {
            let top = (0..n).map(|i| k[i * n + i] / m[i * n + i]).fold(0.0, f64::max);
            let sigma = 1e-8 * top;
            (sigma, generalized_symmetric_eigen(m, &shifted(sigma), n)?)
        }
        Err(e) => return Err(e),
    };
    // μ ascending is λ descending; the solver's vectors satisfy φᵀ(K + σM)φ = 1, so φᵀMφ = μ
    let mut vals = Vec::with_capacity(n);
    let mut shapes = Vec::with_capacity(n * n);
    for j in (0..n).rev() {
        vals.push(1.0 / mu[j] - sigma);
        shapes.extend(vecs[j * n..(j + 1) * n].iter().map(|v| v / mu[j].sqrt()));
    }
    Ok((vals, shapes))
}

/// The direct solve of `K φ = λ M φ` resolves eigenvalues to about `n ε` of the largest. A fine
/// mesh widens the spectrum (the top grows as the element length to the -2, with a lumped
/// rotary inertia far below the translational one), and from about 240 SE(2) elements of the
/// paper's beam the lowest modes come out wrong (52.08 Hz for 53.13 at 240, 0 Hz at 400):
/// when any of the lowest [`LOW_MODES`] has a relative residual `|K φ - λ M φ| / |K φ|` above
/// this, the modes come from the inverted problem ([`inverted_eigen`]) instead.
const LOW_MODE_RESIDUAL: f64 = 1e-6;

/// The modes whose residual decides the solve: those the continuation uses most (its start
/// mode, the Arnoldi start block, the labels of the low tongues).
const LOW_MODES: usize = 12;

/// The largest relative residual `|K φ - λ M φ| / |K φ|` of the lowest [`LOW_MODES`] eigenpairs.
fn low_mode_residual(k: &BandMatrix, m: &BandMatrix, vals: &[f64], vecs: &[f64], n: usize) -> f64 {
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    (0..LOW_MODES.min(vals.len()))
        .map(|j| {
            let phi = &vecs[j * n..(j + 1) * n];
            let (mut kp, mut r) = (vec![0.0; n], vec![0.0; n]);
            k.mul_vec_add(1.0, phi, &mut kp);
            m.mul_vec_add(-vals[j], phi, &mut r);
            r.iter_mut().zip(&kp).for_each(|(r, k)| *r += k);
            let scale = norm(&kp);
            if scale > 0.0 { norm(&r) / scale } else { f64::INFINITY }
        })
        .fold(0.0, f64::max)
}

/// All linear modes, lowest first.
pub fn linear_modes(model: &dyn Model) -> Result<Vec<Mode>, DenseError> {
    let n = model.ndof();
    let w = model.half_bandwidth();
    let mut k = BandMatrix::zeros(n, w, w);
    let mut g = vec![0.0; n];
    model.internal(model.reference(), &mut g, Some(&mut k));
    let (kd, md) = (k.to_dense(), model.mass().to_dense());
    let (vals, vecs) = if model.inverted_modal_problem() {
        inverted_eigen(&kd, &md, n)?
    } else {
        let (vals, vecs) = generalized_symmetric_eigen(&kd, &md, n)?;
        let worst = low_mode_residual(&k, model.mass(), &vals, &vecs, n);
        tracing::debug!(n, worst, "linear modes: residual of the lowest by the direct solve");
        if worst > LOW_MODE_RESIDUAL { inverted_eigen(&kd, &md, n)? } else { (vals, vecs) }
    };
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

#[cfg(test)]
mod se3_tests {
    use super::*;
    use crate::job::{JobSpec, build};

    /// `lienm modes` on the clamped-clamped scene with `model.kind = "se3"` and a 10 mm x 5 mm
    /// rectangle (5 mm in the plane): the in-plane modes are the SE(2) ones to 1e-8, the
    /// out-of-plane ones at twice their frequency (I_out = 4 I), torsion and axial labelled.
    #[test]
    fn se3_modes_are_labelled_and_the_in_plane_ones_are_the_se2_ones() {
        let text = include_str!("../jobs/cc-nnm1-se2.json")
            .replace("\"area_m2\": 0.0001", "\"area_m2\": 5e-5")
            .replace("8.333333333333334e-10", "1.0416666666666667e-10")
            .replace("\"thickness_m\": 0.01", "\"thickness_m\": 0.005");
        let mut spec = JobSpec::from_json(&text).unwrap();
        let se2 = linear_modes(build::model(&spec).unwrap().as_ref()).unwrap();
        spec.model.kind = crate::job::spec::ModelKind::Se3;
        (spec.beam.section.width_m, spec.beam.section.height_m) = (Some(0.01), Some(0.005));
        spec.validate().unwrap();
        let se3 = linear_modes(build::model(&spec).unwrap().as_ref()).unwrap();
        let in_plane: Vec<&Mode> = se3.iter().filter(|m| m.kind == ModeKind::Bending).collect();
        for (a, b) in se2.iter().filter(|m| m.kind == ModeKind::Bending).zip(&in_plane).take(5) {
            let rel = (b.frequency_hz / a.frequency_hz - 1.0).abs();
            eprintln!("in-plane {:.4} Hz (SE(2) {:.4} Hz, {rel:.1e})", b.frequency_hz, a.frequency_hz);
            assert!(rel < 1e-8, "{} vs {}", b.frequency_hz, a.frequency_hz);
        }
        let out: Vec<&Mode> = se3.iter().filter(|m| m.kind == ModeKind::BendingOutOfPlane).collect();
        let ratio = out[0].frequency_hz / in_plane[0].frequency_hz;
        assert!((ratio - 2.0).abs() < 0.01, "out-of-plane / in-plane bending 1: {ratio}");
        let torsion = se3.iter().find(|m| m.kind == ModeKind::Torsion).expect("a torsion mode");
        let axial = se3.iter().find(|m| m.kind == ModeKind::Axial).expect("an axial mode");
        eprintln!(
            "bending 1 {:.3} / {:.3} Hz, torsion 1 {:.1} Hz (mode {}), axial 1 {:.1} Hz (mode {})",
            in_plane[0].frequency_hz, out[0].frequency_hz, torsion.frequency_hz, torsion.index, axial.frequency_hz, axial.index
        );
    }

    /// se3 section fields: refused on se2, a rectangle must agree with area and second moment,
    /// an incomplete section names the missing field.
    #[test]
    fn se3_section_fields_are_validated() {
        let base = include_str!("../jobs/cc-nnm1-se2.json");
        let err = |edit: &str, kind: &str| {
            let text = base
                .replace("\"shear_factor\": 0.8333333333333334", &format!("\"shear_factor\": 0.8333333333333334{edit}"))
                .replace("\"kind\": \"se2\"", &format!("\"kind\": \"{kind}\""));
            JobSpec::from_json(&text).err().map(|e| e.field)
        };
        assert_eq!(err(", \"width_m\": 0.01", "se2").as_deref(), Some("beam.section.width_m"));
        assert_eq!(err("", "se3").as_deref(), Some("beam.section.second_moment_out_m4"));
        assert_eq!(err(", \"width_m\": 0.01", "se3").as_deref(), Some("beam.section.height_m"));
        assert_eq!(err(", \"width_m\": 0.02, \"height_m\": 0.005", "se3").as_deref(), Some("beam.section.second_moment_m4"));
        assert_eq!(err(", \"second_moment_out_m4\": 1e-9", "se3").as_deref(), Some("beam.section.torsion_constant_m4"));
        assert_eq!(err(", \"width_m\": 0.01, \"height_m\": 0.01", "se3"), None);
        assert_eq!(err(", \"second_moment_out_m4\": 1e-9, \"torsion_constant_m4\": 1e-9", "se3"), None);
    }
}
