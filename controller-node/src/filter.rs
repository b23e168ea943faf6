//! Temporal filtering of the measurements: one noisy frame should not jitter
//! every robot.
//!
//! Two filters, both pure (time comes in with each frame, no clock):
//!
//! - **Landmarks** ([`LandmarkFilter`]): each landmark's image position is
//!   tracked by a constant-velocity Kalman filter per pixel coordinate (the
//!   camera moves smoothly; white image acceleration of standard deviation
//!   `landmark_accel_px_s2`, discrete white-noise-acceleration model, Bar-
//!   Shalom sec. 6.3.2). The rectification is computed from the filtered
//!   positions, and a landmark missing from a frame is predicted for up to
//!   `hold_s`. The landmarks' innovations also estimate the detector's pixel
//!   noise online (innovation-based estimation: `E[nu^2] = P^- + R`), unless
//!   `pixel_sigma_px` is given.
//! - **Robots** ([`RobotFilter`]): an extended Kalman filter per robot on
//!   `(x, y, phi)` in the floor frame (fixed on the floor: the landmarks
//!   define it). Prediction is the unicycle (eq. 13) driven by the command
//!   the controller itself sent, saturated as the agents saturate it, over
//!   the exact arc ([`crate::kinematics::drive`]). Process covariance per
//!   prediction of length `dt` with command `(v, omega)`:
//!   `Q = diag(q_p, q_p, q_h)`, `q_p = (f |v| dt)^2 + w_p^2 dt`,
//!   `q_h = (f |omega| dt)^2 + w_h^2 dt` (`f = motion_fraction`, the error
//!   of executed motion relative to the commanded one, as in an odometry
//!   model; `w_p`, `w_h` random walks for what no command explains).
//!   Measurement: the rectified marker centre and the heading of the front
//!   point from it, with covariance `R = sigma^2 G G^T`, `G` the Jacobian of
//!   `(centre, heading)` with respect to the four pixel coordinates through
//!   the frame's rectification (central differences), `sigma` the pixel
//!   noise. An innovation whose squared Mahalanobis distance exceeds `gate`
//!   (the robot was pushed, the model is wrong) restarts the track from the
//!   measurement.
//!
//! Both are off unless configured ([`FilterConfig`] in
//! [`crate::control::ControlConfig::filter`]); the configuration file turns
//! them on by default (`[filter]`).

use nalgebra::{Matrix2x3, Matrix3, Matrix3x4, Vector3};
use protocol::{LandmarkId, LandmarkObservation, PixelPoint};

use crate::geometry::{direction_angle, wrap_angle, RectifiedPoint};
use crate::kinematics::drive;
use crate::rectify::Rectification;

/// The filters' settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterConfig {
    /// Pixel noise, standard deviation per coordinate, of every detected
    /// point; `None`: estimated online from the landmarks.
    pub pixel_sigma_px: Option<f64>,
    /// The smallest pixel noise the online estimate may take (and its
    /// starting value's floor).
    pub min_pixel_sigma_px: f64,
    /// Error of the executed motion, as a fraction of the commanded motion.
    pub motion_fraction: f64,
    /// Position random walk, floor units per square-root second.
    pub position_walk: f64,
    /// Heading random walk, radians per square-root second.
    pub heading_walk_rad: f64,
    /// Standard deviation of the landmarks' image acceleration, px/s²
    /// (how briskly the camera moves).
    pub landmark_accel_px_s2: f64,
    /// Squared Mahalanobis distance beyond which a track restarts from the
    /// measurement.
    pub gate: f64,
    /// The agents' speed cap, floor units per second: the commands are
    /// saturated by it (keeping curvature) before prediction.
    pub max_linear: Option<f64>,
    /// The agents' turn-rate cap, rad/s.
    pub max_angular: Option<f64>,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            pixel_sigma_px: None,
            min_pixel_sigma_px: 0.05,
            motion_fraction: 0.3,
            position_walk: 0.002,
            heading_walk_rad: 0.01,
            landmark_accel_px_s2: 50.0,
            gate: 25.0,
            max_linear: None,
            max_angular: None,
        }
    }
}

/// Why a [`FilterConfig`] cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {problem}")]
pub struct FilterConfigError {
    /// The setting.
    pub field: &'static str,
    /// What is wrong.
    pub problem: String,
}

impl FilterConfig {
    /// Checks every value.
    pub fn validate(&self) -> Result<(), FilterConfigError> {
        let positive = |field, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(FilterConfigError {
                    field,
                    problem: format!("must be a positive number, got {v}"),
                })
            }
        };
        let non_negative = |field, v: f64| {
            if v >= 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(FilterConfigError {
                    field,
                    problem: format!("must be zero or positive, got {v}"),
                })
            }
        };
        if let Some(s) = self.pixel_sigma_px {
            positive("pixel_sigma_px", s)?;
        }
        positive("min_pixel_sigma_px", self.min_pixel_sigma_px)?;
        non_negative("motion_fraction", self.motion_fraction)?;
        positive("position_walk", self.position_walk)?;
        positive("heading_walk_rad", self.heading_walk_rad)?;
        positive("landmark_accel_px_s2", self.landmark_accel_px_s2)?;
        positive("gate", self.gate)?;
        if let Some(v) = self.max_linear {
            positive("max_linear", v)?;
        }
        if let Some(v) = self.max_angular {
            positive("max_angular", v)?;
        }
        Ok(())
    }

    /// `(v, omega)` as the agents execute it: scaled by one factor so both
    /// are within the caps.
    fn executed(&self, v: f64, w: f64) -> (f64, f64) {
        crate::kinematics::Limits {
            max_linear: self.max_linear,
            max_angular: self.max_angular,
        }
        .saturate(v, w)
    }
}

/// One pixel coordinate's constant-velocity track.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Axis {
    p: f64,
    v: f64,
    // Covariance [[a, b], [b, c]].
    a: f64,
    b: f64,
    c: f64,
}

/// Initial velocity standard deviation of a new landmark track, px/s.
const INITIAL_IMAGE_SPEED_PX_S: f64 = 200.0;

impl Axis {
    fn new(z: f64, r: f64) -> Self {
        Self {
            p: z,
            v: 0.0,
            a: r,
            b: 0.0,
            c: INITIAL_IMAGE_SPEED_PX_S * INITIAL_IMAGE_SPEED_PX_S,
        }
    }

    fn predict(&mut self, dt: f64, q: f64) {
        self.p += self.v * dt;
        let (a, b, c) = (self.a, self.b, self.c);
        let q2 = q * q;
        self.a = a + 2.0 * dt * b + dt * dt * c + q2 * dt.powi(4) / 4.0;
        self.b = b + dt * c + q2 * dt.powi(3) / 2.0;
        self.c = c + q2 * dt * dt;
    }

    /// The innovation and its variance.
    fn innovation(&self, z: f64, r: f64) -> (f64, f64) {
        (z - self.p, self.a + r)
    }

    fn update(&mut self, z: f64, r: f64) {
        let (nu, s) = self.innovation(z, r);
        let (k0, k1) = (self.a / s, self.b / s);
        self.p += k0 * nu;
        self.v += k1 * nu;
        let (a, b, c) = (self.a, self.b, self.c);
        self.a = a - k0 * a;
        self.b = b - k0 * b;
        self.c = c - k1 * b;
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct LandmarkTrack {
    id: LandmarkId,
    u: Axis,
    v: Axis,
    time_s: f64,
    seen_s: f64,
    // The last two raw measurements and their times (for the noise estimate).
    last: [(f64, PixelPoint); 2],
    measured: u32,
}

impl LandmarkTrack {
    fn new(id: LandmarkId, z: PixelPoint, r: f64, time_s: f64) -> Self {
        Self {
            id,
            u: Axis::new(z.u, r),
            v: Axis::new(z.v, r),
            time_s,
            seen_s: time_s,
            last: [(time_s, z); 2],
            measured: 1,
        }
    }
}

/// Weight of one sample in the running noise estimate (about the last
/// hundred samples count).
const NOISE_WEIGHT: f64 = 0.01;
/// Samples before the noise estimate clips outliers.
const NOISE_WARM_UP: u64 = 20;
/// A sample above this many times the running estimate counts as this many.
const NOISE_CLIP: f64 = 25.0;

/// The landmarks' image tracks and the online pixel-noise estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct LandmarkFilter {
    config: FilterConfig,
    tracks: Vec<LandmarkTrack>,
    // Running mean of (innovation^2 - predicted variance), px^2.
    noise_var: f64,
    noise_samples: u64,
    out: Vec<LandmarkObservation>,
}

/// Noise samples from three equally spaced measurements of a smoothly
/// moving point: the second difference `z0 - 2 z1 + z2` has variance
/// `6 sigma^2` (independent noise; the motion's own second difference,
/// `a dt^2`, is small at camera frame rates).
fn noise_samples(last: &[(f64, PixelPoint); 2], time_s: f64, z: PixelPoint) -> Option<[f64; 2]> {
    let [(t0, z0), (t1, z1)] = *last;
    let (d1, d2) = (t1 - t0, time_s - t1);
    if !(d1 > 0.0 && d2 > 0.0 && (d1 - d2).abs() <= 0.01 * d2) {
        return None;
    }
    let su = z0.u - 2.0 * z1.u + z.u;
    let sv = z0.v - 2.0 * z1.v + z.v;
    Some([su * su / 6.0, sv * sv / 6.0])
}

impl LandmarkFilter {
    /// No track yet.
    pub fn new(config: FilterConfig) -> Self {
        Self {
            config,
            tracks: Vec::with_capacity(4),
            noise_var: config.min_pixel_sigma_px.powi(2),
            noise_samples: 0,
            out: Vec::with_capacity(4),
        }
    }

    /// The pixel noise in use, standard deviation per coordinate.
    pub fn pixel_sigma_px(&self) -> f64 {
        self.config.pixel_sigma_px.unwrap_or_else(|| {
            self.noise_var
                .max(self.config.min_pixel_sigma_px.powi(2))
                .sqrt()
        })
    }

    /// Filters one frame's landmarks, captured at `time_s`: the filtered
    /// positions of those seen, and the predictions of those not seen for
    /// up to `hold_s`.
    pub fn update(
        &mut self,
        landmarks: &[LandmarkObservation],
        time_s: f64,
        hold_s: f64,
    ) -> &[LandmarkObservation] {
        let q = self.config.landmark_accel_px_s2;
        let gate = self.config.gate;
        for t in &mut self.tracks {
            let dt = time_s - t.time_s;
            if dt > 0.0 {
                t.u.predict(dt, q);
                t.v.predict(dt, q);
                t.time_s = time_s;
            }
        }
        let r = self.pixel_sigma_px().powi(2);
        for l in landmarks {
            let z = l.pixel;
            match self.tracks.iter_mut().find(|t| t.id == l.id) {
                Some(t) => {
                    let (nu, su) = t.u.innovation(z.u, r);
                    let (nv, sv) = t.v.innovation(z.v, r);
                    if self.config.pixel_sigma_px.is_none() && t.measured >= 2 {
                        for sample in noise_samples(&t.last, time_s, z).into_iter().flatten() {
                            self.noise_samples += 1;
                            let sample = if self.noise_samples > NOISE_WARM_UP {
                                sample.min(NOISE_CLIP * self.noise_var)
                            } else {
                                sample
                            };
                            let w = NOISE_WEIGHT.max(1.0 / self.noise_samples as f64);
                            self.noise_var += w * (sample - self.noise_var);
                        }
                    }
                    t.last = [t.last[1], (time_s, z)];
                    t.measured += 1;
                    t.seen_s = time_s;
                    if nu * nu / su + nv * nv / sv > gate {
                        // The camera jumped (or zoomed): start again here.
                        let last = t.last;
                        let measured = t.measured;
                        *t = LandmarkTrack::new(l.id, z, r, time_s);
                        t.last = last;
                        t.measured = measured;
                        continue;
                    }
                    t.u.update(z.u, r);
                    t.v.update(z.v, r);
                }
                None => self.tracks.push(LandmarkTrack::new(l.id, z, r, time_s)),
            }
        }
        self.out.clear();
        for t in &self.tracks {
            if time_s - t.seen_s <= hold_s {
                self.out.push(LandmarkObservation {
                    id: t.id,
                    pixel: PixelPoint::new(t.u.p, t.v.p),
                });
            }
        }
        &self.out
    }
}

/// One robot's measurement in the floor frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// The marker centre, rectified.
    pub point: RectifiedPoint,
    /// The heading of the front point from the centre.
    pub heading: Option<f64>,
    /// Covariance of `(x, y, phi)` (the heading's row and column unused
    /// without a heading).
    pub covariance: Matrix3<f64>,
}

/// Step of the central differences of the rectification, pixels.
const JACOBIAN_STEP_PX: f64 = 0.5;

/// The rectification's Jacobian at `p`, floor units per pixel.
fn jacobian(rect: &Rectification, p: PixelPoint) -> Option<nalgebra::Matrix2<f64>> {
    let h = JACOBIAN_STEP_PX;
    let d = |du: f64, dv: f64| rect.rectify(PixelPoint::new(p.u + du, p.v + dv));
    let (a, b) = (d(h, 0.0)?, d(-h, 0.0)?);
    let (c, e) = (d(0.0, h)?, d(0.0, -h)?);
    Some(nalgebra::Matrix2::new(
        (a.x - b.x) / (2.0 * h),
        (c.x - e.x) / (2.0 * h),
        (a.y - b.y) / (2.0 * h),
        (c.y - e.y) / (2.0 * h),
    ))
}

/// A robot's measurement from its pixel points: `None` when its centre is
/// not on the floor.
pub fn measure(
    rect: &Rectification,
    pixel: PixelPoint,
    front: Option<PixelPoint>,
    sigma_px: f64,
) -> Option<Measurement> {
    let point = rect.rectify(pixel)?;
    let jc = jacobian(rect, pixel)?;
    let var = sigma_px * sigma_px;
    let mut g = Matrix3x4::zeros();
    g.fixed_view_mut::<2, 2>(0, 0).copy_from(&jc);
    let mut heading = None;
    if let Some(fp) = front {
        if let (Some(f), Some(jf)) = (rect.rectify(fp), jacobian(rect, fp)) {
            let (dx, dy) = (f.x - point.x, f.y - point.y);
            let r2 = dx * dx + dy * dy;
            if r2 > 0.0 {
                heading = Some(direction_angle(dx, dy));
                // d phi / d(dx, dy) for phi = atan2(-dx, dy).
                let n = nalgebra::RowVector2::new(-dy / r2, dx / r2);
                let row_c = -(n * jc);
                let row_f = n * jf;
                g[(2, 0)] = row_c[0];
                g[(2, 1)] = row_c[1];
                g[(2, 2)] = row_f[0];
                g[(2, 3)] = row_f[1];
            }
        }
    }
    let mut covariance = g * g.transpose() * var;
    // The centre's error also turns the measured heading, but with a 5 cm
    // lever and pixel noise of a centimetre or two on the floor the heading
    // error is far from Gaussian (it wraps), and the linearised
    // correlation lets heading innovations drag the position: fig5 at
    // sigma = 10 px ended with 2.7 times the final distance error with it.
    // The heading is taken as a measurement independent of the centre.
    for k in 0..2 {
        covariance[(k, 2)] = 0.0;
        covariance[(2, k)] = 0.0;
    }
    Some(Measurement {
        point,
        heading,
        covariance,
    })
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct RobotTrack {
    x: Vector3<f64>,
    p: Matrix3<f64>,
    has_heading: bool,
    time_s: f64,
    // The command in force since `time_s`.
    command: (f64, f64),
}

/// Heading variance of a track that has not seen its heading yet.
const UNKNOWN_HEADING_VAR: f64 = std::f64::consts::PI * std::f64::consts::PI;

/// The robots' tracks, by index (the controller's target order).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotFilter {
    config: FilterConfig,
    tracks: Vec<Option<RobotTrack>>,
    restarts: u64,
}

/// A robot's filtered state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Its place.
    pub point: RectifiedPoint,
    /// Its heading, once a heading was measured.
    pub heading: Option<f64>,
}

impl RobotFilter {
    /// `n` robots, none tracked yet.
    pub fn new(config: FilterConfig, n: usize) -> Self {
        Self {
            config,
            tracks: vec![None; n],
            restarts: 0,
        }
    }

    /// Tracks restarted by the gate so far.
    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    /// Forgets robot `i` (it starts again from its next measurement).
    pub fn forget(&mut self, i: usize) {
        self.tracks[i] = None;
    }

    fn predict(config: &FilterConfig, t: &mut RobotTrack, time_s: f64) {
        let dt = time_s - t.time_s;
        if !(dt > 0.0) {
            return;
        }
        let (v, w) = config.executed(t.command.0, t.command.1);
        let phi = t.x[2];
        let (q, phi1) = drive(RectifiedPoint::new(t.x[0], t.x[1]), phi, v, w, dt);
        // d(x, y)/d phi along the arc (straight for omega ~ 0).
        let (dxdphi, dydphi) = if w.abs() < 1e-9 {
            (-v * dt * phi.cos(), -v * dt * phi.sin())
        } else {
            let r = v / w;
            let p1 = phi + w * dt;
            (r * (phi.sin() - p1.sin()), r * (p1.cos() - phi.cos()))
        };
        let mut f = Matrix3::identity();
        f[(0, 2)] = dxdphi;
        f[(1, 2)] = dydphi;
        let c = config;
        let qp = (c.motion_fraction * v.abs() * dt).powi(2) + c.position_walk.powi(2) * dt;
        let qh = (c.motion_fraction * w.abs() * dt).powi(2) + c.heading_walk_rad.powi(2) * dt;
        t.x = Vector3::new(q.x, q.y, phi1);
        t.p = f * t.p * f.transpose() + Matrix3::from_diagonal(&Vector3::new(qp, qp, qh));
        t.time_s = time_s;
    }

    fn start(m: &Measurement, time_s: f64) -> RobotTrack {
        let mut p = m.covariance;
        let phi = match m.heading {
            Some(h) => h,
            None => {
                p.fixed_view_mut::<1, 3>(2, 0).fill(0.0);
                p.fixed_view_mut::<3, 1>(0, 2).fill(0.0);
                p[(2, 2)] = UNKNOWN_HEADING_VAR;
                0.0
            }
        };
        RobotTrack {
            x: Vector3::new(m.point.x, m.point.y, phi),
            p,
            has_heading: m.heading.is_some(),
            time_s,
            command: (0.0, 0.0),
        }
    }

    /// Robot `i` measured at `time_s`: its filtered state.
    pub fn update(&mut self, i: usize, m: &Measurement, time_s: f64) -> Estimate {
        let config = self.config;
        let track = match &mut self.tracks[i] {
            Some(t) => {
                Self::predict(&config, t, time_s);
                let restart = match (m.heading, t.has_heading) {
                    (Some(h), true) => {
                        let nu = Vector3::new(
                            m.point.x - t.x[0],
                            m.point.y - t.x[1],
                            wrap_angle(h - t.x[2]),
                        );
                        !Self::correct(t, nu, m.covariance, config.gate)
                    }
                    (Some(_), false) => true,
                    (None, _) => {
                        let nu = nalgebra::Vector2::new(m.point.x - t.x[0], m.point.y - t.x[1]);
                        !Self::correct_position(t, nu, &m.covariance, config.gate)
                    }
                };
                if restart {
                    // A first heading, or the model is wrong: start again.
                    let command = t.command;
                    if t.has_heading {
                        self.restarts += 1;
                    }
                    *t = Self::start(m, time_s);
                    t.command = command;
                }
                *t
            }
            None => {
                let t = Self::start(m, time_s);
                self.tracks[i] = Some(t);
                t
            }
        };
        Estimate {
            point: RectifiedPoint::new(track.x[0], track.x[1]),
            heading: track.has_heading.then(|| wrap_angle(track.x[2])),
        }
    }

    /// Full update; false (nothing changed) when the gate refuses it.
    fn correct(t: &mut RobotTrack, nu: Vector3<f64>, r: Matrix3<f64>, gate: f64) -> bool {
        let s = t.p + r;
        let Some(s_inv) = s.try_inverse() else {
            return false;
        };
        if (nu.transpose() * s_inv * nu)[0] > gate {
            return false;
        }
        let k = t.p * s_inv;
        t.x += k * nu;
        t.x[2] = wrap_angle(t.x[2]);
        let i_k = Matrix3::identity() - k;
        // Joseph form: stays symmetric and positive.
        t.p = i_k * t.p * i_k.transpose() + k * r * k.transpose();
        true
    }

    /// Position-only update.
    fn correct_position(
        t: &mut RobotTrack,
        nu: nalgebra::Vector2<f64>,
        r: &Matrix3<f64>,
        gate: f64,
    ) -> bool {
        let h = Matrix2x3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
        let r2 = r.fixed_view::<2, 2>(0, 0).into_owned();
        let s = h * t.p * h.transpose() + r2;
        let Some(s_inv) = s.try_inverse() else {
            return false;
        };
        if (nu.transpose() * s_inv * nu)[0] > gate {
            return false;
        }
        let k = t.p * h.transpose() * s_inv;
        t.x += k * nu;
        t.x[2] = wrap_angle(t.x[2]);
        let i_kh = Matrix3::identity() - k * h;
        t.p = i_kh * t.p * i_kh.transpose() + k * r2 * k.transpose();
        true
    }

    /// Robot `i`'s state predicted to `time_s` (not seen now): `None` when
    /// it has no track.
    pub fn predicted(&mut self, i: usize, time_s: f64) -> Option<Estimate> {
        let config = self.config;
        let t = self.tracks[i].as_mut()?;
        Self::predict(&config, t, time_s);
        Some(Estimate {
            point: RectifiedPoint::new(t.x[0], t.x[1]),
            heading: t.has_heading.then(|| wrap_angle(t.x[2])),
        })
    }

    /// The command sent to robot `i` at `time_s`, in force until the next.
    pub fn commanded(&mut self, i: usize, time_s: f64, linear: f64, angular: f64) {
        let config = self.config;
        if let Some(t) = self.tracks[i].as_mut() {
            Self::predict(&config, t, time_s);
            t.command = (linear, angular);
        }
    }

    /// Robot `i`'s position standard deviation (the covariance's larger
    /// axis), floor units.
    pub fn position_sigma(&self, i: usize) -> Option<f64> {
        let t = self.tracks[i].as_ref()?;
        let p = t.p.fixed_view::<2, 2>(0, 0).into_owned();
        Some(p.symmetric_eigenvalues().max().sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rectify::{rectify_rectangle, RectangleLayout, RectangleMethod};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// A top-down view: 500 px per metre, the unit square's corners.
    fn top_down() -> (RectangleLayout, Vec<LandmarkObservation>) {
        let layout = RectangleLayout {
            ids: [0, 1, 2, 3],
            width: 1.0,
            height: 1.0,
        };
        let px = |x: f64, y: f64| PixelPoint::new(100.0 + 500.0 * x, 600.0 - 500.0 * y);
        let lm = layout
            .corners()
            .iter()
            .enumerate()
            .map(|(k, c)| LandmarkObservation {
                id: k as LandmarkId,
                pixel: px(c.x, c.y),
            })
            .collect();
        (layout, lm)
    }

    #[test]
    fn measurement_covariance_is_the_pixel_noise_through_the_view() {
        let (layout, lm) = top_down();
        let rect = rectify_rectangle(&layout, &lm, RectangleMethod::FourPoint).unwrap();
        // Robot at (0.5, 0.5) facing +y (phi = 0): front 0.05 m ahead.
        let m = measure(
            &rect,
            PixelPoint::new(350.0, 350.0),
            Some(PixelPoint::new(350.0, 325.0)),
            2.0,
        )
        .unwrap();
        assert!((m.point.x - 0.5).abs() < 1e-12 && (m.point.y - 0.5).abs() < 1e-12);
        assert!(m.heading.unwrap().abs() < 1e-12);
        // By hand: 2 px is 4 mm; the heading's variance is the two points'
        // sideways variances over the 5 cm lever, (2 * 0.004^2) / 0.05^2;
        // the centre's sideways error turns the heading the other way.
        let c = m.covariance;
        assert!((c[(0, 0)] - 0.004f64.powi(2)).abs() < 1e-12, "{c}");
        assert!((c[(1, 1)] - 0.004f64.powi(2)).abs() < 1e-12);
        assert!((c[(2, 2)] - 2.0 * 0.004f64.powi(2) / 0.0025).abs() < 1e-9);
        // The centre's error also turns the heading (+e in x: +e/0.05 rad),
        // but the heading is taken as an independent measurement.
        assert_eq!(c[(0, 2)], 0.0, "{c}");
        assert_eq!(c[(1, 2)], 0.0);
    }

    #[test]
    fn a_still_robot_is_averaged_and_its_covariance_tells_the_truth() {
        let (layout, lm) = top_down();
        let rect = rectify_rectangle(&layout, &lm, RectangleMethod::FourPoint).unwrap();
        let config = FilterConfig {
            pixel_sigma_px: Some(3.0),
            ..FilterConfig::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let n = Normal::new(0.0, 3.0).unwrap();
        let (mut raw_sq, mut filt_sq, mut count) = (0.0, 0.0, 0.0);
        let mut predicted_var = 0.0;
        for _ in 0..40 {
            let mut f = RobotFilter::new(config, 1);
            for k in 0..300 {
                let t = k as f64 * 0.1;
                let c = PixelPoint::new(350.0 + n.sample(&mut rng), 350.0 + n.sample(&mut rng));
                let fr = PixelPoint::new(350.0 + n.sample(&mut rng), 325.0 + n.sample(&mut rng));
                let m = measure(&rect, c, Some(fr), 3.0).unwrap();
                let e = f.update(0, &m, t);
                f.commanded(0, t, 0.0, 0.0);
                if k == 299 {
                    raw_sq += (m.point.x - 0.5).powi(2);
                    filt_sq += (e.point.x - 0.5).powi(2);
                    count += 1.0;
                    predicted_var += f.tracks[0].unwrap().p[(0, 0)];
                }
            }
        }
        let (raw, filt) = ((raw_sq / count).sqrt(), (filt_sq / count).sqrt());
        let stated = (predicted_var / count).sqrt();
        // Raw: 3 px = 6 mm. With a 2 mm/sqrt(s) walk the steady state
        // averages ~ a dozen frames: below a third of the raw error.
        assert!((raw - 0.006).abs() < 0.0015, "raw {raw}");
        assert!(filt < raw / 3.0, "filtered {filt} raw {raw}");
        // The covariance states the error it makes (40 runs: within 30%).
        assert!(
            (filt / stated - 1.0).abs() < 0.3,
            "{filt} vs stated {stated}"
        );
    }

    #[test]
    fn a_driven_robot_is_tracked_through_its_commands() {
        let (layout, lm) = top_down();
        let rect = rectify_rectangle(&layout, &lm, RectangleMethod::FourPoint).unwrap();
        let config = FilterConfig {
            pixel_sigma_px: Some(3.0),
            ..FilterConfig::default()
        };
        let mut f = RobotFilter::new(config, 1);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let n = Normal::new(0.0, 3.0).unwrap();
        // An arc: 0.03 m/s, 0.2 rad/s, from (0.3, 0.3) facing +y.
        let (v, w) = (0.03, 0.2);
        let (mut p, mut phi) = (RectifiedPoint::new(0.3, 0.3), 0.0f64);
        let (mut raw, mut filt) = (0.0, 0.0);
        for k in 0..200 {
            let t = k as f64 * 0.1;
            let px = |q: RectifiedPoint| PixelPoint::new(100.0 + 500.0 * q.x, 600.0 - 500.0 * q.y);
            let front = RectifiedPoint::new(p.x - 0.05 * phi.sin(), p.y + 0.05 * phi.cos());
            let noisy = |q: PixelPoint, rng: &mut ChaCha8Rng| {
                PixelPoint::new(q.u + n.sample(rng), q.v + n.sample(rng))
            };
            let m = measure(
                &rect,
                noisy(px(p), &mut rng),
                Some(noisy(px(front), &mut rng)),
                3.0,
            )
            .unwrap();
            let e = f.update(0, &m, t);
            f.commanded(0, t, v, w);
            if k >= 50 {
                raw += m.point.distance(p).powi(2);
                filt += e.point.distance(p).powi(2);
            }
            (p, phi) = drive(p, phi, v, w, 0.1);
        }
        assert!(filt < raw / 4.0, "filtered {filt} raw {raw}");
        assert_eq!(f.restarts(), 0);
    }

    #[test]
    fn a_pushed_robot_restarts_its_track() {
        let (layout, lm) = top_down();
        let rect = rectify_rectangle(&layout, &lm, RectangleMethod::FourPoint).unwrap();
        let config = FilterConfig {
            pixel_sigma_px: Some(1.0),
            ..FilterConfig::default()
        };
        let mut f = RobotFilter::new(config, 1);
        for k in 0..20 {
            let m = measure(
                &rect,
                PixelPoint::new(350.0, 350.0),
                Some(PixelPoint::new(350.0, 325.0)),
                1.0,
            )
            .unwrap();
            f.update(0, &m, k as f64 * 0.1);
        }
        // Moved 10 cm (50 px) between two frames while told to stand.
        let m = measure(
            &rect,
            PixelPoint::new(400.0, 350.0),
            Some(PixelPoint::new(400.0, 325.0)),
            1.0,
        )
        .unwrap();
        let e = f.update(0, &m, 2.0);
        assert_eq!(f.restarts(), 1);
        assert!((e.point.x - 0.6).abs() < 1e-9, "{e:?}");
    }

    #[test]
    fn landmark_tracks_follow_a_moving_camera_and_estimate_the_noise() {
        let mut f = LandmarkFilter::new(FilterConfig::default());
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = Normal::new(0.0, 3.0).unwrap();
        let (mut raw, mut filt, mut count) = (0.0, 0.0, 0.0);
        for k in 0..2000 {
            let t = k as f64 / 30.0;
            // Drifting at 20 px/s and swaying slowly (+-10 px, 20 s period).
            let truth = PixelPoint::new(
                200.0 + 20.0 * t,
                300.0 + 10.0 * (t * std::f64::consts::TAU / 20.0).sin(),
            );
            let z = PixelPoint::new(truth.u + n.sample(&mut rng), truth.v + n.sample(&mut rng));
            let out = f.update(&[LandmarkObservation { id: 7, pixel: z }], t, 1.0);
            if k > 300 {
                raw += (z.u - truth.u).powi(2) + (z.v - truth.v).powi(2);
                let p = out[0].pixel;
                filt += (p.u - truth.u).powi(2) + (p.v - truth.v).powi(2);
                count += 1.0;
            }
        }
        let (raw, filt) = ((raw / count).sqrt(), (filt / count).sqrt());
        assert!(filt < raw / 2.0, "filtered {filt} px, raw {raw} px");
        let s = f.pixel_sigma_px();
        assert!((s - 3.0).abs() < 0.45, "estimated sigma {s}");
        // Not seen: predicted for hold_s, then gone.
        let t = 2000.0 / 30.0;
        assert_eq!(f.update(&[], t, 1.0).len(), 1);
        assert!(f.update(&[], t + 1.5, 1.0).is_empty());
    }
}
