//! The offline `solve` computation: one controller update of a current image
//! against a target image, as a serialisable report (the JSON printed by
//! `controller-node solve`).

use protocol::{ImageObservations, RobotId};
use serde::Serialize;

use crate::config::ControllerSettings;
use crate::control::{CommandStatus, FormationController, Target};
use crate::error::GeometryError;

/// One robot's desired point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DesiredPoint {
    /// Robot id.
    pub id: RobotId,
    /// On the floor frame (metres when the landmark size is known).
    pub rectified: [f64; 2],
    /// In the current image, pixels.
    pub pixel: Option<[f64; 2]>,
}

/// One robot's command.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Command {
    /// Robot id.
    pub id: RobotId,
    /// Linear speed (m/s when the size is known).
    pub v: f64,
    /// Angular speed, rad/s, counter-clockwise seen from above.
    pub omega: f64,
    /// 1 or 2.
    pub step: u8,
    /// `active`, `missing`, `no-heading`, `off-floor`.
    pub status: &'static str,
    /// Distance to the desired point (null when not seen).
    pub rho: Option<f64>,
    /// `alpha_m`, radians (null without a heading).
    pub alpha: Option<f64>,
}

/// The report of one solve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SolveReport {
    /// `s` of the robots' homography.
    pub scale: f64,
    /// `theta` of the robots' homography, radians.
    pub rotation: f64,
    /// H, rows first.
    pub homography: [[f64; 3]; 3],
    /// `H^d` of eq. (12), rows first.
    pub target_homography: [[f64; 3]; 3],
    /// RMS residual of the fit, floor units.
    pub residual_rms: f64,
    /// Desired points of the robots seen in both images.
    pub desired: Vec<DesiredPoint>,
    /// A command per target robot.
    pub commands: Vec<Command>,
    /// RMS formation error, percent of the target's RMS radius.
    pub formation_error_percent: f64,
    /// Mean relative inter-robot distance error, percent.
    pub distance_error_percent: f64,
    /// Robots of the target not seen in the current image (they get a stop).
    pub missing: Vec<RobotId>,
    /// Robots seen but not in the target (ignored).
    pub unknown: Vec<RobotId>,
    /// Orientation sign of the current image (+1 direct, -1 mirrored).
    pub current_sigma: f64,
    /// Orientation sign of the target image.
    pub target_sigma: f64,
    /// `metres` or `unit side c0-c1` or `pixels`.
    pub units: &'static str,
}

fn status_name(s: CommandStatus) -> &'static str {
    match s {
        CommandStatus::Active => "active",
        CommandStatus::Missing => "missing",
        CommandStatus::NoHeading => "no-heading",
        CommandStatus::OffFloor => "off-floor",
        CommandStatus::Halted => "halted",
        CommandStatus::Offline => "offline",
        CommandStatus::Deadlock => "deadlock",
        CommandStatus::Predicted => "predicted",
        CommandStatus::OutOfArena => "out-of-arena",
        CommandStatus::EStopped => "e-stopped",
        CommandStatus::Leader => "leader",
    }
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// Runs one controller update of `current` against `target`.
pub fn solve(
    target: &ImageObservations,
    current: &ImageObservations,
    settings: &ControllerSettings,
) -> Result<SolveReport, GeometryError> {
    current.validate()?;
    let tgt = Target::new(target, &settings.rectification)?;
    let target_sigma = tgt.rectification().orientation().sigma();
    let mut ctl = FormationController::new(settings.control, settings.rectification, tgt);
    let out = ctl.update(current)?.clone();
    let fit = out
        .homography
        .ok_or(GeometryError::NonFinite("homography"))?;
    let hd = out
        .target_homography
        .ok_or(GeometryError::NonFinite("target homography"))?;
    let desired = out
        .commands
        .iter()
        .filter(|c| c.desired.is_finite())
        .map(|c| DesiredPoint {
            id: c.id,
            rectified: [c.desired.x, c.desired.y],
            pixel: c.desired_pixel.map(Into::into),
        })
        .collect();
    let commands = out
        .commands
        .iter()
        .map(|c| Command {
            id: c.id,
            v: c.linear,
            omega: c.angular,
            step: c.step.number(),
            status: status_name(c.status),
            rho: finite(c.rho),
            alpha: finite(c.alpha),
        })
        .collect();
    let missing = out
        .commands
        .iter()
        .filter(|c| c.status == CommandStatus::Missing)
        .map(|c| c.id)
        .collect();
    let units = match (settings.metric, settings.rectification) {
        (_, crate::rectify::RectificationMode::ParallelCamera { .. }) => "pixels",
        (true, _) => "metres",
        (false, _) => "unit side c0-c1",
    };
    Ok(SolveReport {
        scale: fit.scale,
        rotation: fit.rotation,
        homography: fit.h.rows(),
        target_homography: hd.rows(),
        residual_rms: fit.residual_rms,
        desired,
        commands,
        formation_error_percent: out.formation_error_percent,
        distance_error_percent: ctl.distance_error_percent(),
        missing,
        unknown: out.unknown.clone(),
        current_sigma: out.orientation.map_or(f64::NAN, |o| o.sigma()),
        target_sigma,
        units,
    })
}
