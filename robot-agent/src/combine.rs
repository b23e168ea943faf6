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
//! control the final heading. A vector older than its validity is
//! dropped; with none fresh the robot gets no command (the agent's
//! watchdog then stops it, as for a missing command). Pure: time is
//! passed in.

/// One unit's vector for this robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnitVector {
    /// The unit's camera.
    pub camera: u32,
    /// When the unit's frame was taken, seconds on the agent's clock.
    pub stamp_s: f64,
    /// Metres ahead of the robot.
    pub ahead: f64,
    /// Metres to its left.
    pub left: f64,
}

/// The law's gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionGains {
    /// `k_v`, 1/s.
    pub k_v: f64,
    /// `k_w`, 1/s.
    pub k_w: f64,
}

/// The vectors a robot has, the newest of each unit.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Combiner {
    latest: Vec<UnitVector>,
}

impl Combiner {
    /// A unit's vector: it replaces that unit's older one; an older or
    /// non-finite one is ignored (told by `false`).
    pub fn receive(&mut self, v: UnitVector) -> bool {
        if !(v.stamp_s.is_finite() && v.ahead.is_finite() && v.left.is_finite()) {
            return false;
        }
        match self.latest.iter_mut().find(|u| u.camera == v.camera) {
            Some(u) if u.stamp_s >= v.stamp_s => false,
            Some(u) => {
                *u = v;
                true
            }
            None => {
                self.latest.push(v);
                true
            }
        }
    }

    /// The sum of the vectors not older than `valid_s` at `now_s` (the
    /// older ones dropped), with how many were summed; `None` when none is
    /// fresh.
    pub fn sum(&mut self, now_s: f64, valid_s: f64) -> Option<([f64; 2], usize)> {
        self.latest
            .retain(|u| now_s - u.stamp_s <= valid_s && u.stamp_s <= now_s + valid_s);
        if self.latest.is_empty() {
            return None;
        }
        let s = self
            .latest
            .iter()
            .fold([0.0, 0.0], |a, u| [a[0] + u.ahead, a[1] + u.left]);
        Some((s, self.latest.len()))
    }

    /// The command `(v, omega)` at `now_s` by the law (5), or `None` with
    /// no fresh vector.
    pub fn command(&mut self, now_s: f64, valid_s: f64, gains: MotionGains) -> Option<(f64, f64)> {
        self.sum(now_s, valid_s).map(|(m, _)| law(m, gains))
    }
}

/// The paper's law (5) for a summed vector `[ahead, left]`, metres:
/// `(v, omega)` in m/s and rad/s (module docs).
pub fn law(m: [f64; 2], g: MotionGains) -> (f64, f64) {
    let rho = m[0].hypot(m[1]);
    if rho == 0.0 {
        return (0.0, 0.0);
    }
    let alpha = m[1].atan2(m[0]);
    // sign(cos alpha), exactly 0 for a vector square to the heading (whose
    // cosine in floating point is not).
    let side = alpha.abs().total_cmp(&std::f64::consts::FRAC_PI_2);
    let sign = match side {
        std::cmp::Ordering::Less => 1.0,
        std::cmp::Ordering::Greater => -1.0,
        std::cmp::Ordering::Equal => 0.0,
    };
    let alpha_d = if alpha.abs() <= std::f64::consts::FRAC_PI_2 {
        0.0
    } else {
        std::f64::consts::PI
    };
    (g.k_v * sign * rho, g.k_w * wrap(alpha - alpha_d))
}

fn wrap(a: f64) -> f64 {
    let r = a.rem_euclid(std::f64::consts::TAU);
    if r > std::f64::consts::PI {
        r - std::f64::consts::TAU
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: MotionGains = MotionGains { k_v: 0.5, k_w: 2.0 };

    fn unit(camera: u32, stamp_s: f64, ahead: f64, left: f64) -> UnitVector {
        UnitVector {
            camera,
            stamp_s,
            ahead,
            left,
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
        assert!(c.receive(unit(0, 1.0, 0.1, 0.0)));
        assert!(c.receive(unit(1, 1.1, 0.0, 0.2)));
        assert_eq!(c.sum(1.2, 0.5), Some(([0.1, 0.2], 2)));
        assert!(c.receive(unit(0, 1.3, 0.3, 0.0)));
        assert!(!c.receive(unit(0, 1.2, 9.0, 9.0)));
        assert!(!c.receive(unit(1, 1.4, f64::NAN, 0.0)));
        assert_eq!(c.sum(1.4, 0.5), Some(([0.3, 0.2], 2)));
        // At 1.65 unit 1's vector (1.1) is 0.55 s old: dropped.
        assert_eq!(c.sum(1.65, 0.5), Some(([0.3, 0.0], 1)));
        let (v, w) = c.command(1.65, 0.5, G).unwrap();
        assert!((v - 0.15).abs() < 1e-12 && w.abs() < 1e-12);
        assert_eq!(c.command(2.0, 0.5, G), None);
        assert_eq!(c.sum(2.0, 0.5), None);
    }
}
