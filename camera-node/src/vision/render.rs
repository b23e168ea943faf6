//! Synthetic camera frames of the simulated world, for running the whole
//! loop through real image processing: a grey floor, the four landmark
//! markers lying on it, and each robot as a dark cylinder carrying its
//! marker face up on top, seen through the true camera (pose and pinhole
//! intrinsics), with optional blur, pixel noise and a lighting change.
//!
//! Every marker is drawn by warping its bitmap with the homography
//! `K [R e_x | R e_y | R (o - C)]` of its plane into the bounding box it
//! covers (so a frame costs about its markers' area, not the image's area
//! per marker), after its white quiet zone (one cell wide) is filled.
//! Bitmaps are made at about the resolution they are seen at, so bilinear
//! sampling antialiases edges without shifting them. Robots that overlap
//! (the simulated world counts collisions but does not resolve them) are
//! drawn bodies first, then quiet zones, then codes, so both stay readable
//! unless their black squares overlap.

use std::collections::HashMap;

use nalgebra::{Matrix3, Vector3};
use opencv::core::{self, Mat, Point, Rect, Scalar, Size, Vector, RNG};
use opencv::prelude::*;
use opencv::{aruco, imgproc};
use protocol::{CameraPose, Intrinsics, LandmarkId, RobotPose};

use super::detect::opencv_dictionary;
use super::VisionError;
use crate::markers::MarkerConfig;

/// Grey level of the floor.
const FLOOR: f64 = 150.0;
/// Grey level of a robot's body.
const BODY: f64 = 55.0;

/// How frames are rendered besides the geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Robot marker height above the floor (the top of the robot), metres.
    pub marker_height_m: f64,
    /// Robot body radius, metres (0: markers float without a body).
    pub robot_radius_m: f64,
    /// Gaussian blur standard deviation, pixels (0: sharp).
    pub blur_sigma_px: f64,
    /// Gaussian pixel noise standard deviation, grey levels (0: none).
    pub noise_sigma: f64,
    /// Amplitude of a slow brightness change (0: constant; 0.3: +-30 %
    /// over a 20 s period).
    pub lighting: f64,
    /// Seed of the pixel noise.
    pub seed: u64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            marker_height_m: 0.0,
            robot_radius_m: 0.065,
            blur_sigma_px: 0.0,
            noise_sigma: 0.0,
            lighting: 0.0,
            seed: 0,
        }
    }
}

/// What one frame shows.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// The camera's pose.
    pub camera: &'a CameraPose,
    /// Its intrinsics (`radial_k1` must be 0: distortion is not rendered).
    pub intrinsics: &'a Intrinsics,
    /// Robot poses.
    pub robots: &'a [RobotPose],
    /// Landmark floor positions.
    pub landmarks: &'a [(LandmarkId, [f64; 2])],
    /// Time, seconds (drives the lighting change).
    pub time_s: f64,
}

/// The renderer; reuses its buffers and marker bitmaps across frames.
pub struct Renderer {
    config: MarkerConfig,
    options: RenderOptions,
    dictionary: core::Ptr<aruco::Dictionary>,
    bitmaps: HashMap<(u32, i32), Mat>,
    rng: RNG,
    frame: Mat,
    scratch: Mat,
    noise: Mat,
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("options", &self.options)
            .finish_non_exhaustive()
    }
}

/// A plane element in the world: origin and two unit axes.
struct Plane {
    origin: Vector3<f64>,
    ex: Vector3<f64>,
    ey: Vector3<f64>,
}

impl Renderer {
    /// A renderer for markers configured as in `config`.
    pub fn new(config: MarkerConfig, options: RenderOptions) -> Result<Self, VisionError> {
        let dictionary = opencv_dictionary(config.dictionary)?;
        Ok(Self {
            config,
            options,
            dictionary,
            bitmaps: HashMap::new(),
            rng: RNG::new(options.seed.max(1))?,
            frame: Mat::default(),
            scratch: Mat::default(),
            noise: Mat::default(),
        })
    }

    /// The last frame rendered, if any.
    pub fn last_frame(&self) -> Option<&Mat> {
        use opencv::core::MatTraitConst;
        (!self.frame.empty()).then_some(&self.frame)
    }

    /// Renders one frame (grey, 8 bits, the intrinsics' image size).
    pub fn render(&mut self, scene: &Scene<'_>) -> Result<&Mat, VisionError> {
        let intr = scene.intrinsics;
        if intr.radial_k1 != 0.0 {
            return Err(VisionError::Render(
                "radial distortion (radial_k1) is not rendered; set it to 0 or use the virtual camera"
                    .into(),
            ));
        }
        let (w, h) = (intr.image_size.width as i32, intr.image_size.height as i32);
        self.frame = Mat::new_rows_cols_with_default(h, w, core::CV_8UC1, Scalar::all(FLOOR))?;
        let k = Matrix3::new(
            intr.focal_px,
            0.0,
            intr.principal_point[0],
            0.0,
            intr.focal_px,
            intr.principal_point[1],
            0.0,
            0.0,
            1.0,
        );
        let r = Matrix3::from_row_slice(&scene.camera.world_to_camera.concat());
        let c = Vector3::from(scene.camera.position_m);
        let to_image = |p: Vector3<f64>| -> Option<[f64; 2]> {
            let q = k * (r * (p - c));
            (q.z > 1e-6).then(|| [q.x / q.z, q.y / q.z])
        };
        let plane_h = |pl: &Plane| -> Matrix3<f64> {
            let m = Matrix3::from_columns(&[r * pl.ex, r * pl.ey, r * (pl.origin - c)]);
            k * m
        };

        // Every marker's plane: landmarks on the floor, robots' on their tops.
        let mut markers: Vec<(u32, f64, Plane)> = Vec::new();
        for &(id, [x, y]) in scene.landmarks {
            if let Some(marker) = self.config.landmark_marker(id) {
                let plane = Plane {
                    origin: Vector3::new(x, y, 0.0),
                    ex: Vector3::x(),
                    ey: Vector3::y(),
                };
                markers.push((marker, self.config.landmark_size_m, plane));
            }
        }
        // Far robots first, so that nearer ones hide them.
        let mut order: Vec<(f64, &RobotPose)> = scene
            .robots
            .iter()
            .map(|p| {
                let d = Vector3::new(p.x_m, p.y_m, self.options.marker_height_m) - c;
                (d.norm(), p)
            })
            .collect();
        order.sort_by(|a, b| b.0.total_cmp(&a.0));
        for (_, pose) in &order {
            if self.options.robot_radius_m > 0.0 {
                self.draw_body(pose, &to_image)?;
            }
            if let Some(marker) = self.config.robot_marker(pose.id) {
                let (s, co) = pose.heading_rad.sin_cos();
                let plane = Plane {
                    origin: Vector3::new(pose.x_m, pose.y_m, self.options.marker_height_m),
                    ex: Vector3::new(co, s, 0.0),
                    ey: Vector3::new(-s, co, 0.0),
                };
                markers.push((marker, self.config.robot_size_m, plane));
            }
        }
        // The simulated world lets robots overlap (collisions are counted,
        // not resolved): bodies first, then every white quiet zone, then
        // every code, so that two overlapping robots both stay readable
        // unless their black squares themselves overlap.
        for (_, size_m, plane) in &markers {
            self.draw_quiet_zone(*size_m, plane, &to_image)?;
        }
        for (marker, size_m, plane) in &markers {
            let hm = plane_h(plane);
            self.draw_marker(*marker, *size_m, &hm, &to_image, plane)?;
        }
        self.finish(scene.time_s)?;
        Ok(&self.frame)
    }

    /// The robot's body: the convex hull of its bottom and top discs.
    fn draw_body(
        &mut self,
        pose: &RobotPose,
        to_image: &impl Fn(Vector3<f64>) -> Option<[f64; 2]>,
    ) -> Result<(), VisionError> {
        const N: usize = 36;
        let rad = self.options.robot_radius_m;
        let mut pts = Vector::<Point>::new();
        for z in [0.0, self.options.marker_height_m] {
            for i in 0..N {
                let a = i as f64 * std::f64::consts::TAU / N as f64;
                let p = Vector3::new(pose.x_m + rad * a.cos(), pose.y_m + rad * a.sin(), z);
                let Some([u, v]) = to_image(p) else {
                    return Ok(());
                };
                // 4 fractional bits (shift) for smooth edges.
                pts.push(Point::new(
                    (u * 16.0).round() as i32,
                    (v * 16.0).round() as i32,
                ));
            }
        }
        let mut hull = Vector::<Point>::new();
        imgproc::convex_hull(&pts, &mut hull, false, true)?;
        imgproc::fill_convex_poly(
            &mut self.frame,
            &hull,
            Scalar::all(BODY),
            imgproc::LINE_AA,
            4,
        )?;
        Ok(())
    }

    /// The white square one cell wider than the marker on each side.
    fn draw_quiet_zone(
        &mut self,
        size_m: f64,
        plane: &Plane,
        to_image: &impl Fn(Vector3<f64>) -> Option<[f64; 2]>,
    ) -> Result<(), VisionError> {
        let bits = f64::from(self.config.dictionary.bits());
        let half = size_m * (bits + 4.0) / (bits + 2.0) / 2.0;
        let mut pts = Vector::<Point>::new();
        for (sx, sy) in [(-1.0, 1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)] {
            let p = plane.origin + plane.ex * (sx * half) + plane.ey * (sy * half);
            let Some([u, v]) = to_image(p) else {
                return Ok(());
            };
            pts.push(Point::new(
                (u * 16.0).round() as i32,
                (v * 16.0).round() as i32,
            ));
        }
        imgproc::fill_convex_poly(
            &mut self.frame,
            &pts,
            Scalar::all(255.0),
            imgproc::LINE_AA,
            4,
        )?;
        Ok(())
    }

    /// Warps one marker's black square of side `size_m` (with a margin of
    /// `MARGIN` white bitmap pixels, for antialiased outer edges) onto the
    /// frame through the plane homography `hm`, into the box it covers.
    fn draw_marker(
        &mut self,
        marker: u32,
        size_m: f64,
        hm: &Matrix3<f64>,
        to_image: &impl Fn(Vector3<f64>) -> Option<[f64; 2]>,
        plane: &Plane,
    ) -> Result<(), VisionError> {
        const MARGIN: i32 = 2;
        let cells = self.config.dictionary.bits() as i32 + 2; // code and black border
        let cell_m = size_m / f64::from(cells);
        // The black square's corners, for the bitmap resolution.
        let mut quad = [[0.0; 2]; 4];
        let half_black = size_m / 2.0;
        for (q, (sx, sy)) in
            quad.iter_mut()
                .zip([(-1.0, 1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)])
        {
            let p = plane.origin + plane.ex * (sx * half_black) + plane.ey * (sy * half_black);
            match to_image(p) {
                Some(uv) => *q = uv,
                None => return Ok(()),
            }
        }
        // About one bitmap pixel per image pixel at the marker's largest
        // extent, so that bilinear sampling is near area sampling.
        let edge = (0..4)
            .map(|i| {
                let (a, b) = (quad[i], quad[(i + 1) % 4]);
                (a[0] - b[0]).hypot(a[1] - b[1])
            })
            .fold(0.0, f64::max);
        let ppc = ((edge / f64::from(cells)).round() as i32).clamp(1, 64);
        let bitmap = self.bitmap(marker, ppc, MARGIN)?;
        let s = cell_m / f64::from(ppc); // metres per bitmap pixel
        let half = s * f64::from(cells * ppc + 2 * MARGIN) / 2.0;
        // The bitmap's outline (black square plus margin) bounds the box.
        let mut outline = [[0.0; 2]; 4];
        for (q, (sx, sy)) in
            outline
                .iter_mut()
                .zip([(-1.0, 1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)])
        {
            let p = plane.origin + plane.ex * (sx * half) + plane.ey * (sy * half);
            match to_image(p) {
                Some(uv) => *q = uv,
                None => return Ok(()),
            }
        }
        let (w, h) = (self.frame.cols(), self.frame.rows());
        let umin = outline
            .iter()
            .map(|p| p[0])
            .fold(f64::INFINITY, f64::min)
            .floor()
            - 1.0;
        let umax = outline
            .iter()
            .map(|p| p[0])
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil()
            + 1.0;
        let vmin = outline
            .iter()
            .map(|p| p[1])
            .fold(f64::INFINITY, f64::min)
            .floor()
            - 1.0;
        let vmax = outline
            .iter()
            .map(|p| p[1])
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil()
            + 1.0;
        let (x0, x1) = (umin.max(0.0) as i32, umax.min(f64::from(w)) as i32);
        let (y0, y1) = (vmin.max(0.0) as i32, vmax.min(f64::from(h)) as i32);
        if x1 <= x0 || y1 <= y0 {
            return Ok(());
        }
        // Bitmap pixel (col, row) -> marker-plane metres (y up); pixel
        // centres at integers, the bitmap's edge half a pixel outside.
        let b = Matrix3::new(
            s,
            0.0,
            s / 2.0 - half,
            0.0,
            -s,
            half - s / 2.0,
            0.0,
            0.0,
            1.0,
        );
        let t = Matrix3::new(
            1.0,
            0.0,
            -f64::from(x0),
            0.0,
            1.0,
            -f64::from(y0),
            0.0,
            0.0,
            1.0,
        );
        let m = t * hm * b;
        let cv_m = Mat::from_slice_2d(&[
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ])?;
        let mut roi = self.frame.roi_mut(Rect::new(x0, y0, x1 - x0, y1 - y0))?;
        imgproc::warp_perspective(
            &bitmap,
            &mut roi,
            &cv_m,
            Size::new(x1 - x0, y1 - y0),
            imgproc::INTER_LINEAR,
            core::BORDER_TRANSPARENT,
            Scalar::default(),
        )?;
        Ok(())
    }

    /// A marker's bitmap at `ppc` pixels per cell with a white margin of
    /// `margin` pixels.
    fn bitmap(&mut self, marker: u32, ppc: i32, margin: i32) -> Result<Mat, VisionError> {
        if let Some(b) = self.bitmaps.get(&(marker, ppc)) {
            return Ok(b.clone());
        }
        let bits = self.config.dictionary.bits() as i32;
        let mut code = Mat::default();
        aruco::draw_marker(
            &self.dictionary,
            marker as i32,
            (bits + 2) * ppc,
            &mut code,
            1,
        )?;
        let mut padded = Mat::default();
        core::copy_make_border(
            &code,
            &mut padded,
            margin,
            margin,
            margin,
            margin,
            core::BORDER_CONSTANT,
            Scalar::all(255.0),
        )?;
        self.bitmaps.insert((marker, ppc), padded.clone());
        Ok(padded)
    }

    /// Lighting, blur and noise.
    fn finish(&mut self, time_s: f64) -> Result<(), VisionError> {
        let o = self.options;
        if o.lighting > 0.0 {
            let gain = 1.0 + o.lighting * (std::f64::consts::TAU * time_s / 20.0).sin();
            self.frame.convert_to(&mut self.scratch, -1, gain, 0.0)?;
            std::mem::swap(&mut self.frame, &mut self.scratch);
        }
        if o.blur_sigma_px > 0.0 {
            imgproc::gaussian_blur(
                &self.frame,
                &mut self.scratch,
                Size::new(0, 0),
                o.blur_sigma_px,
                o.blur_sigma_px,
                core::BORDER_REPLICATE,
            )?;
            std::mem::swap(&mut self.frame, &mut self.scratch);
        }
        if o.noise_sigma > 0.0 {
            self.noise = Mat::new_rows_cols_with_default(
                self.frame.rows(),
                self.frame.cols(),
                core::CV_16SC1,
                Scalar::all(0.0),
            )?;
            self.rng.fill(
                &mut self.noise,
                core::RNG_NORMAL,
                &Scalar::all(0.0),
                &Scalar::all(o.noise_sigma),
                false,
            )?;
            core::add(
                &self.frame,
                &self.noise,
                &mut self.scratch,
                &core::no_array(),
                core::CV_8U,
            )?;
            std::mem::swap(&mut self.frame, &mut self.scratch);
        }
        Ok(())
    }
}
