//! `REPRODUCTION.md` and its figures (the paper's Figs. 2, 3, 5, 7, 10 and 12 from lienm's
//! branches, both models overlaid).

use super::Measured;
use super::claims::Row;
use super::facts::RunFacts;
use crate::plot::{Branch, amplitude_frequency, frequency_energy};
use std::fmt::Write as _;

/// A difference above this gets a sentence.
pub const EXPLAIN_ABOVE: f64 = 0.02;

/// The figures: (file name, SVG).
pub fn figures(facts: &[RunFacts]) -> Vec<(String, String)> {
    let branches = |names: &[&str]| -> Vec<Branch> {
        names.iter().filter_map(|n| facts.iter().find(|f| f.name == *n)).map(|f| Branch { name: f.name, points: &f.points }).collect()
    };
    let mut out = Vec::new();
    let mut fe = |file: &str, title: &str, names: &[&str], amplitude: bool| {
        let b = branches(names);
        out.push((format!("{file}-frequency-energy.svg"), frequency_energy(title, &b, &[])));
        if amplitude {
            out.push((format!("{file}-amplitude.svg"), amplitude_frequency(title, &b)));
        }
    };
    fe("fig2-cc-nnm1", "Fig. 2: clamped-clamped beam, NNM1", &["cc-nnm1-vk", "cc-nnm1-se2"], true);
    fe("fig3-cc-nnm2", "Fig. 3: clamped-clamped beam, NNM2", &["cc-nnm2-vk", "cc-nnm2-se2"], true);
    fe("fig5-arch-nnm1", "Fig. 5: shallow arch, NNM1", &["arch-nnm1-vk", "arch-nnm1-se2", "arch-nnm1-backbone-vk", "arch-nnm1-backbone-se2"], true);
    fe("fig7-arch-nnm2", "Fig. 7: shallow arch, NNM2", &["arch-nnm2-vk", "arch-nnm2-se2"], false);
    fe("fig10-cantilever-nnm1", "Fig. 10: cantilever, NNM1", &["cantilever-nnm1-vk", "cantilever-nnm1-se2"], false);
    fe("fig12-cantilever-nnm2", "Fig. 12: cantilever, NNM2", &["cantilever-nnm2-vk", "cantilever-nnm2-se2"], false);
    out
}

/// Why lienm's value is where it is, for the rows whose difference passes
/// [`EXPLAIN_ABOVE`] or whose statement lienm's branches do not show. Keyed by row id prefix.
fn explanation(id: &str) -> &'static str {
    const WHY: &[(&str, &str)] = &[
        (
            "cc2-5to1",
            "The paper reads its value off Fig. 3a; lienm's is the first orbit holding 1 % of its modal energy in NNM6's fifth harmonic, a criterion the paper does not use. On the von Kármán branch the same criterion lands within 2 % of the paper's value.",
        ),
        (
            "cc2-17to1-se2",
            "The 17:1 interaction sits on the 5:1 tongue, where NNM13 (about 15 steps per cycle of its harmonic at 256 steps) is carried at its discrete frequency (docs/time-step.md); where the branch passes it depends on the steps per period, which the paper does not give.",
        ),
        (
            "cc2-17to1-vk",
            "The von Kármán job's 1500 points end just below the paper's 221 Hz, and NNM13's Floquet ratio has not passed 17 by then; a longer run (`continuation.max_points`) would be needed to see the crossing.",
        ),
        (
            "arch1-shape-se2",
            "The SE(2) backbone run jumps the 4:1 tongue on the way down; on the way up it meets the 4:1 resonance a second time (near 76.7 Hz), where no jump lands: the orbits beyond it hold more of the 4:1 share, not less. It follows the hardening backbone with that share to its largest amplitude, then the 9:1 tongue with NNM5, whose jump lands on no orbit beyond it, holds the branch to the end of the run (docs/tongues.md).",
        ),
        (
            "arch1-models",
            "The verdict holds only at 1 thickness: the von Kármán backbone run ends at its 1500-point cap without reaching twice the thickness (its largest amplitude is in the run table), so the paper's statement beyond that is not tested here.",
        ),
        (
            "arch2-3to1-se2-start",
            "lienm counts the tongue from the first orbit with 1 % of NNM4 at harmonic 3; the paper reads the start off its Fig. 7, and the two readings need not pick the same orbit.",
        ),
        (
            "arch2-3to1-vk-start",
            "lienm counts the tongue from the first orbit with 1 % of NNM4 at harmonic 3; the paper reads the start off its Fig. 7, and the two readings need not pick the same orbit.",
        ),
        (
            "arch2-3to1",
            "Both jobs stop at their 1500-point cap inside the main tongue, below 180 Hz, so lienm's end of the span is where the run stopped, not where the tongue ends; a longer run (`continuation.max_points`) would follow it further.",
        ),
        (
            "arch2-24h",
            "No mode reaches the 1 % share at harmonic 24 on lienm's branch, which stops at its point cap near 172 Hz; 256 steps per period give harmonic 24 fewer than 11 steps per cycle, so a tongue there is one of the discrete orbit and its place depends on the step (docs/time-step.md).",
        ),
        (
            "arch2-12to1-vk",
            "The von Kármán job stops at its 1500-point cap near 169 Hz, before the 180 Hz where the paper sees the 12:1 interaction with NNM9.",
        ),
        (
            "cant2-lowest-vk",
            "The von Kármán branch stops with `min_step` near 10 thicknesses (no converged orbit even at the smallest step), before the softening reaches the paper's 44.8 Hz; the SE(2) branch gets within 1.5 % of it.",
        ),
        (
            "cant2-lowest",
            "The softening of the cantilever's NNM2 ends where tongues of unresolved modes hold the branch, and that depends on the steps per period (docs/time-step.md, \"The cantilever's NNM2 against the number of steps\").",
        ),
        (
            "cant2-41to1",
            "In continuous time the softening branch never meets 41:1 with NNM11 (ratio 41.2 at rest, growing as it softens); the crossing is one of the discrete orbit, and moves with the steps per period (docs/tongues.md).",
        ),
        (
            "cant2-models",
            "The backbones agree within 0.6 % up to 5 thicknesses; the 10-thickness comparison is the von Kármán branch's last stretch before it stops with `min_step`, where it has softened 2.5 % further than SE(2).",
        ),
    ];
    WHY.iter().find(|(k, _)| id.starts_with(k)).map_or("", |(_, v)| v)
}

fn difference_cell(r: &Row) -> String {
    match (r.difference(), r.agrees) {
        (Some(d), _) => format!("{:+.2} %", 100.0 * d),
        (None, Some(true)) => "agrees".into(),
        (None, Some(false)) => "**differs**".into(),
        (None, None) if r.paper_value.is_some() => "not measured".into(),
        (None, None) => String::new(),
    }
}

/// A comparison of the two models holds its verdict over the amplitudes both branches reached
/// ([`super::claims`]); a row that could not compare at every amplitude says why.
fn needs_sentence(r: &Row) -> bool {
    r.difference().is_some_and(|d| d.abs() > EXPLAIN_ABOVE)
        || r.agrees == Some(false)
        || (r.paper_value.is_some() && r.lienm_value.is_none())
        || r.lienm.contains("not reached by both")
}

/// The report.
pub fn markdown(m: &Measured) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# The paper reproduced\n");
    let _ = writeln!(
        md,
        "Bagheri, Sonneville & Renson (2023), §4 (the planar scenes, SE(2) against von Kármán), by `lienm reproduce{}`: \
         {} branches, {} at a time on one core each, in {:.0} s on {} ({}).\n",
        if m.quick { " --quick" } else { "" },
        m.runs.len(),
        m.parallel,
        m.wall_s,
        m.machine,
        m.date
    );
    if m.quick {
        let _ = writeln!(
            md,
            "**Quick run**: coarse meshes and short branches, so that every row and figure is computed in minutes. \
             Only the linear frequencies are the paper's mesh; the branch numbers are not the paper's. \
             The full run is `lienm reproduce`.\n"
        );
    }
    let _ = writeln!(
        md,
        "How the values are read (src/reproduce/claims.rs): a tongue *starts* at the first orbit whose modal energy holds \
         at least 1 % in the interacting mode at the interaction's harmonic (the fold labels' share, docs/tongues.md), and \
         *spans* the frequencies of the orbits above that share; a crossing is where the mode's Floquet ratio passes the \
         harmonic (`lienm crossings`); the models are compared at equal first-probe amplitude. The paper reads its \
         numbers off its figures (\"approximately\"), so a difference of a few per cent there is the reading's. Every \
         difference above {:.0} %, and every statement lienm's branches do not show, gets a sentence.\n",
        EXPLAIN_ABOVE * 100.0
    );
    let _ = writeln!(md, "## Numbers and statements\n");
    let _ = writeln!(md, "| § | claim | model | paper | lienm | difference |");
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for r in &m.rows {
        let _ = writeln!(md, "| {} | {} | {} | {} | {} | {} |", r.section, r.claim, r.model, r.paper, r.lienm.replace('|', "/"), difference_cell(r));
    }
    let explained: Vec<&Row> = m.rows.iter().filter(|r| needs_sentence(r)).collect();
    if !explained.is_empty() {
        let _ = writeln!(md, "\n### The differences\n");
        for r in explained {
            let why = explanation(&r.id);
            let why = match (m.quick, why.is_empty()) {
                (true, _) => "Quick run: a coarse mesh and a short branch.",
                (false, false) => why,
                (false, true) => "Not explained.",
            };
            let _ = writeln!(md, "- **{} ({}, {})**: {} ({}). {why}", r.claim, r.model, r.section, difference_cell(r), r.lienm);
        }
    }
    let _ = writeln!(md, "\n## The runs\n");
    let _ = writeln!(
        md,
        "The bundled `jobs/` specs as they are{}; `arch-nnm1-backbone-vk` is `arch-nnm1-vk.json` with the 4:1 tongue jumped (`continuation.skip_tongues_from_harmonic = 4`), like `arch-nnm1-backbone-se2.json`.\n",
        if m.quick { " but with the quick mesh" } else { "" }
    );
    let _ = writeln!(md, "| run | model | elements | steps | points | stop | wall s | first Hz | last Hz | max probe |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
    for r in &m.runs {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {:.0} | {:.3} | {:.3} | {:.3} |",
            r.name, r.model, r.elements, r.steps, r.points, r.stop, r.seconds, r.first_hz, r.last_hz, r.max_probe
        );
    }
    let _ = writeln!(md, "\n## Figures\n");
    for (file, caption) in [
        ("fig2-cc-nnm1", "Fig. 2: clamped-clamped NNM1"),
        ("fig3-cc-nnm2", "Fig. 3: clamped-clamped NNM2"),
        ("fig5-arch-nnm1", "Fig. 5: shallow arch NNM1 (tongue and backbone runs)"),
        ("fig7-arch-nnm2", "Fig. 7: shallow arch NNM2"),
        ("fig10-cantilever-nnm1", "Fig. 10: cantilever NNM1"),
        ("fig12-cantilever-nnm2", "Fig. 12: cantilever NNM2"),
    ] {
        let _ = writeln!(md, "![{caption}](reproduction/{file}-frequency-energy.svg)");
        if ["fig2-cc-nnm1", "fig3-cc-nnm2", "fig5-arch-nnm1"].contains(&file) {
            let _ = writeln!(md, "![{caption}, amplitude](reproduction/{file}-amplitude.svg)");
        }
        let _ = writeln!(md);
    }
    md
}
