//! Several cameras with partial views (Aranda, López-Nicolás, Sagüés and
//! Mezouar, "Formation control of mobile robots using multiple aerial
//! cameras", IEEE T-RO 31(4), 2015): the pure parts of one camera's
//! control unit and of the camera graph that ties the units together.
//!
//! - [`unit_motions`]: unit `j` sees the robots `S_j` on its rectified
//!   floor frame (metres). It fits, to the template points of `S_j`, the
//!   least-squares rotation about their centroids (`H_d,j` of the paper,
//!   eq. (1)-(2): the scale is known, the target being metric), places
//!   each robot at `p_d = R (p' - c') + c_p`, and gives each robot its
//!   motion vector `M = p_d - p` in the robot's own frame (ahead, left),
//!   with the unit's cost `V_j = 1/2 sum |p_d - p|^2` (eq. (6)).
//! - [`unit_motions_scale_free`]: the scale-free variant (Aranda et al.,
//!   IEEE TCST 27(4), 2019): a least-squares similarity, so the
//!   formation's size is free and the unit needs no scale (its landmarks'
//!   shape rectifies its frame, their unknown size is its unit).
//! - [`CameraGraph`]: cameras joined when they share at least two robots;
//!   the paper's conditions (Proposition 1: connected and every robot
//!   covered; Corollary 1: a tree, neighbours sharing exactly two robots,
//!   no robot in three views) each checked and named.
//!
//! The robot's side (summing the vectors of the units that see it and the
//! law (5) of the paper) is `robot_agent::combine`; a unit as a node's
//! pure step (a frame in, the wire's `UnitMotion`s out) is
//! [`crate::unit`], and its process `controller-node run --camera ID`
//! (`unit_node`). The cameras' own motion (the paper's Algorithm 1) is
//! the simulated world's (`sim_world::keep`).

use std::collections::{BTreeMap, BTreeSet};

use protocol::RobotId;
use thiserror::Error;

use crate::geometry::RectifiedPoint;

/// A camera's id.
pub type CameraId = u32;

/// One robot as a unit sees it, on the unit's rectified floor frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeenRobot {
    /// The robot.
    pub id: RobotId,
    /// Where it is, metres.
    pub point: RectifiedPoint,
    /// Its heading on the same frame, radians (from its marker).
    pub heading: f64,
}

/// One unit's motion vector for one robot, in the robot's frame: metres
/// ahead of it and to its left.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionVector {
    /// The robot.
    pub id: RobotId,
    /// Along its heading, metres.
    pub ahead: f64,
    /// To its left, metres.
    pub left: f64,
}

/// What a unit computes from one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct UnitOutput {
    /// One vector per robot seen that is in the template, in the order
    /// seen.
    pub motions: Vec<MotionVector>,
    /// Each of those robots' desired point on the unit's frame.
    pub desired: Vec<RectifiedPoint>,
    /// The fitted rotation of the template onto the robots, radians.
    pub rotation: f64,
    /// The fitted scale of the template onto the robots (1 in the metric
    /// mode, which fits no scale).
    pub scale: f64,
    /// The unit's cost `V_j = 1/2 sum |p_d - p|^2`, square metres (in
    /// the scale-free mode, square units of the unit's frame).
    pub cost: f64,
}

/// Why a unit cannot place its robots.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum UnitError {
    /// Fewer than two of the robots seen are in the template.
    #[error("a control unit needs two robots of the formation in view, it sees {0}")]
    TooFewRobots(usize),
    /// The rotation is undetermined: the robots (or their places) are all
    /// at one point.
    #[error("the robots in view or their places coincide: the rotation is undetermined")]
    Degenerate,
    /// A point or a heading is not finite.
    #[error("robot {0}: its point or heading is not finite")]
    NotFinite(RobotId),
}

/// The unit's step for one frame: the least-squares rotation of the
/// template points of the robots seen onto them, each robot's desired
/// point and its motion vector in its own frame (module docs). Robots
/// not in `template` are left out.
pub fn unit_motions(
    seen: &[SeenRobot],
    template: &BTreeMap<RobotId, RectifiedPoint>,
) -> Result<UnitOutput, UnitError> {
    fit(seen, template, None)
}

/// The scale-free unit's step (Aranda, Mezouar, López-Nicolás and
/// Sagüés, IEEE TCST 27(4), 2019, Algorithm 1 and eq. (2)): the
/// least-squares *similarity* (rotation and scale) of the template points
/// of the robots seen onto them, `p_d = c_p + s R (p' - c')`, so that the
/// formation's size is free and the unit's frame needs no scale: its
/// landmarks' shape alone rectifies it, and their size, unknown to the
/// unit, is its unit of length (the paper's unknown per-camera scale
/// `r_j`; a camera's height, zoom or calibration does not reach it, its
/// landmarks being fixed on the floor). The vectors and the cost are in
/// that unit. The robots rescale their units' vectors to one another's by
/// the ratios of the distances the units give (`robot_agent::combine`,
/// the paper's eq. (4)).
///
/// (Dividing the vectors by the view's own spread instead, which makes
/// them independent of the landmarks too, was measured and dropped: the
/// gain then grows as the formation shrinks, and dense random teams
/// collapsed to a few percent of their size.)
///
/// `min_scale` (0 for none) is a floor on the fitted scale: the desired
/// formation is never smaller than `min_scale` times the template. The
/// least-squares similarity shrinks a formation while its shape is off
/// (the robots' net motion is inward, `sum (p_d - p).(p - c) <= 0`), and
/// from a start far from the shape the team would end small, its robots
/// touching. The floor is a size in the template's own terms, which
/// needs no metres either: the unit rectifies the template's picture by
/// the same landmarks as its own frames, so its scale is the size of the
/// formation it sees over the template's. At the floor the fit is the
/// least-squares rotation at that scale (the rotation does not depend on
/// the scale): the T-RO 2015 unit at a known scale, whose vectors also
/// decrease the cost.
pub fn unit_motions_scale_free(
    seen: &[SeenRobot],
    template: &BTreeMap<RobotId, RectifiedPoint>,
    min_scale: f64,
) -> Result<UnitOutput, UnitError> {
    fit(seen, template, Some(min_scale))
}

// The fit: the rotation, and the scale when `free` (at least its floor).
fn fit(
    seen: &[SeenRobot],
    template: &BTreeMap<RobotId, RectifiedPoint>,
    free: Option<f64>,
) -> Result<UnitOutput, UnitError> {
    let mut pairs: Vec<(SeenRobot, RectifiedPoint)> = Vec::with_capacity(seen.len());
    for s in seen {
        if !(s.point.is_finite() && s.heading.is_finite()) {
            return Err(UnitError::NotFinite(s.id));
        }
        if let Some(&t) = template.get(&s.id) {
            pairs.push((*s, t));
        }
    }
    if pairs.len() < 2 {
        return Err(UnitError::TooFewRobots(pairs.len()));
    }
    let n = pairs.len() as f64;
    let (mut cp, mut ct) = ((0.0, 0.0), (0.0, 0.0));
    for (s, t) in &pairs {
        cp = (cp.0 + s.point.x / n, cp.1 + s.point.y / n);
        ct = (ct.0 + t.x / n, ct.1 + t.y / n);
    }
    // theta = atan2(sum t x q, sum t . q), t and q centred.
    let (mut dot, mut cross) = (0.0, 0.0);
    for (s, t) in &pairs {
        let (qx, qy) = (s.point.x - cp.0, s.point.y - cp.1);
        let (tx, ty) = (t.x - ct.0, t.y - ct.1);
        dot += tx * qx + ty * qy;
        cross += tx * qy - ty * qx;
    }
    let scale = pairs
        .iter()
        .map(|(s, t)| (s.point.x - cp.0).hypot(s.point.y - cp.1) + (t.x - ct.0).hypot(t.y - ct.1))
        .sum::<f64>();
    if !(dot.hypot(cross) > 1e-12 * scale.max(1e-300)) {
        return Err(UnitError::Degenerate);
    }
    let rotation = cross.atan2(dot);
    // The scale-free fit: s = |sum conj(t) q| / sum |t|^2 (centred).
    let spread_t: f64 = pairs
        .iter()
        .map(|(_, t)| (t.x - ct.0).powi(2) + (t.y - ct.1).powi(2))
        .sum();
    let scale = match free {
        Some(floor) => {
            if !(spread_t > 0.0) {
                return Err(UnitError::Degenerate);
            }
            (dot.hypot(cross) / spread_t).max(floor)
        }
        None => 1.0,
    };
    let (sn, cs) = rotation.sin_cos();
    let (sn, cs) = (scale * sn, scale * cs);
    let mut out = UnitOutput {
        motions: Vec::with_capacity(pairs.len()),
        desired: Vec::with_capacity(pairs.len()),
        rotation,
        scale,
        cost: 0.0,
    };
    for (s, t) in &pairs {
        let (tx, ty) = (t.x - ct.0, t.y - ct.1);
        let d = RectifiedPoint::new(cp.0 + cs * tx - sn * ty, cp.1 + sn * tx + cs * ty);
        let (mx, my) = (d.x - s.point.x, d.y - s.point.y);
        let (hs, hc) = s.heading.sin_cos();
        out.motions.push(MotionVector {
            id: s.id,
            ahead: mx * hc + my * hs,
            left: -mx * hs + my * hc,
        });
        out.desired.push(d);
        out.cost += 0.5 * (mx * mx + my * my);
    }
    Ok(out)
}

/// The camera graph `G_c`: which robots each camera sees, and the links
/// between cameras that share at least two of them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CameraGraph {
    /// Each camera's robots in view.
    pub views: BTreeMap<CameraId, BTreeSet<RobotId>>,
}

/// The paper's conditions on the camera graph, each with what breaks it.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphConditions {
    /// Links: two cameras and the robots they share (two or more).
    pub links: Vec<(CameraId, CameraId, Vec<RobotId>)>,
    /// The graph's connected components (cameras), the largest first.
    pub components: Vec<Vec<CameraId>>,
    /// The team's robots no camera sees.
    pub uncovered: Vec<RobotId>,
    /// Pairs of cameras sharing a number of robots other than 0 or 2,
    /// with that number.
    pub not_two: Vec<(CameraId, CameraId, usize)>,
    /// Robots in three views or more.
    pub in_three: Vec<RobotId>,
}

impl GraphConditions {
    /// Every camera linked to every other through the graph.
    pub fn connected(&self) -> bool {
        self.components.len() <= 1
    }

    /// Every robot of the team in some view.
    pub fn covered(&self) -> bool {
        self.uncovered.is_empty()
    }

    /// Connected with one link fewer than cameras (no cycle).
    pub fn tree(&self) -> bool {
        let cameras: usize = self.components.iter().map(Vec::len).sum();
        self.connected() && self.links.len() + 1 == cameras.max(1)
    }

    /// Proposition 1: the formation is locally stable.
    pub fn locally_stable(&self) -> bool {
        self.connected() && self.covered()
    }

    /// Corollary 1: it converges from anywhere (a tree, neighbours sharing
    /// exactly two robots and others none, no robot in three views), on
    /// top of [`GraphConditions::locally_stable`].
    pub fn globally_convergent(&self) -> bool {
        self.locally_stable() && self.tree() && self.not_two.is_empty() && self.in_three.is_empty()
    }
}

impl CameraGraph {
    /// The graph of these views.
    pub fn new(views: impl IntoIterator<Item = (CameraId, Vec<RobotId>)>) -> Self {
        Self {
            views: views
                .into_iter()
                .map(|(c, r)| (c, r.into_iter().collect()))
                .collect(),
        }
    }

    /// The conditions for a team of `team` robots.
    pub fn conditions(&self, team: &[RobotId]) -> GraphConditions {
        let cams: Vec<CameraId> = self.views.keys().copied().collect();
        let mut links = Vec::new();
        let mut not_two = Vec::new();
        for (a, &j) in cams.iter().enumerate() {
            for &k in &cams[a + 1..] {
                let shared: Vec<RobotId> = self.views[&j]
                    .intersection(&self.views[&k])
                    .copied()
                    .collect();
                if shared.len() >= 2 {
                    links.push((j, k, shared.clone()));
                }
                if !shared.is_empty() && shared.len() != 2 {
                    not_two.push((j, k, shared.len()));
                }
            }
        }
        // Components by union-find over the links.
        let index: BTreeMap<CameraId, usize> =
            cams.iter().enumerate().map(|(i, &c)| (c, i)).collect();
        let mut parent: Vec<usize> = (0..cams.len()).collect();
        fn root(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                p[i] = p[p[i]];
                i = p[i];
            }
            i
        }
        for (j, k, _) in &links {
            let (a, b) = (root(&mut parent, index[j]), root(&mut parent, index[k]));
            parent[a] = b;
        }
        let mut groups: BTreeMap<usize, Vec<CameraId>> = BTreeMap::new();
        for (i, &c) in cams.iter().enumerate() {
            let r = root(&mut parent, i);
            groups.entry(r).or_default().push(c);
        }
        let mut components: Vec<Vec<CameraId>> = groups.into_values().collect();
        components.sort_by(|a, b| b.len().cmp(&a.len()).then(a.cmp(b)));
        let mut count: BTreeMap<RobotId, usize> = BTreeMap::new();
        for v in self.views.values() {
            for &r in v {
                *count.entry(r).or_default() += 1;
            }
        }
        let uncovered = team
            .iter()
            .copied()
            .filter(|r| !count.contains_key(r))
            .collect();
        let in_three = count
            .iter()
            .filter(|(_, &c)| c >= 3)
            .map(|(&r, _)| r)
            .collect();
        GraphConditions {
            links,
            components,
            uncovered,
            not_two,
            in_three,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn template(points: &[(RobotId, f64, f64)]) -> BTreeMap<RobotId, RectifiedPoint> {
        points
            .iter()
            .map(|&(id, x, y)| (id, RectifiedPoint::new(x, y)))
            .collect()
    }

    fn seen(id: RobotId, x: f64, y: f64, heading: f64) -> SeenRobot {
        SeenRobot {
            id,
            point: RectifiedPoint::new(x, y),
            heading,
        }
    }

    /// A random-looking set: four places, their template, four robots
    /// seen with headings.
    #[allow(clippy::type_complexity)]
    fn scattered() -> (
        [(RobotId, f64, f64); 4],
        BTreeMap<RobotId, RectifiedPoint>,
        [SeenRobot; 4],
    ) {
        let pts = [(1, 0.0, 0.0), (2, 0.7, 0.1), (3, 0.2, 0.9), (5, -0.4, 0.5)];
        let t = template(&pts);
        let s = [
            seen(1, 1.1, 0.3, 0.0),
            seen(2, 1.5, 1.2, 1.0),
            seen(3, 0.2, 0.8, -2.0),
            seen(5, 0.6, -0.1, 3.0),
        ];
        (pts, t, s)
    }

    /// By hand: places 2 m apart along x, robots 1 m apart along x. The
    /// rotation is 0, the centroid (0.5, 0), so the places are (-0.5, 0)
    /// and (1.5, 0): robot 1 must go 0.5 m in -x. Facing +y (heading
    /// pi/2), -x is to its left: (ahead, left) = (0, 0.5). Robot 2, facing
    /// -x (pi), must go +0.5 in x: 0.5 m behind it, (-0.5, 0). The cost is
    /// 1/2 (0.25 + 0.25) = 0.25.
    #[test]
    fn two_robots_by_hand() {
        let t = template(&[(1, 0.0, 0.0), (2, 2.0, 0.0)]);
        let s = [
            seen(1, 0.0, 0.0, std::f64::consts::FRAC_PI_2),
            seen(2, 1.0, 0.0, std::f64::consts::PI),
        ];
        let u = unit_motions(&s, &t).unwrap();
        assert!(u.rotation.abs() < 1e-12);
        assert!((u.cost - 0.25).abs() < 1e-12);
        let m = &u.motions;
        assert_eq!((m[0].id, m[1].id), (1, 2));
        assert!(
            m[0].ahead.abs() < 1e-12 && (m[0].left - 0.5).abs() < 1e-12,
            "{m:?}"
        );
        assert!(
            (m[1].ahead + 0.5).abs() < 1e-12 && m[1].left.abs() < 1e-12,
            "{m:?}"
        );
        assert!((u.desired[0].x + 0.5).abs() < 1e-12 && (u.desired[1].x - 1.5).abs() < 1e-12);
    }

    /// The template turned by 0.6 rad and moved: every vector is zero and
    /// the rotation is 0.6; a robot outside the template is left out.
    #[test]
    fn a_turned_formation_is_in_place() {
        let pts = [(1, 0.0, 0.0), (2, 0.4, 0.0), (3, 0.4, 0.3), (4, 0.0, 0.3)];
        let t = template(&pts);
        let (sn, cs) = 0.6f64.sin_cos();
        let mut s: Vec<SeenRobot> = pts
            .iter()
            .map(|&(id, x, y)| seen(id, 2.0 + cs * x - sn * y, 1.0 + sn * x + cs * y, 0.3))
            .collect();
        s.push(seen(9, 5.0, 5.0, 0.0));
        let u = unit_motions(&s, &t).unwrap();
        assert_eq!(u.motions.len(), 4);
        assert!((u.rotation - 0.6).abs() < 1e-12);
        assert!(u.cost < 1e-24);
        for m in &u.motions {
            assert!(m.ahead.abs() < 1e-12 && m.left.abs() < 1e-12);
        }
    }

    /// The least-squares rotation against a brute-force search over the
    /// angle (every 1e-4 rad) on a random-looking set: the same cost, to
    /// the search's resolution; and the centroids coincide (the vectors
    /// sum to zero, which the paper's proof uses).
    #[test]
    fn the_rotation_is_the_least_squares_one() {
        let (pts, t, s) = scattered();
        let u = unit_motions(&s, &t).unwrap();
        let cp = s.iter().fold((0.0, 0.0), |a, r| {
            (a.0 + r.point.x / 4.0, a.1 + r.point.y / 4.0)
        });
        let ct = pts
            .iter()
            .fold((0.0, 0.0), |a, p| (a.0 + p.1 / 4.0, a.1 + p.2 / 4.0));
        let cost = |th: f64| -> f64 {
            let (sn, cs) = th.sin_cos();
            s.iter()
                .zip(&pts)
                .map(|(r, p)| {
                    let (tx, ty) = (p.1 - ct.0, p.2 - ct.1);
                    let d = (cp.0 + cs * tx - sn * ty, cp.1 + sn * tx + cs * ty);
                    0.5 * ((d.0 - r.point.x).powi(2) + (d.1 - r.point.y).powi(2))
                })
                .sum()
        };
        let best = (0..62_832)
            .map(|k| cost(-std::f64::consts::PI + k as f64 * 1e-4))
            .fold(f64::INFINITY, f64::min);
        assert!((u.cost - cost(u.rotation)).abs() < 1e-12);
        assert!(
            u.cost <= best + 1e-9 && u.cost > best - 1e-6,
            "{} {best}",
            u.cost
        );
        let (sx, sy) = u.desired.iter().zip(&s).fold((0.0, 0.0), |a, (d, r)| {
            (a.0 + d.x - r.point.x, a.1 + d.y - r.point.y)
        });
        assert!(sx.abs() < 1e-12 && sy.abs() < 1e-12);
    }

    /// The scale-free fit by hand: places 2 m apart, robots 1 m apart,
    /// both on x. The similarity halves the template (s = sum conj(t) q /
    /// sum |t|^2 = (0.5 + 0.5) / 2 = 0.5), every place
    /// is its robot's, the vectors are zero. With robot 2 at (1, 0.5) instead: centroid (0.5, 0.25), q =
    /// (-0.5, -0.25), (0.5, 0.25); a + ib = (1 + 0.5 i) / 2, so the places
    /// are c +- (0.5, 0.25): the robots again (a pair always fits), and
    /// the rotation is atan2(0.25, 0.5).
    #[test]
    fn the_scale_free_fit_by_hand() {
        let t = template(&[(1, 0.0, 0.0), (2, 2.0, 0.0)]);
        let u = unit_motions_scale_free(&[seen(1, 0.0, 0.0, 0.3), seen(2, 1.0, 0.0, 2.0)], &t, 0.0)
            .unwrap();
        assert!((u.scale - 0.5).abs() < 1e-12, "{u:?}");
        assert!(u.cost < 1e-24 && u.rotation.abs() < 1e-12);
        let u = unit_motions_scale_free(&[seen(1, 0.0, 0.0, 0.3), seen(2, 1.0, 0.5, 2.0)], &t, 0.0)
            .unwrap();
        assert!((u.rotation - 0.25f64.atan2(0.5)).abs() < 1e-12);
        assert!((u.scale - 1.25f64.sqrt() / 2.0).abs() < 1e-12);
        assert!(u.cost < 1e-24);
        // A floor of 0.8: the pair 1 apart is placed 1.6 apart about its
        // centroid, 0.3 to go each, outwards (robot 1, facing +x, backs
        // 0.3); the cost 1/2 (0.09 + 0.09).
        let f = unit_motions_scale_free(&[seen(1, 0.0, 0.0, 0.0), seen(2, 1.0, 0.0, 2.0)], &t, 0.8)
            .unwrap();
        assert!(
            (f.scale - 0.8).abs() < 1e-12 && (f.cost - 0.09).abs() < 1e-12,
            "{f:?}"
        );
        assert!((f.desired[0].x + 0.3).abs() < 1e-12 && (f.desired[1].x - 1.3).abs() < 1e-12);
        assert!((f.motions[0].ahead + 0.3).abs() < 1e-12 && f.motions[0].left.abs() < 1e-12);
        // Above the floor it changes nothing.
        let g = unit_motions_scale_free(&[seen(1, 0.0, 0.0, 0.0), seen(2, 1.0, 0.0, 2.0)], &t, 0.4)
            .unwrap();
        assert!((g.scale - 0.5).abs() < 1e-12 && g.cost < 1e-24);
        // The metric fit keeps the template's size: 0.5 m to go each.
        let m = unit_motions(&[seen(1, 0.0, 0.0, 0.3), seen(2, 1.0, 0.0, 2.0)], &t).unwrap();
        assert!((m.cost - 0.25).abs() < 1e-12 && m.scale == 1.0);
    }

    /// The scale-free fit is the least-squares similarity (the cost is
    /// quadratic in `s cos`, `s sin`: any step from the fit costs more),
    /// and when the view is scaled by 3, turned by 1 rad and moved (the
    /// robots' headings turned alike) its vectors in the robots' frames
    /// are 3 times as long, its cost 9 times, its desired points move
    /// with the view: a unit of length 3 times as short, nothing else.
    #[test]
    fn the_scale_free_fit_is_least_squares_and_does_not_see_the_camera() {
        let (pts, t, s) = scattered();
        let u = unit_motions_scale_free(&s, &t, 0.0).unwrap();
        let n = 4.0;
        let c = s.iter().fold((0.0, 0.0), |a, r| {
            (a.0 + r.point.x / n, a.1 + r.point.y / n)
        });
        let ct = pts
            .iter()
            .fold((0.0, 0.0), |a, p| (a.0 + p.1 / n, a.1 + p.2 / n));
        let cost = |a: f64, b: f64| -> f64 {
            s.iter()
                .zip(&pts)
                .map(|(r, p)| {
                    let (tx, ty) = (p.1 - ct.0, p.2 - ct.1);
                    let d = (c.0 + a * tx - b * ty, c.1 + b * tx + a * ty);
                    0.5 * ((d.0 - r.point.x).powi(2) + (d.1 - r.point.y).powi(2))
                })
                .sum()
        };
        let (a, b) = (u.scale * u.rotation.cos(), u.scale * u.rotation.sin());
        let best = cost(a, b);
        assert!((u.cost - best).abs() < 1e-12);
        for (da, db) in [(1e-4, 0.0), (-1e-4, 0.0), (0.0, 1e-4), (0.0, -1e-4)] {
            assert!(cost(a + da, b + db) > best);
        }
        // The same view scaled by 3, turned by 1 rad, moved by (5, -2).
        let (sn, cs) = 1.0f64.sin_cos();
        let moved: Vec<SeenRobot> = s
            .iter()
            .map(|r| {
                let (x, y) = (3.0 * r.point.x, 3.0 * r.point.y);
                seen(
                    r.id,
                    5.0 + cs * x - sn * y,
                    -2.0 + sn * x + cs * y,
                    r.heading + 1.0,
                )
            })
            .collect();
        let w = unit_motions_scale_free(&moved, &t, 0.0).unwrap();
        assert!((w.cost - 9.0 * u.cost).abs() < 1e-12 && (w.scale - 3.0 * u.scale).abs() < 1e-12);
        for (m, k) in u.motions.iter().zip(&w.motions) {
            assert!(
                (3.0 * m.ahead - k.ahead).abs() < 1e-12 && (3.0 * m.left - k.left).abs() < 1e-12
            );
        }
        let (d, e) = (u.desired[0], w.desired[0]);
        let (x, y) = (3.0 * d.x, 3.0 * d.y);
        assert!((e.x - (5.0 + cs * x - sn * y)).abs() < 1e-12);
        assert!((e.y - (-2.0 + sn * x + cs * y)).abs() < 1e-12);
    }

    #[test]
    fn bad_views_are_refused() {
        let t = template(&[(1, 0.0, 0.0), (2, 1.0, 0.0)]);
        assert_eq!(
            unit_motions(&[seen(1, 0.0, 0.0, 0.0), seen(7, 1.0, 0.0, 0.0)], &t),
            Err(UnitError::TooFewRobots(1))
        );
        assert_eq!(
            unit_motions(&[seen(1, 0.5, 0.5, 0.0), seen(2, 0.5, 0.5, 0.0)], &t),
            Err(UnitError::Degenerate)
        );
        assert_eq!(
            unit_motions(&[seen(1, f64::NAN, 0.0, 0.0), seen(2, 1.0, 0.0, 0.0)], &t),
            Err(UnitError::NotFinite(1))
        );
    }

    /// The paper's first case: S1 = {1, 2, 3}, S2 = {2, 3, 4}: one link
    /// sharing 2 and 3, a tree, every condition met. A third camera that
    /// sees 3, 4 and 5: still a path (cameras 0-1 share 2 and 3, 1-2
    /// share 3 and 4), but robot 3 is in three views, cameras 0 and 2
    /// share one robot (not linked, and not "exactly two"), and robot 6
    /// is uncovered. Two cameras sharing one robot: two components. Three
    /// in a ring, each pair sharing two: connected, not a tree.
    #[test]
    fn the_graph_conditions_by_hand() {
        let team = [1, 2, 3, 4];
        let g = CameraGraph::new([(0, vec![1, 2, 3]), (1, vec![2, 3, 4])]);
        let c = g.conditions(&team);
        assert_eq!(c.links, vec![(0, 1, vec![2, 3])]);
        assert!(c.connected() && c.covered() && c.tree());
        assert!(c.locally_stable() && c.globally_convergent());

        let g = CameraGraph::new([(0, vec![1, 2, 3]), (1, vec![2, 3, 4]), (2, vec![3, 4, 5])]);
        let c = g.conditions(&[1, 2, 3, 4, 5, 6]);
        assert_eq!(c.links, vec![(0, 1, vec![2, 3]), (1, 2, vec![3, 4])]);
        assert!(c.connected() && c.tree());
        assert_eq!(c.uncovered, vec![6]);
        assert_eq!(c.not_two, vec![(0, 2, 1)]);
        assert_eq!(c.in_three, vec![3]);
        assert!(!c.locally_stable() && !c.globally_convergent());

        // Two cameras sharing one robot: not linked, two components.
        let g = CameraGraph::new([(0, vec![1, 2]), (1, vec![2, 3])]);
        let c = g.conditions(&[1, 2, 3]);
        assert!(c.links.is_empty() && !c.connected() && !c.tree());
        assert_eq!(c.components, vec![vec![0], vec![1]]);

        // Three cameras in a cycle, each pair sharing two robots.
        let g = CameraGraph::new([
            (0, vec![1, 2, 3, 4]),
            (1, vec![3, 4, 5, 6]),
            (2, vec![5, 6, 1, 2]),
        ]);
        let c = g.conditions(&[1, 2, 3, 4, 5, 6]);
        assert_eq!(c.links.len(), 3);
        assert!(c.connected() && !c.tree() && c.not_two.is_empty() && c.in_three.is_empty());
        assert!(c.locally_stable() && !c.globally_convergent());
    }
}
