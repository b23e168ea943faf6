//! The virtual camera: pinhole projection `K [R | t]` with optional radial
//! distortion, seeded Gaussian pixel noise, per-detection dropout, and the
//! rule that points behind the camera or outside the image are not seen.
//!
//! A robot is seen as its marker's centre (at the marker's height above the
//! floor) plus a front point ahead of it along the heading, as a marker
//! detector reports. All randomness comes from the camera's own seeded
//! generator, so the same seed gives bit-identical observations.

use protocol::{
    CameraPose, ImageObservations, Intrinsics, LandmarkId, LandmarkObservation, PixelPoint,
    RobotObservation, RobotPose,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Where a robot's marker is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerGeometry {
    /// Height of the marker above the floor, metres (0: on the floor).
    pub height_m: f64,
    /// Distance from the marker's centre to its front point, metres.
    pub front_offset_m: f64,
}

impl Default for MarkerGeometry {
    /// On the floor, front point 5 cm ahead.
    fn default() -> Self {
        Self {
            height_m: 0.0,
            front_offset_m: 0.05,
        }
    }
}

/// Noise and dropout of the virtual detector.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VirtualCameraConfig {
    /// Standard deviation of the Gaussian noise on each pixel coordinate.
    pub noise_sigma_px: f64,
    /// Probability that a robot or a landmark is not detected in a frame.
    pub dropout_probability: f64,
    /// Probability that a whole frame is lost: nothing in it is detected
    /// (motion blur, a dropped video frame), and the observation is empty.
    pub frame_loss_probability: f64,
    /// Marker placement on the robots.
    pub marker: MarkerGeometry,
}

/// When frames are taken and how late they arrive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameTiming {
    /// Frames per second.
    pub fps: f64,
    /// Delay from capture to the observation's availability, seconds.
    pub latency_s: f64,
}

impl FrameTiming {
    /// Seconds between frames.
    pub fn period_s(&self) -> f64 {
        1.0 / self.fps
    }
}

/// The pinhole projection (one model for the whole system).
pub use protocol::camera_model::project;

/// The virtual camera: a seeded detector model.
#[derive(Debug, Clone)]
pub struct VirtualCamera {
    config: VirtualCameraConfig,
    rng: ChaCha8Rng,
    noise: Option<Normal<f64>>,
}

impl VirtualCamera {
    /// A camera with its own generator seeded by `seed`.
    pub fn new(config: VirtualCameraConfig, seed: u64) -> Self {
        let noise = (config.noise_sigma_px > 0.0)
            .then(|| Normal::new(0.0, config.noise_sigma_px).expect("positive finite sigma"));
        Self {
            config,
            rng: ChaCha8Rng::seed_from_u64(seed),
            noise,
        }
    }

    /// Its configuration.
    pub fn config(&self) -> &VirtualCameraConfig {
        &self.config
    }

    /// Draws one pixel's noise; drawn whether or not the point is seen.
    fn draw_noise(&mut self) -> (f64, f64) {
        match self.noise {
            Some(n) => (n.sample(&mut self.rng), n.sample(&mut self.rng)),
            None => (0.0, 0.0),
        }
    }

    fn dropped(&mut self) -> bool {
        self.config.dropout_probability > 0.0
            && self.rng.random::<f64>() < self.config.dropout_probability
    }

    /// One frame: what the detector reports for these robots and floor
    /// landmarks `(id, [x, y])` seen through this pose and intrinsics.
    pub fn observe(
        &mut self,
        pose: &CameraPose,
        intrinsics: &Intrinsics,
        robots: &[RobotPose],
        landmarks: &[(LandmarkId, [f64; 2])],
    ) -> ImageObservations {
        let h = self.config.marker.height_m;
        let f = self.config.marker.front_offset_m;
        let lost = self.config.frame_loss_probability > 0.0
            && self.rng.random::<f64>() < self.config.frame_loss_probability;
        let mut out = ImageObservations {
            image_size: intrinsics.image_size,
            robots: Vec::with_capacity(robots.len()),
            landmarks: Vec::with_capacity(landmarks.len()),
        };
        if lost {
            return out;
        }
        for r in robots {
            // The generator advances the same way whatever is seen, so that
            // one robot leaving the image does not change another's noise.
            let dropped = self.dropped();
            let centre = project(pose, intrinsics, [r.x_m, r.y_m, h]);
            let front = project(
                pose,
                intrinsics,
                [
                    r.x_m - f * r.heading_rad.sin(),
                    r.y_m + f * r.heading_rad.cos(),
                    h,
                ],
            );
            let (cu, cv) = self.draw_noise();
            let (fu, fv) = self.draw_noise();
            if let (Some(c), false) = (centre, dropped) {
                out.robots.push(RobotObservation {
                    id: r.id,
                    pixel: PixelPoint::new(c.u + cu, c.v + cv),
                    front: front.map(|p| PixelPoint::new(p.u + fu, p.v + fv)),
                });
            }
        }
        for &(id, [x, y]) in landmarks {
            let dropped = self.dropped();
            let (du, dv) = self.draw_noise();
            if let (Some(p), false) = (project(pose, intrinsics, [x, y, 0.0]), dropped) {
                out.landmarks.push(LandmarkObservation {
                    id,
                    pixel: PixelPoint::new(p.u + du, p.v + dv),
                });
            }
        }
        out
    }
}
