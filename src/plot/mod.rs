//! Figures of the paper from stored branches: frequency-energy (Figs. 2a, 3a, 5a, 7, 10, 12),
//! amplitude-frequency (2b, 3b, 5b), time history and phase portrait of a probe over one period
//! (4, 6, 8, 9a, 14), harmonic spectrum (9b) and deformed shapes (11, 13). Several jobs overlay
//! in one figure (SE(2) against von Karman).

pub mod export;
pub mod svg;

use crate::job::history::History;
use crate::store::PointRow;
use rustfft::{FftPlanner, num_complex::Complex};
use svg::{Axis, COLOURS, Figure, Scale};

/// One branch to draw.
pub struct Branch<'a> {
    pub name: &'a str,
    pub points: &'a [PointRow],
}

/// Another mode's backbone drawn with its frequency divided by a harmonic (Fig. 3a's grey
/// lines): where it crosses a branch, that harmonic of the branch meets the other mode.
pub struct Divided<'a> {
    pub name: &'a str,
    pub points: &'a [PointRow],
    pub harmonic: u32,
}

/// Frequency against energy on a log axis; stable points filled, unstable open; folds
/// labelled with their interaction; optional divided backbones of other modes in grey.
pub fn frequency_energy(title: &str, branches: &[Branch], divided: &[Divided]) -> String {
    let x = Axis::fit("energy (J)", Scale::Log10, branches.iter().flat_map(|b| b.points.iter().map(|p| p.energy_j)));
    let y = Axis::fit("frequency (Hz)", Scale::Linear, branches.iter().flat_map(|b| b.points.iter().map(|p| p.frequency_hz)));
    let mut f = Figure::new(title, x, y);
    for d in divided {
        let pts: Vec<(f64, f64)> = d.points.iter().map(|p| (p.energy_j, p.frequency_hz / f64::from(d.harmonic))).collect();
        f.line(&pts, "#9a9a9a", 1.0, true);
        f.legend(&format!("{} / {}", d.name, d.harmonic), "#9a9a9a", true);
    }
    for (i, b) in branches.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        let pts: Vec<(f64, f64)> = b.points.iter().map(|p| (p.energy_j, p.frequency_hz)).collect();
        f.line(&pts, c, 1.2, i % 2 == 1);
        let stable: Vec<_> = b.points.iter().filter(|p| p.stable).map(|p| (p.energy_j, p.frequency_hz)).collect();
        let unstable: Vec<_> = b.points.iter().filter(|p| !p.stable).map(|p| (p.energy_j, p.frequency_hz)).collect();
        f.markers(&stable, c, true);
        f.markers(&unstable, c, false);
        for p in b.points.iter().filter(|p| p.fold) {
            if let Some(label) = &p.interaction {
                f.label(p.energy_j, p.frequency_hz, label);
            }
        }
        f.legend(b.name, c, i % 2 == 1);
    }
    if !branches.is_empty() {
        f.legend("markers filled: stable, open: unstable", "none", false);
    }
    f.finish()
}

/// Largest transverse amplitude of the first probe (in thicknesses) against frequency.
pub fn amplitude_frequency(title: &str, branches: &[Branch]) -> String {
    let amp = |p: &PointRow| p.probes.first().map_or(f64::NAN, |v| v.transverse);
    let x = Axis::fit("frequency (Hz)", Scale::Linear, branches.iter().flat_map(|b| b.points.iter().map(|p| p.frequency_hz)));
    let y = Axis::fit("max |transverse displacement| / thickness", Scale::Linear, branches.iter().flat_map(|b| b.points.iter().map(amp)));
    let mut f = Figure::new(title, x, y);
    for (i, b) in branches.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        let pts: Vec<_> = b.points.iter().map(|p| (p.frequency_hz, amp(p))).collect();
        f.line(&pts, c, 1.2, i % 2 == 1);
        f.legend(b.name, c, i % 2 == 1);
    }
    f.finish()
}

/// One orbit to draw.
pub struct Orbit<'a> {
    pub name: &'a str,
    pub history: &'a History,
}

/// Transverse displacement of the first probe over one period (t/T).
pub fn time_history(title: &str, orbits: &[Orbit]) -> String {
    let x = Axis { label: "t / T".into(), scale: Scale::Linear, min: 0.0, max: 1.0 };
    let y = Axis::fit("transverse displacement / thickness", Scale::Linear, orbits.iter().flat_map(|o| o.history.probes[0].transverse.iter().copied()));
    let mut f = Figure::new(title, x, y);
    for (i, o) in orbits.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        let h = o.history;
        let pts: Vec<_> = h.t_s.iter().zip(&h.probes[0].transverse).map(|(t, w)| (t / h.period_s, *w)).collect();
        f.line(&pts, c, 1.5, i % 2 == 1);
        f.legend(o.name, c, i % 2 == 1);
    }
    f.finish()
}

/// Central-difference velocity of a periodic sampled signal (the last sample closes the period).
fn periodic_derivative(v: &[f64], dt: f64) -> Vec<f64> {
    let n = v.len().saturating_sub(1);
    (0..=n).map(|i| (v[(i + 1) % n.max(1)] - v[(i + n - 1) % n.max(1)]) / (2.0 * dt)).collect()
}

/// Phase portrait of the first probe: displacement against velocity (per thickness, per second).
pub fn phase_portrait(title: &str, orbits: &[Orbit]) -> String {
    let data: Vec<Vec<(f64, f64)>> = orbits
        .iter()
        .map(|o| {
            let h = o.history;
            let dt = h.period_s / (h.t_s.len() - 1) as f64;
            let w = &h.probes[0].transverse;
            w.iter().copied().zip(periodic_derivative(w, dt)).collect()
        })
        .collect();
    let x = Axis::fit("transverse displacement / thickness", Scale::Linear, data.iter().flatten().map(|p| p.0));
    let y = Axis::fit("velocity / thickness (1/s)", Scale::Linear, data.iter().flatten().map(|p| p.1));
    let mut f = Figure::new(title, x, y);
    for (i, (o, d)) in orbits.iter().zip(&data).enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        f.line(d, c, 1.5, i % 2 == 1);
        f.legend(o.name, c, i % 2 == 1);
    }
    f.finish()
}

/// Harmonic amplitudes of the first probe's transverse displacement (log scale).
pub fn spectrum(title: &str, orbits: &[Orbit]) -> String {
    let spectra: Vec<Vec<(f64, f64)>> = orbits
        .iter()
        .map(|o| {
            let w = &o.history.probes[0].transverse;
            let n = w.len() - 1;
            let mut buf: Vec<Complex<f64>> = w[..n].iter().map(|v| Complex::new(*v, 0.0)).collect();
            FftPlanner::<f64>::new().plan_fft_forward(n).process(&mut buf);
            (1..=n.min(64).min(n / 2)).map(|j| (j as f64 / o.history.period_s, 2.0 * buf[j].norm() / n as f64)).collect()
        })
        .collect();
    let x = Axis::fit("frequency (Hz)", Scale::Linear, spectra.iter().flatten().map(|p| p.0));
    let y = Axis::fit("harmonic amplitude / thickness", Scale::Log10, spectra.iter().flatten().map(|p| p.1).filter(|a| *a > 1e-9));
    let mut f = Figure::new(title, x, y);
    for (i, (o, s)) in orbits.iter().zip(&spectra).enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        let pts: Vec<_> = s.iter().copied().filter(|p| p.1 > 1e-9).collect();
        f.markers(&pts, c, true);
        let floor = f.y.min;
        for &(fx, a) in &pts {
            f.line(&[(fx, floor), (fx, a)], c, 1.0, false);
        }
        f.legend(o.name, c, false);
    }
    f.finish()
}

/// Widens the axis of the smaller span so that a unit has the same length on both (the plot
/// area is 656 x 400 px): true scale.
fn true_scale(x: &mut Axis, y: &mut Axis) {
    let (w, h) = (656.0, 400.0);
    let (xs, ys) = (x.max - x.min, y.max - y.min);
    if ys * w < xs * h {
        let mid = 0.5 * (y.max + y.min);
        (y.min, y.max) = (mid - 0.5 * xs * h / w, mid + 0.5 * xs * h / w);
    } else {
        let mid = 0.5 * (x.max + x.min);
        (x.min, x.max) = (mid - 0.5 * ys * w / h, mid + 0.5 * ys * w / h);
    }
}

/// The 8 instants of an orbit its shape plots show.
fn instants(h: &History) -> Vec<usize> {
    let n = h.shapes.len().saturating_sub(1).max(1);
    (0..8).map(|k| k * n / 8).filter(|&i| i < h.shapes.len()).collect()
}

/// Deformed shapes at 8 instants of one orbit, true scale; an SE(3) orbit in two projections
/// ([`shape_projections`]).
pub fn shapes(title: &str, orbits: &[Orbit]) -> String {
    if orbits.iter().any(|o| o.history.spatial) {
        return shapes_3d(title, orbits);
    }
    let all = || orbits.iter().flat_map(|o| o.history.shapes.iter().flatten());
    let mut x = Axis::fit("x (m)", Scale::Linear, all().map(|p| p[0]));
    let mut y = Axis::fit("y (m)", Scale::Linear, all().map(|p| p[1]));
    // true scale: the y span follows the x span
    let want = (x.max - x.min) * 400.0 / 656.0;
    if want > y.max - y.min {
        true_scale(&mut x, &mut y);
    }
    let mut f = Figure::new(title, x, y);
    for (i, o) in orbits.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        for k in instants(o.history) {
            let pts: Vec<_> = o.history.shapes[k].iter().map(|p| (p[0], p[1])).collect();
            f.line(&pts, c, 1.2, i % 2 == 1);
        }
        f.legend(o.name, c, i % 2 == 1);
    }
    f.finish()
}

/// A polyline in the figure's coordinates.
pub type Polyline = Vec<(f64, f64)>;

/// The two views of a spatial shape: its projection on the x-y plane (a planar frame's own
/// plane, the SE(2) view) and the out-of-plane view, z against the reference arc length s
/// (for a beam along x the x-z projection; a frame's members laid end to end).
pub fn shape_projections(h: &History, shape: &[[f64; 3]]) -> (Polyline, Polyline) {
    let xy = shape.iter().map(|p| (p[0], p[1])).collect();
    let sz = shape.iter().zip(&h.arc_m).map(|(p, s)| (*s, p[2])).collect();
    (xy, sz)
}

/// [`shapes`] of SE(3) orbits: the x-y projection above the out-of-plane view, each true scale.
fn shapes_3d(title: &str, orbits: &[Orbit]) -> String {
    let views: Vec<Vec<(Polyline, Polyline)>> =
        orbits.iter().map(|o| instants(o.history).into_iter().map(|k| shape_projections(o.history, &o.history.shapes[k])).collect()).collect();
    let panel = |which: usize, labels: (&str, &str), name: &str| {
        let all = || views.iter().flatten().flat_map(|v| if which == 0 { &v.0 } else { &v.1 });
        let mut x = Axis::fit(labels.0, Scale::Linear, all().map(|p| p.0));
        let mut y = Axis::fit(labels.1, Scale::Linear, all().map(|p| p.1));
        true_scale(&mut x, &mut y);
        let mut f = Figure::new(&format!("{title}: {name}"), x, y);
        for (i, (o, v)) in orbits.iter().zip(&views).enumerate() {
            let c = COLOURS[i % COLOURS.len()];
            for shape in v {
                f.line(if which == 0 { &shape.0 } else { &shape.1 }, c, 1.2, i % 2 == 1);
            }
            f.legend(o.name, c, i % 2 == 1);
        }
        f.finish()
    };
    svg::stack(&[panel(0, ("x (m)", "y (m)"), "x-y projection"), panel(1, ("arc length s (m)", "z (m)"), "out of the x-y plane")])
}

/// The first probe's path over one period in the cross-section plane: its displacement along
/// the section's axes 2 (in the x-y plane) and 3 (out of it), per thickness, true scale (a
/// whirl draws a circle, a planar orbit a segment on the axis-2 line). SE(3) orbits only.
pub fn section_path(title: &str, orbits: &[Orbit]) -> String {
    let paths: Vec<Vec<(f64, f64)>> = orbits.iter().map(|o| o.history.probes[0].section.iter().map(|p| (p[0], p[1])).collect()).collect();
    let mut x = Axis::fit("displacement along axis 2 (in plane) / thickness", Scale::Linear, paths.iter().flatten().map(|p| p.0));
    let mut y = Axis::fit("along axis 3 (out of plane) / thickness", Scale::Linear, paths.iter().flatten().map(|p| p.1));
    true_scale(&mut x, &mut y);
    let mut f = Figure::new(title, x, y);
    for (i, (o, p)) in orbits.iter().zip(&paths).enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        f.line(p, c, 1.5, i % 2 == 1);
        if let Some(start) = p.first() {
            f.markers(&[*start], c, true);
        }
        f.legend(&format!("{} (x/L = {})", o.name, o.history.probes[0].x_over_length), c, i % 2 == 1);
    }
    f.legend("filled marker: t = 0", "none", false);
    f.finish()
}

/// A plot request that could not be served.
#[derive(Debug)]
pub struct PlotError {
    pub message: String,
    /// the request was wrong (unknown kind, job or point), not the computation
    pub input: bool,
}

pub const KINDS: [&str; 7] = ["fep", "amplitude", "history", "phase", "spectrum", "shape", "section"];

/// Renders `kind` for stored jobs (overlaid), reading the store and recomputing orbits as needed.
pub async fn render(store: &crate::store::Store, jobs: &[String], kind: &str, seq: Option<i64>) -> Result<String, PlotError> {
    render_with(store, jobs, kind, seq, &[]).await
}

/// [`render`], with other jobs' branches divided by a harmonic on the frequency-energy plot.
pub async fn render_with(store: &crate::store::Store, jobs: &[String], kind: &str, seq: Option<i64>, divided: &[(String, u32)]) -> Result<String, PlotError> {
    let bad = |m: String| PlotError { message: m, input: true };
    if !KINDS.contains(&kind) {
        return Err(bad(format!("kind must be one of {KINDS:?}, got {kind:?}")));
    }
    let mut rows = Vec::new();
    for j in jobs {
        let job = store.job(j).await.map_err(|e| bad(e.to_string()))?;
        let pts = store.points(j, -1, i64::MAX).await.map_err(|e| PlotError { message: e.to_string(), input: false })?;
        if pts.is_empty() {
            return Err(bad(format!("job {j} has no points yet")));
        }
        rows.push((job, pts));
    }
    let title = rows.iter().map(|(j, _)| j.name.as_str()).collect::<Vec<_>>().join(" | ");
    match kind {
        "fep" | "amplitude" => {
            let branches: Vec<Branch> = rows.iter().map(|(j, p)| Branch { name: &j.name, points: p }).collect();
            let mut others = Vec::new();
            for (j, k) in divided {
                if *k == 0 {
                    return Err(bad("the harmonic of a divided backbone must be at least 1".into()));
                }
                let job = store.job(j).await.map_err(|e| bad(e.to_string()))?;
                let pts = store.points(j, -1, i64::MAX).await.map_err(|e| PlotError { message: e.to_string(), input: false })?;
                others.push((job.name, pts, *k));
            }
            let div: Vec<Divided> = others.iter().map(|(n, p, k)| Divided { name: n, points: p, harmonic: *k }).collect();
            Ok(if kind == "fep" { frequency_energy(&title, &branches, &div) } else { amplitude_frequency(&title, &branches) })
        }
        _ => {
            let mut histories = Vec::new();
            for (job, pts) in &rows {
                let s = seq.unwrap_or(pts.last().expect("non-empty").seq);
                let Some((_, _, cp)) = store.point(&job.id, s).await.map_err(|e| PlotError { message: e.to_string(), input: false })? else {
                    return Err(bad(format!("job {} has no point {s}", job.id)));
                };
                let spec = crate::job::JobSpec::from_json(&job.spec).map_err(|e| PlotError { message: e.to_string(), input: false })?;
                let h = tokio::task::spawn_blocking(move || crate::job::history::orbit_history(&spec, &cp))
                    .await
                    .map_err(|e| PlotError { message: e.to_string(), input: false })?
                    .map_err(|e| PlotError { message: e, input: false })?;
                histories.push((format!("{} (point {s})", job.name), h));
            }
            let orbits: Vec<Orbit> = histories.iter().map(|(n, h)| Orbit { name: n, history: h }).collect();
            if kind == "section" && orbits.iter().any(|o| !o.history.spatial) {
                return Err(bad("section: the probe's path in the cross-section plane needs an SE(3) job".into()));
            }
            Ok(match kind {
                "section" => section_path(&title, &orbits),
                "history" => time_history(&title, &orbits),
                "phase" => phase_portrait(&title, &orbits),
                "spectrum" => spectrum(&title, &orbits),
                _ => shapes(&title, &orbits),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::sqlite::ProbeValue;

    fn row(seq: i64, e: f64, f: f64, fold: bool) -> PointRow {
        PointRow {
            seq,
            frequency_hz: f,
            period_s: 1.0 / f,
            energy_j: e,
            probes: vec![ProbeValue { transverse: e.sqrt(), axial: 0.0 }],
            stable: seq % 2 == 0,
            fold,
            interaction: fold.then(|| "5:1 with NNM3".to_string()),
            skipped: None,
            iterations: 2,
            residual: 1e-9,
            step: 0.1,
        }
    }

    #[test]
    fn frequency_energy_plot_is_well_formed_and_contains_its_data() {
        let pts: Vec<PointRow> = (0..20).map(|i| row(i, 1e-4 * 2f64.powi(i as i32), 53.0 + i as f64 * 0.4, i == 10)).collect();
        let s = frequency_energy(
            "cc NNM1",
            &[Branch { name: "SE(2)", points: &pts }, Branch { name: "von Karman", points: &pts[..10] }],
            &[Divided { name: "NNM13", points: &pts, harmonic: 17 }],
        );
        assert!(s.contains("NNM13 / 17"));
        assert!(s.starts_with("<?xml") && s.trim_end().ends_with("</svg>"));
        assert_eq!(s.matches("<svg").count(), s.matches("</svg>").count());
        assert_eq!(s.matches("class=\"point\"").count(), 30);
        assert!(s.contains("5:1 with NNM3") && s.contains("energy (J)") && s.contains("frequency (Hz)") && s.contains("von Karman"));
        // every marker lies inside the plot area
        for cap in s.split("class=\"point\" cx=\"").skip(1) {
            let cx: f64 = cap.split('"').next().unwrap().parse().unwrap();
            assert!((80.0..=736.0).contains(&cx), "{cx}");
        }
    }

    /// A spatial orbit: a beam along x whose nodes go round a circle of radius a·x (a whirl's
    /// shape), the probe on the circle of radius 2 thicknesses.
    fn whirl() -> History {
        let (n, a) = (16usize, 0.1);
        let arc_m: Vec<f64> = (0..=10).map(|i| i as f64 / 10.0).collect();
        let t_s: Vec<f64> = (0..=n).map(|k| k as f64 / n as f64).collect();
        let phase = |k: usize| 2.0 * std::f64::consts::PI * k as f64 / n as f64;
        let shapes = (0..=n).map(|k| arc_m.iter().map(|x| [*x, a * x * phase(k).cos(), a * x * phase(k).sin()]).collect()).collect();
        let section = (0..=n).map(|k| [2.0 * phase(k).cos(), 2.0 * phase(k).sin()]).collect();
        let probe = crate::job::history::ProbeHistory { x_over_length: 1.0, transverse: vec![2.0; n + 1], axial: vec![0.0; n + 1], section };
        History { period_s: 1.0, t_s, probes: vec![probe], shapes, spatial: true, arc_m }
    }

    #[test]
    fn spatial_shapes_project_on_the_plane_and_out_of_it() {
        let h = whirl();
        // a quarter period: the shape is out of the plane entirely
        let (xy, sz) = shape_projections(&h, &h.shapes[4]);
        for (i, ((x, y), (s, z))) in xy.iter().zip(&sz).enumerate() {
            let want = 0.1 * i as f64 / 10.0;
            assert!((x - s).abs() < 1e-15 && y.abs() < 1e-15 && (z - want).abs() < 1e-15, "{i}: {x} {y} {s} {z}");
        }
        let svg = shapes("whirl", &[Orbit { name: "w", history: &h }]);
        assert_eq!(svg.matches("<svg").count(), svg.matches("</svg>").count());
        // the outer document and the two panels, each with its frame clip
        assert_eq!(svg.matches("<svg").count(), 5, "{svg}");
        assert!(svg.contains("x-y projection") && svg.contains("out of the x-y plane") && svg.contains("z (m)") && svg.contains("arc length s (m)"));
        // 8 instants in each panel
        assert_eq!(svg.matches("class=\"series\"").count(), 16);
        let path = section_path("whirl", &[Orbit { name: "w", history: &h }]);
        assert!(path.contains("in plane") && path.contains("out of plane"));
        assert_eq!(path.matches("class=\"point\"").count(), 1);
    }
}
