//! Differential-drive kinematics: `(v, omega)` to wheel speeds and back,
//! with wheel-speed limits applied so that the curvature is kept.

use protocol::WheelSpeeds;

/// A differential-drive robot's geometry and wheel limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiffDrive {
    /// Distance between the wheels' contact points, metres.
    pub wheel_base_m: f64,
    /// Wheel radius, metres.
    pub wheel_radius_m: f64,
    /// Largest wheel speed, rad/s.
    pub max_wheel_radps: f64,
}

impl DiffDrive {
    /// The K-Team Khepera III of the paper's experiments: 88.4 mm wheel base,
    /// 20.5 mm wheel radius, 0.5 m/s top speed.
    pub const KHEPERA_III: Self = Self {
        wheel_base_m: 0.0884,
        wheel_radius_m: 0.0205,
        max_wheel_radps: 0.5 / 0.0205,
    };

    /// Wheel speeds for `(v, omega)`, scaled down together (curvature kept)
    /// when a wheel would exceed its limit.
    pub fn wheels(&self, linear_mps: f64, angular_radps: f64) -> WheelSpeeds {
        let half = self.wheel_base_m / 2.0;
        let left = (linear_mps - angular_radps * half) / self.wheel_radius_m;
        let right = (linear_mps + angular_radps * half) / self.wheel_radius_m;
        let peak = left.abs().max(right.abs());
        let k = if peak > self.max_wheel_radps {
            self.max_wheel_radps / peak
        } else {
            1.0
        };
        WheelSpeeds {
            left_radps: left * k,
            right_radps: right * k,
        }
    }

    /// `(v, omega)` that wheel speeds produce, with the wheel limit applied.
    pub fn body(&self, wheels: WheelSpeeds) -> (f64, f64) {
        let clamp = |w: f64| w.clamp(-self.max_wheel_radps, self.max_wheel_radps);
        let (l, r) = (clamp(wheels.left_radps), clamp(wheels.right_radps));
        let v = self.wheel_radius_m * (l + r) / 2.0;
        let omega = self.wheel_radius_m * (r - l) / self.wheel_base_m;
        (v, omega)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_limits() {
        let d = DiffDrive::KHEPERA_III;
        let w = d.wheels(0.03, 0.2);
        let (v, om) = d.body(w);
        assert!((v - 0.03).abs() < 1e-12 && (om - 0.2).abs() < 1e-12);
        // By hand: left = (0.03 - 0.2 * 0.0442) / 0.0205.
        assert!((w.left_radps - (0.03 - 0.2 * 0.0442) / 0.0205).abs() < 1e-12);
        // Far beyond the limit: scaled, curvature kept.
        let w = d.wheels(2.0, 10.0);
        assert!(w.left_radps.abs().max(w.right_radps.abs()) <= d.max_wheel_radps + 1e-12);
        let (v, om) = d.body(w);
        assert!((om / v - 5.0).abs() < 1e-9);
    }
}
