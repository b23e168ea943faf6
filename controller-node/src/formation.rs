//! The homography induced by the robots (eq. 7-11), the target homography
//! (eq. 12), each robot's desired point, and the formation error measures.
//!
//! All in rectified coordinates of one common unit (section 1 of
//! ALGORITHM.md): current points `p_i`, target points `p'_i`, index `i`
//! pairing the same robot in both images.

use crate::error::GeometryError;
use crate::geometry::{RectifiedPoint, SimilarityHomography};

/// The least-squares fit of the constrained homography to the common robots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotHomography {
    /// H, mapping current rectified points to target rectified points.
    pub h: SimilarityHomography,
    /// `s = sqrt(h11^2 + h12^2)`: 1 when the robots are in formation.
    pub scale: f64,
    /// `theta = atan2(h12, h11)`, radians.
    pub rotation: f64,
    /// RMS of `|H p_i - p'_i|`, target units: 0 for an exact similarity.
    pub residual_rms: f64,
    /// Centroid of the current points `c`.
    pub current_centroid: RectifiedPoint,
    /// Centroid of the target points `c'`.
    pub target_centroid: RectifiedPoint,
}

/// The centroid of `points` (NaN when there are none).
pub fn centroid(points: &[RectifiedPoint]) -> RectifiedPoint {
    let n = points.len() as f64;
    let (sx, sy) = points
        .iter()
        .fold((0.0, 0.0), |(x, y), p| (x + p.x, y + p.y));
    RectifiedPoint::new(sx / n, sy / n)
}

/// Fits `p'_i ~ H p_i` over all pairs by least squares in the centred closed
/// form (ALGORITHM.md section 2):
///
/// ```text
/// h11 = sum(qx q'x + qy q'y) / sum(qx^2 + qy^2)
/// h12 = sum(qy q'x - qx q'y) / sum(qx^2 + qy^2)
/// (h13, h23) = c' - A c
/// ```
///
/// It equals the least-squares solution of the 2N x 4 system of eq. (9).
/// O(N), no allocation. `current` and `target` are paired by index.
pub fn fit_robot_homography(
    current: &[RectifiedPoint],
    target: &[RectifiedPoint],
) -> Result<RobotHomography, GeometryError> {
    fit_weighted(current, target, |_| 1.0)
}

/// [`fit_robot_homography`] with a weight per pair (`weights[i] > 0`):
/// the weighted centroids and sums. A leader robot's weight far above
/// the others' pins the fit to it: its desired point is where it is, and
/// the others fix only the rotation about it ([`crate::leader`]). Equal
/// weights give the unweighted fit exactly.
pub fn fit_robot_homography_weighted(
    current: &[RectifiedPoint],
    target: &[RectifiedPoint],
    weights: &[f64],
) -> Result<RobotHomography, GeometryError> {
    assert_eq!(current.len(), weights.len(), "weights are paired by index");
    if !weights.iter().all(|w| *w > 0.0 && w.is_finite()) {
        return Err(GeometryError::NonFinite("robot weight"));
    }
    fit_weighted(current, target, |i| weights[i])
}

fn fit_weighted(
    current: &[RectifiedPoint],
    target: &[RectifiedPoint],
    weight: impl Fn(usize) -> f64,
) -> Result<RobotHomography, GeometryError> {
    assert_eq!(current.len(), target.len(), "points are paired by index");
    let n = current.len();
    if n < 2 {
        return Err(GeometryError::TooFewCommonRobots { found: n });
    }
    if !current.iter().chain(target).all(RectifiedPoint::is_finite) {
        return Err(GeometryError::NonFinite("rectified robot point"));
    }
    let weighted_centroid = |points: &[RectifiedPoint]| {
        let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for (i, p) in points.iter().enumerate() {
            let w = weight(i);
            sw += w;
            sx += w * p.x;
            sy += w * p.y;
        }
        RectifiedPoint::new(sx / sw, sy / sw)
    };
    let c = weighted_centroid(current);
    let ct = weighted_centroid(target);
    let (mut sqq, mut sa, mut sb, mut stt, mut sw) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut extent: f64 = 0.0;
    for (i, (p, t)) in current.iter().zip(target).enumerate() {
        let w = weight(i);
        let (qx, qy) = (p.x - c.x, p.y - c.y);
        let (tx, ty) = (t.x - ct.x, t.y - ct.y);
        sw += w;
        sqq += w * (qx * qx + qy * qy);
        stt += w * (tx * tx + ty * ty);
        sa += w * (qx * tx + qy * ty);
        sb += w * (qy * tx - qx * ty);
        extent = extent.max(p.x.abs()).max(p.y.abs());
    }
    // Spread below rounding of the coordinates themselves: one point.
    let floor = (f64::EPSILON * extent.max(f64::MIN_POSITIVE)).powi(2) * sw;
    if !(sqq > floor) {
        return Err(GeometryError::DegenerateRobotSet);
    }
    let target_extent = target
        .iter()
        .fold(0.0_f64, |m, t| m.max(t.x.abs()).max(t.y.abs()));
    if !(stt > (f64::EPSILON * target_extent.max(f64::MIN_POSITIVE)).powi(2) * sw) {
        return Err(GeometryError::DegenerateTarget);
    }
    let h11 = sa / sqq;
    let h12 = sb / sqq;
    let h13 = ct.x - (h11 * c.x + h12 * c.y);
    let h23 = ct.y - (-h12 * c.x + h11 * c.y);
    let h = SimilarityHomography { h11, h12, h13, h23 };
    // Residual of the centred fit: sum w |t - A q|^2 = stt - (sa^2 + sb^2) / sqq.
    let residual = (stt - (sa * sa + sb * sb) / sqq).max(0.0);
    Ok(RobotHomography {
        h,
        scale: h.scale(),
        rotation: h.rotation(),
        residual_rms: (residual / sw).sqrt(),
        current_centroid: c,
        target_centroid: ct,
    })
}

impl RobotHomography {
    /// The target homography of eq. (12), `H^d = H diag(1/s, 1/s, 1)`, with
    /// the global frame at the current centroid: the rotation of `H` kept,
    /// the scale dropped.
    pub fn target_homography(&self) -> SimilarityHomography {
        let (c, s) = (self.rotation.cos(), self.rotation.sin());
        let p = self.current_centroid;
        let t = self.target_centroid;
        // H^d p = R p + (c' - R c), so that H^d c = c'.
        SimilarityHomography {
            h11: c,
            h12: s,
            h13: t.x - (c * p.x + s * p.y),
            h23: t.y - (-s * p.x + c * p.y),
        }
    }

    /// The desired point of a robot whose target point is `target`:
    /// `p^d = c + R(theta)^T (p' - c')` (ALGORITHM.md section 3), i.e.
    /// `(H^d)^-1 p'`. The target shape at the target's scale, turned by the
    /// best-fit rotation, centred where the robots are now.
    pub fn desired_point(&self, target: RectifiedPoint) -> RectifiedPoint {
        let (c, s) = (self.rotation.cos(), self.rotation.sin());
        let (dx, dy) = (
            target.x - self.target_centroid.x,
            target.y - self.target_centroid.y,
        );
        RectifiedPoint::new(
            self.current_centroid.x + c * dx - s * dy,
            self.current_centroid.y + s * dx + c * dy,
        )
    }
}

/// RMS distance of points about their centroid.
pub fn rms_radius(points: &[RectifiedPoint]) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let c = centroid(points);
    let s: f64 = points
        .iter()
        .map(|p| (p.x - c.x).powi(2) + (p.y - c.y).powi(2))
        .sum();
    (s / points.len() as f64).sqrt()
}

/// RMS of `|p_i - p^d_i|` as a percentage of `target_rms_radius`.
pub fn formation_error_percent(
    current: &[RectifiedPoint],
    desired: &[RectifiedPoint],
    target_rms_radius: f64,
) -> f64 {
    if current.is_empty() || !(target_rms_radius > 0.0) {
        return f64::NAN;
    }
    let s: f64 = current
        .iter()
        .zip(desired)
        .map(|(p, d)| (p.x - d.x).powi(2) + (p.y - d.y).powi(2))
        .sum();
    100.0 * (s / current.len() as f64).sqrt() / target_rms_radius
}

/// The paper's measure: mean relative error of all inter-robot distances
/// against the desired ones, percent. O(N^2): a report, not the hot path.
pub fn distance_error_percent(current: &[RectifiedPoint], desired: &[RectifiedPoint]) -> f64 {
    let n = current.len().min(desired.len());
    let mut sum = 0.0;
    let mut count = 0usize;
    for i in 0..n {
        for j in i + 1..n {
            let want = desired[i].distance(desired[j]);
            if want > 0.0 {
                sum += (current[i].distance(current[j]) - want).abs() / want;
                count += 1;
            }
        }
    }
    if count == 0 {
        f64::NAN
    } else {
        100.0 * sum / count as f64
    }
}
/// The assignment of `n` rows to `n` columns of least total `cost(row,
/// column)` (the Hungarian method, `pathfinding`'s Kuhn-Munkres on the
/// costs scaled to integers: 1e-12 of the largest); `result[row]` is the
/// row's column. None when `n` is 0 or a cost is not finite.
pub fn least_cost_assignment(n: usize, cost: impl Fn(usize, usize) -> f64) -> Option<Vec<usize>> {
    if n == 0 {
        return None;
    }
    let mut top: f64 = 0.0;
    for r in 0..n {
        for c in 0..n {
            let v = cost(r, c);
            if !v.is_finite() || v < 0.0 {
                return None;
            }
            top = top.max(v);
        }
    }
    let unit = if top > 0.0 { top / 1e12 } else { 1.0 };
    let weights =
        pathfinding::matrix::Matrix::from_fn(n, n, |(r, c)| (cost(r, c) / unit).round() as i64);
    Some(pathfinding::kuhn_munkres::kuhn_munkres_min(&weights).1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Every permutation of `0..n`.
    fn permutations(n: usize) -> Vec<Vec<usize>> {
        if n == 0 {
            return vec![Vec::new()];
        }
        let mut out = Vec::new();
        for p in permutations(n - 1) {
            for k in 0..=p.len() {
                let mut q = p.clone();
                q.insert(k, n - 1);
                out.push(q);
            }
        }
        out
    }

    /// The Hungarian method's assignment costs what the best of all 720
    /// (or 24, or 2) permutations costs, by brute force, on seeded random
    /// squared distances.
    #[test]
    fn the_least_cost_assignment_is_the_brute_force_one() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
        for n in [2usize, 4, 6] {
            let perms = permutations(n);
            for _ in 0..50 {
                let pts: Vec<(f64, f64)> = (0..2 * n)
                    .map(|_| (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)))
                    .collect();
                let cost = |r: usize, c: usize| {
                    let (a, b) = (pts[r], pts[n + c]);
                    (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)
                };
                let total =
                    |p: &[usize]| p.iter().enumerate().map(|(r, &c)| cost(r, c)).sum::<f64>();
                let best = perms.iter().map(|p| total(p)).fold(f64::INFINITY, f64::min);
                let got = least_cost_assignment(n, cost).unwrap();
                let mut seen = got.clone();
                seen.sort_unstable();
                assert_eq!(seen, (0..n).collect::<Vec<_>>(), "a permutation");
                assert!(
                    (total(&got) - best).abs() <= 1e-9 * best.max(1.0),
                    "{} vs {best}",
                    total(&got)
                );
            }
        }
        assert_eq!(least_cost_assignment(0, |_, _| 0.0), None);
        assert_eq!(least_cost_assignment(2, |_, _| f64::NAN), None);
    }
}
