//! Campaigns: one submission holding a base job spec and the axes to vary, expanded into one
//! job per combination (the cartesian product of the axes given). Each job is an ordinary job
//! spec, validated like any submitted one; this module knows nothing of the store or HTTP.
//!
//! Axes, outermost first (the order of the expanded jobs and of the labels): `scene` (a named
//! JSON merge patch of the base, RFC 7386: another beam, other supports, another probe),
//! `model` (`model.kind`), `mode` (`nnm.mode`), `elements` (`beam.elements`) and
//! `steps_per_period` (`integration.steps_per_period`).

use super::spec::ModelKind;
use super::{JobSpec, SpecError};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};

/// Most jobs one campaign may expand into.
pub const MAX_JOBS: usize = 1000;
/// Longest scene label, in bytes.
pub const MAX_LABEL_BYTES: usize = 64;

/// A campaign as submitted (docs/interface.md "Campaigns").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CampaignSpec {
    pub name: String,
    /// the job spec every job starts from (docs/spec.md); the axes change it
    #[schema(value_type = Object)]
    pub base: Value,
    #[serde(default)]
    pub axes: Axes,
}

/// The values each varied field takes; an axis left out keeps the base's value.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Axes {
    /// variants of the base, each a label and a JSON merge patch applied to `base`
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene: Option<Vec<Scene>>,
    /// `model.kind`: se2, se3 or von_karman
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<Vec<ModelKind>>,
    /// `nnm.mode`: the linear mode each branch starts from (1-based)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mode: Option<Vec<usize>>,
    /// `beam.elements`: the mesh
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elements: Option<Vec<usize>>,
    /// `integration.steps_per_period`
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps_per_period: Option<Vec<usize>>,
}

/// One variant of the base spec.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// a short name for the labels and the results table
    pub label: String,
    /// JSON merge patch (RFC 7386) of the base spec: objects merge, `null` removes a field,
    /// anything else replaces
    #[schema(value_type = Object)]
    pub patch: Value,
}

/// One expanded job: its axis values, its readable label and its spec as JSON (not yet
/// parsed: [`Member::spec`] parses and validates it).
#[derive(Clone, Debug, PartialEq)]
pub struct Member {
    /// 0-based position in the expansion
    pub index: usize,
    /// axis name to value (`{"mode": 2, "elements": 8}`; [`label`] puts them in axis order)
    pub axes: Map<String, Value>,
    /// `mode=2 elements=8` (`base` for a campaign without axes)
    pub label: String,
    pub spec: Value,
}

/// The spec field each axis sets, and the axis names in order.
pub const AXES: [(&str, &str); 5] =
    [("scene", ""), ("model", "model.kind"), ("mode", "nnm.mode"), ("elements", "beam.elements"), ("steps_per_period", "integration.steps_per_period")];

impl CampaignSpec {
    /// Parses a campaign document; every error names its field (`axes.mode`, `base`).
    pub fn from_json(text: &str) -> Result<CampaignSpec, SpecError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let c: CampaignSpec = serde_path_to_error::deserialize(&mut *de).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            let syntax = matches!(inner.classify(), serde_json::error::Category::Syntax | serde_json::error::Category::Eof | serde_json::error::Category::Io);
            SpecError { field: if path.is_empty() { ".".into() } else { path }, message: inner.to_string(), syntax }
        })?;
        de.end().map_err(|e| SpecError { field: ".".into(), message: format!("trailing characters after the JSON document: {e}"), syntax: true })?;
        c.check()?;
        Ok(c)
    }

    /// The axes' own rules: no empty axis, no value twice, unique short scene labels, at
    /// most [`MAX_JOBS`] combinations.
    fn check(&self) -> Result<(), SpecError> {
        if self.name.trim().is_empty() {
            return Err(SpecError::new("name", "a campaign needs a name"));
        }
        if !self.base.is_object() {
            return Err(SpecError::new("base", "base must be a job spec (a JSON object, docs/spec.md)"));
        }
        let a = &self.axes;
        let scenes: Option<Vec<Value>> = a.scene.as_ref().map(|s| s.iter().map(|s| json!(s.label)).collect());
        let lists: [(&str, Option<Vec<Value>>); 5] = [
            ("scene", scenes),
            ("model", a.model.as_ref().map(|v| v.iter().map(|k| json!(k)).collect())),
            ("mode", a.mode.as_ref().map(|v| v.iter().map(|x| json!(x)).collect())),
            ("elements", a.elements.as_ref().map(|v| v.iter().map(|x| json!(x)).collect())),
            ("steps_per_period", a.steps_per_period.as_ref().map(|v| v.iter().map(|x| json!(x)).collect())),
        ];
        let mut count: usize = 1;
        for (name, values) in lists {
            let Some(values) = values else { continue };
            let field = format!("axes.{name}");
            if values.is_empty() {
                return Err(SpecError::new(&field, "give at least one value, or leave the axis out"));
            }
            if let Some((i, v)) = values.iter().enumerate().find(|(i, v)| values[..*i].contains(v)) {
                return Err(SpecError::new(&format!("{field}[{i}]"), format!("{v} is given twice (two identical jobs)")));
            }
            count = count.saturating_mul(values.len());
        }
        for (i, s) in a.scene.iter().flatten().enumerate() {
            let ok = !s.label.is_empty() && s.label.len() <= MAX_LABEL_BYTES && s.label.chars().all(|c| c.is_ascii_alphanumeric() || "-_.+".contains(c));
            if !ok {
                return Err(SpecError::new(
                    &format!("axes.scene[{i}].label"),
                    format!("a label is 1 to {MAX_LABEL_BYTES} letters, digits or -_.+ (it names the scene in job names and the results table)"),
                ));
            }
            if !s.patch.is_object() {
                return Err(SpecError::new(&format!("axes.scene[{i}].patch"), "a patch is a JSON object (a merge patch of base)"));
            }
        }
        if count > MAX_JOBS {
            return Err(SpecError::new("axes", format!("the axes make {count} combinations; a campaign holds at most {MAX_JOBS} jobs")));
        }
        Ok(())
    }

    /// Axis names this campaign varies, in axis order (the results table's columns).
    pub fn axis_names(&self) -> Vec<&'static str> {
        let a = &self.axes;
        let given = [a.scene.is_some(), a.model.is_some(), a.mode.is_some(), a.elements.is_some(), a.steps_per_period.is_some()];
        AXES.iter().zip(given).filter(|(_, g)| *g).map(|((n, _), _)| *n).collect()
    }

    /// Every combination, outermost axis first.
    pub fn expand(&self) -> Result<Vec<Member>, SpecError> {
        let a = &self.axes;
        // each axis as (name, [(value shown, edit of the spec)])
        type Edit<'a> = Box<dyn Fn(&mut Value) -> Result<(), SpecError> + 'a>;
        let mut axes: Vec<(&str, Vec<(Value, Edit)>)> = Vec::new();
        if let Some(scenes) = &a.scene {
            axes.push((
                "scene",
                scenes
                    .iter()
                    .map(|s| {
                        (
                            json!(s.label),
                            Box::new(move |v: &mut Value| {
                                merge_patch(v, &s.patch);
                                Ok(())
                            }) as Edit,
                        )
                    })
                    .collect(),
            ));
        }
        if let Some(kinds) = &a.model {
            axes.push(("model", kinds.iter().map(|k| (json!(k), Box::new(move |v: &mut Value| set(v, &["model", "kind"], json!(k))) as Edit)).collect()));
        }
        if let Some(modes) = &a.mode {
            axes.push(("mode", modes.iter().map(|m| (json!(m), Box::new(move |v: &mut Value| set(v, &["nnm", "mode"], json!(m))) as Edit)).collect()));
        }
        if let Some(els) = &a.elements {
            let edit = |n: usize| -> Edit {
                Box::new(move |v: &mut Value| {
                    if v["beam"]["members"].as_array().is_some_and(|m| !m.is_empty()) {
                        return Err(SpecError::new("axes.elements", "this spec is a frame of members (elements per member): vary them with a scene instead"));
                    }
                    set(v, &["beam", "elements"], json!(n))
                })
            };
            axes.push(("elements", els.iter().map(|n| (json!(n), edit(*n))).collect()));
        }
        if let Some(steps) = &a.steps_per_period {
            let edit = |n: usize| -> Edit { Box::new(move |v: &mut Value| set(v, &["integration", "steps_per_period"], json!(n))) };
            axes.push(("steps_per_period", steps.iter().map(|n| (json!(n), edit(*n))).collect()));
        }
        let total: usize = axes.iter().map(|(_, vs)| vs.len()).product();
        let mut out = Vec::with_capacity(total);
        for index in 0..total {
            // mixed-radix digits of the index, the last axis fastest
            let mut rest = index;
            let mut picks = vec![0; axes.len()];
            for (k, (_, vs)) in axes.iter().enumerate().rev() {
                picks[k] = rest % vs.len();
                rest /= vs.len();
            }
            let mut spec = self.base.clone();
            let mut values = Map::new();
            for ((name, vs), &p) in axes.iter().zip(&picks) {
                (vs[p].1)(&mut spec)?;
                values.insert(name.to_string(), vs[p].0.clone());
            }
            let label = label(&values);
            let name = spec["name"].as_str().map_or_else(|| self.name.clone(), str::to_string);
            spec["name"] = json!(format!("{name} [{label}]"));
            out.push(Member { index, axes: values, label, spec });
        }
        Ok(out)
    }
}

impl Member {
    /// The member's job spec, parsed and validated; an error names the combination and the
    /// field: the axis (`axes.mode`) when an axis set it, else the base's (`base.beam.length_m`).
    pub fn spec(&self) -> Result<JobSpec, SpecError> {
        JobSpec::from_json(&self.spec.to_string()).map_err(|e| self.blame(e))
    }

    /// `e`, an error of this member's spec, as the campaign's.
    pub fn blame(&self, e: SpecError) -> SpecError {
        let field = AXES
            .iter()
            .find(|(axis, field)| !field.is_empty() && e.field == *field && self.axes.contains_key(*axis))
            .map_or_else(|| if e.field == "." { "base".to_string() } else { format!("base.{}", e.field) }, |(axis, _)| format!("axes.{axis}"));
        // an admission detail names its field already
        let what = if e.message.starts_with(&format!("{}:", e.field)) { e.message } else { format!("{}: {}", e.field, e.message) };
        SpecError { field, message: format!("job {} ({}): {what}", self.index, self.label), syntax: false }
    }
}

/// `scene=arch mode=2 elements=8`: the axis values in axis order.
pub fn label(values: &Map<String, Value>) -> String {
    let shown = |v: &Value| v.as_str().map_or_else(|| v.to_string(), str::to_string);
    let parts: Vec<String> = AXES.iter().filter_map(|(k, _)| values.get(*k).map(|v| format!("{k}={}", shown(v)))).collect();
    if parts.is_empty() { "base".into() } else { parts.join(" ") }
}

/// Sets `path` in `v`, creating the objects on the way; a non-object on the way is an error
/// naming its field.
fn set(v: &mut Value, path: &[&str], value: Value) -> Result<(), SpecError> {
    let mut at = v;
    for (i, key) in path.iter().enumerate() {
        let Some(obj) = at.as_object_mut() else {
            return Err(SpecError::new(&format!("base.{}", path[..i].join(".")), "must be an object"));
        };
        if i + 1 == path.len() {
            obj.insert(key.to_string(), value);
            return Ok(());
        }
        at = obj.entry(key.to_string()).or_insert_with(|| Value::Object(Map::new()));
    }
    Ok(())
}

/// RFC 7386 JSON merge patch: objects merge key by key, `null` removes, anything else
/// replaces.
pub fn merge_patch(target: &mut Value, patch: &Value) {
    let Value::Object(p) = patch else {
        *target = patch.clone();
        return;
    };
    if !target.is_object() {
        *target = Value::Object(Map::new());
    }
    let t = target.as_object_mut().expect("made an object");
    for (k, v) in p {
        if v.is_null() {
            t.remove(k);
        } else {
            merge_patch(t.entry(k.clone()).or_insert(Value::Null), v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn campaign(axes: Value) -> Result<CampaignSpec, SpecError> {
        let base: Value = serde_json::from_str(include_str!("../../jobs/cc-nnm1-se2.json")).unwrap();
        CampaignSpec::from_json(&json!({ "name": "c", "base": base, "axes": axes }).to_string())
    }

    #[test]
    fn axes_expand_to_their_cartesian_product_last_axis_fastest() {
        let c = campaign(json!({ "elements": [4, 8], "steps_per_period": [32, 64, 128] })).unwrap();
        let m = c.expand().unwrap();
        assert_eq!(m.len(), 6);
        let labels: Vec<&str> = m.iter().map(|m| m.label.as_str()).collect();
        assert_eq!(labels[0], "elements=4 steps_per_period=32");
        assert_eq!(labels[2], "elements=4 steps_per_period=128");
        assert_eq!(labels[5], "elements=8 steps_per_period=128");
        let s = m[4].spec().unwrap();
        assert_eq!((s.beam.elements, s.integration.steps_per_period), (8, 64));
        assert!(s.name.ends_with("[elements=8 steps_per_period=64]"), "{}", s.name);
        assert_eq!(c.axis_names(), ["elements", "steps_per_period"]);
        // no axes: the base alone
        let one = campaign(json!({})).unwrap().expand().unwrap();
        assert_eq!((one.len(), one[0].label.as_str()), (1, "base"));
    }

    #[test]
    fn scenes_patch_the_base_and_models_set_the_kind() {
        let c = campaign(json!({
            "scene": [{ "label": "cc", "patch": {} }, { "label": "cantilever", "patch": { "beam": { "supports": { "end": "free" } } } }],
            "model": ["se2", "von_karman"],
            "mode": [1, 2]
        }))
        .unwrap();
        let m = c.expand().unwrap();
        assert_eq!(m.len(), 8);
        assert_eq!(m[7].label, "scene=cantilever model=von_karman mode=2");
        let s = m[7].spec().unwrap();
        assert_eq!(s.model.kind, ModelKind::VonKarman);
        assert_eq!(s.nnm.mode, 2);
        assert_eq!(serde_json::to_value(&s.beam.supports).unwrap()["end"], "free");
        // the patch merged: the rest of the beam is the base's
        assert_eq!(s.beam.elements, 30);
        assert_eq!(serde_json::to_value(&m[0].spec().unwrap().beam.supports).unwrap()["end"], "clamped");
    }

    #[test]
    fn a_bad_combination_is_named_with_its_field() {
        let c = campaign(json!({ "mode": [1], "elements": [4, 0] })).unwrap();
        let bad: Vec<SpecError> = c.expand().unwrap().iter().filter_map(|m| m.spec().err()).collect();
        assert_eq!(bad.len(), 1);
        assert_eq!(bad[0].field, "axes.elements");
        assert!(bad[0].message.starts_with("job 1 (mode=1 elements=0): beam.elements:"), "{}", bad[0].message);
        let e = campaign(json!({ "mode": [] })).unwrap_err();
        assert_eq!(e.field, "axes.mode");
        let e = campaign(json!({ "steps_per_period": [32, 64, 32] })).unwrap_err();
        assert_eq!(e.field, "axes.steps_per_period[2]");
        let e = campaign(json!({ "scene": [{ "label": "a b", "patch": {} }] })).unwrap_err();
        assert_eq!(e.field, "axes.scene[0].label");
        let e = campaign(json!({ "colour": [1] })).unwrap_err();
        assert!(e.message.contains("unknown field"), "{e}");
        let many: Vec<usize> = (1..=40).collect();
        let e = campaign(json!({ "mode": many, "elements": many })).unwrap_err();
        assert_eq!(e.field, "axes");
    }

    #[test]
    fn merge_patch_follows_rfc_7386() {
        // RFC 7386 appendix A, a few of its cases
        let cases = [
            (json!({"a": "b"}), json!({"a": "c"}), json!({"a": "c"})),
            (json!({"a": "b"}), json!({"a": null}), json!({})),
            (json!({"a": {"b": "c"}}), json!({"a": {"b": "d", "c": null}}), json!({"a": {"b": "d"}})),
            (json!({"a": [{"b": "c"}]}), json!({"a": [1]}), json!({"a": [1]})),
            (json!([1, 2]), json!({"a": "b"}), json!({"a": "b"})),
            (json!({"e": null}), json!({"a": 1}), json!({"e": null, "a": 1})),
        ];
        for (mut t, p, want) in cases {
            merge_patch(&mut t, &p);
            assert_eq!(t, want);
        }
    }
}
