//! Every number and statement of the paper's §4, measured on lienm's branches.
//!
//! A tongue *starts* where the orbit's modal energy share of the interacting mode at the
//! interaction's harmonic first reaches [`TONGUE_SHARE`] (the fold labels' default share,
//! docs/tongues.md) and *spans* the frequencies of the points above it; a crossing is where the
//! mode's Floquet ratio passes the harmonic (`lienm crossings`). The paper reads its values
//! off its figures ("approximately 160 Hz"), so its numbers carry that reading's uncertainty.

use super::facts::{Query, RunFacts, probe};
use crate::job::{JobSpec, build};
use crate::modal::linear_modes;
use serde::{Deserialize, Serialize};

/// The share at which a tongue counts as started (`continuation.tongue_share`'s default).
pub const TONGUE_SHARE: f64 = 0.01;

/// One claim of the paper beside lienm's measurement.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Row {
    /// stable key (the report's explanations are keyed on it)
    pub id: String,
    /// the paper's section
    pub section: String,
    /// what the paper states, in words
    pub claim: String,
    /// "SE(2)", "von Kármán" or "both"
    pub model: String,
    /// the paper's value as it states it
    pub paper: String,
    /// the paper's number, where it gives one
    pub paper_value: Option<f64>,
    /// lienm's measurement in words
    pub lienm: String,
    /// lienm's number, comparable with `paper_value`
    pub lienm_value: Option<f64>,
    /// for a statement without a number: whether lienm's branches show it
    pub agrees: Option<bool>,
}

impl Row {
    /// lienm against the paper, relative.
    pub fn difference(&self) -> Option<f64> {
        match (self.paper_value, self.lienm_value) {
            (Some(p), Some(l)) if p != 0.0 => Some((l - p) / p),
            _ => None,
        }
    }
}

fn by_name<'a>(facts: &'a [RunFacts], name: &str) -> Result<&'a RunFacts, String> {
    facts.iter().find(|f| f.name == name).ok_or_else(|| format!("run {name} missing"))
}

const SE2: &str = "SE(2)";
const VK: &str = "von Kármán";

fn model_label(f: &RunFacts) -> &'static str {
    model_label_of(f.name)
}

/// The model of a paper run, by its name's suffix.
pub fn model_label_of(name: &str) -> &'static str {
    if name.ends_with("-vk") { VK } else { SE2 }
}

/// The first point at which the query's share reaches `TONGUE_SHARE`: (frequency, seq, probe).
fn onset(f: &RunFacts, q: Query) -> Option<(f64, i64, f64)> {
    let s = f.shares_of(q)?;
    f.points.iter().zip(s).find(|(_, (share, _))| *share >= TONGUE_SHARE).map(|(p, _)| (p.frequency_hz, p.seq, probe(p)))
}

/// The lowest and highest frequency of the points at which the query's share is at least
/// `TONGUE_SHARE`, and the mode holding it at the first such point.
fn span(f: &RunFacts, q: Query) -> Option<(f64, f64, usize)> {
    let s = f.shares_of(q)?;
    let over: Vec<(f64, usize)> = f.points.iter().zip(s).filter(|(_, (share, _))| *share >= TONGUE_SHARE).map(|(p, (_, k))| (p.frequency_hz, *k)).collect();
    let first = over.first()?;
    Some((over.iter().map(|o| o.0).fold(f64::INFINITY, f64::min), over.iter().map(|o| o.0).fold(f64::NEG_INFINITY, f64::max), first.1))
}

/// The largest share of a query along the branch and its frequency.
fn largest(f: &RunFacts, q: Query) -> Option<(f64, f64, usize)> {
    let s = f.shares_of(q)?;
    f.points.iter().zip(s).map(|(p, (share, k))| (*share, p.frequency_hz, *k)).fold(None, |a: Option<(f64, f64, usize)>, b| match a {
        Some(a) if a.0 >= b.0 => Some(a),
        _ => Some(b),
    })
}

/// Frequencies of the folds labelled `label`.
fn folds(f: &RunFacts, label: &str) -> Vec<f64> {
    f.points.iter().filter(|p| p.fold && p.interaction.as_deref() == Some(label)).map(|p| p.frequency_hz).collect()
}

/// The frequency where the branch first reaches a first-probe amplitude of `a` thicknesses,
/// interpolated linearly between the two points around it.
fn frequency_at(f: &RunFacts, a: f64) -> Option<f64> {
    f.points.windows(2).find(|w| probe(&w[0]) < a && probe(&w[1]) >= a).map(|w| {
        let t = (a - probe(&w[0])) / (probe(&w[1]) - probe(&w[0]));
        w[0].frequency_hz + t * (w[1].frequency_hz - w[0].frequency_hz)
    })
}

fn hz(v: f64) -> String {
    format!("{v:.2} Hz")
}

fn range(fs: &[f64]) -> String {
    let (lo, hi) = (fs.iter().copied().fold(f64::INFINITY, f64::min), fs.iter().copied().fold(f64::NEG_INFINITY, f64::max));
    if fs.len() == 1 { hz(lo) } else { format!("{lo:.2}-{hi:.2} Hz") }
}

/// Which claim a row is about: its id, the paper's section, the claim in words, the model.
struct Claim {
    id: String,
    section: String,
    claim: String,
    model: String,
}

impl Claim {
    fn new(id: impl Into<String>, section: &str, claim: impl Into<String>, model: &str) -> Self {
        Claim { id: id.into(), section: section.into(), claim: claim.into(), model: model.into() }
    }
}

/// A row for a statement without a paper number.
fn statement(c: Claim, paper: &str, lienm: String, value: Option<f64>, agrees: bool) -> Row {
    Row {
        id: c.id,
        section: c.section,
        claim: c.claim,
        model: c.model,
        paper: paper.into(),
        paper_value: None,
        lienm,
        lienm_value: value,
        agrees: Some(agrees),
    }
}

/// A row for a paper number.
fn number(c: Claim, paper: f64, approx: bool, lienm: String, value: Option<f64>) -> Row {
    Row {
        id: c.id,
        section: c.section,
        claim: c.claim,
        model: c.model,
        paper: format!("{}{paper} Hz", if approx { "≈ " } else { "" }),
        paper_value: Some(paper),
        lienm,
        lienm_value: value,
        agrees: None,
    }
}

/// A tongue's start against the paper's number, or its presence where the paper gives none.
fn tongue_start(id: &str, section: &str, claim: &str, f: &RunFacts, q: Query, paper: Option<f64>) -> Row {
    let label = format!("{}:1 with NNM{}", q.harmonic, q.mode.unwrap_or(0));
    let fl = folds(f, &label);
    let mut text = match onset(f, q) {
        Some((hz_, seq, a)) => format!(
            "NNM{} holds {:.0} % at harmonic {} from {} (point {seq}, {a:.2} thicknesses)",
            q.mode.unwrap_or(0),
            TONGUE_SHARE * 100.0,
            q.harmonic,
            hz(hz_)
        ),
        None => format!(
            "not reached: the share stays below {:.0} % (largest {:.1e}); the branch ends at {}",
            TONGUE_SHARE * 100.0,
            largest(f, q).map_or(0.0, |l| l.0),
            last_hz(f)
        ),
    };
    if !fl.is_empty() {
        text.push_str(&format!("; folds labelled {label} at {}", range(&fl)));
    }
    let value = onset(f, q).map(|o| o.0);
    match paper {
        Some(p) => number(Claim::new(id, section, claim, model_label(f)), p, true, text, value),
        None => statement(Claim::new(id, section, claim, model_label(f)), "seen", text, value, value.is_some() || !fl.is_empty()),
    }
}

/// A tongue's frequency span (start and end rows) against the paper's.
fn tongue_span(id: &str, section: &str, claim: &str, f: &RunFacts, q: Query, paper: (f64, f64)) -> [Row; 2] {
    let s = span(f, q);
    let text = match s {
        Some((lo, hi, _)) => {
            format!("NNM{} holds ≥ {:.0} % at harmonic {} from {} to {}", q.mode.unwrap_or(0), TONGUE_SHARE * 100.0, q.harmonic, hz(lo), hz(hi))
        }
        None => format!("not reached (largest share {:.1e}); the branch ends at {}", largest(f, q).map_or(0.0, |l| l.0), last_hz(f)),
    };
    [
        number(Claim::new(format!("{id}-start"), section, format!("{claim}: start"), model_label(f)), paper.0, false, text.clone(), s.map(|s| s.0)),
        number(Claim::new(format!("{id}-end"), section, format!("{claim}: end"), model_label(f)), paper.1, false, text, s.map(|s| s.1)),
    ]
}

fn last_hz(f: &RunFacts) -> String {
    f.points.last().map_or("no point".into(), |p| format!("{} ({})", hz(p.frequency_hz), f.stop))
}

/// The two models' frequencies at equal first-probe amplitudes, and the largest difference:
/// the paper's statement holds if that stays within `tolerance` where it says "agree", and
/// passes it where it says "differ".
fn agreement(c: Claim, paper: &str, [se2, vk]: [&RunFacts; 2], amplitudes: &[f64], tolerance: f64) -> Row {
    let expect_agree = paper == "agree";
    let mut parts = Vec::new();
    let mut worst: Option<f64> = None;
    for &a in amplitudes {
        match (frequency_at(se2, a), frequency_at(vk, a)) {
            (Some(s), Some(v)) => {
                let d = (v - s) / s;
                worst = Some(worst.map_or(d, |w: f64| if d.abs() > w.abs() { d } else { w }));
                parts.push(format!("{a} thicknesses: {s:.2} / {v:.2} Hz ({:+.2} %)", 100.0 * d));
            }
            _ => parts.push(format!("{a} thicknesses: not reached by both")),
        }
    }
    let text = format!("SE(2) / von Kármán at {}", parts.join("; "));
    let agrees = worst.is_some_and(|w| (w.abs() <= tolerance) == expect_agree);
    let mut r = statement(c, paper, text, worst, agrees);
    r.agrees = worst.map(|_| agrees);
    r
}

/// Linear frequencies of a bundled spec, on its own (the paper's 30-element) mesh.
fn linear_frequencies(text: &str) -> Result<Vec<f64>, String> {
    let spec = JobSpec::from_json(text).map_err(|e| e.to_string())?;
    let m = build::model(&spec).map_err(|e| e.to_string())?;
    Ok(linear_modes(m.as_ref()).map_err(|e| e.to_string())?.iter().map(|m| m.frequency_hz).collect())
}

/// The paper's linear frequency of clamped-clamped mode 13.
fn mode_13(text: &str) -> Result<f64, String> {
    linear_frequencies(text)?.get(12).copied().ok_or_else(|| "fewer than 13 modes".into())
}

/// The scene's first two linear frequencies in both models (the paper gives none).
fn linear_row(scene: &str, se2: &str, vk: &str) -> Result<Row, String> {
    let (s, v) = (linear_frequencies(se2)?, linear_frequencies(vk)?);
    let text = (0..2).map(|k| format!("mode {}: {:.3} / {:.3} Hz ({:+.2} %)", k + 1, s[k], v[k], 100.0 * (v[k] / s[k] - 1.0))).collect::<Vec<_>>().join("; ");
    Ok(Row {
        id: format!("lin-{scene}"),
        section: "§4".into(),
        claim: format!("{scene}: linear frequencies (30 elements)"),
        model: "both".into(),
        paper: "not stated".into(),
        paper_value: None,
        lienm: format!("SE(2) / von Kármán, {text}"),
        lienm_value: None,
        agrees: None,
    })
}

/// The crossing a run was asked for, against the paper's frequency.
fn crossing_row(id: &str, section: &str, claim: &str, f: &RunFacts, paper: f64) -> Row {
    let text;
    let mut value = None;
    match &f.crossing {
        Some((q, Some(c))) => {
            value = Some(c.frequency_hz);
            text = format!(
                "NNM{}'s Floquet ratio passes {} at {} (between points {} and {}{})",
                q.mode,
                q.harmonic,
                hz(c.frequency_hz),
                c.after_seq,
                c.before_seq,
                if c.sure { "" } else { ", pick not sure" }
            );
        }
        Some((q, None)) => {
            // where the harmonic meets the mode's linear frequency as the time step carries it:
            // K f = (N f/π) atan(π f_k/(N f)) gives f = π f_k / (N tan(K π/N)), for K < N/2
            let fk = f.modes.get(q.mode - 1).map_or(f64::NAN, |m| m.frequency_hz);
            let (k, n) = (q.harmonic as f64, f.steps as f64);
            let meet = if 2.0 * k < n { std::f64::consts::PI * fk / (n * (k * std::f64::consts::PI / n).tan()) } else { f64::NAN };
            text = format!(
                "no crossing on the branch{} (it ends at {}); harmonic {} meets NNM{}'s linear frequency ({:.1} Hz) as {} steps per period carry it at {}",
                if q.max_hz.is_finite() { format!(" in {:.0}-{:.0} Hz", q.min_hz, q.max_hz) } else { format!(" above {:.0} Hz", q.min_hz) },
                last_hz(f),
                q.harmonic,
                q.mode,
                fk,
                f.steps,
                if meet.is_finite() { hz(meet) } else { "no frequency (above the step's Nyquist harmonic)".into() }
            );
        }
        None => text = "not asked".into(),
    }
    number(Claim::new(id, section, claim, model_label(f)), paper, true, text, value)
}

/// Every row of the report, in the paper's order.
pub fn rows(facts: &[RunFacts], progress: &(dyn Fn(&str) + Sync)) -> Result<Vec<Row>, String> {
    let f = |name: &str| by_name(facts, name);
    let q = |mode, harmonic| Query { mode: Some(mode), harmonic };
    let mut rows = Vec::new();

    // §4.2's linear frequencies, on the paper's mesh whatever the run's
    let (se2_13, vk_13) = (mode_13(include_str!("../../jobs/cc-nnm1-se2.json"))?, mode_13(include_str!("../../jobs/cc-nnm1-vk.json"))?);
    progress("linear frequencies");
    rows.push(linear_row("clamped-clamped", include_str!("../../jobs/cc-nnm1-se2.json"), include_str!("../../jobs/cc-nnm1-vk.json"))?);
    rows.push(linear_row("arch", include_str!("../../jobs/arch-nnm1-se2.json"), include_str!("../../jobs/arch-nnm1-vk.json"))?);
    rows.push(linear_row("cantilever", include_str!("../../jobs/cantilever-nnm1-se2.json"), include_str!("../../jobs/cantilever-nnm1-vk.json"))?);
    rows.push(number(Claim::new("lin-13-se2", "§4.2", "clamped-clamped mode 13, linear (30 elements)", SE2), 3928.0, false, hz(se2_13), Some(se2_13)));
    rows.push(number(Claim::new("lin-13-vk", "§4.2", "clamped-clamped mode 13, linear (30 elements)", VK), 3672.0, false, hz(vk_13), Some(vk_13)));

    // §4.1 clamped-clamped NNM1
    let (cc1, cc1v) = (f("cc-nnm1-se2")?, f("cc-nnm1-vk")?);
    for x in [cc1, cc1v] {
        rows.push(tongue_start(
            &format!("cc1-5to1-{}", x.name.rsplit('-').next().unwrap_or("")),
            "§4.1",
            "NNM1: a thin 5:1 tongue with NNM3",
            x,
            q(3, 5),
            None,
        ));
    }
    rows.push(agreement(
        Claim::new("cc1-models", "§4.1", "NNM1: the two models agree well, to large amplitudes", "both"),
        "agree",
        [cc1, cc1v],
        &[1.0, 2.0, 3.0],
        0.02,
    ));

    // §4.2 clamped-clamped NNM2
    let (cc2, cc2v) = (f("cc-nnm2-se2")?, f("cc-nnm2-vk")?);
    for x in [cc2, cc2v] {
        let m = x.name.rsplit('-').next().unwrap_or("");
        rows.push(tongue_start(&format!("cc2-3to1-{m}"), "§4.2", "NNM2: the 3:1 tongue with NNM4 starts", x, q(4, 3), Some(160.0)));
        rows.push(tongue_start(&format!("cc2-5to1-{m}"), "§4.2", "NNM2: the 5:1 tongue with NNM6 starts", x, q(6, 5), Some(207.0)));
    }
    rows.push(crossing_row("cc2-17to1-se2", "§4.2", "NNM2: 17:1 with NNM13 on the 5:1 tongue", cc2, 233.0));
    rows.push(crossing_row("cc2-17to1-vk", "§4.2", "NNM2: 17:1 with NNM13 on the 5:1 tongue", cc2v, 221.0));
    rows.push(agreement(
        Claim::new("cc2-models", "§4.2", "NNM2: the models differ where the higher modes matter", "both"),
        "differ",
        [cc2, cc2v],
        &[0.25, 0.5, 1.0],
        0.005,
    ));

    // §4.3 arch NNM1
    let (a1, a1v, b1, b1v) = (f("arch-nnm1-se2")?, f("arch-nnm1-vk")?, f("arch-nnm1-backbone-se2")?, f("arch-nnm1-backbone-vk")?);
    for (tongue, backbone) in [(a1, b1), (a1v, b1v)] {
        let m = tongue.name.rsplit('-').next().unwrap_or("");
        let f0 = backbone.f0();
        // the hardening is read at the largest amplitude after the softening minimum: a run
        // may end climbing a tongue it could not jump, below its largest amplitude
        let lo_at = backbone.points.iter().enumerate().min_by(|a, b| a.1.frequency_hz.total_cmp(&b.1.frequency_hz)).map(|(i, _)| i);
        let lowest = lo_at.map(|i| &backbone.points[i]);
        let top = lo_at.and_then(|i| backbone.points[i..].iter().max_by(|a, b| probe(a).total_cmp(&probe(b))));
        let (text, agrees) = match (lowest, top, backbone.points.last()) {
            (Some(lo), Some(top), Some(end)) => {
                let soft = lo.frequency_hz < f0 * (1.0 - 1e-3);
                let hard = top.frequency_hz > lo.frequency_hz * (1.0 + 1e-3) && probe(top) > probe(lo);
                let ends = if std::ptr::eq(top, end) {
                    String::new()
                } else {
                    format!("; the run ends at {} and {:.2} thicknesses", hz(end.frequency_hz), probe(end))
                };
                (
                    format!(
                        "from {} softens to {} ({:+.2} %) at {:.2} thicknesses, then {} {} at {:.2} thicknesses, its largest amplitude ({}, tongue jumped{ends})",
                        hz(f0),
                        hz(lo.frequency_hz),
                        100.0 * (lo.frequency_hz / f0 - 1.0),
                        probe(lo),
                        if hard { "hardens to" } else { "reaches" },
                        hz(top.frequency_hz),
                        probe(top),
                        backbone.stop
                    ),
                    soft && hard,
                )
            }
            _ => ("no point".into(), false),
        };
        rows.push(statement(
            Claim::new(format!("arch1-shape-{m}"), "§4.3", "NNM1: softening, then hardening", model_label(tongue)),
            "softening-hardening",
            text,
            lowest.map(|p| p.frequency_hz),
            agrees,
        ));
        let mut t = tongue_start(&format!("arch1-4to1-{m}"), "§4.3", "NNM1: a 4:1 tongue with NNM3 in the softening region", tongue, q(3, 4), None);
        if let Some(v) = t.lienm_value {
            t.agrees = Some(v < f0);
        }
        rows.push(t);
    }
    rows.push(agreement(
        Claim::new("arch1-models", "§4.3", "NNM1: von Kármán right beyond twice the thickness", "both"),
        "agree",
        [b1, b1v],
        &[1.0, 2.0, 2.5],
        0.02,
    ));

    // §4.4 arch NNM2
    let (a2, a2v) = (f("arch-nnm2-se2")?, f("arch-nnm2-vk")?);
    for x in [a2, a2v] {
        let m = x.name.rsplit('-').next().unwrap_or("");
        rows.extend(tongue_span(&format!("arch2-3to1-{m}"), "§4.4", "NNM2: the 3:1 tongue with NNM4", x, q(4, 3), (160.0, 180.0)));
        rows.extend(tongue_span(&format!("arch2-8to1-{m}"), "§4.4", "NNM2: the 8:1 secondary tongue with NNM7", x, q(7, 8), (168.0, 170.0)));
    }
    for (x, paper_sees) in [(a2, true), (a2v, false)] {
        let m = x.name.rsplit('-').next().unwrap_or("");
        let any = Query { mode: None, harmonic: 24 };
        let text = match span(x, any) {
            Some((lo, _, k)) => format!("NNM{k} holds ≥ {:.0} % at harmonic 24 from {}", TONGUE_SHARE * 100.0, hz(lo)),
            None => match largest(x, any) {
                Some((s, fq, k)) => format!("no mode reaches {:.0} % at harmonic 24 (largest: NNM{k}, {s:.1e} at {})", TONGUE_SHARE * 100.0, hz(fq)),
                None => "no point".into(),
            },
        };
        let value = span(x, any).map(|s| s.0);
        if paper_sees {
            rows.push(number(
                Claim::new(format!("arch2-24h-{m}"), "§4.4", "NNM2: a small tongue through harmonic 24 (SE(2) only)", model_label(x)),
                172.0,
                true,
                text,
                value,
            ));
        } else {
            rows.push(statement(
                Claim::new(format!("arch2-24h-{m}"), "§4.4", "NNM2: no harmonic-24 tongue on von Kármán", model_label(x)),
                "not seen",
                text,
                value,
                value.is_none(),
            ));
        }
        let t = tongue_start(
            &format!("arch2-12to1-{m}"),
            "§4.4",
            "NNM2: 12:1 with NNM9 on the main tongue (von Kármán only)",
            x,
            q(9, 12),
            if paper_sees { None } else { Some(180.0) },
        );
        let t = if paper_sees {
            let seen = t.lienm_value.is_some();
            Row { paper: "not seen".into(), agrees: Some(!seen), ..t }
        } else {
            t
        };
        rows.push(t);
    }

    // §4.5 cantilever NNM1
    for (name, hardens) in [("cantilever-nnm1-se2", true), ("cantilever-nnm1-vk", false)] {
        let x = f(name)?;
        let m = name.rsplit('-').next().unwrap_or("");
        let top = x.points.iter().max_by(|a, b| probe(a).total_cmp(&probe(b)));
        let (text, value, agrees) = match top {
            Some(p) => {
                let shift = p.frequency_hz / x.f0() - 1.0;
                (
                    format!("{} at {:.1} thicknesses against {} at rest ({:+.2} %)", hz(p.frequency_hz), probe(p), hz(x.f0()), 100.0 * shift),
                    Some(p.frequency_hz),
                    (shift > 0.0) == hardens,
                )
            }
            None => ("no point".into(), None, false),
        };
        rows.push(statement(
            Claim::new(
                format!("cant1-{m}"),
                "§4.5",
                if hardens { "NNM1 hardens (SE(2))" } else { "NNM1 softens (von Kármán, reduced integration)" },
                model_label(x),
            ),
            if hardens { "hardening" } else { "softening" },
            text,
            value,
            agrees,
        ));
    }

    // §4.6 cantilever NNM2
    let (c2, c2v) = (f("cantilever-nnm2-se2")?, f("cantilever-nnm2-vk")?);
    for x in [c2, c2v] {
        let m = x.name.rsplit('-').next().unwrap_or("");
        let lowest = x.points.iter().min_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
        let text = lowest.map_or("no point".into(), |p| {
            format!("{} at {:.2} thicknesses (point {}; the branch stops with {})", hz(p.frequency_hz), probe(p), p.seq, x.stop)
        });
        rows.push(number(
            Claim::new(format!("cant2-lowest-{m}"), "§4.6", "NNM2: lowest frequency on the softening backbone", model_label(x)),
            44.8,
            true,
            text,
            lowest.map(|p| p.frequency_hz),
        ));
    }
    rows.push(crossing_row("cant2-41to1-se2", "§4.6", "NNM2: the prominent 41:1 tongue with NNM11", c2, 51.0));
    rows.push(agreement(Claim::new("cant2-models", "§4.6", "NNM2: the backbones agree", "both"), "agree", [c2, c2v], &[2.0, 5.0, 10.0], 0.02));
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::rows::{PointRow, ProbeValue};

    fn point(seq: i64, f: f64, a: f64) -> PointRow {
        PointRow {
            seq,
            frequency_hz: f,
            period_s: 1.0 / f,
            energy_j: seq as f64,
            probes: vec![ProbeValue { transverse: a, axial: 0.0 }],
            stable: true,
            fold: false,
            interaction: None,
            skipped: None,
            iterations: 2,
            residual: 1e-10,
            step: 0.1,
        }
    }

    /// A branch at 100, 110, 120, 130 Hz and 0, 1, 2, 3 thicknesses, with NNM4's share at
    /// harmonic 3 at 0, 0.5 %, 2 % and 1 %.
    fn branch() -> RunFacts {
        let q = Query { mode: Some(4), harmonic: 3 };
        RunFacts {
            name: "cc-nnm2-vk",
            title: String::new(),
            model_kind: VK.into(),
            elements: 30,
            steps: 256,
            mode: 2,
            points: (0..4).map(|i| point(i, 100.0 + 10.0 * i as f64, i as f64)).collect(),
            stop: "max_points".into(),
            seconds: 1.0,
            modes: Vec::new(),
            shares: vec![(q, vec![(0.0, 4), (0.005, 4), (0.02, 4), (0.01, 4)])],
            crossing: None,
        }
    }

    #[test]
    fn amplitudes_and_tongues_are_read_off_the_points() {
        let b = branch();
        let q = Query { mode: Some(4), harmonic: 3 };
        assert_eq!(frequency_at(&b, 1.5), Some(115.0));
        assert_eq!(frequency_at(&b, 3.5), None);
        assert_eq!(onset(&b, q), Some((120.0, 2, 2.0)));
        assert_eq!(span(&b, q), Some((120.0, 130.0, 4)));
        assert_eq!(largest(&b, q), Some((0.02, 120.0, 4)));
        // asked nothing of harmonic 5: no value, and the row says it was not reached
        let r = tongue_start("x", "§4.2", "c", &b, Query { mode: Some(6), harmonic: 5 }, Some(207.0));
        assert_eq!(r.lienm_value, None);
        assert!(r.lienm.starts_with("not reached"), "{}", r.lienm);
        let r = tongue_start("x", "§4.2", "c", &b, q, Some(125.0));
        assert!((r.difference().unwrap() + 0.04).abs() < 1e-12, "{:?}", r.difference());
        assert_eq!(r.model, VK);
    }

    #[test]
    fn model_agreement_holds_for_the_statement_the_paper_makes() {
        let a = branch();
        let mut b = branch();
        b.name = "cc-nnm2-se2";
        for p in &mut b.points {
            p.frequency_hz *= 1.01;
        }
        // 1 % apart: within a 2 % "agree", not beyond a 0.5 % "differ"
        let agree = agreement(Claim::new("a", "§", "c", "both"), "agree", [&b, &a], &[1.0, 2.0], 0.02);
        assert_eq!(agree.agrees, Some(true));
        let differ = agreement(Claim::new("d", "§", "c", "both"), "differ", [&b, &a], &[1.0, 2.0], 0.005);
        assert_eq!(differ.agrees, Some(true));
        let differ = agreement(Claim::new("d", "§", "c", "both"), "differ", [&b, &a], &[1.0, 2.0], 0.02);
        assert_eq!(differ.agrees, Some(false));
        // no amplitude reached by both: no verdict
        let none = agreement(Claim::new("n", "§", "c", "both"), "agree", [&b, &a], &[10.0], 0.02);
        assert_eq!(none.agrees, None);
    }
}
