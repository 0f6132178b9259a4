//! From a validated spec to a model: the one place that knows how spec fields map to physics.

use super::spec::{JobSpec, ModelKind, SpecError};
use crate::beam::{BeamParams, Geometry, SeBeam, SectionInertia, SectionStiffness};
use crate::model::Model;

/// The SE(2) beam of a spec: `K_c = diag(EA, k_s G A, EI)`, `M_c = diag(ρA, ρA, ρI)`.
pub fn se2_beam(spec: &JobSpec) -> SeBeam {
    let b = &spec.beam;
    let e = b.material.youngs_modulus_pa;
    let rho = b.material.density_kg_m3;
    let (a, i) = (b.section.area_m2, b.section.second_moment_m4);
    let geometry = if b.rise_m > 0.0 { Geometry::arch(b.length_m, b.rise_m, b.elements) } else { Geometry::straight(b.length_m, b.elements) };
    SeBeam::new(BeamParams {
        geometry,
        start: b.supports.start,
        end: b.supports.end,
        stiffness: SectionStiffness { ea: e * a, gas: b.section.shear_factor * spec.shear_modulus_pa() * a, ei: e * i },
        inertia: SectionInertia { rho_a: rho * a, rho_i: if spec.model.rotary_inertia { rho * i } else { 0.0 } },
        mass: spec.model.mass,
    })
}

/// The model a job runs on.
pub fn model(spec: &JobSpec) -> Result<Box<dyn Model>, SpecError> {
    match spec.model.kind {
        ModelKind::Se2 => Ok(Box::new(se2_beam(spec))),
        other => Err(SpecError { field: "model.kind".into(), message: format!("{other:?} is not available yet") }),
    }
}
