//! The controller node's pure step: what the node does with each message,
//! without a network or a clock. The Zenoh shell ([`crate::node`], feature
//! `node`) receives, calls these methods with the time it wants on the
//! commands, and publishes; the in-process runner (`system::runner`) calls
//! the very same methods.
//!
//! - [`ControllerNode::on_frame`]: one frame of image points in, one
//!   command per target robot and one [`ControllerStatus`] out. Sequence
//!   numbers count per robot from 1.
//! - [`ControllerNode::on_target`]: a new target image (or refused, the
//!   old one kept).
//! - [`ControllerNode::on_agent`]: an agent's liveliness; a robot whose
//!   agent was alive and is gone is offline and left out of the formation.
//! - [`ControllerNode::on_estop`]: the operator's emergency stop; while it
//!   is latched every command is a stop and the status says `estopped`.
//! - [`ControllerNode::stop_all`]: a stop for every robot (shutdown).
//!
//! The shell and the runner call them through the one step shape
//! ([`protocol::Step`]: a [`ControllerInput`] and the time in, the
//! [`ControllerMessage`]s to publish and the status when due out).

use std::collections::{BTreeMap, BTreeSet};

use protocol::step::{Level, Now, Outputs, Step};
use protocol::{
    Clock, ControllerDetail, ControllerStatus, Counters, EmergencyStop, ImagePoints, MotionStatus,
    NodeDetail, NodeStatus, RobotId, RobotStatus, Role, TargetImage, VelocityCommand,
};
use thiserror::Error;

use crate::config::ControllerSettings;
use crate::control::{CommandStatus, FormationController, Target};
use crate::error::GeometryError;
use crate::motion::{MotionInfeasible, TargetMotion};
use crate::rectify::{RectangleLayout, RectificationMode};
use crate::safety::{check_formation, Infeasible};

/// The `frame` of the stops sent on shutdown (they answer no frame).
pub const SHUTDOWN_FRAME: u64 = u64::MAX;

/// The node's configuration.
#[derive(Debug, Clone)]
pub struct NodeConfig {
    /// Validated controller settings.
    pub settings: ControllerSettings,
    /// The initial target.
    pub target: TargetImage,
    /// How long a command stays valid, seconds.
    pub command_valid_s: f64,
}

/// Why a target cannot be used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TargetError {
    /// The target image does not give a formation.
    #[error("target: {0}")]
    Geometry(#[from] GeometryError),
    /// The robots do not fit in the formation (the safety filter is on).
    #[error("target: {0}")]
    Infeasible(#[from] Infeasible),
    /// The formation cannot follow its path within the robots' caps.
    #[error("target: {0}")]
    Motion(Box<MotionInfeasible>),
    /// The configured leader is not a robot of the target formation.
    #[error("target: leader.robot = {0} is not a robot of the target image; give one of its robots' ids, or remove [leader]")]
    LeaderNotInTarget(RobotId),
}

/// The rectification a target message asks for (its layout, or the configured one).
fn mode_for(target: &TargetImage, settings: &ControllerSettings) -> RectificationMode {
    match (target.layout, settings.rectification) {
        (Some(l), RectificationMode::Rectangle { method, .. }) => {
            let layout = match l.size_m {
                Some([w, h]) => RectangleLayout {
                    ids: l.ids,
                    width: w,
                    height: h,
                },
                None => RectangleLayout::with_aspect_ratio(l.ids, l.aspect_ratio),
            };
            RectificationMode::Rectangle { layout, method }
        }
        (_, mode) => mode,
    }
}

fn controller_for(
    target: &TargetImage,
    settings: &ControllerSettings,
) -> Result<FormationController, TargetError> {
    let mode = mode_for(target, settings);
    let t = Target::new(&target.observations, &mode)?;
    if let Some(safety) = &settings.control.safety {
        let places: Vec<(RobotId, [f64; 2])> = t
            .robots()
            .iter()
            .map(|r| (r.id, [r.point.x, r.point.y]))
            .collect();
        check_formation(safety, &places)?;
    }
    if let Some(m) = &settings.motion {
        check_motion(m, &t, settings).map_err(|e| TargetError::Motion(Box::new(e)))?;
    }
    if let Some(l) = &settings.leader {
        if !t.robots().iter().any(|r| r.id == l.robot) {
            return Err(TargetError::LeaderNotInTarget(l.robot));
        }
    }
    Ok(FormationController::new(settings.control, mode, t)
        .with_motion(settings.motion.clone())
        .with_start(settings.start.clone())
        .with_leader(settings.leader))
}

/// A path the formation cannot follow is refused: its farthest place from
/// the centre against the caps (the controller's limits, else the safety
/// filter's speed bounds, which default to the agents' caps).
fn check_motion(
    motion: &TargetMotion,
    target: &Target,
    settings: &ControllerSettings,
) -> Result<(), MotionInfeasible> {
    let pts: Vec<[f64; 2]> = target
        .robots()
        .iter()
        .map(|r| [r.point.x, r.point.y])
        .collect();
    let n = pts.len().max(1) as f64;
    let c = [
        pts.iter().map(|p| p[0]).sum::<f64>() / n,
        pts.iter().map(|p| p[1]).sum::<f64>() / n,
    ];
    let reach = pts
        .iter()
        .fold(0.0f64, |m, p| m.max((p[0] - c[0]).hypot(p[1] - c[1])));
    let limits = settings.control.limits;
    let safety = settings.control.safety.as_ref();
    motion.check(
        reach,
        limits.max_linear.or(safety.map(|s| s.max_speed_mps)),
        limits.max_angular.or(safety.and_then(|s| s.max_turn_radps)),
    )
}

/// The next command to `robot`: its sequence number goes up by one.
fn next_command(
    sequence: &mut BTreeMap<RobotId, u64>,
    counters: &mut Counters,
    valid_for_s: f64,
    (robot, frame, stamp_s): (RobotId, u64, f64),
    (v, w): (f64, f64),
) -> VelocityCommand {
    let seq = sequence.entry(robot).or_insert(0);
    *seq += 1;
    counters.sent += 1;
    VelocityCommand {
        robot_id: robot,
        sequence: *seq,
        frame,
        stamp_s,
        valid_for_s,
        linear_mps: v,
        angular_radps: w,
    }
}

/// The controller node's state.
#[derive(Debug, Clone)]
pub struct ControllerNode {
    config: NodeConfig,
    controller: FormationController,
    sequence: BTreeMap<RobotId, u64>,
    seen_alive: BTreeSet<RobotId>,
    offline: Vec<RobotId>,
    counters: Counters,
    detail: ControllerDetail,
    problem: Option<String>,
    latch: EmergencyStop,
    clock: Clock,
}

/// What the controller's step takes ([`Step`] for [`ControllerNode`]).
#[derive(Debug, Clone, PartialEq)]
pub enum ControllerInput {
    /// One camera frame's image points.
    Frame(ImagePoints),
    /// A new target image.
    Target(TargetImage),
    /// A message that did not decode (what and why, for the log).
    Invalid(String),
    /// Robot `id`'s agent came up (`alive`) or went away.
    Agent {
        /// The robot.
        id: RobotId,
        /// Its agent is alive.
        alive: bool,
    },
    /// The operator's emergency stop, engaged or released.
    EStop(EmergencyStop),
    /// The periodic status is due.
    Status,
    /// The end: a stop for every robot, and the final status.
    Shutdown,
}

/// What the controller publishes.
#[derive(Debug, Clone, PartialEq)]
pub enum ControllerMessage {
    /// A command, on its robot's key.
    Command(VelocityCommand),
    /// A frame's status (`<ns>/controller/status`).
    Frame(Box<ControllerStatus>),
}

impl Step for ControllerNode {
    type Input = ControllerInput;
    type Message = ControllerMessage;

    /// One input at `now`. A frame's commands are stamped with the
    /// frame's capture time in lockstep and `now.unix_s` in real time; an
    /// engaged stop is answered at once in real time with a stop to every
    /// robot (lockstep answers frames only).
    fn step(&mut self, now: Now, input: ControllerInput) -> Outputs<ControllerMessage> {
        let commands = |c: Vec<VelocityCommand>| c.into_iter().map(ControllerMessage::Command);
        match input {
            ControllerInput::Frame(frame) => {
                let stamp = match self.clock {
                    Clock::Realtime => now.unix_s,
                    Clock::Lockstep => frame.capture_time_s,
                };
                let (c, status) = self.on_frame(&frame, stamp);
                let mut out = Outputs::messages(commands(c));
                out.messages
                    .push(ControllerMessage::Frame(Box::new(status)));
                out
            }
            ControllerInput::Target(t) => match self.on_target(t) {
                Ok(()) => Outputs::none().log(Level::Info, "target replaced"),
                Err(e) => Outputs::none().log(Level::Warn, format!("refused new target: {e}")),
            },
            ControllerInput::Invalid(why) => {
                self.on_invalid();
                Outputs::none().log(Level::Warn, why)
            }
            ControllerInput::Agent { id, alive } => {
                self.on_agent(id, alive);
                match alive {
                    true => Outputs::none(),
                    false => {
                        Outputs::none().log(Level::Warn, format!("robot {id}'s agent went offline"))
                    }
                }
            }
            ControllerInput::EStop(stop) => {
                let mut out = Outputs::none();
                if stop.engaged && self.clock == Clock::Realtime {
                    out.messages.extend(commands(self.stop_all(now.unix_s)));
                }
                self.on_estop(&stop);
                match stop.engaged {
                    true => out.log(
                        Level::Warn,
                        format!(
                            "emergency stop ({}): every robot is commanded to stop",
                            stop.reason
                        ),
                    ),
                    false => out.log(
                        Level::Info,
                        format!("emergency stop released ({})", stop.reason),
                    ),
                }
            }
            ControllerInput::Status => Outputs::status(self.status(false)),
            ControllerInput::Shutdown => Outputs::messages(commands(self.stop_all(now.unix_s)))
                .with_status(self.status(true)),
        }
    }

    fn status(&self, final_report: bool) -> NodeStatus {
        ControllerNode::status(self, final_report)
    }
}

impl ControllerNode {
    /// A controller for the configured target.
    pub fn new(config: NodeConfig) -> Result<Self, TargetError> {
        let controller = controller_for(&config.target, &config.settings)?;
        Ok(Self {
            config,
            controller,
            sequence: BTreeMap::new(),
            seen_alive: BTreeSet::new(),
            offline: Vec::new(),
            counters: Counters::default(),
            detail: ControllerDetail::default(),
            problem: None,
            latch: EmergencyStop::never_engaged(),
            clock: Clock::Lockstep,
        })
    }

    /// The same node on `clock` (default lockstep): which time stamps the
    /// commands of [`Step::step`], and whether an engaged stop is answered
    /// at once.
    pub fn with_clock(mut self, clock: Clock) -> Self {
        self.clock = clock;
        self
    }

    /// The operator's emergency stop, engaged or released: from the next
    /// frame every command is a stop, or the law drives again.
    pub fn on_estop(&mut self, stop: &EmergencyStop) {
        self.counters.received += 1;
        self.latch = stop.clone();
        self.controller.set_estopped(stop.engaged);
    }

    /// The last emergency stop or resume applied: the answer to a latch
    /// query.
    pub fn latch(&self) -> &EmergencyStop {
        &self.latch
    }

    /// The target robots, in the target's order.
    pub fn robots(&self) -> Vec<RobotId> {
        self.controller
            .target()
            .robots()
            .iter()
            .map(|r| r.id)
            .collect()
    }

    /// The target in force.
    pub fn target(&self) -> &TargetImage {
        &self.config.target
    }

    /// One frame: the commands to send (one per target robot) and the
    /// status to publish. `stamp_s` stamps the commands (the frame's
    /// capture time in lockstep, the clock at issue in real time).
    pub fn on_frame(
        &mut self,
        frame: &ImagePoints,
        stamp_s: f64,
    ) -> (Vec<VelocityCommand>, ControllerStatus) {
        self.counters.received += 1;
        self.detail.frames += 1;
        let error = self
            .controller
            .update_at(&frame.observations, frame.capture_time_s)
            .err()
            .map(|e| e.to_string());
        if let Some(e) = &error {
            self.detail.frame_errors += 1;
            self.problem = Some(e.clone());
        }
        let out = self.controller.output();
        let stalled = out.stalled_s.is_some();
        if stalled && !self.detail.stalled {
            self.detail.stalls += 1;
        }
        self.detail.stalled = stalled;
        let mut commands = Vec::with_capacity(out.commands.len());
        let mut robots = Vec::with_capacity(out.commands.len());
        for c in &out.commands {
            // The leader is driven by someone else: it gets nothing.
            if c.status != CommandStatus::Leader {
                commands.push(next_command(
                    &mut self.sequence,
                    &mut self.counters,
                    self.config.command_valid_s,
                    (c.id, frame.frame, stamp_s),
                    (c.linear, c.angular),
                ));
            }
            robots.push(RobotStatus {
                id: c.id,
                status: c.status,
                linear_mps: c.linear,
                angular_radps: c.angular,
                rho: c.rho.is_finite().then_some(c.rho),
                alpha: c.alpha.is_finite().then_some(c.alpha),
                desired_px: c.desired_pixel.map(|p| [p.u, p.v]),
                desired_floor: (c.desired.x.is_finite() && c.desired.y.is_finite())
                    .then_some([c.desired.x, c.desired.y]),
                floor: c.position.map(|(p, _)| [p.x, p.y]),
                heading_rad: c.position.and_then(|(_, h)| h),
                held_by: c.held_by,
            });
        }
        let h = out.homography;
        let status = ControllerStatus {
            frame: frame.frame,
            capture_time_s: frame.capture_time_s,
            step: if h.is_some() {
                out.step.map_or(0, |s| s.number())
            } else {
                0
            },
            homography: h.map(|h| [h.h.h11, h.h.h12, h.h.h13, h.h.h23]),
            target_homography: out.target_homography.map(|t| [t.h11, t.h12, t.h13, t.h23]),
            scale: h.map(|h| h.scale),
            rotation: h.map(|h| h.rotation),
            formation_error_percent: out
                .formation_error_percent
                .is_finite()
                .then_some(out.formation_error_percent),
            distance_error_percent: if out.formation_error_percent.is_finite() {
                let d = self.controller.distance_error_percent();
                d.is_finite().then_some(d)
            } else {
                None
            },
            missing: out
                .commands
                .iter()
                .filter(|c| c.status == CommandStatus::Missing)
                .map(|c| c.id)
                .collect(),
            unknown: out.unknown.clone(),
            offline: self.offline.clone(),
            robots,
            error,
            stalled_s: out.stalled_s,
            estopped: self.controller.estopped(),
            motion: out.motion.map(|m| MotionStatus {
                phase: m.phase,
                path_time_s: m.path_time_s,
                centre_m: m.reference.centre,
                rotation_rad: m.reference.rotation,
            }),
            positioning: out.positioning,
            counters: self.counters,
        };
        (commands, status)
    }

    /// A new target: used from the next frame on, or refused (the old one
    /// stays) with the reason.
    pub fn on_target(&mut self, target: TargetImage) -> Result<(), TargetError> {
        self.counters.received += 1;
        match controller_for(&target, &self.config.settings) {
            Ok(mut c) => {
                c.set_offline(&self.offline);
                c.set_estopped(self.controller.estopped());
                self.controller = c;
                self.config.target = target;
                Ok(())
            }
            Err(e) => {
                self.counters.dropped += 1;
                self.problem = Some(format!("refused new target: {e}"));
                Err(e)
            }
        }
    }

    /// A message that did not decode.
    pub fn on_invalid(&mut self) {
        self.counters.received += 1;
        self.counters.invalid += 1;
    }

    /// Robot `id`'s agent came up (`alive`) or went away.
    pub fn on_agent(&mut self, id: RobotId, alive: bool) {
        if alive {
            self.seen_alive.insert(id);
            self.offline.retain(|&o| o != id);
        } else if self.seen_alive.contains(&id) && !self.offline.contains(&id) {
            self.offline.push(id);
        }
        self.detail.offline_agents = self.offline.len() as u64;
        self.controller.set_offline(&self.offline);
    }

    /// Robots whose agent is offline.
    pub fn offline(&self) -> &[RobotId] {
        &self.offline
    }

    /// A stop for every target robot, stamped `stamp_s`.
    pub fn stop_all(&mut self, stamp_s: f64) -> Vec<VelocityCommand> {
        let valid = self.config.command_valid_s;
        self.robots()
            .into_iter()
            .map(|id| {
                next_command(
                    &mut self.sequence,
                    &mut self.counters,
                    valid,
                    (id, SHUTDOWN_FRAME, stamp_s),
                    (0.0, 0.0),
                )
            })
            .collect()
    }

    /// Message counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The node's status report.
    pub fn status(&self, final_report: bool) -> NodeStatus {
        NodeStatus {
            role: Role::Controller,
            id: "0".into(),
            counters: self.counters,
            detail: NodeDetail::Controller(self.detail),
            problem: self.problem.clone(),
            final_report,
        }
    }
}
