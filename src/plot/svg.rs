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
    /// positions of the labels placed so far (a label that would overprint one is skipped)
    labels: Vec<(f64, f64)>,
}

pub const COLOURS: [&str; 6] = ["#d95f02", "#1b1b1b", "#1f78b4", "#33a02c", "#6a3d9a", "#b15928"];

impl Figure {
    pub fn new(title: &str, x: Axis, y: Axis) -> Figure {
        Figure { title: title.into(), x, y, w: 760.0, h: 500.0, left: 80.0, right: 24.0, top: 40.0, bottom: 60.0, body: String::new(), legend: vec![], labels: vec![] }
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
            let _ = write!(self.body, r#"<circle class="point" cx="{:.2}" cy="{:.2}" r="2.6" fill="{fill}" stroke="{colour}" stroke-width="1"/>"#, self.px(x), self.py(y));
        }
    }

    /// A text label anchored at a data point.
    pub fn label(&mut self, x: f64, y: f64, text: &str) {
        if self.visible(x, y) {
            let (lx, ly) = (self.px(x), self.py(y));
            if self.labels.iter().any(|(a, b)| (a - lx).abs() < 110.0 && (b - ly).abs() < 13.0) {
                return;
            }
            self.labels.push((lx, ly));
            // labels near the right edge are anchored at their end so they stay inside
            let (px, anchor) = if self.px(x) > self.w - self.right - 120.0 { (self.px(x) - 5.0, "end") } else { (self.px(x) + 5.0, "start") };
            let _ = write!(self.body, r#"<text class="label" x="{px:.2}" y="{:.2}" font-size="11" text-anchor="{anchor}">{}</text>"#, self.py(y) - 5.0, esc(text));
        }
    }

    pub fn legend(&mut self, text: &str, colour: &str, dashed: bool) {
        self.legend.push((text.into(), colour.into(), dashed));
    }

    /// The finished SVG document.
    pub fn finish(self) -> String {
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
            let _ = write!(s, r##"<line x1="{p:.2}" y1="{y1}" x2="{p:.2}" y2="{}" stroke="black"/><line x1="{p:.2}" y1="{y0}" x2="{p:.2}" y2="{y1}" stroke="#e6e6e6"/><text class="tick" x="{p:.2}" y="{}" text-anchor="middle" font-size="12">{}</text>"##, y1 + 5.0, y1 + 20.0, fmt_tick(t, self.x.scale));
        }
        for t in self.y.ticks() {
            let p = self.py(t);
            let _ = write!(s, r##"<line x1="{}" y1="{p:.2}" x2="{x0}" y2="{p:.2}" stroke="black"/><line x1="{x0}" y1="{p:.2}" x2="{x1}" y2="{p:.2}" stroke="#e6e6e6"/><text class="tick" x="{}" y="{:.2}" text-anchor="end" font-size="12">{}</text>"##, x0 - 5.0, x0 - 8.0, p + 4.0, fmt_tick(t, self.y.scale));
        }
        let _ = write!(s, r#"<text class="axis-label" x="{}" y="{}" text-anchor="middle" font-size="13">{}</text>"#, (x0 + x1) / 2.0, self.h - 15.0, esc(&self.x.label));
        let _ = write!(s, r#"<text class="axis-label" transform="translate(18 {}) rotate(-90)" text-anchor="middle" font-size="13">{}</text>"#, (y0 + y1) / 2.0, esc(&self.y.label));
        let _ = write!(s, r#"<svg x="{x0}" y="{y0}" width="{}" height="{}" viewBox="{x0} {y0} {} {}" overflow="hidden">"#, x1 - x0, y1 - y0, x1 - x0, y1 - y0);
        // data clipped to the plot area
        s.push_str(&self.body);
        s.push_str("</svg>");
        let _ = write!(s, r#"<text class="title" x="{}" y="24" text-anchor="middle" font-size="16">{}</text>"#, self.w / 2.0, esc(&self.title));
        for (i, (text, colour, dashed)) in self.legend.iter().enumerate() {
            let y = y0 + 18.0 + 18.0 * i as f64;
            let dash = if *dashed { r#" stroke-dasharray="6,4""# } else { "" };
            // legend below the plot area's top-left corner; long names are shortened
            let short: String = if text.chars().count() > 70 { text.chars().take(67).chain("...".chars()).collect() } else { text.clone() };
            let _ = write!(s, r#"<rect x="{}" y="{}" width="{}" height="16" fill="white" fill-opacity="0.8"/><line x1="{}" y1="{y}" x2="{}" y2="{y}" stroke="{colour}" stroke-width="2"{dash}/><text class="legend" x="{}" y="{}" font-size="12">{}</text>"#, x0 + 6.0, y - 9.0, 7.0 * short.chars().count() as f64 + 44.0, x0 + 10.0, x0 + 40.0, x0 + 45.0, y + 4.0, esc(&short));
        }
        s.push_str("</svg>\n");
        s
    }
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
}
