//! Rectification: the map from an image to the floor seen from above, up to a
//! similarity (paper section III-B; Hartley and Zisserman, section 2.7).
//!
//! Two routes are implemented and tested against each other:
//!
//! * the stratified method, [`stratified`]: the imaged line at infinity from
//!   imaged parallel line pairs (affine step), then the metric upgrade from
//!   imaged orthogonal line pairs, then the common scale from one reference
//!   length;
//! * the everyday four-landmark case, [`rectify_rectangle`]: four floor
//!   markers at the corners of a rectangle of known aspect ratio, either by
//!   the stratified method on the rectangle's sides (and, for the metric step,
//!   the diagonals of a square drawn inside it) or by the 4-point homography
//!   onto the canonical rectangle.
//!
//! Both end in the same canonical floor frame: the first reference point at
//! the origin, the reference segment along `+x` with its known length, and
//! `+y` 90 degrees counter-clockwise of `+x` *as seen from above*. The last
//! condition is the orientation sign of the paper: it comes from points
//! declared counter-clockwise on the floor, never from a constant, so a
//! mirrored image rectifies to the same frame as a normal one.
//!
//! Degenerate views: ALGORITHM.md suggests rejecting a vanishing line that
//! crosses the image. A 4 mm lens tilted 60 degrees (a pose this module must
//! handle) does see the horizon, so instead the line is rejected when it
//! passes between the landmarks (they cannot all be on the floor), the
//! homogeneous coordinates are centred on the landmarks (so the line never
//! passes near the origin), and points beyond the line are refused one by
//! one ([`Rectification::rectify`] returns `None`).

use nalgebra::{Matrix3, OMatrix, Vector3, U3};
use protocol::{ImageSize, LandmarkId, LandmarkObservation, PixelPoint};

use crate::error::LandmarkProblem;
use crate::geometry::{line_through, Homography, Pixel, Rectified, RectifiedPoint};

/// Relative size below which a cross product counts as zero (collinear points).
const COLLINEAR_TOLERANCE: f64 = 1e-9;

/// A segment between two image points; it stands for the line through them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// First end.
    pub a: PixelPoint,
    /// Second end.
    pub b: PixelPoint,
}

impl Segment {
    /// The segment from `a` to `b`.
    pub const fn new(a: PixelPoint, b: PixelPoint) -> Self {
        Self { a, b }
    }
}

/// Whether an image shows the floor as seen from above or its mirror image:
/// the paper's orientation sign `sigma`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Orientation {
    /// Counter-clockwise on the floor appears counter-clockwise on screen
    /// (`v` drawn downwards): a camera looking down. `sigma = +1`.
    Direct,
    /// The image is mirrored (a mirror, a flipped video feed). `sigma = -1`.
    Mirrored,
}

impl Orientation {
    /// `+1` for [`Orientation::Direct`], `-1` for [`Orientation::Mirrored`].
    pub fn sigma(self) -> f64 {
        match self {
            Orientation::Direct => 1.0,
            Orientation::Mirrored => -1.0,
        }
    }
}

/// The rectification of one image: pixel points to the canonical floor frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rectification {
    to_floor: Homography<Pixel, Rectified>,
    to_image: Homography<Rectified, Pixel>,
    orientation: Orientation,
}

impl Rectification {
    /// Wraps a pixel-to-floor map, scaled so that `w = 1` at `floor_point`
    /// (a landmark): floor points then have `w > 0` and points beyond the
    /// vanishing line `w < 0`.
    fn from_map(
        to_floor: Matrix3<f64>,
        orientation: Orientation,
        floor_point: PixelPoint,
    ) -> Result<Self, LandmarkProblem> {
        let w = Homography::<Pixel, Rectified>::from_matrix(to_floor).homogeneous_w(floor_point);
        if !(w != 0.0 && w.is_finite()) {
            return Err(LandmarkProblem::HorizonThroughLandmarks);
        }
        let to_floor = Homography::from_matrix(to_floor / w);
        let to_image = to_floor.inverse().ok_or(LandmarkProblem::Collinear)?;
        Ok(Self {
            to_floor,
            to_image,
            orientation,
        })
    }

    /// The identity-like rectification for a camera parallel to the floor
    /// ("no rectification"): rectified coordinates are pixels about the image
    /// centre with `y` flipped to point up the image, or not flipped for a
    /// mirrored image. Only valid for a camera parallel to the floor at a
    /// constant height; it must be chosen explicitly.
    pub fn parallel_camera(image_size: ImageSize, orientation: Orientation) -> Self {
        let c = image_size.centre();
        let flip = -orientation.sigma();
        let m = Matrix3::new(1.0, 0.0, -c.u, 0.0, flip, -flip * c.v, 0.0, 0.0, 1.0);
        let to_floor = Homography::from_matrix(m);
        let to_image = to_floor
            .inverse()
            .expect("a translation and a flip are invertible");
        Self {
            to_floor,
            to_image,
            orientation,
        }
    }

    /// Maps an image point to the floor frame; `None` on or beyond the
    /// floor's vanishing line.
    pub fn rectify(&self, p: PixelPoint) -> Option<RectifiedPoint> {
        // Points on the far side of the vanishing line are not on the floor.
        if self.to_floor.homogeneous_w(p) <= 0.0 {
            return None;
        }
        self.to_floor.apply(p)
    }

    /// Maps a floor point back into the image.
    pub fn to_pixel(&self, p: RectifiedPoint) -> Option<PixelPoint> {
        self.to_image.apply(p)
    }

    /// The pixel-to-floor homography.
    pub fn homography(&self) -> Homography<Pixel, Rectified> {
        self.to_floor
    }

    /// Whether the image is mirrored (the orientation sign).
    pub fn orientation(&self) -> Orientation {
        self.orientation
    }
}

/// The input of the stratified method, all in pixels.
#[derive(Debug, Clone, Copy)]
pub struct StratifiedInput<'a> {
    /// Two or more pairs of segments whose lines are parallel on the floor,
    /// with at least two different directions.
    pub parallel_pairs: &'a [[Segment; 2]],
    /// Two or more pairs of segments whose lines are orthogonal on the floor.
    pub orthogonal_pairs: &'a [[Segment; 2]],
    /// The segment that fixes the common scale and the frame: its first end
    /// becomes the origin and it points along `+x`.
    pub reference: Segment,
    /// The reference segment's length on the floor (metres when known, else 1).
    pub reference_length: f64,
    /// Three floor points in counter-clockwise order seen from above.
    pub counter_clockwise: [PixelPoint; 3],
}

/// Hartley's normalization: centres on the points' centroid and scales their
/// RMS distance to sqrt(2), so that homogeneous coordinates are well
/// conditioned. The centroid of floor landmarks is on the floor, so the
/// vanishing line never passes near the new origin.
fn normalization(points: &[PixelPoint]) -> Result<Homography<Pixel, Pixel>, LandmarkProblem> {
    let n = points.len() as f64;
    let cu = points.iter().map(|p| p.u).sum::<f64>() / n;
    let cv = points.iter().map(|p| p.v).sum::<f64>() / n;
    let rms = (points
        .iter()
        .map(|p| (p.u - cu).powi(2) + (p.v - cv).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    if !(rms > 0.0 && rms.is_finite()) {
        return Err(LandmarkProblem::Collinear);
    }
    let s = rms / std::f64::consts::SQRT_2;
    let c = PixelPoint::new(cu, cv);
    Ok(Homography::from_matrix(Matrix3::new(
        1.0 / s,
        0.0,
        -c.u / s,
        0.0,
        1.0 / s,
        -c.v / s,
        0.0,
        0.0,
        1.0,
    )))
}

fn xy(p: PixelPoint) -> (f64, f64) {
    (p.u, p.v)
}

/// The unit null vector of the rows (least squares for more than two rows).
fn null_vector(rows: &[Vector3<f64>]) -> Option<Vector3<f64>> {
    let v = if rows.len() == 2 {
        rows[0].cross(&rows[1])
    } else {
        let m = OMatrix::<f64, nalgebra::Dyn, U3>::from_rows(
            &rows.iter().map(|r| r.transpose()).collect::<Vec<_>>(),
        );
        let svd = m.svd(false, true);
        let v_t = svd.v_t?;
        let (i, _) = svd.singular_values.argmin();
        v_t.row(i).transpose()
    };
    let n = v.norm();
    (n > 0.0 && n.is_finite()).then(|| v / n)
}

/// The imaged line at infinity (vanishing line) of the floor, in normalized
/// image coordinates, from imaged parallel line pairs: each pair meets at a
/// vanishing point, and the vanishing points lie on the line.
fn vanishing_line(
    pairs: &[[Segment; 2]],
    norm: &Homography<Pixel, Pixel>,
) -> Result<Vector3<f64>, LandmarkProblem> {
    if pairs.len() < 2 {
        return Err(LandmarkProblem::TooFewLinePairs {
            what: "parallel",
            needed: 2,
            given: pairs.len(),
        });
    }
    let mut points = Vec::with_capacity(pairs.len());
    for [s, t] in pairs {
        let n = |p| {
            norm.apply(p)
                .map(xy)
                .ok_or(LandmarkProblem::NoVanishingLine)
        };
        let l = line_through(n(s.a)?, n(s.b)?).normalize();
        let m = line_through(n(t.a)?, n(t.b)?).normalize();
        let v = l.cross(&m);
        if !(v.norm() > 0.0) {
            return Err(LandmarkProblem::NoVanishingLine);
        }
        points.push(v.normalize());
    }
    let line = null_vector(&points).ok_or(LandmarkProblem::NoVanishingLine)?;
    // Two vanishing points in one direction do not span a line.
    if points.len() == 2 && points[0].cross(&points[1]).norm() < COLLINEAR_TOLERANCE {
        return Err(LandmarkProblem::NoVanishingLine);
    }
    Ok(line)
}

/// Orients `l` (normalized coordinates) so that the floor points are on its
/// positive side, or fails when they are not all strictly on one side: the
/// vanishing line cannot pass between points of the floor.
fn floor_side(
    l: Vector3<f64>,
    points: &[PixelPoint],
    norm: &Homography<Pixel, Pixel>,
) -> Result<Vector3<f64>, LandmarkProblem> {
    // The new origin is the points' centroid: on the floor side.
    let l = if l.z < 0.0 { -l } else { l };
    let scale = l.norm();
    for p in points {
        let q = norm
            .apply(*p)
            .ok_or(LandmarkProblem::HorizonThroughLandmarks)?;
        if !(l.dot(&Vector3::new(q.u, q.v, 1.0)) > COLLINEAR_TOLERANCE * scale) {
            return Err(LandmarkProblem::HorizonThroughLandmarks);
        }
    }
    Ok(l)
}

/// Affine step: the map sending the vanishing line back to infinity, in
/// normalized coordinates; the image centre keeps a positive `w`.
fn affine_step(l: Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, l.x / l.z, l.y / l.z, 1.0)
}

/// Metric step: from orthogonal pairs (already affine-rectified, as
/// directions), the conic `S = K K^T` with `l^T S m = 0` for each pair; its
/// Cholesky factor `K` undone leaves a similarity (possibly a reflection).
fn metric_step(directions: &[[(f64, f64); 2]]) -> Result<Matrix3<f64>, LandmarkProblem> {
    if directions.len() < 2 {
        return Err(LandmarkProblem::TooFewLinePairs {
            what: "orthogonal",
            needed: 2,
            given: directions.len(),
        });
    }
    let rows: Vec<Vector3<f64>> = directions
        .iter()
        .map(|[d, e]| {
            let nd = d.0.hypot(d.1);
            let ne = e.0.hypot(e.1);
            // Line normals: perpendicular to the directions.
            let (l1, l2) = (-d.1 / nd, d.0 / nd);
            let (m1, m2) = (-e.1 / ne, e.0 / ne);
            Vector3::new(l1 * m1, l1 * m2 + l2 * m1, l2 * m2)
        })
        .collect();
    if rows.iter().any(|r| !r.iter().all(|x| x.is_finite())) {
        return Err(LandmarkProblem::Collinear);
    }
    let mut s = null_vector(&rows).ok_or(LandmarkProblem::InconsistentOrthogonality)?;
    if s.x < 0.0 {
        s = -s;
    }
    let (s11, s12, s22) = (s.x, s.y, s.z);
    let det = s11 * s22 - s12 * s12;
    if !(s11 > 0.0 && det > COLLINEAR_TOLERANCE * (s11 * s11 + s22 * s22)) {
        return Err(LandmarkProblem::InconsistentOrthogonality);
    }
    // S = L L^T, L = [[a, 0], [b, c]]; apply L^-1.
    let a = s11.sqrt();
    let b = s12 / a;
    let c = (s22 - b * b).sqrt();
    Ok(Matrix3::new(
        1.0 / a,
        0.0,
        0.0,
        -b / (a * c),
        1.0 / c,
        0.0,
        0.0,
        0.0,
        1.0,
    ))
}

/// Twice the signed area of the triangle `(a, b, c)`, counter-clockwise positive
/// in a right-handed `(x, y)` frame.
fn cross3(a: (f64, f64), b: (f64, f64), c: (f64, f64)) -> f64 {
    (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0)
}

/// Orientation of the image from three points counter-clockwise on the floor:
/// counter-clockwise on screen (`v` down) is clockwise in `(u, v)` taken as a
/// right-handed frame.
fn image_orientation(ccw: [PixelPoint; 3]) -> Result<Orientation, LandmarkProblem> {
    let z = cross3(xy(ccw[0]), xy(ccw[1]), xy(ccw[2]));
    let scale = (ccw[1].u - ccw[0].u).hypot(ccw[1].v - ccw[0].v)
        * (ccw[2].u - ccw[0].u).hypot(ccw[2].v - ccw[0].v);
    if !(z.abs() > COLLINEAR_TOLERANCE * scale) {
        return Err(LandmarkProblem::Collinear);
    }
    Ok(if z < 0.0 {
        Orientation::Direct
    } else {
        Orientation::Mirrored
    })
}

/// The similarity putting `a` at the origin and `b` on `+x` at distance `length`.
fn anchor(
    a: RectifiedPoint,
    b: RectifiedPoint,
    length: f64,
) -> Result<Matrix3<f64>, LandmarkProblem> {
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let len = dx.hypot(dy);
    if !(len > 0.0 && len.is_finite()) {
        return Err(LandmarkProblem::Collinear);
    }
    let (c, s) = (dx / len, dy / len);
    let k = length / len;
    Ok(Matrix3::new(
        k * c,
        k * s,
        -k * (c * a.x + s * a.y),
        -k * s,
        k * c,
        -k * (-s * a.x + c * a.y),
        0.0,
        0.0,
        1.0,
    ))
}

/// Mirrors (if needed so that the counter-clockwise points are counter-clockwise)
/// and anchors a map that is already a similarity of the floor.
fn finish(
    similarity: Matrix3<f64>,
    reference: Segment,
    reference_length: f64,
    ccw: [PixelPoint; 3],
) -> Result<Rectification, LandmarkProblem> {
    let orientation = image_orientation(ccw)?;
    let mut m = similarity;
    let map = |m: &Matrix3<f64>, p: PixelPoint| {
        Homography::<Pixel, Rectified>::from_matrix(*m)
            .apply(p)
            .ok_or(LandmarkProblem::HorizonThroughLandmarks)
    };
    let tri = [map(&m, ccw[0])?, map(&m, ccw[1])?, map(&m, ccw[2])?];
    let z = cross3(
        (tri[0].x, tri[0].y),
        (tri[1].x, tri[1].y),
        (tri[2].x, tri[2].y),
    );
    if z < 0.0 {
        m = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0) * m;
    }
    let a = map(&m, reference.a)?;
    let b = map(&m, reference.b)?;
    let m = anchor(a, b, reference_length)? * m;
    Rectification::from_map(m, orientation, reference.a)
}

/// The stratified rectification (paper section III-B): vanishing line from the
/// parallel pairs, metric upgrade from the orthogonal pairs, orientation from
/// the counter-clockwise points, scale and frame from the reference segment.
pub fn stratified(input: &StratifiedInput<'_>) -> Result<Rectification, LandmarkProblem> {
    if !(input.reference_length > 0.0 && input.reference_length.is_finite()) {
        return Err(LandmarkProblem::BadReferenceLength);
    }
    let mut all_points: Vec<PixelPoint> = Vec::new();
    for pair in input.parallel_pairs.iter().chain(input.orthogonal_pairs) {
        all_points.extend(pair.iter().flat_map(|s| [s.a, s.b]));
    }
    all_points.extend([input.reference.a, input.reference.b]);
    all_points.extend(input.counter_clockwise);
    let norm = normalization(&all_points)?;
    let l = vanishing_line(input.parallel_pairs, &norm)?;
    let l = floor_side(l, &all_points, &norm)?;
    let affine = affine_step(l) * norm.matrix();
    let to_affine = Homography::<Pixel, Pixel>::from_matrix(affine);
    let mut directions = Vec::with_capacity(input.orthogonal_pairs.len());
    for [s, t] in input.orthogonal_pairs {
        let dir = |seg: &Segment| -> Result<(f64, f64), LandmarkProblem> {
            let a = to_affine
                .apply(seg.a)
                .ok_or(LandmarkProblem::HorizonThroughLandmarks)?;
            let b = to_affine
                .apply(seg.b)
                .ok_or(LandmarkProblem::HorizonThroughLandmarks)?;
            Ok((b.u - a.u, b.v - a.v))
        };
        directions.push([dir(s)?, dir(t)?]);
    }
    let metric = metric_step(&directions)? * affine;
    finish(
        metric,
        input.reference,
        input.reference_length,
        input.counter_clockwise,
    )
}

/// Which route rectifies a four-landmark rectangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RectangleMethod {
    /// The 4-point homography onto the canonical rectangle (affine and metric
    /// in one step).
    #[default]
    FourPoint,
    /// The paper's stratified method on the rectangle's sides.
    Stratified,
}

/// Four floor landmarks at the corners of a rectangle, listed
/// counter-clockwise seen from above: `c0 -> c1` is the side of length
/// `width`, `c1 -> c2` the side of length `height`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RectangleLayout {
    /// Landmark ids at the corners, counter-clockwise seen from above.
    pub ids: [LandmarkId; 4],
    /// Length of side `c0 -> c1`: metres when the size is known, else 1.
    pub width: f64,
    /// Length of side `c1 -> c2`, in the same unit.
    pub height: f64,
}

impl RectangleLayout {
    /// A layout of unknown physical size: side `c0 -> c1` has length 1 and
    /// `aspect_ratio = |c0 c1| / |c1 c2|` (1 for a square).
    pub fn with_aspect_ratio(ids: [LandmarkId; 4], aspect_ratio: f64) -> Self {
        Self {
            ids,
            width: 1.0,
            height: 1.0 / aspect_ratio,
        }
    }

    /// The corners in the canonical floor frame.
    pub fn corners(&self) -> [RectifiedPoint; 4] {
        [
            RectifiedPoint::new(0.0, 0.0),
            RectifiedPoint::new(self.width, 0.0),
            RectifiedPoint::new(self.width, self.height),
            RectifiedPoint::new(0.0, self.height),
        ]
    }

    /// The four corners as `rect` puts them on the floor frame, each
    /// paired with its place on the landmark frame (`c0` at the origin,
    /// `x` toward `c1`, `y` toward `c3`); `None` when one is missing or
    /// off the floor. For the four-point route the two coincide.
    pub fn corners_on_floor(
        &self,
        rect: &Rectification,
        landmarks: &[LandmarkObservation],
    ) -> Option<[(RectifiedPoint, RectifiedPoint); 4]> {
        let c = self.find(landmarks).ok()?;
        let frame = [
            (0.0, 0.0),
            (self.width, 0.0),
            (self.width, self.height),
            (0.0, self.height),
        ];
        let mut out = [(RectifiedPoint::default(), RectifiedPoint::default()); 4];
        for ((slot, p), (x, y)) in out.iter_mut().zip(c).zip(frame) {
            *slot = (rect.rectify(p)?, RectifiedPoint::new(x, y));
        }
        Some(out)
    }

    fn find(&self, landmarks: &[LandmarkObservation]) -> Result<[PixelPoint; 4], LandmarkProblem> {
        let mut out = [PixelPoint::new(0.0, 0.0); 4];
        for (slot, id) in out.iter_mut().zip(self.ids) {
            *slot = landmarks
                .iter()
                .find(|l| l.id == id)
                .map(|l| l.pixel)
                .ok_or(LandmarkProblem::Missing(id))?;
        }
        Ok(out)
    }
}

/// Checks that the corners, in order, form a strictly convex quadrilateral.
fn check_convex(c: &[PixelPoint; 4]) -> Result<(), LandmarkProblem> {
    let mut perimeter = 0.0;
    for i in 0..4 {
        let (a, b) = (c[i], c[(i + 1) % 4]);
        perimeter += (b.u - a.u).hypot(b.v - a.v);
    }
    let tol = COLLINEAR_TOLERANCE * perimeter * perimeter;
    let mut positive = 0;
    for i in 0..4 {
        let z = cross3(xy(c[i]), xy(c[(i + 1) % 4]), xy(c[(i + 2) % 4]));
        if !(z.abs() > tol) {
            return Err(LandmarkProblem::Collinear);
        }
        if z > 0.0 {
            positive += 1;
        }
    }
    if positive == 0 || positive == 4 {
        Ok(())
    } else {
        Err(LandmarkProblem::NotConvex)
    }
}

/// Projective map of the unit square onto a quadrilateral (Heckbert 1989):
/// `(0,0), (1,0), (1,1), (0,1)` to `q[0..4]`, closed form.
fn square_to_quad(q: &[PixelPoint; 4]) -> Matrix3<f64> {
    let (x0, y0, x1, y1) = (q[0].u, q[0].v, q[1].u, q[1].v);
    let (x2, y2, x3, y3) = (q[2].u, q[2].v, q[3].u, q[3].v);
    let (dx1, dx2, dx3) = (x1 - x2, x3 - x2, x0 - x1 + x2 - x3);
    let (dy1, dy2, dy3) = (y1 - y2, y3 - y2, y0 - y1 + y2 - y3);
    let den = dx1 * dy2 - dx2 * dy1;
    let g = (dx3 * dy2 - dx2 * dy3) / den;
    let h = (dx1 * dy3 - dx3 * dy1) / den;
    Matrix3::new(
        x1 - x0 + g * x1,
        x3 - x0 + h * x3,
        x0,
        y1 - y0 + g * y1,
        y3 - y0 + h * y3,
        y0,
        g,
        h,
        1.0,
    )
}

/// Rectifies an image from four landmarks at the corners of a rectangle.
pub fn rectify_rectangle(
    layout: &RectangleLayout,
    landmarks: &[LandmarkObservation],
    method: RectangleMethod,
) -> Result<Rectification, LandmarkProblem> {
    if !(layout.width > 0.0
        && layout.height > 0.0
        && layout.width.is_finite()
        && layout.height.is_finite())
    {
        return Err(LandmarkProblem::BadReferenceLength);
    }
    let c = layout.find(landmarks)?;
    check_convex(&c)?;
    let ccw = [c[0], c[1], c[2]];
    match method {
        RectangleMethod::FourPoint => {
            let norm = normalization(&c)?;
            let mut cn = c;
            for p in cn.iter_mut() {
                *p = norm.apply(*p).ok_or(LandmarkProblem::Collinear)?;
            }
            let quad = square_to_quad(&cn);
            let to_square = quad.try_inverse().ok_or(LandmarkProblem::Collinear)?;
            let m =
                Matrix3::from_diagonal(&Vector3::new(layout.width, layout.height, 1.0)) * to_square;
            // Its third row is the vanishing line in normalized coordinates.
            let mut l = m.row(2).transpose();
            if l.dot(&Vector3::new(cn[0].u, cn[0].v, 1.0)) < 0.0 {
                l = -l;
            }
            floor_side(l, &c, &norm)?;
            Rectification::from_map(m * norm.matrix(), image_orientation(ccw)?, c[0])
        }
        RectangleMethod::Stratified => {
            let s01 = Segment::new(c[0], c[1]);
            let s32 = Segment::new(c[3], c[2]);
            let s12 = Segment::new(c[1], c[2]);
            let s03 = Segment::new(c[0], c[3]);
            let parallel = [[s01, s32], [s12, s03]];
            let norm = normalization(&c)?;
            let l = floor_side(vanishing_line(&parallel, &norm)?, &c, &norm)?;
            // A square of side `height` inside the rectangle, drawn in the
            // affine-rectified image (where ratios along lines and
            // parallelism hold): its diagonals are orthogonal on the floor.
            let affine = Homography::<Pixel, Pixel>::from_matrix(affine_step(l) * norm.matrix());
            let back = affine.inverse().ok_or(LandmarkProblem::Collinear)?;
            let mut a = [(0.0, 0.0); 4];
            for (slot, p) in a.iter_mut().zip(c) {
                *slot = xy(affine
                    .apply(p)
                    .ok_or(LandmarkProblem::HorizonThroughLandmarks)?);
            }
            let e1 = (
                (a[1].0 - a[0].0 + a[2].0 - a[3].0) / 2.0,
                (a[1].1 - a[0].1 + a[2].1 - a[3].1) / 2.0,
            );
            let e2 = (
                (a[3].0 - a[0].0 + a[2].0 - a[1].0) / 2.0,
                (a[3].1 - a[0].1 + a[2].1 - a[1].1) / 2.0,
            );
            let r = layout.width / layout.height;
            let corner = |s: f64, t: f64| {
                back.apply(PixelPoint::new(
                    a[0].0 + s * e1.0 + t * e2.0,
                    a[0].1 + s * e1.1 + t * e2.1,
                ))
                .ok_or(LandmarkProblem::HorizonThroughLandmarks)
            };
            let (q0, q1, q2, q3) = (
                corner(0.0, 0.0)?,
                corner(1.0 / r, 0.0)?,
                corner(1.0 / r, 1.0)?,
                corner(0.0, 1.0)?,
            );
            let orthogonal = [[s01, s03], [Segment::new(q0, q2), Segment::new(q1, q3)]];
            stratified(&StratifiedInput {
                parallel_pairs: &parallel,
                orthogonal_pairs: &orthogonal,
                reference: s01,
                reference_length: layout.width,
                counter_clockwise: ccw,
            })
        }
    }
}

/// How each image is rectified.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RectificationMode {
    /// No landmarks: the camera is parallel to the floor at a constant
    /// height. Rectified units are pixels.
    ParallelCamera {
        /// Whether the image is mirrored.
        orientation: Orientation,
    },
    /// Four landmarks at the corners of a rectangle.
    Rectangle {
        /// The landmarks' layout.
        layout: RectangleLayout,
        /// The route.
        method: RectangleMethod,
    },
}

impl RectificationMode {
    /// Rectifies one image.
    pub fn rectify(
        &self,
        landmarks: &[LandmarkObservation],
        image_size: ImageSize,
    ) -> Result<Rectification, LandmarkProblem> {
        match self {
            RectificationMode::ParallelCamera { orientation } => {
                Ok(Rectification::parallel_camera(image_size, *orientation))
            }
            RectificationMode::Rectangle { layout, method } => {
                rectify_rectangle(layout, landmarks, *method)
            }
        }
    }
}
