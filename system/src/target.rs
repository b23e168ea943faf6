//! The target image of a scenario: the virtual camera's picture of the
//! robots standing in the target formation, from the target camera (by
//! default the run's camera at t = 0). The paper defines the target by an
//! image; this is how a simulation takes one.

use camera_node::{MarkerGeometry, VirtualCamera, VirtualCameraConfig};
use protocol::{CameraPose, ImageObservations, Intrinsics, LandmarkId, RobotPose};
use sim_world::motion::CameraRig;
use thiserror::Error;

use crate::scenario::Scenario;

/// Mixed into the scenario seed for the target image's own noise generator.
const TARGET_IMAGE_SEED: u64 = 0x7A26_E7A2;

/// Something of the target formation is not in the target image.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("target image: {0} is not visible from the target camera; move the target camera or the formation")]
pub struct TargetNotVisible(pub String);

/// The scenario's marker geometry.
pub fn marker(scn: &Scenario) -> MarkerGeometry {
    MarkerGeometry {
        height_m: scn.marker.height_m,
        front_offset_m: scn.marker.front_offset_m,
    }
}

/// What the target camera sees: the robots standing in the target
/// formation, through the target camera's pose and intrinsics.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetView {
    /// The target camera's pose.
    pub camera: CameraPose,
    /// Its intrinsics.
    pub intrinsics: Intrinsics,
    /// The robots in the target formation.
    pub robots: Vec<RobotPose>,
    /// The landmarks.
    pub landmarks: Vec<(LandmarkId, [f64; 2])>,
}

/// The target camera's view of the target formation.
pub fn target_view(scn: &Scenario) -> TargetView {
    let tc = &scn.target.camera;
    let rig = CameraRig::new(
        tc.motion
            .clone()
            .unwrap_or_else(|| scn.camera.motion.clone()),
        tc.aim.clone().unwrap_or_else(|| scn.camera.aim.clone()),
        tc.intrinsics
            .clone()
            .unwrap_or_else(|| scn.camera.intrinsics.clone()),
    );
    TargetView {
        camera: rig.pose(tc.time_s),
        intrinsics: rig.intrinsics(tc.time_s),
        robots: scn.target_poses(),
        landmarks: scn
            .landmark_positions()
            .into_iter()
            .chain(scn.more_landmark_positions())
            .collect(),
    }
}

/// The virtual camera's target image.
pub fn target_image(scn: &Scenario) -> Result<ImageObservations, TargetNotVisible> {
    let view = target_view(scn);
    let config = VirtualCameraConfig {
        noise_sigma_px: scn.target.noise_px,
        dropout_probability: 0.0,
        frame_loss_probability: 0.0,
        marker: marker(scn),
    };
    let mut cam = VirtualCamera::new(config, scn.seed ^ TARGET_IMAGE_SEED);
    let obs = cam.observe(
        &view.camera,
        &view.intrinsics,
        &view.robots,
        &view.landmarks,
    );
    check_target_image(scn, &obs)?;
    Ok(obs)
}

/// Checks that a target image shows every robot with its heading and every
/// landmark.
pub fn check_target_image(scn: &Scenario, obs: &ImageObservations) -> Result<(), TargetNotVisible> {
    for p in &scn.target_poses() {
        match obs.robot(p.id) {
            None => return Err(TargetNotVisible(format!("robot {}", p.id))),
            Some(r) if r.front.is_none() => {
                return Err(TargetNotVisible(format!("robot {}'s heading", p.id)))
            }
            Some(_) => {}
        }
    }
    for (id, _) in scn
        .landmark_positions()
        .into_iter()
        .chain(scn.more_landmark_positions())
    {
        if obs.landmark(id).is_none() {
            return Err(TargetNotVisible(format!("landmark {id}")));
        }
    }
    Ok(())
}
