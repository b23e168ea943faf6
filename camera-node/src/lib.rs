//! The camera node's library: the virtual camera ([`virtual_camera`]), which
//! turns a simulated world's ground truth into the observations a marker
//! detector produces; the marker configuration and geometry ([`markers`],
//! no OpenCV); with the `opencv` feature, the real camera path ([`vision`]:
//! capture, ArUco detection, rendered frames, printable sheets); the
//! world-driven camera's pure step ([`step`]); a frame's JPEG and its
//! image message ([`jpeg`]); and, with the `node`
//! feature, the node loops over Zenoh ([`node`]).

#[cfg(feature = "node")]
pub mod cli;
pub mod jpeg;
pub mod markers;
#[cfg(feature = "node")]
pub mod node;
pub mod step;
pub mod virtual_camera;
#[cfg(feature = "opencv")]
pub mod vision;
#[cfg(all(feature = "node", feature = "opencv"))]
pub mod vision_cli;

pub use markers::{CameraConfigError, CameraFile, Dictionary, MarkerConfig, MarkerRole};
pub use virtual_camera::{
    project, FrameTiming, MarkerGeometry, VirtualCamera, VirtualCameraConfig,
};
