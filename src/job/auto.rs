//! `model.kind = "auto"`: the model a spec runs on, and why (docs/spec.md, `model`). "Model
//! only what a scene needs": SE(2) when the scene is planar, SE(3) otherwise.
//!
//! A spec whose section has no out-of-plane data (neither `width_m`/`height_m` nor
//! `second_moment_out_m4`/`torsion_constant_m4`) describes in-plane bending only and runs on
//! SE(2). With out-of-plane data the spec is an SE(3) one, and `nnm.mode` (like
//! `partner_mode` and `switch.mode`) counts the modes of the SE(3) model, the ones `lienm
//! modes` lists in all planes. It still runs on SE(2) when everything it asks for stays in the
//! x-y plane: a straight beam (always in x-y, the section's axis 2 along y), supports whose
//! in-plane components (u1, u2, r3) are an SE(2) support, loads in the plane, no whirl, and
//! every requested mode in the plane (its out-of-plane kinetic energy share below
//! [`PLANAR_SHARE`], no mode of the other plane within [`DEGENERATE`] of its frequency), with
//! an SE(2) twin of the same frequency ([`TWIN`]). The SE(2) run then starts from that twin.

use super::build;
use super::spec::{JobSpec, ModelKind, SpecError, SupportSpec};
use crate::beam::Support;
use crate::modal::{Mode, linear_modes};
use crate::model::Model;
use serde::Serialize;

/// Out-of-plane share of a mode's kinetic energy below which it is in the plane: the SE(3)
/// beam along x decouples the planes exactly, so an in-plane mode's share is at round-off
/// (1e-33 measured on a clamped-clamped 10 mm x 5 mm beam), far below this.
pub const PLANAR_SHARE: f64 = 1e-8;
/// Relative frequency gap below which two modes of different planes are a degenerate pair (a
/// square section): the solver returns an arbitrary mix, and the mode has no plane of its own.
pub const DEGENERATE: f64 = 1e-6;
/// Relative frequency difference allowed between an in-plane SE(3) mode and its SE(2) twin
/// (the same in-plane physics: the two agree to about 1e-12).
pub const TWIN: f64 = 1e-6;

/// What a model is chosen for: the modes asked of it matter only for an orbit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Purpose {
    /// a continuation or a free vibration from `nnm.mode`
    Orbit,
    /// `lienm modes`: all the modes of the scene
    Modes,
    /// `lienm static`
    Static,
}

/// The model chosen and why.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Choice {
    /// `se2`, `se3` or `von_karman`, never `auto`
    #[serde(rename = "chosen")]
    pub kind: ModelKind,
    pub reason: String,
}

/// The spec as it runs: `model.kind` concrete and, when `auto` chose SE(2) for an SE(3) spec,
/// the SE(2) spec of the same in-plane physics (supports as SE(2) kinds, no out-of-plane
/// section data, the mode numbers of the SE(2) twins). An explicit kind is returned as it is.
pub fn resolve(spec: &JobSpec, purpose: Purpose) -> Result<(JobSpec, Choice), SpecError> {
    if spec.model.kind != ModelKind::Auto {
        let reason = format!("model.kind = \"{}\" given", kind_name(spec.model.kind));
        return Ok((spec.clone(), Choice { kind: spec.model.kind, reason }));
    }
    let se3 = |reason: String| {
        let mut s = spec.clone();
        s.model.kind = ModelKind::Se3;
        Ok((s, Choice { kind: ModelKind::Se3, reason }))
    };
    if !spec.beam.section.is_spatial() {
        let mut s = spec.clone();
        s.model.kind = ModelKind::Se2;
        let reason = "planar: the section gives in-plane bending only (no width_m/height_m or second_moment_out_m4), SE(2)".to_string();
        return Ok((s, Choice { kind: ModelKind::Se2, reason }));
    }
    if !spec.beam.members.is_empty() {
        return se3("beam.members: a frame of members (the SE(2) model has no joints), SE(3)".into());
    }
    let mut supports = [Support::Free; 2];
    for (slot, (field, s)) in supports.iter_mut().zip([("start", &spec.beam.supports.start), ("end", &spec.beam.supports.end)]) {
        match planar_support(s) {
            Some(k) => *slot = k,
            None => return se3(format!("beam.supports.{field}: its in-plane components (u1, u2, r3) are no SE(2) support, SE(3)")),
        }
    }
    if let Some(i) = spec.loads.iter().position(|l| !l.is_planar()) {
        return se3(format!("loads[{i}]: out of the x-y plane (a force along z or a moment about x or y), SE(3)"));
    }
    match purpose {
        Purpose::Modes => return se3("the section has out-of-plane data: the modes of both planes and torsion, SE(3) (nnm.mode counts these)".into()),
        Purpose::Static => {
            return se3("lienm static with out-of-plane section data: SE(3), whose tangent's lowest eigenvalue shows out-of-plane buckling".into());
        }
        Purpose::Orbit => {}
    }
    if spec.integration.whirl {
        return se3("integration.whirl: a whirl goes round the beam's axis, out of any plane, SE(3)".into());
    }
    let model3 = build::se3_beam(spec)?;
    let model3: &dyn Model = &model3;
    let modes3 = linear_modes(model3).map_err(|e| SpecError::new("beam", format!("linear modes of the SE(3) model: {e}")))?;
    let shares: Vec<f64> = modes3.iter().map(|m| model3.out_of_plane_share(&m.shape).unwrap_or(1.0)).collect();
    let mut s2 = spec.clone();
    s2.model.kind = ModelKind::Se2;
    s2.beam.supports.start = SupportSpec::Kind(supports[0]);
    s2.beam.supports.end = SupportSpec::Kind(supports[1]);
    let c = &mut s2.beam.section;
    (c.width_m, c.height_m, c.second_moment_out_m4, c.torsion_constant_m4) = (None, None, None, None);
    let modes2 = linear_modes(&build::se2_beam(&s2)).map_err(|e| SpecError::new("beam", format!("linear modes of the SE(2) model: {e}")))?;
    let mut requested: Vec<(&str, usize)> = vec![("nnm.mode", spec.nnm.mode)];
    requested.extend(spec.nnm.partner_mode.map(|p| ("nnm.partner_mode", p)));
    requested.extend(spec.nnm.switch.as_ref().map(|w| ("nnm.switch.mode", w.mode)));
    let mut found = Vec::new();
    for (field, k) in requested {
        match in_plane_twin(&modes3, &shares, &modes2, k) {
            Ok(twin) => found.push((field, k, twin)),
            Err(why) => return se3(format!("{field} = {k}: {why}, SE(3)")),
        }
    }
    let mut said = Vec::new();
    for (field, k, twin) in found {
        said.push(format!(
            "{field} = {k} is the SE(3) model's in-plane mode at {:.6} Hz (out-of-plane share {:.1e}), SE(2) mode {twin}",
            modes3[k - 1].frequency_hz,
            shares[k - 1]
        ));
        match field {
            "nnm.mode" => s2.nnm.mode = twin,
            "nnm.partner_mode" => s2.nnm.partner_mode = Some(twin),
            _ => {
                if let Some(w) = s2.nnm.switch.as_mut() {
                    w.mode = twin;
                }
            }
        }
    }
    let reason = format!(
        "planar: {} in the x-y plane, in-plane supports{}, and {}: SE(2) (its Floquet multipliers leave out \
         out-of-plane perturbations; model.kind = \"se3\" has them)",
        if spec.beam.rise_m > 0.0 { "an arch" } else { "a straight beam" },
        if spec.loads.is_empty() { "" } else { " and loads" },
        said.join("; ")
    );
    Ok((s2, Choice { kind: ModelKind::Se2, reason }))
}

/// The SE(2) mode (1-based) of the same shape as SE(3) mode `k`, or why there is none.
fn in_plane_twin(modes3: &[Mode], shares: &[f64], modes2: &[Mode], k: usize) -> Result<usize, String> {
    let Some(m) = modes3.get(k.wrapping_sub(1)) else { return Err(format!("the SE(3) model has {} modes", modes3.len())) };
    let share = shares[k - 1];
    if share > PLANAR_SHARE {
        return Err(format!("the SE(3) model's mode at {:.6} Hz moves out of the plane (out-of-plane share {share:.3})", m.frequency_hz));
    }
    let pair = modes3
        .iter()
        .zip(shares)
        .enumerate()
        .find(|(j, (o, s))| *j != k - 1 && **s > PLANAR_SHARE && (o.frequency_hz - m.frequency_hz).abs() <= DEGENERATE * m.frequency_hz);
    if let Some((j, (o, _))) = pair {
        return Err(format!("degenerate with mode {} of the other plane ({:.6} Hz): it has no plane of its own", j + 1, o.frequency_hz));
    }
    let twin = shares[..k].iter().filter(|s| **s < 0.5).count();
    match modes2.get(twin.wrapping_sub(1)) {
        Some(t) if (t.frequency_hz - m.frequency_hz).abs() <= TWIN * m.frequency_hz => Ok(twin),
        Some(t) => Err(format!("its SE(2) twin, mode {twin}, is at {:.6} Hz, not {:.6} Hz", t.frequency_hz, m.frequency_hz)),
        None => Err(format!("the SE(2) model has no mode {twin}")),
    }
}

/// The SE(2) support with the in-plane components (u1, u2, r3) of `s` fixed, if there is one
/// (the out-of-plane ones do not act on motion in the plane).
fn planar_support(s: &SupportSpec) -> Option<Support> {
    let f = s.fixed().0;
    match (f[0], f[1], f[5]) {
        (true, true, true) => Some(Support::Clamped),
        (true, true, false) => Some(Support::Pinned),
        (false, false, false) => Some(Support::Free),
        _ => None,
    }
}

/// The spec's name of a kind.
pub fn kind_name(kind: ModelKind) -> &'static str {
    match kind {
        ModelKind::Auto => "auto",
        ModelKind::Se2 => "se2",
        ModelKind::Se3 => "se3",
        ModelKind::VonKarman => "von_karman",
    }
}

#[cfg(test)]
mod tests;
