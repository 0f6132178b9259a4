//! From a validated spec to a model: the one place that knows how spec fields map to physics.

use super::spec::MemberSpec;
use super::spec::{JobSpec, LinearSolverSpec, MembraneQuadrature, ModelKind, PhaseConditionSpec, SpecError};
use crate::beam::se3_beam::{Member, Se3Beam, Se3BeamParams, polyline_frames, straight_frames};
use crate::beam::section::{Material, Section, rectangle_torsion_constant};
use crate::beam::vk::{VkBeam, VkParams};
use crate::beam::{BeamParams, Geometry, SeBeam, SectionInertia, SectionStiffness};
use crate::model::Model;
use crate::nnm::{
    Continuation, ContinuationParams, IntegratorOptions, LinearSolver, NnmProblem, ParamError, Params, PhaseCondition, Shooter, Stops, TonguePolicy,
};
use nalgebra::Vector3;

pub use super::auto::{Choice, Purpose, resolve};

/// The reference line of a spec: straight, or a circular arch of the given rise.
fn geometry(spec: &JobSpec) -> Geometry {
    let b = &spec.beam;
    if b.rise_m > 0.0 { Geometry::arch(b.length_m, b.rise_m, b.elements) } else { Geometry::straight(b.length_m, b.elements) }
}

/// The SE(2) beam of a spec: `K_c = diag(EA, k_s G A, EI)`, `M_c = diag(ρA, ρA, ρI)`.
pub fn se2_beam(spec: &JobSpec) -> SeBeam {
    let b = &spec.beam;
    let e = b.material.youngs_modulus_pa;
    let rho = b.material.density_kg_m3;
    let (a, i) = (b.section.area_m2, b.section.second_moment_m4);
    let geometry = geometry(spec);
    SeBeam::new(BeamParams {
        geometry,
        start: b.supports.start.kind(),
        end: b.supports.end.kind(),
        stiffness: SectionStiffness { ea: e * a, gas: b.section.shear_factor * spec.shear_modulus_pa() * a, ei: e * i },
        inertia: SectionInertia { rho_a: rho * a, rho_i: if spec.model.rotary_inertia.unwrap_or(true) { rho * i } else { 0.0 } },
        mass: spec.model.mass,
    })
}

/// The von Karman beam of a spec (membrane rule `reduced` = 1 Gauss point unless `full` = 5).
pub fn vk_beam(spec: &JobSpec) -> VkBeam {
    let b = &spec.beam;
    let e = b.material.youngs_modulus_pa;
    let rho = b.material.density_kg_m3;
    let (a, i) = (b.section.area_m2, b.section.second_moment_m4);
    let geometry = geometry(spec);
    VkBeam::new(VkParams {
        geometry,
        start: b.supports.start.kind(),
        end: b.supports.end.kind(),
        ea: e * a,
        ei: e * i,
        rho_a: rho * a,
        rho_i: if spec.model.rotary_inertia.unwrap_or(false) { rho * i } else { 0.0 },
        membrane_points: match spec.model.membrane_quadrature.unwrap_or_default() {
            MembraneQuadrature::Reduced => 1,
            MembraneQuadrature::Full => 5,
        },
    })
}

/// The members of a frame as the SE(3) beam takes them, each with its reference vector: given,
/// or by default `n × e1`, which puts the section's axis 3 along the frame's plane normal n,
/// the normalised `d_0 × d_j` of the first member and the first one not parallel to it (z when
/// all are parallel, x if they are along z); so a planar frame bends with `second_moment_m4`
/// in its plane, as a straight beam along x does in x-y. Errors name a member whose reference
/// is parallel to it, or that lies along n in a non-planar frame and has none.
pub fn member_references(members: &[MemberSpec]) -> Result<Vec<Member>, SpecError> {
    let dirs: Vec<Vector3<f64>> = members.iter().map(|m| Vector3::from(m.direction).normalize()).collect();
    let n = dirs
        .iter()
        .find_map(|d| dirs[0].cross(d).try_normalize(1e-9))
        .unwrap_or_else(|| if dirs[0].cross(&Vector3::z()).norm() > 1e-9 { Vector3::z() } else { Vector3::x() });
    members
        .iter()
        .zip(&dirs)
        .enumerate()
        .map(|(i, (m, e1))| {
            let field = format!("beam.members[{i}].reference_vector");
            let reference = match m.reference_vector {
                Some(r) => Vector3::from(r),
                None => n.cross(e1),
            };
            if e1.cross(&reference).norm() <= 1e-9 * reference.norm() || reference.norm() == 0.0 {
                let why = if m.reference_vector.is_some() {
                    "must not be parallel to the member's direction"
                } else {
                    "required: the member lies along the frame's plane normal"
                };
                return Err(SpecError::new(&field, why));
            }
            Ok(Member { direction: *e1, length: m.length_m, elements: m.elements, reference })
        })
        .collect()
}

/// The SE(3) beam of a spec: straight along x, the section's axis 2 along y (so a planar scene
/// stays in the x-y plane of its SE(2) twin), or the frame of `beam.members` from the origin;
/// `K_c = diag(EA, k GA, k GA, GJ, EI_out, EI)` with `second_moment_m4` for bending in the
/// plane of axes 1-2 (formulation.md §2.2).
pub fn se3_beam(spec: &JobSpec) -> Result<Se3Beam, SpecError> {
    let b = &spec.beam;
    let c = &b.section;
    let (i_out, j) = match (c.width_m, c.height_m) {
        (Some(w), Some(h)) => (h * w.powi(3) / 12.0, rectangle_torsion_constant(w, h)),
        // validate_se3_section admits only a rectangle or the explicit pair
        _ => (c.second_moment_out_m4.unwrap_or(c.second_moment_m4), c.torsion_constant_m4.unwrap_or(c.second_moment_m4)),
    };
    let section = Section::explicit(c.area_m2, i_out, c.second_moment_m4, j, c.shear_factor, c.shear_factor);
    let material =
        Material { youngs_modulus_pa: b.material.youngs_modulus_pa, density_kg_m3: b.material.density_kg_m3, poisson_ratio: b.material.poisson_ratio };
    let bad = |field: &str| SpecError::new(field, "does not give a frame of straight members");
    let (nodes, offsets) = if b.rise_m > 0.0 {
        (arch_frames(&Geometry::arch(b.length_m, b.rise_m, b.elements)), Vec::new())
    } else if b.members.is_empty() {
        (straight_frames(Vector3::zeros(), Vector3::x(), Vector3::y(), b.length_m, b.elements).ok_or_else(|| bad("beam.length_m"))?, Vec::new())
    } else {
        polyline_frames(Vector3::zeros(), &member_references(&b.members)?).ok_or_else(|| bad("beam.members"))?
    };
    Ok(Se3Beam::new(Se3BeamParams { nodes, offsets, start: b.supports.start.fixed(), end: b.supports.end.fixed(), section, material, mass: spec.model.mass }))
}

/// The SE(2) arch's node frames on SE(3): the same positions in the x-y plane, turned about z
/// by the same angles (axis 1 along the arc, 2 in the plane, 3 along z), so that every element
/// has the SE(2) arch's `d0`, its curvature about axis 3, and the in-plane physics is SE(2)'s.
fn arch_frames(arch: &Geometry) -> Vec<crate::lie::se3::Se3> {
    arch.nodes
        .iter()
        .map(|n| {
            let (s, c) = n.theta.sin_cos();
            crate::lie::se3::Se3 { r: nalgebra::Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0), x: Vector3::new(n.x, n.y, 0.0) }
        })
        .collect()
}

/// The end loads of a spec (summed) on the end node of its SE(3) beam, global force and moment.
pub fn se3_end_loads(spec: &JobSpec, beam: &Se3Beam) -> Vec<crate::statics::se3::NodeLoad3> {
    let (mut f, mut m) = (Vector3::zeros(), Vector3::zeros());
    for l in &spec.loads {
        f += Vector3::from(l.force3());
        m += Vector3::from(l.moment3());
    }
    vec![crate::statics::se3::NodeLoad3 { node: beam.nodes() - 1, force_n: f, moment_nm: m }]
}

/// The model a job runs on; `auto` chooses it for an orbit ([`resolve`]; a caller that also
/// needs the parameters resolves once and passes the resolved spec to both).
pub fn model(spec: &JobSpec) -> Result<Box<dyn Model>, SpecError> {
    match spec.model.kind {
        ModelKind::Se2 => Ok(Box::new(se2_beam(spec))),
        ModelKind::VonKarman => Ok(Box::new(vk_beam(spec))),
        ModelKind::Se3 => Ok(Box::new(se3_beam(spec)?)),
        ModelKind::Auto => model(&resolve(spec, Purpose::Orbit)?.0),
    }
}

/// The engine's parameters of a continuation job, with `threads` for the sensitivity columns
/// (a property of the process running the job, not of the job: the bits are the same either
/// way). The start amplitude defaults to 1 % of the thickness (linear regime: the first point
/// lies within 1e-4 of the linear frequency); probes default to mid-span.
///
/// With `model.kind = "auto"` the mode numbers are those of the chosen model ([`resolve`]);
/// a spec it cannot resolve keeps its own (the error comes from [`model`]).
pub fn params(spec: &JobSpec, threads: usize) -> Params {
    if spec.model.kind == ModelKind::Auto
        && let Ok((resolved, _)) = resolve(spec, Purpose::Orbit)
    {
        return params_as_given(&resolved, threads);
    }
    params_as_given(spec, threads)
}

/// [`params`] with the spec's own mode numbers (what validation checks, with no model built).
pub fn params_as_given(spec: &JobSpec, threads: usize) -> Params {
    let c = &spec.continuation;
    let h = spec.beam.section.thickness_m;
    let probes: Vec<f64> = if spec.probes.is_empty() { vec![0.5] } else { spec.probes.iter().map(|p| p.x_over_length).collect() };
    let problem = NnmProblem {
        mode: spec.nnm.mode,
        start_amplitude_m: spec.nnm.start_amplitude_m.unwrap_or(0.01 * h),
        length_scale_m: h,
        probes,
        partner_mode: spec.nnm.partner_mode,
    };
    let i = &spec.integration;
    let phase = match i.phase_condition {
        PhaseConditionSpec::Rest => PhaseCondition::Rest,
        PhaseConditionSpec::Poincare => PhaseCondition::Poincare,
    };
    let linear_solver = match i.linear_solver {
        LinearSolverSpec::Direct => LinearSolver::Direct,
        LinearSolverSpec::Krylov => LinearSolver::Krylov,
        LinearSolverSpec::Auto => LinearSolver::Auto,
    };
    let integrator = IntegratorOptions {
        steps_per_period: i.steps_per_period,
        rho_inf: i.rho_inf,
        half_period: i.half_period,
        threads,
        phase,
        whirl: i.whirl,
        linear_solver,
    };
    let stops = Stops {
        max_points: c.max_points,
        max_energy_j: c.max_energy_j,
        min_frequency_hz: c.min_frequency_hz,
        max_frequency_hz: c.max_frequency_hz,
        max_probe_amplitude: c.max_probe_amplitude,
    };
    let continuation = ContinuationParams {
        initial_step: c.initial_step,
        min_step: c.min_step,
        max_step: c.max_step,
        target_iterations: c.target_iterations,
        max_iterations: c.max_iterations,
        tolerance: c.tolerance,
        stops,
        ..ContinuationParams::default()
    };
    let tongues = TonguePolicy { skip_from_harmonic: c.skip_tongues_from_harmonic, share: c.tongue_share, skip_unresolved: c.skip_unresolved_tongues };
    Params { problem, integrator, continuation, tongues }
}

/// Validates every part of `p`, naming a refused field by its JSON path in the spec.
pub fn validate(p: &Params) -> Result<(), SpecError> {
    let at = |path: fn(&str) -> String| move |e: ParamError| SpecError::new(&path(e.field), e.message);
    p.problem.validate().map_err(|e| match (e.field, e.index) {
        ("probes", Some(i)) => SpecError::new(&format!("probes[{i}].x_over_length"), e.message),
        ("length_scale_m", _) => SpecError::new("beam.section.thickness_m", e.message),
        (f, _) => SpecError::new(&format!("nnm.{f}"), e.message),
    })?;
    p.integrator.validate().map_err(at(|f| format!("integration.{f}")))?;
    p.continuation.stops.validate().map_err(at(|f| format!("continuation.{f}")))?;
    p.continuation.validate().map_err(at(|f| format!("continuation.{f}")))?;
    p.tongues.validate().map_err(at(|f| match f {
        "share" => "continuation.tongue_share".into(),
        "skip_from_harmonic" => "continuation.skip_tongues_from_harmonic".into(),
        f => format!("continuation.{f}"),
    }))?;
    // what the sets require of one another
    p.validate().map_err(at(|f| match f {
        "half_period" | "whirl" => format!("integration.{f}"),
        f => format!("nnm.{f}"),
    }))
}

/// The shooting problem of a spec on its model (`model(spec)`), with `threads` for the
/// sensitivity columns.
pub fn shooter<'m>(spec: &JobSpec, model: &'m dyn Model, threads: usize) -> Shooter<'m> {
    Shooter::new(model, &params(spec, threads).integrator)
}

/// The continuation of a spec on its model (`model(spec)`): the one way every caller (runner,
/// bench, history, crossings, CLI) turns a spec into the engine.
pub fn continuation<'m>(spec: &JobSpec, model: &'m dyn Model, threads: usize) -> Continuation<'m> {
    Continuation::with_params(model, params(spec, threads))
}
