//! The smooth falloff that fades a deformation out with distance: outside a lattice
//! ([`OutsidePolicy::Falloff`](crate::OutsidePolicy::Falloff)) and, in bevy_ffd, outside
//! a sphere or box mask.
//!
//! w(d) = 1 − smoothstep(x), smoothstep(x) = 3x² − 2x³, x = min(d / distance, 1):
//! w(0) = 1 and w'(0) = 0, so at the boundary the faded map equals the unfaded one in
//! value and in derivative; from d = distance on, w = 0 and w' = 0 as well, so the fade
//! is C¹ at both ends.

/// (w(d), dw/dd) for the falloff over `distance`.
///
/// A `distance` that is not positive (zero, negative, NaN) is a step: w = 1 at d = 0,
/// 0 beyond. An infinite one never fades (w = 1).
#[inline]
pub fn falloff(d: f32, distance: f32) -> (f32, f32) {
    if distance.is_nan() || distance <= 0.0 {
        return if d > 0.0 { (0.0, 0.0) } else { (1.0, 0.0) };
    }
    let x = d / distance;
    if x.is_nan() || x >= 1.0 {
        return (0.0, 0.0);
    }
    // 1 − (3x² − 2x³), and d/dd = −(6x − 6x²) / distance.
    let w = 1.0 - x * x * (3.0 - 2.0 * x);
    let dw = -6.0 * x * (1.0 - x) / distance;
    (w, dw)
}

#[cfg(test)]
mod tests {
    use super::falloff;

    #[test]
    fn ends_and_middle() {
        assert_eq!(falloff(0.0, 2.0), (1.0, 0.0));
        // x = ½: 1 − (¾ − ¼) = ½, slope −6·¼ / 2 = −¾.
        assert_eq!(falloff(1.0, 2.0), (0.5, -0.75));
        assert_eq!(falloff(2.0, 2.0), (0.0, 0.0));
        assert_eq!(falloff(5.0, 2.0), (0.0, 0.0));
        assert_eq!(falloff(0.0, 0.0), (1.0, 0.0));
        assert_eq!(falloff(0.1, 0.0), (0.0, 0.0));
        assert_eq!(falloff(0.1, f32::NAN), (0.0, 0.0));
        assert_eq!(falloff(1e30, f32::INFINITY), (1.0, 0.0));
    }

    #[test]
    fn slope_is_the_derivative() {
        for i in 1..20 {
            let d = i as f64 * 0.1;
            let h = 1e-3;
            let w = |d: f64| falloff(d as f32, 2.0).0 as f64;
            let fd = (w(d + h) - w(d - h)) / (2.0 * h);
            assert!((fd - falloff(d as f32, 2.0).1 as f64).abs() < 1e-4, "{d}");
        }
    }
}
