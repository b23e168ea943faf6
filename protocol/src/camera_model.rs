//! The pinhole camera model of a [`CameraPose`] and its [`Intrinsics`], both
//! ways: [`project`] takes a world point to its pixel (`K [R | t]` with the
//! first radial distortion term), [`pixel_to_floor`] takes a pixel back to
//! the floor point it sees. The virtual camera projects with the first;
//! the live view and the figures cast desired pixels onto the floor with
//! the second. Plain arithmetic on the wire types: no linear-algebra crate.

use crate::observation::PixelPoint;
use crate::world_to_camera::{CameraPose, Intrinsics};

/// `m v` for a 3x3 matrix given by rows.
fn mul(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2])
}

/// `m^T v` for a 3x3 matrix given by rows.
fn mul_transposed(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| m[0][i] * v[0] + m[1][i] * v[1] + m[2][i] * v[2])
}

/// Projects a world point to pixels; `None` behind the camera (or on its
/// focal plane) or outside the image.
pub fn project(pose: &CameraPose, intrinsics: &Intrinsics, world: [f64; 3]) -> Option<PixelPoint> {
    let c = pose.position_m;
    let xc = mul(
        &pose.world_to_camera,
        [world[0] - c[0], world[1] - c[1], world[2] - c[2]],
    );
    if !(xc[2] > 1e-9) {
        return None;
    }
    let (x, y) = (xc[0] / xc[2], xc[1] / xc[2]);
    let d = 1.0 + intrinsics.radial_k1 * (x * x + y * y);
    let p = PixelPoint::new(
        intrinsics.focal_px * x * d + intrinsics.principal_point[0],
        intrinsics.focal_px * y * d + intrinsics.principal_point[1],
    );
    intrinsics.image_size.contains(p).then_some(p)
}

/// The direction, in floor (world) axes, of the ray through pixel `(u, v)`
/// (not normalised: its camera `z` is 1). The radial distortion is
/// inverted by fixed-point iteration.
pub fn pixel_ray(pose: &CameraPose, k: &Intrinsics, u: f64, v: f64) -> [f64; 3] {
    let (xd, yd) = (
        (u - k.principal_point[0]) / k.focal_px,
        (v - k.principal_point[1]) / k.focal_px,
    );
    let (mut x, mut y) = (xd, yd);
    for _ in 0..20 {
        let d = 1.0 + k.radial_k1 * (x * x + y * y);
        x = xd / d;
        y = yd / d;
    }
    // The rotation is orthonormal by construction (the world builds it
    // so): its transpose is its inverse.
    mul_transposed(&pose.world_to_camera, [x, y, 1.0])
}

/// Where the ray through pixel `(u, v)` meets the floor (`z = 0`), `None`
/// at or above the horizon; and the ray's direction ([`pixel_ray`]).
pub fn pixel_to_floor(
    pose: &CameraPose,
    k: &Intrinsics,
    u: f64,
    v: f64,
) -> (Option<[f64; 2]>, [f64; 3]) {
    let dir = pixel_ray(pose, k, u, v);
    let c = pose.position_m;
    let hit = (dir[2] < -1e-9).then(|| {
        let t = -c[2] / dir[2];
        [c[0] + t * dir[0], c[1] + t * dir[1]]
    });
    (hit, dir)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observation::ImageSize;

    /// A camera 2.5 m up, looking down and tilted 30 degrees about its x
    /// axis, with distortion. Rows of `tilt * diag(1, -1, -1)`, by hand.
    fn camera() -> (CameraPose, Intrinsics) {
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        (
            CameraPose {
                position_m: [1.0, -0.5, 2.5],
                world_to_camera: [[1.0, 0.0, 0.0], [0.0, -c, s], [0.0, -s, -c]],
            },
            Intrinsics {
                focal_px: 800.0,
                principal_point: [640.0, 480.0],
                image_size: ImageSize::new(1280, 960),
                radial_k1: -0.08,
            },
        )
    }

    #[test]
    fn a_camera_looking_straight_down_sees_by_hand_computed_pixels() {
        // 2 m up, image x along floor x, image y along floor -y: a floor
        // point (dx, dy) from below the camera is at f dx / 2, -f dy / 2.
        let pose = CameraPose {
            position_m: [0.5, 0.25, 2.0],
            world_to_camera: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
        };
        let k = Intrinsics {
            radial_k1: 0.0,
            ..camera().1
        };
        let p = project(&pose, &k, [0.9, 0.05, 0.0]).expect("in view");
        assert!((p.u - (640.0 + 800.0 * 0.4 / 2.0)).abs() < 1e-9, "{p:?}");
        assert!((p.v - (480.0 + 800.0 * 0.2 / 2.0)).abs() < 1e-9, "{p:?}");
        let (floor, dir) = pixel_to_floor(&pose, &k, 640.0, 480.0);
        assert_eq!(floor, Some([0.5, 0.25]));
        assert_eq!(dir, [0.0, 0.0, -1.0]);
        // Behind the camera, and outside the image.
        assert!(project(&pose, &k, [0.5, 0.25, 3.0]).is_none());
        assert!(project(&pose, &k, [5.0, 0.0, 0.0]).is_none());
    }

    #[test]
    fn a_pixel_goes_back_to_the_floor_point_the_camera_projected() {
        let (pose, k) = camera();
        for (u, v) in [
            (100.0, 100.0),
            (640.0, 480.0),
            (1200.0, 900.0),
            (300.0, 800.0),
        ] {
            let (floor, _) = pixel_to_floor(&pose, &k, u, v);
            let p = floor.expect("on the floor");
            let px = project(&pose, &k, [p[0], p[1], 0.0]).expect("in view");
            assert!(
                (px.u - u).abs() < 1e-6 && (px.v - v).abs() < 1e-6,
                "({u}, {v}) -> {p:?} -> {px:?}"
            );
        }
        // Above the horizon: no floor point.
        let level = CameraPose {
            position_m: [0.0, 0.0, 1.0],
            world_to_camera: [[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]],
        };
        assert!(pixel_to_floor(&level, &k, 640.0, 100.0).0.is_none());
    }
}
