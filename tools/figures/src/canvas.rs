//! A small raster canvas for the theory guide's figures: lines, dots, text (Hack, the
//! monospace font egui ships, rasterised by ab_glyph: no system font), axes with ticks
//! and labels, legends and colour bars.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use glam::Vec2;

pub type Rgb = [u8; 3];

pub const PALETTE: [Rgb; 8] = [
    [214, 39, 40],
    [31, 119, 180],
    [44, 160, 44],
    [148, 103, 189],
    [255, 127, 14],
    [140, 86, 75],
    [227, 119, 194],
    [23, 190, 207],
];
pub const BLACK: Rgb = [20, 20, 20];
pub const GREY: Rgb = [130, 130, 130];
pub const LIGHT: Rgb = [225, 225, 225];

/// An RGB canvas whose plot area maps `lo..hi` (data) to pixels, inside margins that hold
/// the title, ticks and axis labels.
pub struct Canvas {
    w: u32,
    h: u32,
    px: Vec<Rgb>,
    lo: Vec2,
    hi: Vec2,
    /// Left, right, top, bottom margins in pixels.
    margin: [f32; 4],
    font: FontRef<'static>,
}

impl Canvas {
    pub fn new(w: u32, h: u32, lo: Vec2, hi: Vec2) -> Self {
        Self {
            w,
            h,
            px: vec![[255; 3]; (w * h) as usize],
            lo,
            hi,
            margin: [62.0, 18.0, 40.0, 52.0],
            font: FontRef::try_from_slice(epaint_default_fonts::HACK_REGULAR)
                .expect("egui's Hack font"),
        }
    }

    /// Room on the right, in pixels (for a legend beside the plot).
    pub fn with_right_margin(mut self, px: f32) -> Self {
        self.margin[1] = px;
        self
    }

    /// The canvas made as tall as equal scales on both axes need (as many pixels per unit
    /// in y as in x), its width and margins kept: for plots in space, where a circle must
    /// stay a circle. Call after setting the margins.
    pub fn with_equal_aspect(mut self) -> Self {
        let [ml, mr, mt, mb] = self.margin;
        let per_unit = (self.w as f32 - ml - mr) / (self.hi.x - self.lo.x);
        self.h = (mt + mb + per_unit * (self.hi.y - self.lo.y)).round() as u32;
        self.px = vec![[255; 3]; (self.w * self.h) as usize];
        self
    }

    /// The plot area's top-right corner plus `offset`, in pixels: where a legend beside
    /// the plot goes.
    pub fn beside(&self, offset: Vec2) -> Vec2 {
        self.to_px(self.hi) + offset
    }

    /// Data coordinates to pixels (y up).
    pub fn to_px(&self, p: Vec2) -> Vec2 {
        let [ml, mr, mt, mb] = self.margin;
        let t = (p - self.lo) / (self.hi - self.lo);
        Vec2::new(
            ml + t.x * (self.w as f32 - ml - mr),
            self.h as f32 - mb - t.y * (self.h as f32 - mt - mb),
        )
    }

    fn blend(&mut self, x: i32, y: i32, color: Rgb, a: f32) {
        if x < 0 || y < 0 || x >= self.w as i32 || y >= self.h as i32 || a <= 0.0 {
            return;
        }
        let p = &mut self.px[(y as u32 * self.w + x as u32) as usize];
        for k in 0..3 {
            p[k] = (p[k] as f32 * (1.0 - a) + color[k] as f32 * a) as u8;
        }
    }

    /// A filled disc at pixel position `c`, anti-aliased.
    pub fn dot_px(&mut self, c: Vec2, r: f32, color: Rgb) {
        let (x0, x1) = ((c.x - r).floor() as i32, (c.x + r).ceil() as i32);
        let (y0, y1) = ((c.y - r).floor() as i32, (c.y + r).ceil() as i32);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let d = (Vec2::new(x as f32, y as f32) - c).length();
                self.blend(x, y, color, (r + 0.5 - d).clamp(0.0, 1.0));
            }
        }
    }

    /// A disc at data position `p`.
    pub fn dot(&mut self, p: Vec2, r: f32, color: Rgb) {
        self.dot_px(self.to_px(p), r, color);
    }

    /// A ring (hollow disc) at data position `p`.
    pub fn ring(&mut self, p: Vec2, r: f32, color: Rgb) {
        let c = self.to_px(p);
        for k in 0..64 {
            let a = k as f32 / 64.0 * std::f32::consts::TAU;
            self.dot_px(c + Vec2::new(a.cos(), a.sin()) * r, 1.0, color);
        }
    }

    pub fn line_px(&mut self, a: Vec2, b: Vec2, width: f32, color: Rgb) {
        let steps = ((b - a).length() * 2.0).ceil().max(1.0) as usize;
        for i in 0..=steps {
            self.dot_px(a.lerp(b, i as f32 / steps as f32), width * 0.5, color);
        }
    }

    pub fn line(&mut self, a: Vec2, b: Vec2, width: f32, color: Rgb) {
        self.line_px(self.to_px(a), self.to_px(b), width, color);
    }

    /// A dashed line (data coordinates).
    pub fn dashed(&mut self, a: Vec2, b: Vec2, width: f32, color: Rgb) {
        let (pa, pb) = (self.to_px(a), self.to_px(b));
        let n = ((pb - pa).length() / 6.0).ceil().max(1.0) as usize;
        for i in (0..n).step_by(2) {
            let (t0, t1) = (i as f32 / n as f32, (i + 1) as f32 / n as f32);
            self.line_px(pa.lerp(pb, t0), pa.lerp(pb, t1), width, color);
        }
    }

    /// An arrow from `a` to `b` (data coordinates).
    pub fn arrow(&mut self, a: Vec2, b: Vec2, width: f32, color: Rgb) {
        let (pa, pb) = (self.to_px(a), self.to_px(b));
        self.line_px(pa, pb, width, color);
        let d = (pb - pa).normalize_or_zero();
        let n = Vec2::new(-d.y, d.x);
        for side in [-1.0, 1.0] {
            self.line_px(pb, pb - d * 9.0 + n * 4.5 * side, width, color);
        }
    }

    pub fn polyline(&mut self, pts: &[Vec2], width: f32, color: Rgb) {
        for w in pts.windows(2) {
            self.line(w[0], w[1], width, color);
        }
    }

    /// A filled data-space rectangle.
    pub fn fill(&mut self, lo: Vec2, hi: Vec2, color: Rgb) {
        let (a, b) = (self.to_px(lo), self.to_px(hi));
        let (x0, x1) = (a.x.min(b.x).floor() as i32, a.x.max(b.x).ceil() as i32);
        let (y0, y1) = (a.y.min(b.y).floor() as i32, a.y.max(b.y).ceil() as i32);
        for y in y0..y1 {
            for x in x0..x1 {
                self.blend(x, y, color, 1.0);
            }
        }
    }

    fn text_width(&self, s: &str, size: f32) -> f32 {
        let f = self.font.as_scaled(PxScale::from(size));
        s.chars().map(|c| f.h_advance(f.glyph_id(c))).sum()
    }

    /// Text at pixel position `at`; `anchor` (0..1, 0..1) picks which point of the text's
    /// box sits there: (0, 0) top left, (0.5, 0.5) centre, (1, 1) bottom right.
    pub fn text(&mut self, at: Vec2, s: &str, size: f32, anchor: Vec2, color: Rgb) {
        let scaled = self.font.as_scaled(PxScale::from(size));
        let (ascent, height) = (scaled.ascent(), scaled.ascent() - scaled.descent());
        let width = self.text_width(s, size);
        let mut x = at.x - anchor.x * width;
        let baseline = at.y - anchor.y * height + ascent;
        let mut glyphs = Vec::new();
        for c in s.chars() {
            let id = scaled.glyph_id(c);
            glyphs.push(id.with_scale_and_position(size, point(x, baseline)));
            x += scaled.h_advance(id);
        }
        for g in glyphs {
            if let Some(outline) = self.font.outline_glyph(g) {
                let b = outline.px_bounds();
                let mut cover = Vec::new();
                outline.draw(|gx, gy, c| cover.push((gx, gy, c)));
                for (gx, gy, c) in cover {
                    self.blend(
                        b.min.x as i32 + gx as i32,
                        b.min.y as i32 + gy as i32,
                        color,
                        c,
                    );
                }
            }
        }
    }

    /// Text at a data position.
    pub fn label(&mut self, p: Vec2, s: &str, size: f32, anchor: Vec2, color: Rgb) {
        self.text(self.to_px(p), s, size, anchor, color);
    }

    /// A frame around the plot area, ticks with labels at `xticks` and `yticks`, axis
    /// labels and a title.
    pub fn axes(
        &mut self,
        xticks: &[f32],
        yticks: &[f32],
        xlabel: &str,
        ylabel: &str,
        title: &str,
    ) {
        let (lo, hi) = (self.lo, self.hi);
        let corners = [
            Vec2::new(lo.x, lo.y),
            Vec2::new(hi.x, lo.y),
            Vec2::new(hi.x, hi.y),
            Vec2::new(lo.x, hi.y),
        ];
        for k in 0..4 {
            self.line(corners[k], corners[(k + 1) % 4], 1.0, GREY);
        }
        for &x in xticks {
            let p = self.to_px(Vec2::new(x, lo.y));
            self.line_px(p, p + Vec2::new(0.0, 5.0), 1.0, GREY);
            self.text(
                p + Vec2::new(0.0, 7.0),
                &tick(x),
                13.0,
                Vec2::new(0.5, 0.0),
                BLACK,
            );
        }
        for &y in yticks {
            let p = self.to_px(Vec2::new(lo.x, y));
            self.line_px(p, p - Vec2::new(5.0, 0.0), 1.0, GREY);
            self.text(
                p - Vec2::new(8.0, 0.0),
                &tick(y),
                13.0,
                Vec2::new(1.0, 0.5),
                BLACK,
            );
        }
        let [ml, _, mt, mb] = self.margin;
        let (w, h) = (self.w as f32, self.h as f32);
        let mid_x = (self.to_px(lo).x + self.to_px(hi).x) / 2.0;
        self.text(
            Vec2::new(mid_x, h - mb + 26.0),
            xlabel,
            15.0,
            Vec2::new(0.5, 0.0),
            BLACK,
        );
        self.text(
            Vec2::new(4.0, mt - 20.0),
            ylabel,
            15.0,
            Vec2::new(0.0, 0.5),
            BLACK,
        );
        self.text(
            Vec2::new(w / 2.0 + ml / 2.0, 4.0),
            title,
            16.0,
            Vec2::new(0.5, 0.0),
            BLACK,
        );
    }

    /// Light grid lines at the ticks.
    pub fn grid(&mut self, xticks: &[f32], yticks: &[f32]) {
        let (lo, hi) = (self.lo, self.hi);
        for &x in xticks {
            self.line(Vec2::new(x, lo.y), Vec2::new(x, hi.y), 1.0, LIGHT);
        }
        for &y in yticks {
            self.line(Vec2::new(lo.x, y), Vec2::new(hi.x, y), 1.0, LIGHT);
        }
    }

    /// A legend box with one line per entry, its top-right corner at pixel `at`.
    pub fn legend(&mut self, at: Vec2, entries: &[(String, Rgb)]) {
        let width = entries
            .iter()
            .map(|(s, _)| self.text_width(s, 13.0))
            .fold(0.0, f32::max)
            + 38.0;
        let height = entries.len() as f32 * 17.0 + 8.0;
        let lo = at - Vec2::new(width, 0.0);
        for y in lo.y as i32..(lo.y + height) as i32 {
            for x in lo.x as i32..at.x as i32 {
                self.blend(x, y, [255, 255, 255], 0.9);
            }
        }
        for (k, (s, c)) in entries.iter().enumerate() {
            let y = lo.y + 12.0 + k as f32 * 17.0;
            self.line_px(Vec2::new(lo.x + 6.0, y), Vec2::new(lo.x + 26.0, y), 3.0, *c);
            self.text(
                Vec2::new(lo.x + 32.0, y),
                s,
                13.0,
                Vec2::new(0.0, 0.5),
                BLACK,
            );
        }
    }

    /// A vertical colour bar at pixel rectangle `lo..hi` for values `v0..v1` (of whatever
    /// scale `color` takes: a log scale is drawn evenly in its logarithm), with ticks at
    /// positions in that scale carrying their own labels, and a title above it.
    pub fn colorbar(
        &mut self,
        lo: Vec2,
        hi: Vec2,
        (v0, v1): (f32, f32),
        ticks: &[(f32, String)],
        title: &str,
        color: impl Fn(f32) -> Rgb,
    ) {
        self.text(
            Vec2::new((lo.x + hi.x) / 2.0, lo.y - 6.0),
            title,
            14.0,
            Vec2::new(0.5, 1.0),
            BLACK,
        );
        for y in lo.y as i32..hi.y as i32 {
            let t = 1.0 - (y as f32 - lo.y) / (hi.y - lo.y);
            let c = color(v0 + t * (v1 - v0));
            for x in lo.x as i32..hi.x as i32 {
                self.blend(x, y, c, 1.0);
            }
        }
        for (v, label) in ticks {
            let y = hi.y - (v - v0) / (v1 - v0) * (hi.y - lo.y);
            self.line_px(Vec2::new(hi.x, y), Vec2::new(hi.x + 5.0, y), 1.0, BLACK);
            self.text(
                Vec2::new(hi.x + 8.0, y),
                label,
                13.0,
                Vec2::new(0.0, 0.5),
                BLACK,
            );
        }
    }

    pub fn save(&self, name: &str) {
        let mut img = image::RgbImage::new(self.w, self.h);
        for (i, p) in self.px.iter().enumerate() {
            img.put_pixel(i as u32 % self.w, i as u32 / self.w, image::Rgb(*p));
        }
        let path = format!("docs/figures/{name}.png");
        img.save(&path).expect("write figure");
        println!("wrote {path}");
    }
}

/// A tick label: as few decimals as the value needs (up to 2).
fn tick(v: f32) -> String {
    let s = format!("{v:.2}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}
