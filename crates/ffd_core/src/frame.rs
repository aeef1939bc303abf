//! The lattice frame, eq. (1) of Sederberg & Parry: X = X0 + sS + tT + uU.

use glam::{Mat3, Vec3};

use crate::FfdError;

/// A parallelepiped X0 + sS + tT + uU with s, t, u in [0, 1] (eq. 1).
///
/// S, T and U may be any three independent vectors: the lattice need not be an
/// axis-aligned box. [`Frame::local`] inverts eq. (1) with the paper's cross-product
/// formulas.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    origin: Vec3,
    axes: Mat3,
    /// Rows are (T×U)/((T×U)·S), (U×S)/((U×S)·T), (S×T)/((S×T)·U): the gradients of s, t, u.
    inverse: Mat3,
}

/// Frames whose volume is below this fraction of |S||T||U| are refused as degenerate.
const MIN_RELATIVE_VOLUME: f32 = 1e-6;

impl Frame {
    /// A frame with origin X0 and edge vectors S, T, U.
    ///
    /// Fails when the axes are zero-length, (nearly) coplanar, or not finite.
    ///
    /// # Errors
    /// [`FfdError::NonFiniteFrame`] for a NaN or infinite origin or axis, and
    /// [`FfdError::DegenerateFrame`] (with the signed volume) for axes that are zero-length or
    /// (nearly) coplanar.
    pub fn new(origin: Vec3, s: Vec3, t: Vec3, u: Vec3) -> Result<Self, FfdError> {
        if !(origin.is_finite() && s.is_finite() && t.is_finite() && u.is_finite()) {
            return Err(FfdError::NonFiniteFrame);
        }
        let txu = t.cross(u);
        let volume = txu.dot(s);
        let scale = s.length() * t.length() * u.length();
        if !(volume.abs() > MIN_RELATIVE_VOLUME * scale && scale > 0.0 && volume.is_normal()) {
            return Err(FfdError::DegenerateFrame { volume });
        }
        // Eq. (1) inverted: s = (T×U)·(X−X0) / ((T×U)·S), and cyclically for t and u.
        // All three denominators equal the same triple product.
        let inverse =
            Mat3::from_cols(txu / volume, u.cross(s) / volume, s.cross(t) / volume).transpose();
        Ok(Self {
            origin,
            axes: Mat3::from_cols(s, t, u),
            inverse,
        })
    }

    /// The axis-aligned box from `min` to `max`.
    ///
    /// # Errors
    /// As [`Frame::new`]: a flat box (an extent of zero) is degenerate.
    pub fn from_aabb(min: Vec3, max: Vec3) -> Result<Self, FfdError> {
        let d = max - min;
        Self::new(min, Vec3::X * d.x, Vec3::Y * d.y, Vec3::Z * d.z)
    }

    /// The box from `min` to `max`, grown on every side by `padding` times its largest
    /// extent (and by at least a tiny absolute amount), so that flat or degenerate boxes,
    /// such as the bounds of a plane mesh, still give a valid frame.
    ///
    /// # Errors
    /// [`FfdError::NonFiniteFrame`] for a non-finite corner or padding.
    pub fn from_aabb_padded(min: Vec3, max: Vec3, padding: f32) -> Result<Self, FfdError> {
        if !(min.is_finite() && max.is_finite() && padding.is_finite()) {
            return Err(FfdError::NonFiniteFrame);
        }
        let (lo, hi) = (min.min(max), min.max(max));
        let largest = (hi - lo).max_element();
        // The absolute floor keeps a single point (all extents zero) valid too.
        let pad = (largest * padding.max(0.0)).max(1e-4 * largest.max(1.0));
        let mut lo = lo - Vec3::splat(pad);
        let mut hi = hi + Vec3::splat(pad);
        // A flat axis gets at least the padding on each side, so its extent is never
        // more than ~1e6 times smaller than the largest one.
        for a in 0..3 {
            if hi[a] - lo[a] < 2.0 * pad {
                let c = 0.5 * (hi[a] + lo[a]);
                lo[a] = c - pad;
                hi[a] = c + pad;
            }
        }
        Self::from_aabb(lo, hi)
    }

    /// X0, the corner where s = t = u = 0.
    #[inline]
    pub fn origin(&self) -> Vec3 {
        self.origin
    }

    /// The edge vectors S, T, U as the columns of a matrix.
    #[inline]
    pub fn axes(&self) -> Mat3 {
        self.axes
    }

    /// The gradients of s, t and u with respect to X, as the rows of a matrix
    /// (the inverse of [`Frame::axes`]).
    #[inline]
    pub fn inverse_axes(&self) -> Mat3 {
        self.inverse
    }

    /// Local coordinates (s, t, u) of a world point: eq. (1) solved for s, t, u.
    #[inline]
    pub fn local(&self, x: Vec3) -> Vec3 {
        self.inverse * (x - self.origin)
    }

    /// The world point at local coordinates (s, t, u): eq. (1), X = X0 + sS + tT + uU.
    #[inline]
    pub fn world(&self, stu: Vec3) -> Vec3 {
        self.origin + self.axes * stu
    }

    /// Signed volume (T×U)·S of the parallelepiped.
    #[inline]
    pub fn volume(&self) -> f32 {
        self.axes.determinant()
    }

    /// How far local coordinates may leave [0, 1] and still count as inside the box, so
    /// that points on faces, edges and corners are inside despite rounding: 10⁻⁵, plus the
    /// f32 rounding of eq. (1) inverted for a point of this box, which grows with the
    /// distance from the world origin and shrinks with the box's size.
    pub fn inside_tolerance(&self) -> f32 {
        let span = 2.0 * self.origin.abs().element_sum()
            + self.axes.x_axis.abs().element_sum()
            + self.axes.y_axis.abs().element_sum()
            + self.axes.z_axis.abs().element_sum();
        let inv = self.inverse;
        // ‖A⁻¹‖∞, the largest row sum: how much a world error grows in (s, t, u).
        let norm = (0..3)
            .map(|r| inv.x_axis[r].abs() + inv.y_axis[r].abs() + inv.z_axis[r].abs())
            .fold(0.0, f32::max);
        1e-5 + 4.0 * f32::EPSILON * span * norm
    }

    /// The length of the longest diagonal-ish measure |S| + |T| + |U|, a size scale for
    /// tolerances.
    #[inline]
    pub fn size(&self) -> f32 {
        self.axes.x_axis.length() + self.axes.y_axis.length() + self.axes.z_axis.length()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_inverts_world() {
        let f = Frame::new(
            Vec3::new(1.0, -2.0, 0.5),
            Vec3::new(2.0, 0.3, 0.0),
            Vec3::new(-0.4, 1.5, 0.2),
            Vec3::new(0.1, 0.2, 3.0),
        )
        .unwrap();
        let stu = Vec3::new(0.25, 0.5, 0.75);
        assert!((f.local(f.world(stu)) - stu).abs().max_element() < 1e-6);
        // Eq. (1)'s values, worked by hand: X = X0 + sS + tT + uU.
        let x = Vec3::new(
            1.0 + 0.5 - 0.2 + 0.075,
            -2.0 + 0.075 + 0.75 + 0.15,
            0.5 + 0.1 + 2.25,
        );
        assert!(f.world(stu).abs_diff_eq(x, 1e-6), "{}", f.world(stu));
        // And back by the paper's cross products: s = (T×U)·(X−X0) / ((T×U)·S), …
        let (s, t, u) = (f.axes().x_axis, f.axes().y_axis, f.axes().z_axis);
        let d = Vec3::new(0.4, -0.3, 1.2);
        let want = Vec3::new(
            t.cross(u).dot(d) / t.cross(u).dot(s),
            s.cross(u).dot(d) / s.cross(u).dot(t),
            s.cross(t).dot(d) / s.cross(t).dot(u),
        );
        assert!(f.local(f.origin() + d).abs_diff_eq(want, 1e-6));
    }

    #[test]
    fn flat_box_is_refused_and_padding_fixes_it() {
        let min = Vec3::new(-1.0, 0.0, -1.0);
        let max = Vec3::new(1.0, 0.0, 1.0);
        assert!(matches!(
            Frame::from_aabb(min, max),
            Err(FfdError::DegenerateFrame { .. })
        ));
        let f = Frame::from_aabb_padded(min, max, 0.01).unwrap();
        assert!(f.axes().y_axis.y > 0.0);
        let p = Frame::from_aabb_padded(Vec3::ONE, Vec3::ONE, 0.0).unwrap();
        assert!(p.volume() > 0.0);
    }

    #[test]
    fn coplanar_and_nan_axes_are_refused() {
        let r = Frame::new(Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::X + Vec3::Y);
        assert!(matches!(r, Err(FfdError::DegenerateFrame { .. })));
        let r = Frame::new(Vec3::NAN, Vec3::X, Vec3::Y, Vec3::Z);
        assert_eq!(r, Err(FfdError::NonFiniteFrame));
    }
}
