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
    /// when a wheel would exceed its limit. Always finite: a NaN or
    /// infinite input is a stop, and `(v, omega)` are first scaled (together)
    /// into what the wheels can reach, so that no huge finite value
    /// overflows.
    pub fn wheels(&self, linear_mps: f64, angular_radps: f64) -> WheelSpeeds {
        if !(linear_mps.is_finite() && angular_radps.is_finite()) {
            return WheelSpeeds::STOP;
        }
        let reach_v = self.max_wheel_radps * self.wheel_radius_m;
        let reach_omega = 2.0 * reach_v / self.wheel_base_m;
        // reach / |x| rather than |x| / reach: no overflow near f64::MAX.
        let k = (reach_v / linear_mps.abs())
            .min(reach_omega / angular_radps.abs())
            .min(1.0);
        let (linear_mps, angular_radps) = (linear_mps * k, angular_radps * k);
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

    #[test]
    fn any_input_gives_finite_wheel_speeds_within_the_limit() {
        let d = DiffDrive::KHEPERA_III;
        let huge = [f64::MAX, -f64::MAX, 1e308, -1e308, 1e300, 5e-324, 0.0];
        for &v in &huge {
            for &om in &huge {
                let w = d.wheels(v, om);
                assert!(
                    w.left_radps.is_finite() && w.right_radps.is_finite(),
                    "{v} {om}: {w:?}"
                );
                let peak = w.left_radps.abs().max(w.right_radps.abs());
                assert!(peak <= d.max_wheel_radps * (1.0 + 1e-12), "{v} {om}: {w:?}");
            }
        }
        // Huge omega alone: a turn in place at the wheel limit, by hand
        // (left = -right = max).
        let w = d.wheels(0.0, 1e308);
        assert!((w.right_radps - d.max_wheel_radps).abs() < 1e-9, "{w:?}");
        assert!((w.left_radps + d.max_wheel_radps).abs() < 1e-9, "{w:?}");
        // Curvature kept when scaled from a huge command: omega / v = 2.
        let (v, om) = d.body(d.wheels(1e300, 2e300));
        assert!((om / v - 2.0).abs() < 1e-9, "{v} {om}");
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(d.wheels(bad, 0.1), WheelSpeeds::STOP);
            assert_eq!(d.wheels(0.01, bad), WheelSpeeds::STOP);
        }
    }
}
