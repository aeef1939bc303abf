//! The conics figure: rational quadratic Bézier arcs on one control polygon with end
//! weights 1 and the middle weight w (ellipse, parabola, hyperbola), extended past the
//! polygon's ends (t outside [0, 1]) so that each conic's shape shows.

use ffd_figures::canvas::{BLACK, Canvas, GREY, Rgb};
use ffd_figures::scenes::{CONIC_POLYGON, CONIC_WEIGHTS, conic_point};
use glam::Vec2;

const COLORS: [Rgb; 3] = [[31, 119, 180], [44, 160, 44], [214, 39, 40]];

/// Draws the three arcs (solid for t in [0, 1], dashed beyond) and the polygon.
pub fn plot_conics(name: &str) {
    let (lo, hi) = (Vec2::new(-0.5, -1.1), Vec2::new(1.5, 1.2));
    let mut c = Canvas::new(620, 400, lo, hi)
        .with_right_margin(200.0)
        .with_equal_aspect();
    let ticks = [-0.5, 0.0, 0.5, 1.0, 1.5];
    c.grid(&ticks, &[-1.0, -0.5, 0.0, 0.5, 1.0]);
    let inside_plot = |q: Vec2| q.is_finite() && q.cmpge(lo).all() && q.cmple(hi).all();
    let p = CONIC_POLYGON;
    c.polyline(&p, 1.5, GREY);
    let mut legend = Vec::new();
    for (w, color) in CONIC_WEIGHTS.into_iter().zip(COLORS) {
        let inside: Vec<Vec2> = (0..=200)
            .map(|k| conic_point(p, w, k as f32 / 200.0))
            .collect();
        c.polyline(&inside, 2.5, color);
        // Beyond the ends, within the plot (a hyperbola's branch runs off to infinity
        // where the denominator vanishes; the ellipse closes).
        for side in [-1.0f32, 1.0] {
            let mut prev = None;
            for k in 0..=400 {
                // t out to about ±1000 (the tangent of an angle towards π/2): far enough
                // for the ellipse to close.
                let far = (k as f32 / 400.0 * (std::f32::consts::FRAC_PI_2 - 1e-3)).tan();
                let t = if side < 0.0 { -far } else { 1.0 + far };
                let q = conic_point(p, w, t);
                let visible = inside_plot(q);
                if let (Some(a), true) = (prev, visible) {
                    c.dashed(a, q, 1.0, color);
                }
                prev = visible.then_some(q);
            }
        }
        let kind = if w < 1.0 {
            "ellipse"
        } else if w == 1.0 {
            "parabola"
        } else {
            "hyperbola"
        };
        legend.push((format!("w = {w}: {kind}"), color));
    }
    for q in p {
        c.ring(q, 5.0, BLACK);
    }
    c.axes(
        &ticks,
        &[-1.0, -0.5, 0.0, 0.5, 1.0],
        "x",
        "y",
        "Rational quadratic, weights (1, w, 1)",
    );
    legend.push(("control polygon".into(), GREY));
    // (A legend's anchor is its top-right corner.)
    let at = c.beside(Vec2::new(196.0, 0.0));
    c.legend(at, &legend);
    c.save(name);
}
