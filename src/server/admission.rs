//! Checks at the door: everything about a submitted spec that is knowable before it runs, so
//! that a job queued with 201 fails at run time only for reasons of the computation itself.
//! Each refusal is a 422 naming the field.

use super::problem::{Problem, spec_problem};
use crate::job::{JobSpec, build, runner};
use crate::store::Store;

const TITLE: &str = "invalid job spec";

/// All the checks, in the order a reader of the spec meets the fields.
pub async fn admit(store: &Store, spec: &JobSpec) -> Result<(), Problem> {
    // off the async workers: `model.kind = "auto"` may solve the SE(3) model's linear modes
    let alone = spec.clone();
    tokio::task::spawn_blocking(move || admit_alone(&alone)).await.map_err(|e| Problem::internal("admission", e.to_string()))??;
    if let Some(w) = &spec.nnm.switch {
        switch_source(store, spec, w).await?;
    }
    Ok(())
}

/// The checks that need no store (`lienm run` makes them too). Sizes come first: the model
/// is built only from sane numbers.
pub fn admit_alone(spec: &JobSpec) -> Result<(), Problem> {
    sizes(spec)?;
    continuation_only(spec)?;
    runner::check_runnable(spec).map_err(spec_problem)?;
    modes(spec)
}

/// Physical sizes and tolerances must be normal numbers: a subnormal one (`1e-320`) passes
/// "positive" but makes every matrix singular or every step zero.
fn sizes(spec: &JobSpec) -> Result<(), Problem> {
    let b = &spec.beam;
    let c = &spec.continuation;
    let mut named = vec![
        ("beam.length_m", b.length_m),
        ("beam.section.area_m2", b.section.area_m2),
        ("beam.section.second_moment_m4", b.section.second_moment_m4),
        ("beam.section.thickness_m", b.section.thickness_m),
        ("beam.section.shear_factor", b.section.shear_factor),
        ("beam.material.youngs_modulus_pa", b.material.youngs_modulus_pa),
        ("beam.material.density_kg_m3", b.material.density_kg_m3),
        ("continuation.initial_step", c.initial_step),
        ("continuation.min_step", c.min_step),
        ("continuation.max_step", c.max_step),
        ("continuation.tolerance", c.tolerance),
    ];
    let optional = [
        ("beam.rise_m", Some(b.rise_m).filter(|r| *r != 0.0)),
        ("nnm.start_amplitude_m", spec.nnm.start_amplitude_m),
        ("nnm.switch.amplitude_m", spec.nnm.switch.as_ref().map(|w| w.amplitude_m)),
        ("continuation.max_energy_j", c.max_energy_j),
        ("continuation.min_frequency_hz", c.min_frequency_hz),
        ("continuation.max_frequency_hz", c.max_frequency_hz),
        ("continuation.max_probe_amplitude", c.max_probe_amplitude),
    ];
    named.extend(optional.into_iter().filter_map(|(f, v)| v.map(|v| (f, v))));
    match named.into_iter().find(|(_, v)| !v.is_normal()) {
        Some((field, v)) => Err(Problem::invalid(TITLE, field, format!("{field}: {v:e} is too small to compute with (not a normal floating-point number)"))),
        None => Ok(()),
    }
}

/// A submitted job is a continuation: the static-load fields would be silently ignored.
fn continuation_only(spec: &JobSpec) -> Result<(), Problem> {
    if !spec.loads.is_empty() {
        return Err(Problem::invalid(TITLE, "loads", "loads: end loads are for `lienm static`; a continuation job starts from the unloaded reference state"));
    }
    Ok(())
}

/// The linear modes named must exist: the model has one per free dof.
fn modes(spec: &JobSpec) -> Result<(), Problem> {
    // the mode numbers of the model `auto` chooses ([`build::resolve`])
    let (spec, _) = build::resolve(spec, build::Purpose::Orbit).map_err(spec_problem)?;
    let spec = &spec;
    let model = build::model(spec).map_err(spec_problem)?;
    let n = model.ndof();
    let check = |field: &str, mode: usize| {
        if mode > n {
            return Err(Problem::invalid(TITLE, field, format!("{field}: the model has {n} linear modes (one per free dof), not {mode}")));
        }
        Ok(())
    };
    check("nnm.mode", spec.nnm.mode)?;
    if let Some(w) = &spec.nnm.switch {
        check("nnm.switch.mode", w.mode)?;
    }
    if let Some(p) = spec.nnm.partner_mode {
        check("nnm.partner_mode", p)?;
    }
    if spec.integration.whirl && model.symmetry_generators(model.reference(), &vec![0.0; n]).is_empty() {
        return Err(Problem::invalid(
            TITLE,
            "integration.whirl",
            "integration.whirl: a whirl needs a beam symmetric about its axis (model.kind = \"se3\", straight, a section with equal bending stiffness both ways)",
        ));
    }
    Ok(())
}

/// A branch switch starts from a stored point of a job of the same discrete system.
async fn switch_source(store: &Store, spec: &JobSpec, w: &crate::job::spec::SwitchSpec) -> Result<(), Problem> {
    let row = match store.job(&w.job).await {
        Ok(row) => row,
        Err(crate::store::StoreError::NoSuchJob(_)) => return Err(Problem::invalid(TITLE, "nnm.switch.job", format!("nnm.switch.job: no job {}", w.job))),
        Err(e) => return Err(e.into()),
    };
    let source = JobSpec::from_json(&row.spec).map_err(|e| Problem::internal("stored spec", format!("job {}: {e}", w.job)))?;
    // compared as they run: `auto` may choose another model for another mode (off the async
    // workers, as in `admit`)
    let asked = spec.clone();
    let (source, spec) = tokio::task::spawn_blocking(move || -> Result<(JobSpec, JobSpec), Problem> {
        Ok((build::resolve(&source, build::Purpose::Orbit).map_err(spec_problem)?.0, build::resolve(&asked, build::Purpose::Orbit).map_err(spec_problem)?.0))
    })
    .await
    .map_err(|e| Problem::internal("admission", e.to_string()))??;
    if let Some(why) = runner::switch_mismatch(&source, &spec, w) {
        return Err(Problem::invalid(TITLE, "nnm.switch.job", format!("nnm.switch.job: job {} {why}", w.job)));
    }
    // a job still running may yet store the point
    if row.state.is_terminal() && w.seq as i64 >= row.points {
        return Err(Problem::invalid(TITLE, "nnm.switch.seq", format!("nnm.switch.seq: job {} has points 0..{}", w.job, row.points)));
    }
    Ok(())
}
