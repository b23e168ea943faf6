//! The robots' kinematics as the controller models them (eq. 13: `x' = -v
//! sin(phi)`, `y' = v cos(phi)`, `phi' = omega`): where a command takes a
//! robot ([`drive`]), and the velocity caps every command is scaled into
//! ([`Limits`]). Below both the law ([`crate::control`]) and the filter's
//! prediction ([`crate::filter`]), which use them.

use crate::geometry::{wrap_angle, RectifiedPoint};

/// Velocity limits. `None` means no limit on that quantity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Limits {
    /// Largest |v|, rectified units per second (m/s when the size is known).
    pub max_linear: Option<f64>,
    /// Largest |omega|, rad/s.
    pub max_angular: Option<f64>,
}

impl Limits {
    /// Scales `(v, omega)` by one common factor so that both are within the
    /// limits: the path's curvature `omega / v` is kept.
    pub fn saturate(&self, v: f64, omega: f64) -> (f64, f64) {
        let mut k: f64 = 1.0;
        if let Some(m) = self.max_linear {
            if v.abs() > m {
                k = k.min(m / v.abs());
            }
        }
        if let Some(m) = self.max_angular {
            if omega.abs() > m {
                k = k.min(m / omega.abs());
            }
        }
        (v * k, omega * k)
    }
}

/// Where a unicycle at `p` with heading `phi` (from `+y`, counter-clockwise)
/// is after `dt` at constant `(v, omega)`: the exact arc.
pub fn drive(p: RectifiedPoint, phi: f64, v: f64, omega: f64, dt: f64) -> (RectifiedPoint, f64) {
    if !(dt > 0.0) {
        return (p, phi);
    }
    let phi1 = phi + omega * dt;
    if omega.abs() < 1e-9 {
        let (s, c) = phi.sin_cos();
        return (
            RectifiedPoint::new(p.x - v * dt * s, p.y + v * dt * c),
            phi1,
        );
    }
    let r = v / omega;
    (
        RectifiedPoint::new(
            p.x + r * (phi1.cos() - phi.cos()),
            p.y + r * (phi1.sin() - phi.sin()),
        ),
        wrap_angle(phi1),
    )
}
