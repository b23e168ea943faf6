//! Test support: an independent pinhole camera `K [R | t]` looking at the
//! floor (`Z = 0`, `Z` up), seeded random poses, and observation builders.
#![allow(dead_code)]

use nalgebra::{Matrix3, Rotation3, Vector3};
use protocol::{ImageObservations, ImageSize, LandmarkObservation, PixelPoint, RobotObservation};
use rand::Rng;

/// Image width and height used by the tests.
pub const WIDTH: u32 = 1280;
/// Image height.
pub const HEIGHT: u32 = 960;
/// Pixel pitch, metres (a 1/3" 1280x960 sensor).
pub const PIXEL_PITCH: f64 = 3.75e-6;

/// A pinhole camera.
#[derive(Debug, Clone, Copy)]
pub struct Pinhole {
    /// Intrinsics.
    pub k: Matrix3<f64>,
    /// World-to-camera rotation.
    pub r: Matrix3<f64>,
    /// Camera centre in the world.
    pub centre: Vector3<f64>,
    /// Mirror the image horizontally.
    pub mirrored: bool,
}

impl Pinhole {
    /// A camera looking at `look_at` on the floor from height `height`,
    /// optical axis `tilt` from the vertical, turned by `yaw` about the
    /// vertical and by `roll` about its optical axis, focal length in mm.
    pub fn looking_at(
        look_at: Vector3<f64>,
        height: f64,
        tilt: f64,
        yaw: f64,
        roll: f64,
        focal_mm: f64,
    ) -> Self {
        // Looking straight down: image x = world X, image y (down) = world -Y.
        let down = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let c2w = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).into_inner()
            * Rotation3::from_axis_angle(&Vector3::x_axis(), tilt).into_inner()
            * down
            * Rotation3::from_axis_angle(&Vector3::z_axis(), roll).into_inner();
        let axis = c2w.column(2).into_owned();
        let centre = look_at - axis * (height / tilt.cos());
        let f = focal_mm * 1e-3 / PIXEL_PITCH;
        let k = Matrix3::new(
            f,
            0.0,
            f64::from(WIDTH) / 2.0,
            0.0,
            f,
            f64::from(HEIGHT) / 2.0,
            0.0,
            0.0,
            1.0,
        );
        Self {
            k,
            r: c2w.transpose(),
            centre,
            mirrored: false,
        }
    }

    /// A random general pose: height 1.5-4 m, tilt up to 60 degrees, any yaw
    /// and roll, focal 4-12 mm, looking near `around`.
    pub fn random(rng: &mut impl Rng, around: Vector3<f64>) -> Self {
        let look = around
            + Vector3::new(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                0.0,
            );
        Self::looking_at(
            look,
            rng.random_range(1.5..4.0),
            rng.random_range(0.0..60f64.to_radians()),
            rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            rng.random_range(4.0..12.0),
        )
    }

    /// Projects a world point; `None` behind the camera.
    pub fn project(&self, x: Vector3<f64>) -> Option<PixelPoint> {
        let xc = self.r * (x - self.centre);
        if xc.z <= 0.0 {
            return None;
        }
        let p = self.k * (xc / xc.z);
        let u = if self.mirrored {
            f64::from(WIDTH) - p.x
        } else {
            p.x
        };
        Some(PixelPoint::new(u, p.y))
    }

    /// Projects a floor point `(x, y)`.
    pub fn floor(&self, x: f64, y: f64) -> PixelPoint {
        self.project(Vector3::new(x, y, 0.0))
            .expect("floor point in front of the camera")
    }
}

/// Landmark ids used in the tests, counter-clockwise seen from above.
pub const LANDMARKS: [u32; 4] = [100, 101, 102, 103];

/// Observations of robots `(id, x, y, heading)` on the floor and of the four
/// corners of a `w x h` rectangle at the origin.
pub fn observe(
    cam: &Pinhole,
    robots: &[(u32, f64, f64, f64)],
    w: f64,
    h: f64,
) -> ImageObservations {
    let corners = [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)];
    ImageObservations {
        image_size: ImageSize::new(WIDTH, HEIGHT),
        robots: robots
            .iter()
            .map(|&(id, x, y, phi)| RobotObservation {
                id,
                pixel: cam.floor(x, y),
                // Heading phi from +y, counter-clockwise: direction (-sin, cos).
                front: Some(cam.floor(x - 0.05 * phi.sin(), y + 0.05 * phi.cos())),
            })
            .collect(),
        landmarks: LANDMARKS
            .iter()
            .zip(corners)
            .map(|(&id, (x, y))| LandmarkObservation {
                id,
                pixel: cam.floor(x, y),
            })
            .collect(),
    }
}
