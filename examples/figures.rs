//! Draws the figures of `docs/theory.md` from `ffd_core` itself, so the pictures cannot
//! drift from the code: `cargo run --example figures` writes `docs/figures/*.png`.

use bevy::math::{UVec3, Vec2, Vec3};
use ffd_core::{AxisBasis, Frame, Lattice};

/// A white RGB canvas with a plot area mapping `lo..hi` to pixels.
struct Canvas {
    w: u32,
    h: u32,
    px: Vec<[u8; 3]>,
    lo: Vec2,
    hi: Vec2,
}

const PALETTE: [[u8; 3]; 8] = [
    [214, 39, 40],
    [31, 119, 180],
    [44, 160, 44],
    [148, 103, 189],
    [255, 127, 14],
    [140, 86, 75],
    [227, 119, 194],
    [23, 190, 207],
];

impl Canvas {
    fn new(w: u32, h: u32, lo: Vec2, hi: Vec2) -> Self {
        Self {
            w,
            h,
            px: vec![[255; 3]; (w * h) as usize],
            lo,
            hi,
        }
    }

    /// Plot coordinates to pixels (y up), with a margin.
    fn to_px(&self, p: Vec2) -> Vec2 {
        let m = 30.0;
        let t = (p - self.lo) / (self.hi - self.lo);
        Vec2::new(
            m + t.x * (self.w as f32 - 2.0 * m),
            self.h as f32 - m - t.y * (self.h as f32 - 2.0 * m),
        )
    }

    fn dot(&mut self, c: Vec2, r: f32, color: [u8; 3]) {
        let (x0, x1) = ((c.x - r).floor() as i32, (c.x + r).ceil() as i32);
        let (y0, y1) = ((c.y - r).floor() as i32, (c.y + r).ceil() as i32);
        for y in y0..=y1 {
            for x in x0..=x1 {
                if x < 0 || y < 0 || x >= self.w as i32 || y >= self.h as i32 {
                    continue;
                }
                let d = (Vec2::new(x as f32, y as f32) - c).length();
                // Soft edge: blend by coverage.
                let a = (r + 0.5 - d).clamp(0.0, 1.0);
                if a > 0.0 {
                    let p = &mut self.px[(y as u32 * self.w + x as u32) as usize];
                    for k in 0..3 {
                        p[k] = (p[k] as f32 * (1.0 - a) + color[k] as f32 * a) as u8;
                    }
                }
            }
        }
    }

    fn line(&mut self, a: Vec2, b: Vec2, width: f32, color: [u8; 3]) {
        let (pa, pb) = (self.to_px(a), self.to_px(b));
        let steps = ((pb - pa).length() * 2.0).ceil().max(1.0) as usize;
        for i in 0..=steps {
            self.dot(pa.lerp(pb, i as f32 / steps as f32), width * 0.5, color);
        }
    }

    fn polyline(&mut self, pts: &[Vec2], width: f32, color: [u8; 3]) {
        for w in pts.windows(2) {
            self.line(w[0], w[1], width, color);
        }
    }

    fn axes(&mut self) {
        let (lo, hi) = (self.lo, self.hi);
        let grey = [170, 170, 170];
        self.line(Vec2::new(lo.x, 0.0), Vec2::new(hi.x, 0.0), 1.0, grey);
        self.line(Vec2::new(0.0, lo.y), Vec2::new(0.0, hi.y), 1.0, grey);
        self.line(
            Vec2::new(lo.x, 1.0),
            Vec2::new(hi.x, 1.0),
            1.0,
            [225, 225, 225],
        );
        self.line(
            Vec2::new(1.0, lo.y),
            Vec2::new(1.0, hi.y),
            1.0,
            [225, 225, 225],
        );
    }

    fn save(&self, name: &str) {
        let mut img = image::RgbImage::new(self.w, self.h);
        for (i, p) in self.px.iter().enumerate() {
            img.put_pixel(i as u32 % self.w, i as u32 / self.w, image::Rgb(*p));
        }
        let path = format!("docs/figures/{name}.png");
        img.save(&path).expect("write figure");
        println!("wrote {path}");
    }
}

/// Every basis function of one axis, sampled on [0, 1].
fn plot_basis(name: &str, basis: AxisBasis, divisions: u32) {
    let mut c = Canvas::new(640, 320, Vec2::new(0.0, 0.0), Vec2::new(1.0, 1.05));
    c.axes();
    let n = divisions as usize + 1;
    let samples: Vec<(f32, Vec<f32>)> = (0..=400)
        .map(|k| {
            let s = k as f32 / 400.0;
            let mut v = vec![0.0; n];
            basis.evaluate(divisions, s, &mut v, None);
            (s, v)
        })
        .collect();
    for i in 0..n {
        let pts: Vec<Vec2> = samples.iter().map(|(s, v)| Vec2::new(*s, v[i])).collect();
        c.polyline(&pts, 2.5, PALETTE[i % PALETTE.len()]);
    }
    // Knots (B-splines) or control parameters i/l (Bernstein) along the bottom.
    for i in 0..n {
        let x = basis.rest_parameter(divisions, i as u32);
        c.dot(c.to_px(Vec2::new(x, 0.0)), 4.0, [0, 0, 0]);
    }
    c.save(name);
}

/// The slice u = ½ of a 4 × 4 × 2 lattice with one interior point pulled, drawn as the
/// image of a fine grid, with the control net.
fn deformed_grid(name: &str, lattice: &Lattice) {
    let f = lattice.frame();
    let mut c = Canvas::new(480, 480, Vec2::splat(-0.25), Vec2::splat(1.25));
    let to2 = |p: Vec3| Vec2::new(p.x, p.y);
    let lines = 20;
    for k in 0..=lines {
        let a = k as f32 / lines as f32;
        let row: Vec<Vec2> = (0..=100)
            .map(|i| to2(lattice.deform_point(f.world(Vec3::new(i as f32 / 100.0, a, 0.5)))))
            .collect();
        let col: Vec<Vec2> = (0..=100)
            .map(|i| to2(lattice.deform_point(f.world(Vec3::new(a, i as f32 / 100.0, 0.5)))))
            .collect();
        c.polyline(&row, 1.5, [31, 119, 180]);
        c.polyline(&col, 1.5, [31, 119, 180]);
    }
    let d = lattice.point_dims();
    for i in 0..d.x {
        for j in 0..d.y {
            let p = to2(lattice.point(UVec3::new(i, j, 0)));
            if i + 1 < d.x {
                c.line(
                    p,
                    to2(lattice.point(UVec3::new(i + 1, j, 0))),
                    1.0,
                    [120, 120, 120],
                );
            }
            if j + 1 < d.y {
                c.line(
                    p,
                    to2(lattice.point(UVec3::new(i, j + 1, 0))),
                    1.0,
                    [120, 120, 120],
                );
            }
            c.dot(c.to_px(p), 5.0, [214, 39, 40]);
        }
    }
    c.save(name);
}

/// det(J) over the slice u = ½: blue below 1 (compressed), red above (expanded).
fn det_heat_map(name: &str, lattice: &Lattice) {
    let f = lattice.frame();
    let mut c = Canvas::new(480, 480, Vec2::splat(0.0), Vec2::splat(1.0));
    let n = 240;
    for y in 0..n {
        for x in 0..n {
            let stu = Vec3::new(
                (x as f32 + 0.5) / n as f32,
                (y as f32 + 0.5) / n as f32,
                0.5,
            );
            let det = lattice.jacobian(f.world(stu)).determinant();
            // log2 scale: det ≤ 0.59 → full blue, ≥ 1.68 → full red, 1 → white.
            let t = (det.max(1e-6).log2() / 0.75).clamp(-1.0, 1.0);
            let color = if t < 0.0 {
                [(255.0 * (1.0 + t)) as u8, (255.0 * (1.0 + t)) as u8, 255]
            } else {
                [255, (255.0 * (1.0 - t)) as u8, (255.0 * (1.0 - t)) as u8]
            };
            let p = c.to_px(Vec2::new(stu.x, stu.y));
            c.dot(p, 1.2, color);
        }
    }
    c.save(name);
}

/// The shared example deformation: a 4 × 4 × 2 lattice on the unit square, one interior
/// control point (2, 1) pulled up and right.
pub fn example_lattice(bases: [AxisBasis; 3], weight: Option<f32>) -> Lattice {
    let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
    let mut l = Lattice::with_bases(f, UVec3::new(3, 3, 1), bases).unwrap();
    for k in 0..2 {
        let ijk = UVec3::new(2, 1, k);
        l.set_point(ijk, l.point(ijk) + Vec3::new(0.25, 0.35, 0.0));
        if let Some(w) = weight {
            l.set_weight(ijk, w).unwrap();
        }
    }
    l
}

fn main() {
    std::fs::create_dir_all("docs/figures").expect("docs/figures");
    plot_basis("bernstein_basis_3", AxisBasis::Bernstein, 3);
    plot_basis("bernstein_basis_6", AxisBasis::Bernstein, 6);
    plot_basis("bspline_basis_cubic_7", AxisBasis::CUBIC_BSPLINE, 7);
    let bern = [AxisBasis::Bernstein; 3];
    let quad = [
        AxisBasis::BSpline { degree: 2 },
        AxisBasis::BSpline { degree: 2 },
        AxisBasis::Bernstein,
    ];
    deformed_grid("grid_bernstein", &example_lattice(bern, None));
    deformed_grid("grid_bspline", &example_lattice(quad, None));
    deformed_grid("grid_nurbs", &example_lattice(bern, Some(4.0)));
    det_heat_map("det_bernstein", &example_lattice(bern, None));
}
