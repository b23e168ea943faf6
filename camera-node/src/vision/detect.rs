//! ArUco detection: one grey or colour frame in, our observation types out.
//! OpenCV types stay in this module and its siblings; callers get
//! [`ImageObservations`] and [`DetectionStats`].

use std::path::Path;

use opencv::core::{Mat, Point2f, Ptr, Vector};
use opencv::prelude::*;
use opencv::{aruco, imgcodecs, imgproc};
use protocol::{ImageObservations, ImageSize, LandmarkObservation, RobotObservation};

use super::VisionError;
use crate::markers::{marker_points, Dictionary, MarkerConfig, MarkerRole};

/// One marker as the detector found it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectedMarker {
    /// Dictionary id.
    pub marker_id: u32,
    /// Corners in detector order (printed top-left first, clockwise), pixels.
    pub corners: [[f64; 2]; 4],
}

/// What a frame's detection found beyond the observations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DetectionStats {
    /// Markers decoded.
    pub markers: u32,
    /// Decoded markers whose id has no role in the configuration.
    pub unknown: u32,
    /// Ids seen more than once in the frame (all copies dropped).
    pub duplicates: u32,
}

pub(crate) fn opencv_dictionary(d: Dictionary) -> Result<Ptr<aruco::Dictionary>, VisionError> {
    use aruco::PREDEFINED_DICTIONARY_NAME as P;
    let name = match d {
        Dictionary::Dict4x4_50 => P::DICT_4X4_50,
        Dictionary::Dict4x4_100 => P::DICT_4X4_100,
        Dictionary::Dict4x4_250 => P::DICT_4X4_250,
        Dictionary::Dict5x5_100 => P::DICT_5X5_100,
        Dictionary::Dict6x6_250 => P::DICT_6X6_250,
    };
    Ok(aruco::get_predefined_dictionary(name)?)
}

/// The marker detector, built once and reused for every frame.
pub struct Detector {
    config: MarkerConfig,
    dictionary: Ptr<aruco::Dictionary>,
    params: Ptr<aruco::DetectorParameters>,
    grey: Mat,
    corners: Vector<Vector<Point2f>>,
    rejected: Vector<Vector<Point2f>>,
    ids: Vector<i32>,
    found: Vec<DetectedMarker>,
}

impl std::fmt::Debug for Detector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Detector")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl Detector {
    /// A detector for this configuration.
    pub fn new(config: MarkerConfig) -> Result<Self, VisionError> {
        let dictionary = opencv_dictionary(config.dictionary)?;
        let mut params = aruco::DetectorParameters::create()?;
        if config.detector.subpixel {
            params.set_corner_refinement_method(aruco::CORNER_REFINE_SUBPIX);
            params.set_corner_refinement_win_size(4);
            params.set_corner_refinement_min_accuracy(0.01);
        }
        params.set_min_marker_perimeter_rate(config.detector.min_perimeter_rate);
        Ok(Self {
            config,
            dictionary,
            params,
            grey: Mat::default(),
            corners: Vector::new(),
            rejected: Vector::new(),
            ids: Vector::new(),
            found: Vec::new(),
        })
    }

    /// Its configuration.
    pub fn config(&self) -> &MarkerConfig {
        &self.config
    }

    /// Every decoded marker of a frame (grey `CV_8UC1` or BGR `CV_8UC3`).
    pub fn markers(&mut self, frame: &Mat) -> Result<&[DetectedMarker], VisionError> {
        if frame.empty() {
            return Err(VisionError::EmptyFrame);
        }
        let input: &Mat = match frame.channels() {
            1 => frame,
            3 | 4 => {
                let code = if frame.channels() == 3 {
                    imgproc::COLOR_BGR2GRAY
                } else {
                    imgproc::COLOR_BGRA2GRAY
                };
                imgproc::cvt_color(frame, &mut self.grey, code, 0)?;
                &self.grey
            }
            n => return Err(VisionError::Format(format!("{n}-channel frame"))),
        };
        aruco::detect_markers(
            input,
            &self.dictionary,
            &mut self.corners,
            &mut self.ids,
            &self.params,
            &mut self.rejected,
        )?;
        self.found.clear();
        for (id, quad) in self.ids.iter().zip(self.corners.iter()) {
            if quad.len() != 4 || id < 0 {
                continue;
            }
            let mut corners = [[0.0; 2]; 4];
            for (k, p) in quad.iter().enumerate() {
                corners[k] = [f64::from(p.x), f64::from(p.y)];
            }
            self.found.push(DetectedMarker {
                marker_id: id as u32,
                corners,
            });
        }
        Ok(&self.found)
    }

    /// One frame's observations.
    pub fn detect(
        &mut self,
        frame: &Mat,
    ) -> Result<(ImageObservations, DetectionStats), VisionError> {
        let image_size = ImageSize {
            width: frame.cols() as u32,
            height: frame.rows() as u32,
        };
        self.markers(frame)?;
        Ok(observations(&self.config, &self.found, image_size))
    }

    /// Reads an image file and detects its markers.
    pub fn detect_file(
        &mut self,
        path: &Path,
    ) -> Result<(ImageObservations, DetectionStats), VisionError> {
        let frame = read_image(path)?;
        self.detect(&frame)
    }
}

/// Turns decoded markers into observations: roles from the configuration,
/// centre and front point from the corners, ids seen twice dropped.
pub fn observations(
    config: &MarkerConfig,
    markers: &[DetectedMarker],
    image_size: ImageSize,
) -> (ImageObservations, DetectionStats) {
    let mut stats = DetectionStats {
        markers: markers.len() as u32,
        ..DetectionStats::default()
    };
    let mut out = ImageObservations {
        image_size,
        robots: Vec::new(),
        landmarks: Vec::new(),
    };
    for (k, m) in markers.iter().enumerate() {
        let copies = markers
            .iter()
            .filter(|o| o.marker_id == m.marker_id)
            .count();
        if copies > 1 {
            if markers[..k].iter().all(|o| o.marker_id != m.marker_id) {
                stats.duplicates += 1;
            }
            continue;
        }
        match config.role(m.marker_id) {
            Some(MarkerRole::Robot(id)) => {
                if let Some((pixel, front)) =
                    marker_points(&m.corners, config.robot_size_m, config.front_offset_m)
                {
                    out.robots.push(RobotObservation {
                        id,
                        pixel,
                        front: image_size.contains(front).then_some(front),
                    });
                }
            }
            Some(MarkerRole::Landmark(id)) => {
                if let Some((pixel, _)) =
                    marker_points(&m.corners, config.landmark_size_m, config.front_offset_m)
                {
                    out.landmarks.push(LandmarkObservation { id, pixel });
                }
            }
            None => stats.unknown += 1,
        }
    }
    out.robots.sort_by_key(|r| r.id);
    out.landmarks.sort_by_key(|l| l.id);
    (out, stats)
}

/// Reads an image file, with a clear error for a missing, empty, corrupt or
/// non-image file.
pub fn read_image(path: &Path) -> Result<Mat, VisionError> {
    let bytes = std::fs::read(path).map_err(|e| VisionError::File {
        path: path.display().to_string(),
        problem: e.to_string(),
    })?;
    if bytes.is_empty() {
        return Err(VisionError::File {
            path: path.display().to_string(),
            problem: "the file is empty".into(),
        });
    }
    let buf = Vector::<u8>::from_slice(&bytes);
    let frame = imgcodecs::imdecode(&buf, imgcodecs::IMREAD_COLOR)?;
    if frame.empty() {
        return Err(VisionError::File {
            path: path.display().to_string(),
            problem: "not an image OpenCV can decode (PNG, JPEG, BMP, TIFF, ...), or corrupt"
                .into(),
        });
    }
    Ok(frame)
}
