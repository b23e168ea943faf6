//! Fiducial markers, without OpenCV: the camera configuration (dictionary,
//! marker sizes, which marker is which robot or landmark) and the geometry
//! that turns a detected marker's four corners into the observation points
//! (centre and front point).
//!
//! Marker-local frame, seen from above with the robot's front up: corner 0 of
//! a detected marker is the printed sheet's top-left, then clockwise as
//! printed. A robot carries its marker face up with the printed top towards
//! its front, so the marker's "up" is the robot's heading. The centre is the
//! image of the marker's centre (the intersection of the image diagonals,
//! exact under perspective), and the front point is the image of the point
//! `front_offset_m` ahead of it on the marker plane, both through the
//! homography of the four corners.

use std::collections::BTreeMap;

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use protocol::{LandmarkId, PixelPoint, RobotId};
use serde::{Deserialize, Serialize};

/// A camera-configuration problem: the field and what to do about it.
pub type CameraConfigError = protocol::ConfigError;

/// The ArUco dictionaries a lab is likely to print.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Dictionary {
    /// 4x4 bits, 50 markers (ids 0-49): the default, the largest cells.
    #[default]
    #[serde(rename = "4x4_50")]
    Dict4x4_50,
    /// 4x4 bits, 100 markers.
    #[serde(rename = "4x4_100")]
    Dict4x4_100,
    /// 4x4 bits, 250 markers.
    #[serde(rename = "4x4_250")]
    Dict4x4_250,
    /// 5x5 bits, 100 markers.
    #[serde(rename = "5x5_100")]
    Dict5x5_100,
    /// 6x6 bits, 250 markers.
    #[serde(rename = "6x6_250")]
    Dict6x6_250,
}

impl Dictionary {
    /// How many markers it holds (ids `0..count`).
    pub fn count(self) -> u32 {
        match self {
            Dictionary::Dict4x4_50 => 50,
            Dictionary::Dict4x4_100 => 100,
            Dictionary::Dict4x4_250 => 250,
            Dictionary::Dict5x5_100 => 100,
            Dictionary::Dict6x6_250 => 250,
        }
    }

    /// Bits per side of the inner code.
    pub fn bits(self) -> u32 {
        match self {
            Dictionary::Dict4x4_50 | Dictionary::Dict4x4_100 | Dictionary::Dict4x4_250 => 4,
            Dictionary::Dict5x5_100 => 5,
            Dictionary::Dict6x6_250 => 6,
        }
    }

    /// Its name in configuration files.
    pub fn name(self) -> &'static str {
        match self {
            Dictionary::Dict4x4_50 => "4x4_50",
            Dictionary::Dict4x4_100 => "4x4_100",
            Dictionary::Dict4x4_250 => "4x4_250",
            Dictionary::Dict5x5_100 => "5x5_100",
            Dictionary::Dict6x6_250 => "6x6_250",
        }
    }
}

/// `[markers]`: the printed markers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MarkersSection {
    /// ArUco dictionary.
    pub dictionary: Dictionary,
    /// Side of a robot marker's black square, metres.
    pub robot_size_m: f64,
    /// Side of a landmark marker's black square, metres.
    pub landmark_size_m: f64,
    /// Distance from a robot marker's centre to the reported front point.
    pub front_offset_m: f64,
}

impl Default for MarkersSection {
    fn default() -> Self {
        Self {
            dictionary: Dictionary::default(),
            robot_size_m: 0.08,
            landmark_size_m: 0.10,
            front_offset_m: 0.05,
        }
    }
}

/// `[landmarks]`: which markers mark the workspace corners.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LandmarksSection {
    /// Marker ids of the four corners, counter-clockwise seen from above.
    pub marker_ids: [u32; 4],
    /// The landmark ids they stand for (the controller's `landmark_ids`).
    pub ids: [LandmarkId; 4],
    /// Several cameras: the markers of the other landmarks on the floor
    /// (the other cameras' corners), in any order. Each is reported by
    /// its id (`more_ids`, the same length), as the four are; a control
    /// unit rectifies by its own four.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub more_marker_ids: Vec<u32>,
    /// The landmark ids those markers stand for.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub more_ids: Vec<LandmarkId>,
}

impl Default for LandmarksSection {
    fn default() -> Self {
        Self {
            marker_ids: [46, 47, 48, 49],
            ids: [100, 101, 102, 103],
            more_marker_ids: Vec::new(),
            more_ids: Vec::new(),
        }
    }
}

/// `[robots]`: which marker is which robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RobotsSection {
    /// Marker id (as a key) to robot id. Empty: marker `n` is robot `n` for
    /// every marker that is not a landmark.
    pub markers: BTreeMap<String, RobotId>,
}

/// `[detector]`: detector tuning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorSection {
    /// Sub-pixel corner refinement (recommended; off is faster).
    pub subpixel: bool,
    /// Smallest marker perimeter as a fraction of the image's larger side.
    pub min_perimeter_rate: f64,
}

impl Default for DetectorSection {
    fn default() -> Self {
        Self {
            subpixel: true,
            min_perimeter_rate: 0.02,
        }
    }
}

/// The camera node's configuration file (TOML), every section optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct CameraFile {
    /// The printed markers.
    pub markers: MarkersSection,
    /// The workspace corners.
    pub landmarks: LandmarksSection,
    /// The robots.
    pub robots: RobotsSection,
    /// Detector tuning.
    pub detector: DetectorSection,
}

/// What one marker id stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkerRole {
    /// A robot's marker.
    Robot(RobotId),
    /// A workspace corner.
    Landmark(LandmarkId),
}

/// A checked camera configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerConfig {
    /// The dictionary.
    pub dictionary: Dictionary,
    /// Robot marker side, metres.
    pub robot_size_m: f64,
    /// Landmark marker side, metres.
    pub landmark_size_m: f64,
    /// Front point distance, metres.
    pub front_offset_m: f64,
    /// Role of each marker id (`None`: ignored).
    roles: Vec<Option<MarkerRole>>,
    /// Detector tuning.
    pub detector: DetectorSection,
}

impl Default for MarkerConfig {
    fn default() -> Self {
        CameraFile::default()
            .validate()
            .expect("the defaults are valid")
    }
}

fn positive(field: &'static str, v: f64) -> Result<f64, CameraConfigError> {
    if v > 0.0 && v.is_finite() {
        Ok(v)
    } else {
        Err(CameraConfigError::Invalid {
            field,
            problem: format!("must be a positive length in metres, got {v}"),
        })
    }
}

impl CameraFile {
    /// Parses TOML text.
    pub fn parse(text: &str) -> Result<Self, CameraConfigError> {
        toml::from_str(text).map_err(|e| CameraConfigError::Syntax(e.to_string()))
    }

    /// Checks every value and builds the configuration.
    pub fn validate(&self) -> Result<MarkerConfig, CameraConfigError> {
        let m = &self.markers;
        let count = m.dictionary.count();
        let robot_size_m = positive("markers.robot_size_m", m.robot_size_m)?;
        let landmark_size_m = positive("markers.landmark_size_m", m.landmark_size_m)?;
        let front_offset_m = positive("markers.front_offset_m", m.front_offset_m)?;
        let rate = self.detector.min_perimeter_rate;
        if !(rate > 0.0 && rate < 4.0) {
            return Err(CameraConfigError::Invalid {
                field: "detector.min_perimeter_rate",
                problem: format!("must be in (0, 4), got {rate}; 0.02 suits most lenses"),
            });
        }
        let in_dictionary = |field: &'static str, marker: u32| {
            if marker < count {
                Ok(())
            } else {
                Err(CameraConfigError::Invalid {
                    field,
                    problem: format!(
                        "marker {marker} is not in dictionary {} (ids 0-{})",
                        m.dictionary.name(),
                        count - 1
                    ),
                })
            }
        };
        let mut roles: Vec<Option<MarkerRole>> = vec![None; count as usize];
        for (k, &marker) in self.landmarks.marker_ids.iter().enumerate() {
            in_dictionary("landmarks.marker_ids", marker)?;
            if roles[marker as usize].is_some() {
                return Err(CameraConfigError::Invalid {
                    field: "landmarks.marker_ids",
                    problem: format!("marker {marker} is listed twice; give four distinct ids"),
                });
            }
            roles[marker as usize] = Some(MarkerRole::Landmark(self.landmarks.ids[k]));
        }
        let mut lids = self.landmarks.ids;
        lids.sort_unstable();
        if lids.windows(2).any(|w| w[0] == w[1]) {
            return Err(CameraConfigError::Invalid {
                field: "landmarks.ids",
                problem: "the four landmark ids must be distinct".into(),
            });
        }
        let l = &self.landmarks;
        if l.more_marker_ids.len() != l.more_ids.len() {
            return Err(CameraConfigError::Invalid {
                field: "landmarks.more_ids",
                problem: format!(
                    "{} ids for {} markers (more_marker_ids); give one landmark id per marker",
                    l.more_ids.len(),
                    l.more_marker_ids.len()
                ),
            });
        }
        for (&marker, &id) in l.more_marker_ids.iter().zip(&l.more_ids) {
            in_dictionary("landmarks.more_marker_ids", marker)?;
            if roles[marker as usize].is_some() {
                return Err(CameraConfigError::Invalid {
                    field: "landmarks.more_marker_ids",
                    problem: format!(
                        "marker {marker} is already a landmark's; give every landmark its own marker"
                    ),
                });
            }
            if roles.contains(&Some(MarkerRole::Landmark(id))) {
                return Err(CameraConfigError::Invalid {
                    field: "landmarks.more_ids",
                    problem: format!("landmark {id} has two markers; give each landmark one"),
                });
            }
            roles[marker as usize] = Some(MarkerRole::Landmark(id));
        }
        if self.robots.markers.is_empty() {
            for (marker, role) in roles.iter_mut().enumerate() {
                if role.is_none() {
                    *role = Some(MarkerRole::Robot(marker as RobotId));
                }
            }
        } else {
            let mut robots_seen = Vec::new();
            for (key, &robot) in &self.robots.markers {
                let marker: u32 = key.parse().map_err(|_| CameraConfigError::Invalid {
                    field: "robots.markers",
                    problem: format!("key {key:?} is not a marker id; write `{{ 3 = 1 }}` for marker 3 on robot 1"),
                })?;
                in_dictionary("robots.markers", marker)?;
                if roles[marker as usize].is_some() {
                    return Err(CameraConfigError::Invalid {
                        field: "robots.markers",
                        problem: format!("marker {marker} is already a landmark"),
                    });
                }
                if robots_seen.contains(&robot) {
                    return Err(CameraConfigError::Invalid {
                        field: "robots.markers",
                        problem: format!("robot {robot} has two markers; give each robot one"),
                    });
                }
                robots_seen.push(robot);
                roles[marker as usize] = Some(MarkerRole::Robot(robot));
            }
        }
        Ok(MarkerConfig {
            dictionary: m.dictionary,
            robot_size_m,
            landmark_size_m,
            front_offset_m,
            roles,
            detector: self.detector.clone(),
        })
    }
}

impl MarkerConfig {
    /// Reads and checks a camera configuration file.
    pub fn from_toml(text: &str) -> Result<Self, CameraConfigError> {
        CameraFile::parse(text)?.validate()
    }

    /// What a marker id stands for, if anything.
    pub fn role(&self, marker: u32) -> Option<MarkerRole> {
        self.roles.get(marker as usize).copied().flatten()
    }

    /// The marker id of a robot.
    pub fn robot_marker(&self, robot: RobotId) -> Option<u32> {
        self.roles
            .iter()
            .position(|r| *r == Some(MarkerRole::Robot(robot)))
            .map(|m| m as u32)
    }

    /// The marker id of a landmark.
    pub fn landmark_marker(&self, landmark: LandmarkId) -> Option<u32> {
        self.roles
            .iter()
            .position(|r| *r == Some(MarkerRole::Landmark(landmark)))
            .map(|m| m as u32)
    }
}

/// The homography from a marker's normalised frame (corners at
/// `(-1, 1), (1, 1), (1, -1), (-1, -1)`, `y` towards the printed top) to the
/// image, from its four detected corners in detector order. `None` for a
/// degenerate quadrilateral.
pub fn marker_homography(corners: &[[f64; 2]; 4]) -> Option<Matrix3<f64>> {
    const LOCAL: [[f64; 2]; 4] = [[-1.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]];
    // Eight equations in h11..h32 with h33 = 1 (a marker's centre is never
    // at infinity in an image that shows it).
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut b = SVector::<f64, 8>::zeros();
    for (k, (&[x, y], &[u, v])) in LOCAL.iter().zip(corners.iter()).enumerate() {
        let r = 2 * k;
        a.set_row(
            r,
            &SMatrix::<f64, 1, 8>::from_row_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y]),
        );
        a.set_row(
            r + 1,
            &SMatrix::<f64, 1, 8>::from_row_slice(&[0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y]),
        );
        b[r] = u;
        b[r + 1] = v;
    }
    let h = a.lu().solve(&b)?;
    let m = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], 1.0);
    m.iter().all(|x| x.is_finite()).then_some(m)
}

/// Maps a point of the marker's normalised frame to the image.
pub fn map_point(h: &Matrix3<f64>, x: f64, y: f64) -> Option<PixelPoint> {
    let p = h * Vector3::new(x, y, 1.0);
    (p.z.abs() > 1e-12).then(|| PixelPoint::new(p.x / p.z, p.y / p.z))
}

/// A marker's observation points: its centre and a point `front_offset_m`
/// ahead of it (towards the printed top), for a marker of side `size_m`.
pub fn marker_points(
    corners: &[[f64; 2]; 4],
    size_m: f64,
    front_offset_m: f64,
) -> Option<(PixelPoint, PixelPoint)> {
    let h = marker_homography(corners)?;
    let centre = map_point(&h, 0.0, 0.0)?;
    let front = map_point(&h, 0.0, 2.0 * front_offset_m / size_m)?;
    Some((centre, front))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_is_the_diagonals_intersection() {
        // A perspective quadrilateral: the centre is where the diagonals
        // cross, not the corners' mean.
        let c = [
            [100.0, 100.0],
            [300.0, 120.0],
            [280.0, 260.0],
            [90.0, 200.0],
        ];
        let (centre, _) = marker_points(&c, 0.1, 0.05).unwrap();
        // Intersection of 0-2 and 1-3 by hand (Cramer's rule).
        let (p, r) = ([100.0, 100.0], [180.0, 160.0]);
        let (q, s) = ([300.0, 120.0], [-210.0, 80.0]);
        let cross = |a: [f64; 2], b: [f64; 2]| a[0] * b[1] - a[1] * b[0];
        let t = cross([q[0] - p[0], q[1] - p[1]], s) / cross(r, s);
        let x = [p[0] + t * r[0], p[1] + t * r[1]];
        assert!((centre.u - x[0]).abs() < 1e-9 && (centre.v - x[1]).abs() < 1e-9);
    }

    #[test]
    fn front_point_of_a_square_seen_straight_on() {
        // 40 px square, printed top up in the image: the front 0.05 m ahead
        // of a 0.1 m marker is the top edge's midpoint.
        let c = [[0.0, 0.0], [40.0, 0.0], [40.0, 40.0], [0.0, 40.0]];
        let (centre, front) = marker_points(&c, 0.1, 0.05).unwrap();
        assert!((centre.u - 20.0).abs() < 1e-12 && (centre.v - 20.0).abs() < 1e-12);
        assert!((front.u - 20.0).abs() < 1e-12 && (front.v - 0.0).abs() < 1e-12);
        assert!(marker_points(&[[0.0, 0.0]; 4], 0.1, 0.05).is_none());
    }

    #[test]
    fn defaults_and_bad_fields() {
        let c = MarkerConfig::default();
        assert_eq!(c.role(46), Some(MarkerRole::Landmark(100)));
        assert_eq!(c.role(49), Some(MarkerRole::Landmark(103)));
        assert_eq!(c.role(3), Some(MarkerRole::Robot(3)));
        assert_eq!(c.role(50), None);
        let mapped = MarkerConfig::from_toml("[robots]\nmarkers = { 7 = 1, 8 = 2 }\n").unwrap();
        assert_eq!(mapped.role(7), Some(MarkerRole::Robot(1)));
        assert_eq!(mapped.role(3), None);
        assert_eq!(mapped.robot_marker(2), Some(8));
        for (text, field) in [
            ("[markers]\nrobot_size_m = 0\n", "markers.robot_size_m"),
            (
                "[landmarks]\nmarker_ids = [1, 2, 3, 60]\n",
                "landmarks.marker_ids",
            ),
            (
                "[landmarks]\nmarker_ids = [1, 2, 3, 3]\n",
                "landmarks.marker_ids",
            ),
            ("[robots]\nmarkers = { 46 = 1 }\n", "robots.markers"),
            ("[robots]\nmarkers = { x = 1 }\n", "robots.markers"),
            ("[robots]\nmarkers = { 1 = 1, 2 = 1 }\n", "robots.markers"),
        ] {
            match MarkerConfig::from_toml(text) {
                Err(CameraConfigError::Invalid { field: f, .. }) => assert_eq!(f, field, "{text}"),
                other => panic!("{text}: {other:?}"),
            }
        }
        // Several cameras: the other cameras' corners, each by its id.
        let more = MarkerConfig::from_toml(
            "[landmarks]\nmore_marker_ids = [45, 44]\nmore_ids = [110, 111]\n",
        )
        .unwrap();
        assert_eq!(more.role(45), Some(MarkerRole::Landmark(110)));
        assert_eq!(more.landmark_marker(111), Some(44));
        assert_eq!(more.role(46), Some(MarkerRole::Landmark(100)));
        assert_eq!(more.role(43), Some(MarkerRole::Robot(43)));
        for (text, field) in [
            (
                "[landmarks]\nmore_marker_ids = [45]\nmore_ids = []\n",
                "landmarks.more_ids",
            ),
            (
                "[landmarks]\nmore_marker_ids = [46]\nmore_ids = [110]\n",
                "landmarks.more_marker_ids",
            ),
            (
                "[landmarks]\nmore_marker_ids = [45]\nmore_ids = [101]\n",
                "landmarks.more_ids",
            ),
            (
                "[landmarks]\nmore_marker_ids = [45, 45]\nmore_ids = [110, 111]\n",
                "landmarks.more_marker_ids",
            ),
            (
                "[landmarks]\nmore_marker_ids = [50]\nmore_ids = [110]\n",
                "landmarks.more_marker_ids",
            ),
        ] {
            match MarkerConfig::from_toml(text) {
                Err(CameraConfigError::Invalid { field: f, .. }) => assert_eq!(f, field, "{text}"),
                other => panic!("{text}: {other:?}"),
            }
        }
        let e = MarkerConfig::from_toml("[markers]\ndictionary = \"7x7\"\n").unwrap_err();
        assert!(e.to_string().contains("dictionary"), "{e}");
    }
}
