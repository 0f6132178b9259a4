//! A small SVG figure writer: axes (linear or log10) with ticks, polylines, markers and text.
//! Text is SVG `<text>` in a generic sans-serif family, so nothing depends on installed fonts
//! at render time and nothing is rasterised here.

use std::fmt::Write;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scale {
    Linear,
    Log10,
}

#[derive(Clone, Debug)]
pub struct Axis {
    pub label: String,
    pub scale: Scale,
    pub min: f64,
    pub max: f64,
}

impl Axis {
    /// An axis spanning `values` with 4 % padding (log axes pad whole decades out).
    pub fn fit(label: &str, scale: Scale, values: impl Iterator<Item = f64>) -> Axis {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.filter(|v| v.is_finite() && (scale == Scale::Linear || *v > 0.0)) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        match scale {
            Scale::Linear => {
                let pad = if hi > lo { 0.04 * (hi - lo) } else { 0.5 * lo.abs().max(1e-12) };
                Axis { label: label.into(), scale, min: lo - pad, max: hi + pad }
            }
            Scale::Log10 => {
                let (a, b) = (lo.log10().floor(), hi.log10().ceil().max(lo.log10().floor() + 1.0));
                Axis { label: label.into(), scale, min: 10f64.powf(a), max: 10f64.powf(b) }
            }
        }
    }

    fn unit(&self, v: f64) -> f64 {
        match self.scale {
            Scale::Linear => (v - self.min) / (self.max - self.min),
            Scale::Log10 => (v.log10() - self.min.log10()) / (self.max.log10() - self.min.log10()),
        }
    }

    /// Tick positions: decades on log axes, 1-2-5 steps on linear ones.
    pub fn ticks(&self) -> Vec<f64> {
        match self.scale {
            Scale::Log10 => {
                let (a, b) = (self.min.log10().round() as i32, self.max.log10().round() as i32);
                (a..=b).map(|k| 10f64.powi(k)).collect()
            }
            Scale::Linear => {
                let span = self.max - self.min;
                let raw = span / 6.0;
                let mag = 10f64.powf(raw.log10().floor());
                let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
                let mut t = (self.min / step).ceil() * step;
                let mut out = Vec::new();
                while t <= self.max + 1e-9 * step {
                    out.push(if t.abs() < 1e-12 * step { 0.0 } else { t });
                    t += step;
                }
                out
            }
        }
    }
}

fn fmt_tick(v: f64, scale: Scale) -> String {
    match scale {
        Scale::Log10 => format!("1e{}", v.log10().round() as i32),
        Scale::Linear => {
            let a = v.abs();
            if a == 0.0 {
                "0".into()
            } else if !(1e-3..1e5).contains(&a) {
                format!("{v:.1e}")
            } else {
                let s = format!("{v:.4}");
                s.trim_end_matches('0').trim_end_matches('.').to_string()
            }
        }
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Finished figures one above the other in one document (each nested as its own `<svg>`).
pub fn stack(figures: &[String]) -> String {
    let mut body = String::new();
    let (mut width, mut height) = (0.0f64, 0.0f64);
    for f in figures {
        let inner = f.trim_start_matches(r#"<?xml version="1.0" encoding="UTF-8"?>"#);
        let attr =
            |name: &str| -> f64 { inner.split(&format!(" {name}=\"")).nth(1).and_then(|r| r.split('"').next()).and_then(|v| v.parse().ok()).unwrap_or(0.0) };
        let (w, h) = (attr("width"), attr("height"));
        let _ = write!(body, "{}", inner.replacen("<svg ", &format!(r#"<svg x="0" y="{height}" "#), 1));
        width = width.max(w);
        height += h;
    }
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?><svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}">{body}</svg>"#
    )
}

/// One figure: call the drawing methods, then [`Figure::finish`].
pub struct Figure {
    title: String,
    pub x: Axis,
    pub y: Axis,
    w: f64,
    h: f64,
    left: f64,
    right: f64,
    top: f64,
    bottom: f64,
    body: String,
    legend: Vec<(String, String, bool)>,
    /// labels asked for, at their data points in pixels; placed by [`Figure::layout`]
    labels: Vec<(f64, f64, String)>,
    /// pixel positions of what was drawn, to find a corner the legend leaves free
    drawn: Vec<(f64, f64)>,
}

/// A box in pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    pub x: f64,
    pub y: f64,
    pub w: f64,
    pub h: f64,
}

impl Rect {
    pub fn overlaps(&self, o: &Rect) -> bool {
        self.x < o.x + o.w && o.x < self.x + self.w && self.y < o.y + o.h && o.y < self.y + self.h
    }

    pub fn contains(&self, o: &Rect) -> bool {
        o.x >= self.x && o.y >= self.y && o.x + o.w <= self.x + self.w && o.y + o.h <= self.y + self.h
    }

    fn holds(&self, (x, y): (f64, f64)) -> bool {
        x >= self.x && x <= self.x + self.w && y >= self.y && y <= self.y + self.h
    }
}

/// Where the legend and the labels go.
#[derive(Debug)]
pub struct Layout {
    pub figure: Rect,
    pub plot: Rect,
    pub legend: Option<Rect>,
    /// each placed label: its box and text (labels that found no free place are left out)
    pub labels: Vec<(Rect, String)>,
}

/// Width of `text` at `size` px, on the generous side: SVG text is measured by the viewer, so
/// boxes sized by this hold the text in the usual sans-serif fonts.
pub fn text_width(text: &str, size: f64) -> f64 {
    0.62 * size * text.chars().count() as f64
}

const LABEL_SIZE: f64 = 11.0;
const LEGEND_SIZE: f64 = 12.0;
/// legend row height, swatch length and padding
const ROW: f64 = 18.0;
const SWATCH: f64 = 30.0;
const PAD: f64 = 6.0;
/// a legend entry longer than this is shortened
const LEGEND_CHARS: usize = 78;

pub const COLOURS: [&str; 6] = ["#d95f02", "#1b1b1b", "#1f78b4", "#33a02c", "#6a3d9a", "#b15928"];

impl Figure {
    pub fn new(title: &str, x: Axis, y: Axis) -> Figure {
        Figure {
            title: title.into(),
            x,
            y,
            w: 760.0,
            h: 500.0,
            left: 80.0,
            right: 24.0,
            top: 40.0,
            bottom: 60.0,
            body: String::new(),
            legend: vec![],
            labels: vec![],
            drawn: vec![],
        }
    }

    pub fn px(&self, v: f64) -> f64 {
        self.left + self.x.unit(v) * (self.w - self.left - self.right)
    }

    pub fn py(&self, v: f64) -> f64 {
        self.h - self.bottom - self.y.unit(v) * (self.h - self.top - self.bottom)
    }

    fn visible(&self, x: f64, y: f64) -> bool {
        x.is_finite() && y.is_finite() && (self.x.scale == Scale::Linear || x > 0.0) && (self.y.scale == Scale::Linear || y > 0.0)
    }

    /// A polyline, broken where a point is not drawable.
    pub fn line(&mut self, pts: &[(f64, f64)], colour: &str, width: f64, dashed: bool) {
        let mut d = String::new();
        let mut pen = false;
        for &(x, y) in pts {
            if !self.visible(x, y) {
                pen = false;
                continue;
            }
            let _ = write!(d, "{}{:.2},{:.2} ", if pen { "L" } else { "M" }, self.px(x), self.py(y));
            self.drawn.push((self.px(x), self.py(y)));
            pen = true;
        }
        let dash = if dashed { r#" stroke-dasharray="6,4""# } else { "" };
        let _ = write!(self.body, r#"<path class="series" d="{d}" fill="none" stroke="{colour}" stroke-width="{width}"{dash}/>"#);
    }

    /// Markers: filled for `filled`, open otherwise.
    pub fn markers(&mut self, pts: &[(f64, f64)], colour: &str, filled: bool) {
        for &(x, y) in pts {
            if !self.visible(x, y) {
                continue;
            }
            let fill = if filled { colour } else { "none" };
            self.drawn.push((self.px(x), self.py(y)));
            let _ = write!(
                self.body,
                r#"<circle class="point" cx="{:.2}" cy="{:.2}" r="2.6" fill="{fill}" stroke="{colour}" stroke-width="1"/>"#,
                self.px(x),
                self.py(y)
            );
        }
    }

    /// A text label anchored at a data point; placed, or left out where it would collide, by
    /// [`Figure::layout`].
    pub fn label(&mut self, x: f64, y: f64, text: &str) {
        if self.visible(x, y) {
            self.labels.push((self.px(x), self.py(y), text.to_string()));
        }
    }

    pub fn legend(&mut self, text: &str, colour: &str, dashed: bool) {
        self.legend.push((text.into(), colour.into(), dashed));
    }

    fn plot_rect(&self) -> Rect {
        Rect { x: self.left, y: self.top, w: self.w - self.left - self.right, h: self.h - self.top - self.bottom }
    }

    fn legend_texts(&self) -> Vec<String> {
        let short = |t: &String| if t.chars().count() > LEGEND_CHARS { t.chars().take(LEGEND_CHARS - 3).chain("...".chars()).collect() } else { t.clone() };
        self.legend.iter().map(|(t, _, _)| short(t)).collect()
    }

    /// The legend's box in the corner of the plot area that covers the fewest drawn points
    /// (top left first on a tie), sized to its longest entry.
    fn legend_rect(&self, plot: &Rect) -> Option<Rect> {
        let texts = self.legend_texts();
        let widest = texts.iter().map(|t| text_width(t, LEGEND_SIZE)).fold(0.0, f64::max);
        if texts.is_empty() {
            return None;
        }
        let (w, h) = ((SWATCH + 3.0 * PAD + widest).min(plot.w - 2.0 * PAD), ROW * texts.len() as f64 + PAD);
        let (l, r, t, b) = (plot.x + PAD, plot.x + plot.w - PAD - w, plot.y + PAD, plot.y + plot.h - PAD - h);
        let corners = [(l, t), (r, t), (r, b), (l, b)].map(|(x, y)| Rect { x, y, w, h });
        let covered = |c: &Rect| self.drawn.iter().filter(|p| c.holds(**p)).count();
        corners.into_iter().min_by_key(covered)
    }

    /// Places each label at the first free spot near its point: beside it above or below, then
    /// stepped further up or down, inside the plot area and clear of the legend and of the
    /// labels placed before; a label with no free spot is left out rather than overprinted.
    pub fn layout(&self) -> Layout {
        let plot = self.plot_rect();
        let legend = self.legend_rect(&plot);
        let mut labels: Vec<(Rect, String)> = Vec::new();
        for (x, y, text) in &self.labels {
            let (w, h) = (text_width(text, LABEL_SIZE), LABEL_SIZE + 3.0);
            let spot =
                label_spots(*x, *y, w, h).find(|r| plot.contains(r) && !legend.is_some_and(|l| l.overlaps(r)) && !labels.iter().any(|(o, _)| o.overlaps(r)));
            if let Some(r) = spot {
                labels.push((r, text.clone()));
            }
        }
        Layout { figure: Rect { x: 0.0, y: 0.0, w: self.w, h: self.h }, plot, legend, labels }
    }

    /// The finished SVG document.
    pub fn finish(self) -> String {
        let layout = self.layout();
        let (x0, x1, y0, y1) = (self.left, self.w - self.right, self.top, self.h - self.bottom);
        let mut s = String::new();
        let _ = write!(
            s,
            r#"<?xml version="1.0" encoding="UTF-8"?><svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" viewBox="0 0 {} {}" font-family="DejaVu Sans, Arial, sans-serif"><rect width="100%" height="100%" fill="white"/>"#,
            self.w, self.h, self.w, self.h
        );
        let _ = write!(s, r#"<rect x="{x0}" y="{y0}" width="{}" height="{}" fill="none" stroke="black"/>"#, x1 - x0, y1 - y0);
        for t in self.x.ticks() {
            let p = self.px(t);
            let _ = write!(
                s,
                r##"<line x1="{p:.2}" y1="{y1}" x2="{p:.2}" y2="{}" stroke="black"/><line x1="{p:.2}" y1="{y0}" x2="{p:.2}" y2="{y1}" stroke="#e6e6e6"/><text class="tick" x="{p:.2}" y="{}" text-anchor="middle" font-size="12">{}</text>"##,
                y1 + 5.0,
                y1 + 20.0,
                fmt_tick(t, self.x.scale)
            );
        }
        for t in self.y.ticks() {
            let p = self.py(t);
            let _ = write!(
                s,
                r##"<line x1="{}" y1="{p:.2}" x2="{x0}" y2="{p:.2}" stroke="black"/><line x1="{x0}" y1="{p:.2}" x2="{x1}" y2="{p:.2}" stroke="#e6e6e6"/><text class="tick" x="{}" y="{:.2}" text-anchor="end" font-size="12">{}</text>"##,
                x0 - 5.0,
                x0 - 8.0,
                p + 4.0,
                fmt_tick(t, self.y.scale)
            );
        }
        let _ = write!(
            s,
            r#"<text class="axis-label" x="{}" y="{}" text-anchor="middle" font-size="13">{}</text>"#,
            (x0 + x1) / 2.0,
            self.h - 15.0,
            esc(&self.x.label)
        );
        let _ = write!(
            s,
            r#"<text class="axis-label" transform="translate(18 {}) rotate(-90)" text-anchor="middle" font-size="13">{}</text>"#,
            (y0 + y1) / 2.0,
            esc(&self.y.label)
        );
        let _ = write!(s, r#"<svg x="{x0}" y="{y0}" width="{}" height="{}" viewBox="{x0} {y0} {} {}" overflow="hidden">"#, x1 - x0, y1 - y0, x1 - x0, y1 - y0);
        // data clipped to the plot area
        s.push_str(&self.body);
        s.push_str("</svg>");
        let _ = write!(s, r#"<text class="title" x="{}" y="24" text-anchor="middle" font-size="16">{}</text>"#, self.w / 2.0, esc(&self.title));
        for (r, text) in &layout.labels {
            let _ = write!(s, r#"<text class="label" x="{:.2}" y="{:.2}" font-size="{LABEL_SIZE}">{}</text>"#, r.x, r.y + r.h - 3.0, esc(text));
        }
        if let Some(b) = layout.legend {
            self.draw_legend(&mut s, &b);
        }
        s.push_str("</svg>\n");
        s
    }

    fn draw_legend(&self, s: &mut String, b: &Rect) {
        let _ = write!(
            s,
            r##"<rect class="legend-box" x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}" fill="white" fill-opacity="0.85" stroke="#bbbbbb"/>"##,
            b.x, b.y, b.w, b.h
        );
        for (i, ((_, colour, dashed), text)) in self.legend.iter().zip(self.legend_texts()).enumerate() {
            let y = b.y + PAD + ROW * (i as f64 + 0.5);
            let dash = if *dashed { r#" stroke-dasharray="6,4""# } else { "" };
            let (x0, x1) = (b.x + PAD, b.x + PAD + SWATCH);
            let _ = write!(
                s,
                r#"<line x1="{x0:.2}" y1="{y:.2}" x2="{x1:.2}" y2="{y:.2}" stroke="{colour}" stroke-width="2"{dash}/><text class="legend" x="{:.2}" y="{:.2}" font-size="{LEGEND_SIZE}">{}</text>"#,
                x1 + PAD,
                y + 4.0,
                esc(&text)
            );
        }
    }
}

/// Candidate boxes for a `w` x `h` label at pixel (x, y): right then left of the point, just
/// above then just below it, then in steps further away.
fn label_spots(x: f64, y: f64, w: f64, h: f64) -> impl Iterator<Item = Rect> {
    (0..8).flat_map(move |k| {
        let off = 3.0 + h * k as f64;
        [(x + 5.0, y - off - h), (x - 5.0 - w, y - off - h), (x + 5.0, y + off), (x - 5.0 - w, y + off)].map(|(x, y)| Rect { x, y, w, h })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_cover_the_axis() {
        let a = Axis::fit("f", Scale::Linear, [53.2, 61.7].into_iter());
        let t = a.ticks();
        assert!(t.len() >= 3 && t.iter().all(|v| *v >= a.min && *v <= a.max));
        let l = Axis::fit("E", Scale::Log10, [2e-4, 35.0].into_iter());
        assert_eq!(l.ticks(), vec![1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0]);
    }

    /// A branch with a cluster of tongue folds near 228 Hz, one at the frame's top right, and a
    /// long branch name: the labels placed do not overlap one another or the legend and stay in
    /// the frame, and the legend is in the figure, as wide as its text, and clear of the curve.
    #[test]
    fn labels_and_legend_do_not_overlap() {
        let pts: Vec<(f64, f64)> = (0..200).map(|i| (1e-4 * 1.05f64.powi(i), 226.0 + 0.02 * i as f64)).collect();
        let x = Axis::fit("energy (J)", Scale::Log10, pts.iter().map(|p| p.0));
        let y = Axis::fit("frequency (Hz)", Scale::Linear, pts.iter().map(|p| p.1));
        let mut f = Figure::new("cc NNM2", x, y);
        f.line(&pts, "#000", 1.2, false);
        f.markers(&pts, "#000", true);
        let name = "clamped-clamped beam, NNM2, SE(2) (paper section 4.2, Fig. 5), a long name";
        f.legend(name, "#000", false);
        f.legend("markers filled: stable, open: unstable", "none", false);
        for (i, p) in pts.iter().enumerate().skip(150).step_by(3) {
            f.label(p.0, p.1, &format!("{}:1 with NNM{}", 3 + i % 4, 5 + i % 3));
        }
        let last = pts[pts.len() - 1];
        f.label(last.0, last.1, "7:1 with NNM6");
        let l = f.layout();
        assert!(l.labels.len() >= 4, "{l:?}");
        for (i, (a, _)) in l.labels.iter().enumerate() {
            assert!(l.plot.contains(a), "label {a:?} leaves the frame {:?}", l.plot);
            assert!(l.labels[..i].iter().all(|(b, _)| !a.overlaps(b)), "{a:?} overlaps an earlier label: {l:?}");
        }
        let legend = l.legend.unwrap();
        assert!(l.figure.contains(&legend) && l.plot.contains(&legend), "{legend:?}");
        assert!(legend.w >= text_width(name, LEGEND_SIZE) + SWATCH, "{legend:?}");
        assert!(l.labels.iter().all(|(a, _)| !a.overlaps(&legend)));
        // the branch climbs from bottom left to top right: the legend takes another corner
        assert!(pts.iter().all(|p| !legend.holds((f.px(p.0), f.py(p.1)))), "{legend:?}");
        let svg = f.finish();
        assert!(svg.contains(name) && !svg.contains("..."), "the legend text is cut");
    }

    /// A time history over one period (a cosine) leaves its legend a corner clear of the curve.
    #[test]
    fn the_legend_avoids_the_curve() {
        let pts: Vec<(f64, f64)> = (0..=64).map(|i| (i as f64 / 64.0, (std::f64::consts::TAU * i as f64 / 64.0).cos())).collect();
        let y = Axis::fit("w", Scale::Linear, pts.iter().map(|p| p.1));
        let mut f = Figure::new("history", Axis { label: "t / T".into(), scale: Scale::Linear, min: 0.0, max: 1.0 }, y);
        f.line(&pts, "#000", 1.5, false);
        f.legend("seq 200", "#000", false);
        let legend = f.layout().legend.unwrap();
        assert!(pts.iter().all(|p| !legend.holds((f.px(p.0), f.py(p.1)))), "{legend:?}");
    }
}
