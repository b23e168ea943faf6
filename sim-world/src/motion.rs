//! The flying camera: its path (static, helix of varying radius, circle with
//! sinusoidal height, hand-held wander, smooth waypoints), where it looks
//! (a point of the workspace with optional roll and tilt wobble, or a fixed
//! explicit attitude), and its intrinsics over time (zoom).
//!
//! Everything is a pure function of time; the hand-held wander is a sum of
//! seeded sinusoids, smooth (not white noise) and reproducible.

use std::f64::consts::TAU;

use nalgebra::{Matrix3, Rotation3, Vector3};
use protocol::{CameraPose, ImageSize, Intrinsics};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The camera's path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Motion {
    /// A fixed position.
    Static {
        /// Optical centre, metres.
        position: [f64; 3],
    },
    /// A helix about a vertical axis whose radius and height change linearly
    /// over `duration_s` (paper Fig. 5).
    Helix {
        /// Axis position on the floor, metres.
        centre: [f64; 2],
        /// Radius at t = 0, metres.
        radius_start: f64,
        /// Radius at `duration_s`, metres.
        radius_end: f64,
        /// Height at t = 0, metres.
        height_start: f64,
        /// Height at `duration_s`, metres.
        height_end: f64,
        /// Time for one turn, seconds.
        period_s: f64,
        /// Time over which radius and height change, seconds.
        duration_s: f64,
    },
    /// A circle with a sinusoidal height (paper Fig. 6).
    Circle {
        /// Centre on the floor, metres.
        centre: [f64; 2],
        /// Radius, metres.
        radius: f64,
        /// Mean height, metres.
        height: f64,
        /// Height oscillation amplitude, metres.
        height_amplitude: f64,
        /// Height oscillation period, seconds.
        height_period_s: f64,
        /// Time for one turn, seconds.
        period_s: f64,
    },
    /// A hand-held camera: smooth seeded random wander in position and
    /// attitude around a base position.
    HandHeld {
        /// Base position, metres.
        position: [f64; 3],
        /// Typical position excursion, metres.
        amplitude_m: f64,
        /// Typical attitude excursion (roll, tilt, pan), radians.
        angle_amplitude_rad: f64,
        /// Seed of the wander.
        seed: u64,
    },
    /// Smooth (Catmull-Rom) interpolation through timed points `[t, x, y, z]`,
    /// held at the ends.
    Waypoints {
        /// `[t_s, x, y, z]`, times increasing.
        points: Vec<[f64; 4]>,
    },
    /// Several cameras (T-RO 2015, Algorithm 1): a drone that keeps its
    /// robots in view, starting at `position`. From the first frame on it
    /// keeps, for each camera it shares two or more robots with, two of
    /// them, and every robot only it sees; it flies toward their centroid
    /// and climbs or descends so that the farthest of them stays
    /// `image_radius_px` from its image's centre, never under
    /// `min_height_m` ([`crate::keep`]). It looks straight down (`aim =
    /// { kind = "explicit", ... }` with no tilt).
    KeepShared {
        /// Where it starts, metres.
        position: [f64; 3],
        /// The lowest it flies, metres.
        min_height_m: f64,
        /// Where in its image the farthest kept robot stays: pixels from
        /// the centre.
        image_radius_px: f64,
        /// How fast it closes on its place, 1/s.
        gain_per_s: f64,
    },
}

/// Where the camera looks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Aim {
    /// Looks at a point with the image's up towards the world's up, turned
    /// by `roll_rad` about the optical axis, plus sinusoidal wobble.
    LookAt {
        /// The point looked at, metres.
        point: [f64; 3],
        /// Fixed roll about the optical axis, radians.
        #[serde(default)]
        roll_rad: f64,
        /// Roll wobble amplitude, radians.
        #[serde(default)]
        roll_wobble_rad: f64,
        /// Tilt wobble amplitude, radians.
        #[serde(default)]
        tilt_wobble_rad: f64,
        /// Wobble period, seconds.
        #[serde(default = "default_wobble_period")]
        wobble_period_s: f64,
    },
    /// A fixed attitude: looking straight down (image up = world +Y), then
    /// rolled about the optical axis, tilted by `tilt_rad` from the vertical
    /// towards +Y, and turned by `yaw_rad` about the vertical.
    Explicit {
        /// Turn about the vertical, radians.
        yaw_rad: f64,
        /// Angle of the optical axis from the vertical, radians.
        tilt_rad: f64,
        /// Roll about the optical axis, radians.
        roll_rad: f64,
    },
}

fn default_wobble_period() -> f64 {
    20.0
}

/// Focal length over time: `[[t_s, f_mm], ...]`, linear in between, held at
/// the ends; or one constant value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum FocalSchedule {
    /// A fixed focal length, mm.
    Constant(f64),
    /// Timed focal lengths, mm.
    Timed(Vec<[f64; 2]>),
}

impl FocalSchedule {
    /// The focal length at `t`, mm.
    pub fn at(&self, t: f64) -> f64 {
        match self {
            FocalSchedule::Constant(f) => *f,
            FocalSchedule::Timed(points) => piecewise_linear(points, t),
        }
    }
}

fn piecewise_linear(points: &[[f64; 2]], t: f64) -> f64 {
    match points {
        [] => f64::NAN,
        [only] => only[1],
        _ => {
            if t <= points[0][0] {
                return points[0][1];
            }
            for w in points.windows(2) {
                let ([t0, a], [t1, b]) = (w[0], w[1]);
                if t <= t1 {
                    let s = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
                    return a + s * (b - a);
                }
            }
            points[points.len() - 1][1]
        }
    }
}

/// The camera's intrinsics over time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntrinsicsSpec {
    /// Focal length, mm: a number or `[[t_s, f_mm], ...]` (zoom).
    #[serde(default = "default_focal")]
    pub focal_mm: FocalSchedule,
    /// Pixel pitch, micrometres.
    #[serde(default = "default_pitch")]
    pub pixel_pitch_um: f64,
    /// Image size `[width, height]`, pixels.
    #[serde(default = "default_image_size")]
    pub image_size: [u32; 2],
    /// Principal point `[u, v]`; the image centre when absent.
    #[serde(default)]
    pub principal_point: Option<[f64; 2]>,
    /// Radial distortion `k1` on normalized coordinates.
    #[serde(default)]
    pub radial_k1: f64,
}

fn default_focal() -> FocalSchedule {
    FocalSchedule::Constant(8.0)
}
fn default_pitch() -> f64 {
    3.75
}
fn default_image_size() -> [u32; 2] {
    [1280, 960]
}

impl Default for IntrinsicsSpec {
    /// 8 mm, 3.75 um pixels (a 1/3" sensor), 1280x960, no distortion.
    fn default() -> Self {
        Self {
            focal_mm: default_focal(),
            pixel_pitch_um: default_pitch(),
            image_size: default_image_size(),
            principal_point: None,
            radial_k1: 0.0,
        }
    }
}

impl IntrinsicsSpec {
    /// The intrinsics at `t`.
    pub fn at(&self, t: f64) -> Intrinsics {
        let [w, h] = self.image_size;
        Intrinsics {
            focal_px: self.focal_mm.at(t) * 1e-3 / (self.pixel_pitch_um * 1e-6),
            principal_point: self
                .principal_point
                .unwrap_or([f64::from(w) / 2.0, f64::from(h) / 2.0]),
            image_size: ImageSize::new(w, h),
            radial_k1: self.radial_k1,
        }
    }
}

/// Seeded smooth wander: per degree of freedom, three sinusoids of random
/// frequency (0.02-0.25 Hz) and phase; unit typical amplitude.
#[derive(Debug, Clone, PartialEq)]
struct Wander {
    terms: [[(f64, f64, f64); 3]; 6],
}

impl Wander {
    fn new(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut terms = [[(0.0, 0.0, 0.0); 3]; 6];
        for dof in terms.iter_mut() {
            for (k, term) in dof.iter_mut().enumerate() {
                let amp = 0.6 / (k as f64 + 1.0);
                *term = (
                    amp,
                    rng.random_range(0.02..0.25),
                    rng.random_range(0.0..TAU),
                );
            }
        }
        Self { terms }
    }

    fn at(&self, dof: usize, t: f64) -> f64 {
        self.terms[dof]
            .iter()
            .map(|(a, f, p)| a * (TAU * f * t + p).sin())
            .sum()
    }
}

/// The whole camera: path, aim and intrinsics.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraRig {
    motion: Motion,
    aim: Aim,
    intrinsics: IntrinsicsSpec,
    wander: Option<Wander>,
    // A keep-shared camera's position now (the world moves it).
    held: Vector3<f64>,
}

fn catmull_rom(points: &[[f64; 4]], t: f64) -> Vector3<f64> {
    let p = |i: usize| Vector3::new(points[i][1], points[i][2], points[i][3]);
    let n = points.len();
    if n == 0 {
        return Vector3::new(f64::NAN, f64::NAN, f64::NAN);
    }
    if n == 1 || t <= points[0][0] {
        return p(0);
    }
    if t >= points[n - 1][0] {
        return p(n - 1);
    }
    let i = points.windows(2).position(|w| t < w[1][0]).unwrap_or(n - 2);
    let (t1, t2) = (points[i][0], points[i + 1][0]);
    let s = (t - t1) / (t2 - t1);
    let (p1, p2) = (p(i), p(i + 1));
    let p0 = if i > 0 { p(i - 1) } else { p1 };
    let p3 = if i + 2 < n { p(i + 2) } else { p2 };
    let (s2, s3) = (s * s, s * s * s);
    0.5 * ((2.0 * p1)
        + (p2 - p0) * s
        + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * s2
        + (3.0 * p1 - p0 - 3.0 * p2 + p3) * s3)
}

/// Camera-to-world rotation looking from `eye` at `point`: `z` along the
/// view, `x` horizontal (right), `y = z x x` (down in the image).
fn look_at(eye: Vector3<f64>, point: Vector3<f64>) -> Matrix3<f64> {
    let z = (point - eye).normalize();
    let up = Vector3::z();
    let mut x = z.cross(&up);
    if x.norm() < 1e-9 {
        // Looking straight down or up: image up towards world +Y.
        x = Vector3::x();
    }
    let x = x.normalize();
    let y = z.cross(&x);
    Matrix3::from_columns(&[x, y, z])
}

impl CameraRig {
    /// A rig from its parts.
    pub fn new(motion: Motion, aim: Aim, intrinsics: IntrinsicsSpec) -> Self {
        let wander = match &motion {
            Motion::HandHeld { seed, .. } => Some(Wander::new(*seed)),
            _ => None,
        };
        let held = match &motion {
            Motion::KeepShared { position, .. } => Vector3::from(*position),
            _ => Vector3::zeros(),
        };
        Self {
            motion,
            aim,
            intrinsics,
            wander,
            held,
        }
    }

    /// A keep-shared camera's settings, `None` for the other paths.
    pub fn keeping(&self) -> Option<crate::keep::Keeping> {
        match self.motion {
            Motion::KeepShared {
                min_height_m,
                image_radius_px,
                gain_per_s,
                ..
            } => Some(crate::keep::Keeping {
                min_height_m,
                image_radius_px,
                gain_per_s,
            }),
            _ => None,
        }
    }

    /// Moves a keep-shared camera to `p` (ignored for the other paths,
    /// which are functions of time).
    pub fn hold_at(&mut self, p: [f64; 3]) {
        if matches!(self.motion, Motion::KeepShared { .. }) {
            self.held = Vector3::from(p);
        }
    }

    /// The camera's optical centre at `t`, metres.
    pub fn position(&self, t: f64) -> Vector3<f64> {
        match &self.motion {
            Motion::Static { position } => Vector3::from(*position),
            Motion::Helix {
                centre,
                radius_start,
                radius_end,
                height_start,
                height_end,
                period_s,
                duration_s,
            } => {
                let s = (t / duration_s).clamp(0.0, 1.0);
                let r = radius_start + s * (radius_end - radius_start);
                let h = height_start + s * (height_end - height_start);
                let a = TAU * t / period_s;
                Vector3::new(centre[0] + r * a.cos(), centre[1] + r * a.sin(), h)
            }
            Motion::Circle {
                centre,
                radius,
                height,
                height_amplitude,
                height_period_s,
                period_s,
            } => {
                let a = TAU * t / period_s;
                let h = height + height_amplitude * (TAU * t / height_period_s).sin();
                Vector3::new(
                    centre[0] + radius * a.cos(),
                    centre[1] + radius * a.sin(),
                    h,
                )
            }
            Motion::HandHeld {
                position,
                amplitude_m,
                ..
            } => {
                let w = self.wander.as_ref().expect("hand-held rigs have a wander");
                Vector3::from(*position)
                    + *amplitude_m * Vector3::new(w.at(0, t), w.at(1, t), w.at(2, t))
            }
            Motion::Waypoints { points } => catmull_rom(points, t),
            Motion::KeepShared { .. } => self.held,
        }
    }

    /// The camera's pose at `t`.
    pub fn pose(&self, t: f64) -> CameraPose {
        let eye = self.position(t);
        let mut c2w = match &self.aim {
            Aim::LookAt {
                point,
                roll_rad,
                roll_wobble_rad,
                tilt_wobble_rad,
                wobble_period_s,
            } => {
                let base = look_at(eye, Vector3::from(*point));
                let ph = TAU * t / wobble_period_s;
                let roll = roll_rad + roll_wobble_rad * ph.sin();
                let tilt = tilt_wobble_rad * (0.7 * ph).sin();
                base * Rotation3::from_axis_angle(&Vector3::x_axis(), tilt).into_inner()
                    * Rotation3::from_axis_angle(&Vector3::z_axis(), roll).into_inner()
            }
            Aim::Explicit {
                yaw_rad,
                tilt_rad,
                roll_rad,
            } => {
                let down = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
                Rotation3::from_axis_angle(&Vector3::z_axis(), *yaw_rad).into_inner()
                    * Rotation3::from_axis_angle(&Vector3::x_axis(), *tilt_rad).into_inner()
                    * down
                    * Rotation3::from_axis_angle(&Vector3::z_axis(), *roll_rad).into_inner()
            }
        };
        if let (
            Motion::HandHeld {
                angle_amplitude_rad,
                ..
            },
            Some(w),
        ) = (&self.motion, &self.wander)
        {
            let a = *angle_amplitude_rad;
            c2w *= Rotation3::from_euler_angles(a * w.at(3, t), a * w.at(4, t), a * w.at(5, t))
                .into_inner();
        }
        let r = c2w.transpose();
        CameraPose {
            position_m: [eye.x, eye.y, eye.z],
            world_to_camera: [
                [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
                [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
                [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
            ],
        }
    }

    /// The intrinsics at `t`.
    pub fn intrinsics(&self, t: f64) -> Intrinsics {
        self.intrinsics.at(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn helix_radius_and_height_vary() {
        let rig = CameraRig::new(
            Motion::Helix {
                centre: [0.5, 0.5],
                radius_start: 1.0,
                radius_end: 0.5,
                height_start: 2.0,
                height_end: 3.0,
                period_s: 40.0,
                duration_s: 100.0,
            },
            Aim::LookAt {
                point: [0.5, 0.5, 0.0],
                roll_rad: 0.0,
                roll_wobble_rad: 0.0,
                tilt_wobble_rad: 0.0,
                wobble_period_s: 20.0,
            },
            IntrinsicsSpec::default(),
        );
        let p0 = rig.position(0.0);
        assert!((p0 - Vector3::new(1.5, 0.5, 2.0)).norm() < 1e-12);
        let p = rig.position(50.0);
        assert!(((p.x - 0.5).hypot(p.y - 0.5) - 0.75).abs() < 1e-12 && (p.z - 2.5).abs() < 1e-12);
        // The optical axis points at the look-at point.
        let pose = rig.pose(13.0);
        let z = Vector3::from(pose.world_to_camera[2]);
        let to = (Vector3::new(0.5, 0.5, 0.0) - rig.position(13.0)).normalize();
        assert!((z - to).norm() < 1e-12);
    }

    #[test]
    fn zoom_is_piecewise_linear() {
        let s = FocalSchedule::Timed(vec![[0.0, 12.0], [100.0, 6.0]]);
        assert_eq!(s.at(-1.0), 12.0);
        assert!((s.at(50.0) - 9.0).abs() < 1e-12);
        assert_eq!(s.at(200.0), 6.0);
        let i = IntrinsicsSpec {
            focal_mm: s,
            ..IntrinsicsSpec::default()
        };
        assert!((i.at(0.0).focal_px - 3200.0).abs() < 1e-9);
    }

    #[test]
    fn hand_held_is_smooth_and_seeded() {
        let m = Motion::HandHeld {
            position: [0.5, -1.0, 1.6],
            amplitude_m: 0.1,
            angle_amplitude_rad: 0.05,
            seed: 3,
        };
        let aim = Aim::LookAt {
            point: [0.5, 0.5, 0.0],
            roll_rad: 0.0,
            roll_wobble_rad: 0.0,
            tilt_wobble_rad: 0.0,
            wobble_period_s: 20.0,
        };
        let a = CameraRig::new(m.clone(), aim.clone(), IntrinsicsSpec::default());
        let b = CameraRig::new(m, aim, IntrinsicsSpec::default());
        assert_eq!(a.pose(7.3), b.pose(7.3));
        // Smooth: 10 ms apart, positions differ by far less than the amplitude.
        let step = (a.position(7.31) - a.position(7.30)).norm();
        assert!(step < 1e-3, "{step}");
        assert!((a.position(30.0) - Vector3::new(0.5, -1.0, 1.6)).norm() > 1e-3);
    }

    #[test]
    fn waypoints_pass_through_their_points() {
        let m = Motion::Waypoints {
            points: vec![
                [0.0, 0.0, 0.0, 2.0],
                [10.0, 1.0, 0.0, 2.0],
                [20.0, 1.0, 1.0, 3.0],
            ],
        };
        let rig = CameraRig::new(
            m,
            Aim::Explicit {
                yaw_rad: 0.0,
                tilt_rad: 0.0,
                roll_rad: 0.0,
            },
            IntrinsicsSpec::default(),
        );
        assert!((rig.position(10.0) - Vector3::new(1.0, 0.0, 2.0)).norm() < 1e-12);
        assert!((rig.position(25.0) - Vector3::new(1.0, 1.0, 3.0)).norm() < 1e-12);
        // Explicit, no tilt: looking straight down, image x = world X.
        let pose = rig.pose(0.0);
        assert_eq!(pose.world_to_camera[0], [1.0, 0.0, 0.0]);
        assert!((pose.world_to_camera[2][2] + 1.0).abs() < 1e-12);
    }
}
