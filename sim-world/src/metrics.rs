//! Ground-truth formation measures, computed on the floor from the world's
//! true poses (independent of the camera and the controller's estimates).

use controller_node::geometry::{wrap_angle, RectifiedPoint};
use protocol::RobotPose;

/// RMS distance between the robots and the target shape after the best
/// rigid alignment (rotation and translation) of the shape onto them, as a
/// percentage of the shape's RMS radius. `current` and `target` are paired
/// by index.
pub fn rigid_error_percent(current: &[RobotPose], target: &[RobotPose]) -> f64 {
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
    let (cs, sn) = (phi.cos(), phi.sin());
    let (mut err, mut rad) = (0.0, 0.0);
    for (p, q) in current.iter().zip(target) {
        let (qx, qy) = (q.x_m - t.0, q.y_m - t.1);
        let (rx, ry) = (cs * qx - sn * qy, sn * qx + cs * qy);
        err += (p.x_m - c.0 - rx).powi(2) + (p.y_m - c.1 - ry).powi(2);
        rad += qx * qx + qy * qy;
    }
    100.0 * (err / rad).sqrt()
}

/// The paper's measure on the floor: mean relative error of every
/// inter-robot distance against the target's, percent.
pub fn distance_error_percent(current: &[RobotPose], target: &[RobotPose]) -> f64 {
    let pts = |p: &[RobotPose]| {
        p.iter()
            .map(|q| RectifiedPoint::new(q.x_m, q.y_m))
            .collect::<Vec<_>>()
    };
    controller_node::formation::distance_error_percent(&pts(current), &pts(target))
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
