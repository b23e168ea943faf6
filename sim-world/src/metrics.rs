//! Ground-truth formation measures, computed on the floor from the world's
//! true poses, with this crate's own arithmetic: nothing here calls the
//! controller's code, so the measures are an independent check of it.

use std::f64::consts::{PI, TAU};

use protocol::RobotPose;

/// `a` wrapped to `(-pi, pi]`.
pub fn wrap_angle(a: f64) -> f64 {
    let r = a.rem_euclid(TAU);
    if r > PI {
        r - TAU
    } else {
        r
    }
}

/// RMS distance between the robots and the target shape after the best
/// rigid alignment (rotation and translation) of the shape onto them, as a
/// percentage of the shape's RMS radius. `current` and `target` are paired
/// by index.
pub fn rigid_error_percent(current: &[RobotPose], target: &[RobotPose]) -> f64 {
    let (c, t, cs, sn) = rigid_fit(current, target);
    let (mut err, mut rad) = (0.0, 0.0);
    for (p, q) in current.iter().zip(target) {
        let (qx, qy) = (q.x_m - t.0, q.y_m - t.1);
        let (rx, ry) = (cs * qx - sn * qy, sn * qx + cs * qy);
        err += (p.x_m - c.0 - rx).powi(2) + (p.y_m - c.1 - ry).powi(2);
        rad += qx * qx + qy * qy;
    }
    100.0 * (err / rad).sqrt()
}

/// [`rigid_error_percent`] for a formation of free size: the RMS
/// distance between the robots and the target shape after the best
/// *similarity* (rotation, scale, translation) of the shape onto them, as
/// a percentage of the scaled shape's RMS radius; 100 when the best
/// scale is zero (no shape at all).
pub fn similarity_error_percent(current: &[RobotPose], target: &[RobotPose]) -> f64 {
    let n = current.len().min(target.len());
    let (current, target) = (&current[..n], &target[..n]);
    let (c, t, _, _) = rigid_fit(current, target);
    // a + ib = sum conj(q) p / sum |q|^2 (q the shape, p the robots, centred).
    let (mut re, mut im, mut qq) = (0.0, 0.0, 0.0);
    for (p, q) in current.iter().zip(target) {
        let (px, py, qx, qy) = (p.x_m - c.0, p.y_m - c.1, q.x_m - t.0, q.y_m - t.1);
        re += qx * px + qy * py;
        im += qx * py - qy * px;
        qq += qx * qx + qy * qy;
    }
    if !(qq > 0.0) || re.hypot(im) == 0.0 {
        return 100.0;
    }
    let (a, b) = (re / qq, im / qq);
    let (mut err, mut rad) = (0.0, 0.0);
    for (p, q) in current.iter().zip(target) {
        let (qx, qy) = (q.x_m - t.0, q.y_m - t.1);
        let (rx, ry) = (a * qx - b * qy, b * qx + a * qy);
        err += (p.x_m - c.0 - rx).powi(2) + (p.y_m - c.1 - ry).powi(2);
        rad += rx * rx + ry * ry;
    }
    100.0 * (err / rad).sqrt()
}

/// The best rigid alignment of `target` onto `current` (paired by index):
/// their centroids and the rotation's cosine and sine.
fn rigid_fit(current: &[RobotPose], target: &[RobotPose]) -> ((f64, f64), (f64, f64), f64, f64) {
    let n = current.len() as f64;
    let mean = |p: &[RobotPose]| {
        p.iter()
            .fold((0.0, 0.0), |a, q| (a.0 + q.x_m / n, a.1 + q.y_m / n))
    };
    let (c, t) = (mean(current), mean(target));
    let (mut dot, mut cross) = (0.0, 0.0);
    for (p, q) in current.iter().zip(target) {
        let (px, py, qx, qy) = (p.x_m - c.0, p.y_m - c.1, q.x_m - t.0, q.y_m - t.1);
        dot += qx * px + qy * py;
        cross += qx * py - qy * px;
    }
    let phi = cross.atan2(dot);
    (c, t, phi.cos(), phi.sin())
}

/// Unlabelled robots: `target`'s places re-paired with `current` (each
/// robot keeps its id) to the least sum of squared distances after the
/// best rigid alignment. Alternately the Hungarian method
/// (`pathfinding`'s Kuhn-Munkres on distances in micrometres squared) and
/// the rigid alignment, until the pairing holds (at most 10 rounds), from
/// the current pairing and from the best few of [`search_starts`]
/// rotations of the places about the robots' centroid (each start
/// scored by one pairing and its alignment); the least final error wins.
pub fn matched_target(current: &[RobotPose], target: &[RobotPose]) -> Vec<RobotPose> {
    matched(current, target, true)
}

/// [`matched_target`] from the current pairing only (no rotated starts):
/// what keeps a matching up to date between two full searches.
pub fn rematched_target(current: &[RobotPose], target: &[RobotPose]) -> Vec<RobotPose> {
    matched(current, target, false)
}

/// How many rotations of the places the full search starts from: one
/// every `d / (2 r)` radians (`d` the nearest two places' distance, `r`
/// the farthest place's from their centroid), so that one start lies
/// within `d / (4 r)` of any rotation and moves no place by more than a
/// quarter of `d`: each place is then nearer its own robot than any
/// other, and that start's first pairing is already right. At least 12,
/// at most 720. (Twelve alone missed a square of 21 robots turned by 0.2
/// rad, 16 cm apart: 4.1 % where the right pairing gives 0.)
pub fn search_starts(target: &[RobotPose]) -> usize {
    let t = centroid(target);
    let r = target
        .iter()
        .map(|q| (q.x_m - t.0).hypot(q.y_m - t.1))
        .fold(0.0, f64::max);
    let mut d = f64::INFINITY;
    for (k, a) in target.iter().enumerate() {
        for b in &target[k + 1..] {
            let e = (a.x_m - b.x_m).hypot(a.y_m - b.y_m);
            if e > 0.0 {
                d = d.min(e);
            }
        }
    }
    let k = (2.0 * TAU * r / d).ceil();
    if k.is_finite() {
        (k as usize).clamp(12, 720)
    } else {
        12
    }
}

/// How many of the scored starts are followed to their own pairing.
const FOLLOWED_STARTS: usize = 3;

fn matched(current: &[RobotPose], target: &[RobotPose], global: bool) -> Vec<RobotPose> {
    let n = current.len().min(target.len());
    let given: Vec<RobotPose> = target[..n].to_vec();
    if n < 2 {
        return given;
    }
    let c = centroid(&current[..n]);
    let t = centroid(&given);
    // One pairing: the places under the rotation `(sin, cos)` that takes
    // the places' centroid `tt` to `cc`, paired by the Hungarian method.
    let pair = |(cc, tt, cs, sn): ((f64, f64), (f64, f64), f64, f64)| -> Vec<RobotPose> {
        let placed: Vec<(f64, f64)> = given
            .iter()
            .map(|q| {
                let (qx, qy) = (q.x_m - tt.0, q.y_m - tt.1);
                (cc.0 + cs * qx - sn * qy, cc.1 + sn * qx + cs * qy)
            })
            .collect();
        let weights = pathfinding::matrix::Matrix::from_fn(n, n, |(r, k)| {
            let d2 =
                (current[r].x_m - placed[k].0).powi(2) + (current[r].y_m - placed[k].1).powi(2);
            (d2 * 1e12).round() as i64
        });
        let (_, cols) = pathfinding::kuhn_munkres::kuhn_munkres_min(&weights);
        cols.iter()
            .enumerate()
            .map(|(r, &k)| RobotPose {
                id: given[r].id,
                ..given[k]
            })
            .collect()
    };
    // A pairing followed, the alignment and the pairing in turn, until
    // it holds.
    let follow = |mut out: Vec<RobotPose>| -> (f64, Vec<RobotPose>) {
        for _ in 0..10 {
            let next = pair(rigid_fit(&current[..n], &out));
            let same = next
                .iter()
                .zip(&out)
                .all(|(a, b)| (a.x_m, a.y_m) == (b.x_m, b.y_m));
            out = next;
            if same {
                break;
            }
        }
        (rigid_error_percent(&current[..n], &out), out)
    };
    let mut best = follow(given.clone());
    if global {
        let k = search_starts(&given);
        let mut scored: Vec<(f64, Vec<RobotPose>)> = (0..k)
            .map(|j| {
                let (sn, cs) = (TAU * j as f64 / k as f64).sin_cos();
                let out = pair((c, t, cs, sn));
                (rigid_error_percent(&current[..n], &out), out)
            })
            .collect();
        scored.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, out) in scored.into_iter().take(FOLLOWED_STARTS) {
            let f = follow(out);
            if f.0 < best.0 {
                best = f;
            }
        }
    }
    best.1
}

/// The robots' centroid, metres.
pub fn centroid(p: &[RobotPose]) -> (f64, f64) {
    let n = p.len() as f64;
    p.iter()
        .fold((0.0, 0.0), |a, q| (a.0 + q.x_m / n, a.1 + q.y_m / n))
}

/// The paper's measure on the floor: mean relative error of every
/// inter-robot distance against the target's, percent.
/// Pairs with a target distance of zero are skipped; NaN with fewer than
/// two robots.
pub fn distance_error_percent(current: &[RobotPose], target: &[RobotPose]) -> f64 {
    let n = current.len().min(target.len());
    let (mut sum, mut pairs) = (0.0, 0u64);
    for i in 0..n {
        for j in i + 1..n {
            let want = (target[i].x_m - target[j].x_m).hypot(target[i].y_m - target[j].y_m);
            if want > 0.0 {
                let got = (current[i].x_m - current[j].x_m).hypot(current[i].y_m - current[j].y_m);
                sum += (got - want).abs() / want;
                pairs += 1;
            }
        }
    }
    if pairs == 0 {
        f64::NAN
    } else {
        100.0 * sum / pairs as f64
    }
}

/// Largest deviation of the relative headings `phi_i - phi'_i` from robot
/// 0's, degrees: 0 when the formation's headings are those of the target up
/// to one common rotation.
pub fn heading_error_deg(current: &[RobotPose], target: &[RobotPose]) -> f64 {
    let rel: Vec<f64> = current
        .iter()
        .zip(target)
        .map(|(p, q)| wrap_angle(p.heading_rad - q.heading_rad))
        .collect();
    rel.iter()
        .map(|r| wrap_angle(r - rel[0]).abs())
        .fold(0.0, f64::max)
        .to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f64, y: f64, h: f64) -> RobotPose {
        RobotPose {
            id: 0,
            x_m: x,
            y_m: y,
            heading_rad: h,
        }
    }

    /// Unlabelled: a turned and shifted formation whose robots stand on
    /// the places in another order measures 0 once matched (each robot
    /// keeps its id), and 36 % by id; a formation off by a few millimetres
    /// measures the same matched as by id when it is already the best
    /// pairing.
    #[test]
    fn matched_target_pairs_robots_with_their_places() {
        let t: Vec<RobotPose> = [(0.0, 0.0), (0.3, 0.0), (0.3, 0.2), (0.0, 0.25), (0.15, 0.4)]
            .iter()
            .enumerate()
            .map(|(k, &(x, y))| RobotPose {
                id: k as u32 + 1,
                x_m: x,
                y_m: y,
                heading_rad: 0.0,
            })
            .collect();
        let (cs, sn) = (0.7f64.cos(), 0.7f64.sin());
        let perm = [3usize, 0, 4, 1, 2];
        let current: Vec<RobotPose> = perm
            .iter()
            .enumerate()
            .map(|(k, &p)| RobotPose {
                id: k as u32 + 1,
                x_m: 1.0 + cs * t[p].x_m - sn * t[p].y_m,
                y_m: 2.0 + sn * t[p].x_m + cs * t[p].y_m,
                heading_rad: 0.7,
            })
            .collect();
        assert!(rigid_error_percent(&current, &t) > 30.0);
        let m = matched_target(&current, &t);
        assert!(rigid_error_percent(&current, &m) < 1e-9);
        for (k, q) in m.iter().enumerate() {
            assert_eq!(q.id, k as u32 + 1);
            assert_eq!((q.x_m, q.y_m), (t[perm[k]].x_m, t[perm[k]].y_m));
        }
        let near: Vec<RobotPose> = t
            .iter()
            .map(|p| RobotPose {
                x_m: p.x_m + 0.003,
                ..*p
            })
            .collect();
        assert_eq!(matched_target(&near, &t), t);
    }

    /// A square outline of 21 places (1.2 m a side, the study's square
    /// family), turned by 0.1 to 1.3 rad and shuffled: the full search
    /// finds the exact pairing at every angle. Twelve starts alone ended
    /// at 4.098 % at 0.2, 0.26, 0.3 and 1.3 rad (an independent
    /// replica of the old search in numpy/scipy, `linear_sum_assignment`).
    /// The number of starts by hand: nearest places 0.1616 m apart (the
    /// two about a corner), the farthest 0.8466 m from the centroid, so
    /// `ceil(4 pi 0.8466 / 0.1616)` = 66; a unit square of four: 12 (the
    /// floor; `4 pi 0.7071` is 8.9).
    #[test]
    fn the_full_search_pairs_a_turned_square_of_21() {
        let side = 1.2;
        let t: Vec<RobotPose> = (0..21)
            .map(|k| {
                let s = k as f64 * 4.0 * side / 21.0;
                let (e, u) = ((s / side).floor() as usize, s % side);
                let (x, y) = [(u, 0.0), (side, u), (side - u, side), (0.0, side - u)][e];
                RobotPose {
                    id: k as u32 + 1,
                    x_m: x,
                    y_m: y,
                    heading_rad: 0.0,
                }
            })
            .collect();
        assert_eq!(search_starts(&t), 66);
        let unit: Vec<RobotPose> = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
            .iter()
            .map(|&(x, y)| pose(x, y, 0.0))
            .collect();
        assert_eq!(search_starts(&unit), 12);
        for (j, a) in [0.1f64, 0.2, 0.26, 0.3, 0.4, 0.7, 1.0, 1.3]
            .into_iter()
            .enumerate()
        {
            // A shuffle: k -> (5 k + j) mod 21 (5 is prime to 21).
            let perm: Vec<usize> = (0..21).map(|k| (5 * k + j) % 21).collect();
            let current: Vec<RobotPose> = perm
                .iter()
                .enumerate()
                .map(|(k, &p)| RobotPose {
                    id: k as u32 + 1,
                    x_m: 3.0 + a.cos() * t[p].x_m - a.sin() * t[p].y_m,
                    y_m: 1.0 + a.sin() * t[p].x_m + a.cos() * t[p].y_m,
                    heading_rad: a,
                })
                .collect();
            let m = matched_target(&current, &t);
            assert!(rigid_error_percent(&current, &m) < 1e-9, "{a} rad");
            for (k, q) in m.iter().enumerate() {
                assert_eq!((q.x_m, q.y_m), (t[perm[k]].x_m, t[perm[k]].y_m), "{a} rad");
            }
        }
    }

    #[test]
    fn rigid_motion_has_no_error() {
        let t = [
            pose(0.0, 0.0, 0.0),
            pose(1.0, 0.0, 0.5),
            pose(0.0, 2.0, 1.0),
        ];
        let a: f64 = 0.8;
        let c: Vec<_> = t
            .iter()
            .map(|p| {
                pose(
                    3.0 + a.cos() * p.x_m - a.sin() * p.y_m,
                    -1.0 + a.sin() * p.x_m + a.cos() * p.y_m,
                    p.heading_rad + a,
                )
            })
            .collect();
        assert!(rigid_error_percent(&c, &t) < 1e-12);
        assert!(distance_error_percent(&c, &t) < 1e-12);
        assert!(heading_error_deg(&c, &t) < 1e-9);
    }

    /// The similarity error by hand: a unit square's corners against the
    /// same square doubled, turned and moved: 0 (the rigid error is not).
    /// One corner 0.2 out on x of a doubled square with corners at +-1:
    /// the best similarity of the shape is found by hand from sum conj(q)
    /// p / sum |q|^2 with q = (+-0.5, +-0.5) and the centred robots; the
    /// error is checked against that; no shape at all gives 100.
    #[test]
    fn similarity_error_by_hand() {
        let t: Vec<RobotPose> = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
            .iter()
            .map(|&(x, y)| pose(x, y, 0.0))
            .collect();
        let (sn, cs) = 0.4f64.sin_cos();
        let c: Vec<RobotPose> = t
            .iter()
            .map(|p| {
                pose(
                    5.0 + 2.0 * (cs * p.x_m - sn * p.y_m),
                    2.0 * (sn * p.x_m + cs * p.y_m),
                    0.0,
                )
            })
            .collect();
        assert!(similarity_error_percent(&c, &t) < 1e-12);
        assert!(rigid_error_percent(&c, &t) > 50.0);
        // Robots at (-1, -1), (1.2, -1), (1, 1), (-1, 1): centroid (0.05,
        // 0); centred p = (-1.05, -1), (1.15, -1), (0.95, 1), (-1.05, 1);
        // q = (-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5), sum |q|^2
        // = 2; re = sum q.p = 0.5 (1.05 + 1 + 1.15 + 1 + 0.95 + 1 + 1.05 +
        // 1) = 4.1, im = sum q x p = 0.1: the similarity a + ib = 2.05 +
        // 0.05 i; the error and the radius from it.
        let c = [
            pose(-1.0, -1.0, 0.0),
            pose(1.2, -1.0, 0.0),
            pose(1.0, 1.0, 0.0),
            pose(-1.0, 1.0, 0.0),
        ];
        let p = [(-1.05, -1.0), (1.15, -1.0), (0.95, 1.0), (-1.05, 1.0)];
        let q = [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)];
        let re: f64 = p.iter().zip(&q).map(|(p, q)| q.0 * p.0 + q.1 * p.1).sum();
        let im: f64 = p.iter().zip(&q).map(|(p, q)| q.0 * p.1 - q.1 * p.0).sum();
        assert!(
            (re - 4.1).abs() < 1e-12 && (im - 0.1).abs() < 1e-12,
            "{re} {im}"
        );
        let (mut err, mut rad) = (0.0, 0.0);
        let (a, b) = (re / 2.0, im / 2.0);
        for (p, q) in p.iter().zip(&q) {
            let r = (a * q.0 - b * q.1, b * q.0 + a * q.1);
            err += (p.0 - r.0).powi(2) + (p.1 - r.1).powi(2);
            rad += r.0 * r.0 + r.1 * r.1;
        }
        let want = 100.0 * (err / rad).sqrt();
        assert!((similarity_error_percent(&c, &t) - want).abs() < 1e-9);
        assert!(want > 4.0 && want < 8.0, "{want}");
        let point = vec![pose(1.0, 1.0, 0.0); 4];
        assert_eq!(similarity_error_percent(&point, &t), 100.0);
    }

    #[test]
    fn wrapping_by_hand() {
        assert_eq!(wrap_angle(0.25), 0.25);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(PI) - PI).abs() < 1e-12);
    }

    #[test]
    fn distances_by_hand() {
        // A 3-4-5 triangle against one with sides 3, 4.4, 5 (first side unchanged).
        let t = [
            pose(0.0, 0.0, 0.0),
            pose(3.0, 0.0, 0.0),
            pose(0.0, 4.0, 0.0),
        ];
        let c = [
            pose(0.0, 0.0, 0.0),
            pose(3.0, 0.0, 0.0),
            pose(0.0, 4.4, 0.0),
        ];
        let hyp = (9.0f64 + 4.4 * 4.4).sqrt();
        let want = 100.0 * (0.0 + 0.4 / 4.0 + (hyp - 5.0) / 5.0) / 3.0;
        assert!((distance_error_percent(&c, &t) - want).abs() < 1e-12);
        assert!(distance_error_percent(&c[..1], &t[..1]).is_nan());
    }

    #[test]
    fn scaled_formation_by_hand() {
        // Twice the size: every distance 100% off.
        let t = [pose(0.0, 0.0, 0.0), pose(1.0, 0.0, 0.0)];
        let c = [pose(0.0, 0.0, 0.0), pose(2.0, 0.0, 0.3)];
        assert!((distance_error_percent(&c, &t) - 100.0).abs() < 1e-12);
        // Best alignment leaves each robot 0.5 off, RMS radius 0.5: 100%.
        assert!((rigid_error_percent(&c, &t) - 100.0).abs() < 1e-12);
        assert!((heading_error_deg(&c, &t) - 0.3f64.to_degrees()).abs() < 1e-9);
    }
}
