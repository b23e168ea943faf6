//! Several control units, one robot (Aranda et al., IEEE T-RO 31(4),
//! 2015, section III): each unit whose camera sees the robot sends it a
//! motion vector in the robot's own frame (`controller_node::multicam`);
//! the robot sums the fresh ones, `M_g = sum_j M_j`, and drives by the
//! paper's law (5):
//!
//! ```text
//! alpha = atan2(left, ahead)          (the vector's angle from the heading)
//! rho   = |M_g|
//! v     = k_v sign(cos alpha) rho     (forwards or backwards, whichever faces it)
//! omega = k_w wrap(alpha - alpha_d),  alpha_d = 0 if |alpha| <= pi/2, else pi
//! ```
//!
//! (The paper writes `v = -k_v sign(cos alpha_m) rho_m` and `omega =
//! k_w (alpha_d - alpha_m)` with `alpha_m` the heading less the vector's
//! image angle, measured the other way: the same law.) The law does not
//! control the final heading. A vector older than its own validity is
//! dropped; with none fresh the robot gets no command (the agent's
//! watchdog then stops it, as for a missing command). [`Combiner::command`]
//! is the sum as one [`VelocityCommand`] of the agent's own numbering,
//! valid while every vector in it is, which the agent applies through its
//! usual caps, watchdog and stop rules (`crate::step`). Pure: time is
//! passed in.
//!
//! **Scale-free units** (Aranda et al., IEEE TCST 27(4), 2019, eq. (4)):
//! each unit's vector is in that unit's own unknown scale `r_j`, and
//! tells the distances, in that scale, from the robot to robots the unit
//! sees (`UnitMotion::scale_refs`). Two units `j` and `k` that both see
//! the robot see another robot in common (the paper's TC3), so the robot
//! knows their scales' ratio `r_kj = r_k / r_j`: the sum of the distances
//! to their common robots by `k` over that by `j`. The sum is then
//!
//! ```text
//! M_g = 1 / |C| sum_j (sum_k r_kj) M_j      (r_jj = 1)
//! ```
//!
//! that is `r sum_j (x_d,j - x)` with `r` the mean of the units' scales:
//! every unit's vector enters at one scale (the paper's eq. (5)). Two
//! units that tell of no robot in common (or a metric unit, which tells
//! of none) count `r_kj = 1`, and the sum says how many such pairs it
//! had ([`Sum::unscaled`]).

use protocol::{RobotId, VelocityCommand};

/// One unit's vector for this robot.
#[derive(Debug, Clone, PartialEq)]
pub struct UnitVector {
    /// The unit's camera.
    pub camera: String,
    /// The unit's frame it answers.
    pub frame: u64,
    /// When the unit's frame was taken, seconds on the agent's clock.
    pub stamp_s: f64,
    /// How long after `stamp_s` it counts, seconds.
    pub valid_for_s: f64,
    /// Metres ahead of the robot.
    pub ahead: f64,
    /// Metres to its left.
    pub left: f64,
    /// The robots near it that the unit saw (for [`crate::avoid`]).
    pub neighbours: Vec<protocol::Neighbour>,
    /// Scale-free units: the distances to robots the unit sees, in the
    /// vector's units (module docs); empty for a metric unit.
    pub scale_refs: Vec<protocol::ScaleRef>,
}

pub use protocol::controller_to_agent::{law, MotionGains};

/// The sum of the fresh vectors, as [`Combiner::sum`] gives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sum {
    /// `[ahead, left]`, metres.
    pub vector: [f64; 2],
    /// How many units' vectors.
    pub units: usize,
    /// The oldest stamp among them.
    pub oldest_s: f64,
    /// When the first of them runs out.
    pub expires_s: f64,
    /// The newest frame among them.
    pub frame: u64,
    /// Pairs of them without a scale ratio (neither metric nor sharing a
    /// scale reference), each counted once: summed as if of one scale.
    pub unscaled: usize,
}

/// `r_kj = r_k / r_j` of two units' vectors (module docs): the sum of
/// `k`'s distances to the robots both tell of over `j`'s; `None` when
/// they tell of none in common.
pub fn scale_ratio(k: &[protocol::ScaleRef], j: &[protocol::ScaleRef]) -> Option<f64> {
    let (mut dk, mut dj) = (0.0, 0.0);
    for a in k {
        if let Some(b) = j.iter().find(|b| b.robot_id == a.robot_id) {
            dk += a.distance;
            dj += b.distance;
        }
    }
    (dj > 0.0 && dk > 0.0).then(|| dk / dj)
}

/// The vectors a robot has, the newest of each unit, in camera order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Combiner {
    latest: Vec<UnitVector>,
}

impl Combiner {
    /// A unit's vector: it replaces that unit's older one; an older or
    /// non-finite one is ignored (told by `false`).
    pub fn receive(&mut self, v: UnitVector) -> bool {
        if !(v.stamp_s.is_finite()
            && v.valid_for_s > 0.0
            && v.valid_for_s.is_finite()
            && v.ahead.is_finite()
            && v.left.is_finite())
        {
            return false;
        }
        match self.latest.iter_mut().find(|u| u.camera == v.camera) {
            Some(u) if u.stamp_s >= v.stamp_s => false,
            Some(u) => {
                *u = v;
                true
            }
            None => {
                // Kept in camera order, whatever order they came in: the
                // sum and the neighbours' merge (a tie of stamps goes to
                // the first) are then the same in every run, bit for bit.
                let at = self.latest.partition_point(|u| u.camera < v.camera);
                self.latest.insert(at, v);
                true
            }
        }
    }

    /// The sum at `now_s` of the vectors still valid (the others
    /// dropped); `None` when none is.
    pub fn sum(&mut self, now_s: f64) -> Option<Sum> {
        // Neither too old nor from too far ahead (a unit whose clock runs
        // ahead; the agent refuses its commands too).
        self.latest
            .retain(|u| (now_s - u.stamp_s).abs() <= u.valid_for_s);
        let first = self.latest.first()?;
        let mut s = Sum {
            vector: [0.0, 0.0],
            units: 0,
            oldest_s: first.stamp_s,
            expires_s: first.stamp_s + first.valid_for_s,
            frame: first.frame,
            unscaled: 0,
        };
        let n = self.latest.len();
        for (a, u) in self.latest.iter().enumerate() {
            // sum_k r_kj over the units k (r_jj = 1), over |C|.
            let mut weight = 1.0;
            for (b, other) in self.latest.iter().enumerate().filter(|&(b, _)| b != a) {
                let scaled = !u.scale_refs.is_empty() && !other.scale_refs.is_empty();
                match scaled
                    .then(|| scale_ratio(&other.scale_refs, &u.scale_refs))
                    .flatten()
                {
                    Some(r) => weight += r,
                    None => {
                        weight += 1.0;
                        if scaled && b > a {
                            s.unscaled += 1;
                        }
                    }
                }
            }
            let w = weight / n as f64;
            s.vector = [s.vector[0] + w * u.ahead, s.vector[1] + w * u.left];
            s.units += 1;
            s.oldest_s = s.oldest_s.min(u.stamp_s);
            s.expires_s = s.expires_s.min(u.stamp_s + u.valid_for_s);
            s.frame = s.frame.max(u.frame);
        }
        Some(s)
    }

    /// The neighbours the fresh vectors tell of, each once
    /// ([`crate::avoid::merge`]), as of the last [`Combiner::sum`].
    pub fn neighbours(&self) -> Vec<protocol::Neighbour> {
        crate::avoid::merge(
            self.latest
                .iter()
                .map(|u| (u.stamp_s, u.neighbours.as_slice())),
        )
    }

    /// The command `(v, omega)` at `now_s` by the law (5), or `None` with
    /// no fresh vector.
    pub fn law_at(&mut self, now_s: f64, gains: MotionGains) -> Option<(f64, f64)> {
        self.sum(now_s).map(|s| law(s.vector, gains))
    }

    /// The sum at `now_s` as robot `robot`'s command number `sequence`:
    /// stamped with its oldest vector's stamp and valid until the first
    /// of them runs out; `None` with no fresh vector.
    pub fn command(
        &mut self,
        robot: RobotId,
        sequence: u64,
        now_s: f64,
        gains: MotionGains,
    ) -> Option<VelocityCommand> {
        let s = self.sum(now_s)?;
        let (v, w) = law(s.vector, gains);
        Some(VelocityCommand {
            robot_id: robot,
            sequence,
            frame: s.frame,
            stamp_s: s.oldest_s,
            valid_for_s: s.expires_s - s.oldest_s,
            linear_mps: v,
            angular_radps: w,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: MotionGains = MotionGains { k_v: 0.5, k_w: 2.0 };

    fn unit(camera: &str, stamp_s: f64, ahead: f64, left: f64) -> UnitVector {
        UnitVector {
            camera: camera.into(),
            frame: (stamp_s * 10.0).round() as u64,
            stamp_s,
            valid_for_s: 0.5,
            ahead,
            left,
            neighbours: Vec::new(),
            scale_refs: Vec::new(),
        }
    }

    /// By hand: straight ahead 0.2 m: v = 0.5 x 0.2 = 0.1, no turn;
    /// straight behind: v = -0.1, no turn; 0.3 ahead and 0.3 to the left
    /// (45 degrees): v = 0.5 x 0.4243 = 0.2121, omega = 2 x pi/4 = 1.5708;
    /// 0.3 behind and 0.3 to the left (135 degrees): backwards, v =
    /// -0.2121, omega = 2 x (3pi/4 - pi) = -1.5708 (the rear turns to
    /// it); exactly to the side: no translation, a turn of 2 x pi/2.
    #[test]
    fn the_law_by_hand() {
        let (v, w) = law([0.2, 0.0], G);
        assert!((v - 0.1).abs() < 1e-12 && w.abs() < 1e-12);
        let (v, w) = law([-0.2, 0.0], G);
        assert!((v + 0.1).abs() < 1e-12 && w.abs() < 1e-12);
        let half_pi = std::f64::consts::FRAC_PI_2;
        let (v, w) = law([0.3, 0.3], G);
        assert!((v - 0.212_132_034).abs() < 1e-9 && (w - half_pi).abs() < 1e-12);
        let (v, w) = law([-0.3, 0.3], G);
        assert!((v + 0.212_132_034).abs() < 1e-9 && (w + half_pi).abs() < 1e-12);
        let (v, w) = law([0.0, 0.3], G);
        assert!(v.abs() < 1e-12 && (w - std::f64::consts::PI).abs() < 1e-12);
        assert_eq!(law([0.0, 0.0], G), (0.0, 0.0));
    }

    /// Two units' vectors sum; a newer one from a unit replaces its older
    /// one, an older or non-finite one is ignored; a vector older than its
    /// validity is dropped, and with none fresh there is no command.
    #[test]
    fn fresh_vectors_sum_and_stale_ones_drop() {
        let mut c = Combiner::default();
        assert!(c.receive(unit("a", 1.0, 0.1, 0.0)));
        assert!(c.receive(unit("b", 1.1, 0.0, 0.2)));
        let s = c.sum(1.2).unwrap();
        assert_eq!((s.vector, s.units), ([0.1, 0.2], 2));
        assert!(c.receive(unit("a", 1.3, 0.3, 0.0)));
        assert!(!c.receive(unit("a", 1.2, 9.0, 9.0)));
        assert!(!c.receive(unit("b", 1.4, f64::NAN, 0.0)));
        assert!(!c.receive(UnitVector {
            valid_for_s: 0.0,
            ..unit("c", 1.4, 0.1, 0.0)
        }));
        let s = c.sum(1.4).unwrap();
        assert_eq!((s.vector, s.units), ([0.3, 0.2], 2));
        // At 1.65 unit b's vector (1.1) is 0.55 s old: dropped.
        let s = c.sum(1.65).unwrap();
        assert_eq!((s.vector, s.units), ([0.3, 0.0], 1));
        let (v, w) = c.law_at(1.65, G).unwrap();
        assert!((v - 0.15).abs() < 1e-12 && w.abs() < 1e-12);
        assert_eq!(c.law_at(2.0, G), None);
        assert_eq!(c.sum(2.0), None);
    }

    /// The sum as a command: stamped with the oldest vector, valid until
    /// the first runs out, the newest frame; by hand, a at 1.0 s (valid
    /// 0.5) and b at 1.2 s (valid 0.1): stamp 1.0, valid until 1.3, so
    /// 0.3 s; 0.2 ahead + 0.2 left: v = 0.5 x 0.2828 = 0.1414, omega = 2 x
    /// pi/4.
    #[test]
    fn the_sum_is_one_command_valid_while_all_its_vectors_are() {
        let mut c = Combiner::default();
        c.receive(unit("a", 1.0, 0.2, 0.0));
        c.receive(UnitVector {
            valid_for_s: 0.1,
            ..unit("b", 1.2, 0.0, 0.2)
        });
        let cmd = c.command(4, 17, 1.25, G).unwrap();
        assert_eq!((cmd.robot_id, cmd.sequence, cmd.frame), (4, 17, 12));
        assert_eq!(cmd.stamp_s, 1.0);
        assert!((cmd.valid_for_s - 0.3).abs() < 1e-12);
        assert!((cmd.linear_mps - 0.141_421_356).abs() < 1e-9);
        assert!((cmd.angular_radps - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // At 1.31 b has run out: a alone, valid until 1.5.
        let cmd = c.command(4, 18, 1.31, G).unwrap();
        assert!((cmd.valid_for_s - 0.5).abs() < 1e-12 && cmd.angular_radps.abs() < 1e-12);
    }

    fn refs(r: &[(RobotId, f64)]) -> Vec<protocol::ScaleRef> {
        r.iter()
            .map(|&(robot_id, distance)| protocol::ScaleRef { robot_id, distance })
            .collect()
    }

    /// Scale-free units by hand (TCST 2019, eq. (4)-(6)). The robot is
    /// 1 m from robot 7; unit a's scale is 2 per metre, unit b's 6: a
    /// tells of robot 7 at 2 (and of robot 8, which b does not see), b at
    /// 6, so r_ba = 3 and r_ab = 1/3. Both want it 0.1 m ahead (a: 0.2,
    /// b: 0.6), a also 0.05 m to the left (0.1). The sum is 1/2 [(1 + 3)
    /// (0.2, 0.1) + (1 + 1/3) (0.6, 0)] = (0.8, 0.2): the mean scale 4
    /// times the metric sum (0.2, 0.05). Without a common robot the pair
    /// sums unscaled and is counted; metric units sum as before.
    #[test]
    fn scale_free_vectors_are_rescaled_by_their_units_distances() {
        let mut c = Combiner::default();
        c.receive(UnitVector {
            scale_refs: refs(&[(8, 1.0), (7, 2.0)]),
            ..unit("a", 1.0, 0.2, 0.1)
        });
        c.receive(UnitVector {
            scale_refs: refs(&[(7, 6.0)]),
            ..unit("b", 1.0, 0.6, 0.0)
        });
        let s = c.sum(1.1).unwrap();
        assert!(
            (s.vector[0] - 0.8).abs() < 1e-12 && (s.vector[1] - 0.2).abs() < 1e-12,
            "{s:?}"
        );
        assert_eq!((s.units, s.unscaled), (2, 0));
        assert_eq!(
            scale_ratio(&refs(&[(7, 6.0)]), &refs(&[(7, 2.0), (8, 1.0)])),
            Some(3.0)
        );
        // Several common robots: the ratio of the sums, (3 + 9) / (1 + 2).
        assert_eq!(
            scale_ratio(&refs(&[(7, 3.0), (9, 9.0)]), &refs(&[(9, 2.0), (7, 1.0)])),
            Some(4.0)
        );
        assert_eq!(scale_ratio(&refs(&[(7, 3.0)]), &refs(&[(9, 2.0)])), None);
        // b tells of robot 9 only: no ratio, the plain sum, one pair told.
        c.receive(UnitVector {
            scale_refs: refs(&[(9, 6.0)]),
            ..unit("b", 1.05, 0.6, 0.0)
        });
        let s = c.sum(1.1).unwrap();
        assert!(
            (s.vector[0] - 0.8).abs() < 1e-12 && (s.vector[1] - 0.1).abs() < 1e-12,
            "{s:?}"
        );
        assert_eq!(s.unscaled, 1);
        // One scale-free unit alone: its vector as it is.
        let mut one = Combiner::default();
        one.receive(UnitVector {
            scale_refs: refs(&[(7, 2.0)]),
            ..unit("a", 1.0, 0.2, 0.1)
        });
        assert_eq!(one.sum(1.1).unwrap().vector, [0.2, 0.1]);
    }
}
