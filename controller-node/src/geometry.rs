//! Points and plane homographies with their coordinate frame in the type.
//!
//! Two frames exist: [`Pixel`] (image coordinates, `u` right, `v` down) and
//! [`Rectified`] (the floor seen from above up to a similarity: `x`, `y` with
//! `y` 90 degrees counter-clockwise of `x`). A [`Homography<From, To>`] maps
//! one frame to another, so the compiler rejects applying a pixel-to-floor map
//! to a floor point.

use std::marker::PhantomData;

use nalgebra::{Matrix3, Vector3};
pub use protocol::PixelPoint;

/// A point in a rectified image: the floor seen from above up to a
/// similarity, in the units of the landmark layout (metres when its size is
/// known). Counter-clockwise angles here are counter-clockwise on the floor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RectifiedPoint {
    /// First coordinate.
    pub x: f64,
    /// Second coordinate, 90 degrees counter-clockwise of `x`.
    pub y: f64,
}

impl RectifiedPoint {
    /// A rectified point from its coordinates.
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// Euclidean distance to `other`.
    pub fn distance(&self, other: RectifiedPoint) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }

    /// True when both coordinates are finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }
}

/// A coordinate frame of the image plane or the floor.
pub trait Frame {
    /// The point type of this frame.
    type Point: Copy;
    /// The point's two coordinates.
    fn xy(p: Self::Point) -> (f64, f64);
    /// A point from two coordinates.
    fn point(x: f64, y: f64) -> Self::Point;
}

/// The image frame, pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pixel;
/// The rectified floor frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rectified;

impl Frame for Pixel {
    type Point = PixelPoint;
    fn xy(p: PixelPoint) -> (f64, f64) {
        (p.u, p.v)
    }
    fn point(x: f64, y: f64) -> PixelPoint {
        PixelPoint::new(x, y)
    }
}

impl Frame for Rectified {
    type Point = RectifiedPoint;
    fn xy(p: RectifiedPoint) -> (f64, f64) {
        (p.x, p.y)
    }
    fn point(x: f64, y: f64) -> RectifiedPoint {
        RectifiedPoint::new(x, y)
    }
}

/// A projective map of the plane from frame `F` to frame `T`, as a 3x3 matrix
/// acting on homogeneous column vectors `(x, y, 1)`.
#[derive(Debug)]
pub struct Homography<F: Frame, T: Frame> {
    matrix: Matrix3<f64>,
    frames: PhantomData<fn(F) -> T>,
}

impl<F: Frame, T: Frame> Clone for Homography<F, T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<F: Frame, T: Frame> Copy for Homography<F, T> {}

impl<F: Frame, T: Frame> PartialEq for Homography<F, T> {
    fn eq(&self, other: &Self) -> bool {
        self.matrix == other.matrix
    }
}

impl<F: Frame, T: Frame> Homography<F, T> {
    /// Wraps a matrix. It is the caller's promise that it maps `F` to `T`.
    pub fn from_matrix(matrix: Matrix3<f64>) -> Self {
        Self {
            matrix,
            frames: PhantomData,
        }
    }

    /// The matrix (defined up to scale).
    pub fn matrix(&self) -> Matrix3<f64> {
        self.matrix
    }

    /// Maps a point. `None` when the point maps to infinity (it lies on the
    /// line that this map sends to infinity) or the result is not finite.
    pub fn apply(&self, p: F::Point) -> Option<T::Point> {
        let (x, y) = F::xy(p);
        let m = &self.matrix;
        let w = m[(2, 0)] * x + m[(2, 1)] * y + m[(2, 2)];
        if w == 0.0 {
            return None;
        }
        let tx = (m[(0, 0)] * x + m[(0, 1)] * y + m[(0, 2)]) / w;
        let ty = (m[(1, 0)] * x + m[(1, 1)] * y + m[(1, 2)]) / w;
        (tx.is_finite() && ty.is_finite()).then(|| T::point(tx, ty))
    }

    /// The homogeneous scale `w` that the third row gives `p`; its sign tells
    /// on which side of the map's vanishing line `p` lies.
    pub fn homogeneous_w(&self, p: F::Point) -> f64 {
        let (x, y) = F::xy(p);
        let m = &self.matrix;
        m[(2, 0)] * x + m[(2, 1)] * y + m[(2, 2)]
    }

    /// The inverse map, or `None` when the matrix is singular.
    pub fn inverse(&self) -> Option<Homography<T, F>> {
        self.matrix.try_inverse().map(Homography::from_matrix)
    }

    /// `other` after `self`: maps `F` to `U`.
    pub fn then<U: Frame>(&self, other: &Homography<T, U>) -> Homography<F, U> {
        Homography::from_matrix(other.matrix * self.matrix)
    }
}

/// Homogeneous line through two points `(x, y)`.
pub(crate) fn line_through(a: (f64, f64), b: (f64, f64)) -> Vector3<f64> {
    Vector3::new(a.0, a.1, 1.0).cross(&Vector3::new(b.0, b.1, 1.0))
}

/// The robots' homography in the constrained form of eq. (7)-(8), (11):
///
/// ```text
/// H = [ h11  h12  h13 ]
///     [-h12  h11  h23 ]
///     [  0    0    1  ]
/// ```
///
/// a similarity of the rectified plane (rotation by `-theta`, scale `s`,
/// translation), mapping current rectified points to target rectified points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimilarityHomography {
    /// Entry (1,1), also (2,2).
    pub h11: f64,
    /// Entry (1,2), minus entry (2,1).
    pub h12: f64,
    /// Translation, first row.
    pub h13: f64,
    /// Translation, second row.
    pub h23: f64,
}

impl SimilarityHomography {
    /// The identity.
    pub const IDENTITY: Self = Self {
        h11: 1.0,
        h12: 0.0,
        h13: 0.0,
        h23: 0.0,
    };

    /// `s = sqrt(h11^2 + h12^2)`, the square root of the 2x2 block's determinant.
    pub fn scale(&self) -> f64 {
        self.h11.hypot(self.h12)
    }

    /// `theta = atan2(h12, h11)`, radians.
    pub fn rotation(&self) -> f64 {
        self.h12.atan2(self.h11)
    }

    /// Maps a current rectified point to the target image.
    pub fn apply(&self, p: RectifiedPoint) -> RectifiedPoint {
        RectifiedPoint::new(
            self.h11 * p.x + self.h12 * p.y + self.h13,
            -self.h12 * p.x + self.h11 * p.y + self.h23,
        )
    }

    /// The full 3x3 matrix, rows first.
    pub fn rows(&self) -> [[f64; 3]; 3] {
        [
            [self.h11, self.h12, self.h13],
            [-self.h12, self.h11, self.h23],
            [0.0, 0.0, 1.0],
        ]
    }
}

/// Wraps an angle to `(-pi, pi]`.
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let r = a.rem_euclid(TAU); // [0, 2pi)
    if r > PI {
        r - TAU
    } else {
        r
    }
}

/// The paper's angle of a direction `(dx, dy)`: measured from the `+y` axis,
/// positive counter-clockwise, `atan2(-dx, dy)`.
pub fn direction_angle(dx: f64, dy: f64) -> f64 {
    (-dx).atan2(dy)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_angle_range() {
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-15);
        assert!((wrap_angle(-5.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert_eq!(wrap_angle(0.25), 0.25);
    }

    #[test]
    fn direction_angle_convention() {
        assert_eq!(direction_angle(0.0, 1.0), 0.0);
        assert!((direction_angle(-1.0, 0.0) - PI / 2.0).abs() < 1e-15);
        assert!((direction_angle(1.0, 0.0) + PI / 2.0).abs() < 1e-15);
    }

    #[test]
    fn similarity_scale_and_rotation() {
        let th: f64 = 0.7;
        let s = 2.5;
        let h = SimilarityHomography {
            h11: s * th.cos(),
            h12: s * th.sin(),
            h13: 1.0,
            h23: -2.0,
        };
        assert!((h.scale() - s).abs() < 1e-12);
        assert!((h.rotation() - th).abs() < 1e-12);
        let p = h.apply(RectifiedPoint::new(1.0, 0.0));
        assert!((p.x - (s * th.cos() + 1.0)).abs() < 1e-12);
        assert!((p.y - (-s * th.sin() - 2.0)).abs() < 1e-12);
    }

    #[test]
    fn homography_inverse_round_trip() {
        let m = Matrix3::new(1.2, 0.1, 3.0, -0.2, 0.9, 1.0, 0.001, 0.002, 1.0);
        let h: Homography<Pixel, Rectified> = Homography::from_matrix(m);
        let inv = h.inverse().expect("invertible");
        let p = PixelPoint::new(120.0, 45.0);
        let back = inv.apply(h.apply(p).expect("finite")).expect("finite");
        assert!((back.u - p.u).abs() < 1e-9 && (back.v - p.v).abs() < 1e-9);
    }
}
