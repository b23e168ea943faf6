//! The camera node's library. So far: the virtual camera ([`virtual_camera`]),
//! which turns a simulated world's ground truth into the observations a real
//! camera and marker detector produce. The real capture path (OpenCV) and the
//! node process come with later issues.

pub mod node;
pub mod virtual_camera;

pub use virtual_camera::{
    project, FrameTiming, MarkerGeometry, VirtualCamera, VirtualCameraConfig,
};
