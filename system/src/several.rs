//! The in-process run of a scenario with several cameras (`[[cameras]]`,
//! T-RO 2015): the world, one camera (virtual, or any world-driven camera:
//! the rendered one) and one control unit per camera, and the agents, in one process with no network. The same pure
//! steps the processes run (`WorldNode`, `CameraNode`,
//! `controller_node::unit::ControlUnit`, `AgentNode`), built from the
//! same settings as `rendezvous up` ([`crate::nodes`]: camera `k` draws
//! its noise from the scenario's seed plus `k`, each unit rectifies with
//! its own landmarks), in lockstep:
//!
//! world frame k -> every camera -> its unit (its vectors, and its view of
//! the frame) -> each robot's agent answers frame k once every unit's view
//! of k came and each unit that drove it sent its vector (the law of
//! their sum; a robot no unit drove answers with what is still fresh, a
//! stop once it ran out) -> world, then the world steps to frame k + 1.
//!
//! That is how the agents of a lockstep run over processes answer
//! (`robot-agent --clock lockstep --lockstep-units`), whatever order the
//! messages come in, so such a run ends where this one ends.
//!
//! Deterministic: the same scenario gives bit-identical trajectories. The
//! units' views of each frame feed the camera graph's watch
//! ([`crate::cameras::CamerasWatch`]), as the launcher's do.

use std::collections::BTreeMap;

use camera_node::step::{CameraInput, CameraNode, WorldCamera};
use controller_node::control::Target;
use controller_node::unit::{view_of, ControlUnit, UnitConfig};
use protocol::step::{Now, Step};
use protocol::{
    Clock, ImageObservations, NodeStatus, RobotId, Role, UnitMotion, UnitStatus, WorldState,
};
use robot_agent::{AgentInput, AgentNode};
use sim_world::{WorldInput, WorldNode};

use crate::cameras::CamerasWatch;
use crate::nodes::NodeSettings;
use crate::runner::{drive, image_points, lockstep_agents, Lockstep, RunError, RunResult, Sample};
use crate::summary::Summary;

/// Runs `scn`, a scenario with several cameras, against `target` (the
/// picture of the team in formation that shows every landmark), through
/// the virtual camera.
pub(crate) fn run_several(
    settings: &NodeSettings,
    target: &ImageObservations,
) -> Result<RunResult, RunError> {
    run_several_with(settings, target, |k| {
        settings
            .virtual_world_camera_seeded(k as u64)
            .ok_or(RunError::RenderedNeedsCamera)
    })
    .map(|(r, _)| r)
}

/// [`run_several`] through any world-driven camera (the rendered camera,
/// say): `camera(k)` is camera `k`'s (in the settings' units' order), each
/// fed its own view of the world. Hands the cameras back (for their own
/// counts).
pub(crate) fn run_several_with<C: WorldCamera>(
    settings: &NodeSettings,
    target: &ImageObservations,
    camera: impl FnMut(usize) -> Result<C, RunError>,
) -> Result<(RunResult, Vec<C>), RunError> {
    let mut nodes = Units::new(settings, target, camera)?;
    let trajectory = drive(&mut nodes);
    let reports = nodes.reports();
    let mut summary = Summary::new(nodes.world.ground_truth(), &reports);
    // Each unit's frames are its own: the summary's cycles are the
    // frames every unit placed, not their sum.
    summary.cycles /= nodes.units.len().max(1) as u64;
    let result = RunResult {
        summary,
        trajectory,
        target_image: target.clone(),
        reports,
        cameras: Some(nodes.watch.summary()),
    };
    let cameras = nodes.cameras.into_iter().map(CameraNode::into_camera);
    Ok((result, cameras.collect()))
}

/// Every node of a several-camera run, in one process.
struct Units<C: WorldCamera> {
    world: WorldNode,
    cameras: Vec<CameraNode<C>>,
    units: Vec<ControlUnit>,
    agents: Vec<AgentNode>,
    watch: CamerasWatch,
}

impl<C: WorldCamera> Units<C> {
    fn new(
        settings: &NodeSettings,
        target: &ImageObservations,
        mut camera: impl FnMut(usize) -> Result<C, RunError>,
    ) -> Result<Self, RunError> {
        let mut world = WorldNode::new(&settings.world, Clock::Lockstep)?;
        let valid_for_s = settings.command_valid_ms / 1000.0;
        let gains = settings
            .agents
            .first()
            .map(|a| a.config().motion_gains)
            .unwrap_or_default();
        let mut cameras = Vec::new();
        let mut units = Vec::new();
        let mut safety = None;
        for (k, (id, file)) in settings.units.iter().enumerate() {
            cameras.push(CameraNode::new(id, camera(k)?));
            let unit_settings = file.validate().map_err(|e| {
                RunError::Scenario(crate::scenario::ScenarioError::Invalid {
                    field: "cameras",
                    problem: format!("camera {id}'s unit: {e}"),
                })
            })?;
            let target = Target::new(target, &unit_settings.rectification)
                .map_err(|e| RunError::Target(e.into()))?;
            let unit = ControlUnit::new(
                UnitConfig {
                    camera: id.clone(),
                    rectification: unit_settings.rectification,
                    valid_for_s,
                    // A unit's file without the landmarks' size is a
                    // scale-free unit's (`[target] scale = "free"`).
                    scale_free: !unit_settings.metric,
                    min_scale: settings.min_scale,
                    dwell_s: unit_settings.unit_dwell_s,
                    marker_front_m: settings.unit_marker_front_m,
                },
                &target,
            );
            // The safety filter on what its camera sees, predicting the
            // agents' law by their gains; each vector tells of its
            // robot's neighbours, and the agents filter again by the
            // first unit's settings.
            // (A scale-free unit: the agents' floor only, its metres from
            // the markers.)
            let unit_safety = match (unit_settings.metric, settings.unit_marker_front_m) {
                (false, Some(_)) => unit_settings.marker_safety,
                (false, None) => None,
                (true, _) => unit_settings.control.safety,
            };
            if k == 0 {
                safety = unit_safety;
            }
            let unit = match unit_safety {
                Some(safety) => unit.with_safety(safety, gains).map_err(|e| {
                    RunError::Scenario(crate::scenario::ScenarioError::Invalid {
                        field: "safety",
                        problem: e.to_string(),
                    })
                })?,
                None => unit,
            };
            units.push(unit);
            world.on_liveliness(Role::Camera, id, true);
            world.on_liveliness(Role::Controller, id, true);
        }
        let ids: Vec<String> = settings.units.iter().map(|(id, _)| id.clone()).collect();
        let agents: Vec<AgentNode> = lockstep_agents(settings)
            .into_iter()
            .map(|a| {
                let a = a.with_lockstep_units(ids.clone());
                match safety {
                    Some(s) => a.with_safety(s),
                    None => Ok(a),
                }
            })
            .collect::<Result<_, _>>()
            .map_err(|e| {
                RunError::Scenario(crate::scenario::ScenarioError::Invalid {
                    field: "safety",
                    problem: e.to_string(),
                })
            })?;
        for a in &agents {
            world.on_liveliness(Role::Agent, &a.robot().to_string(), true);
        }
        let team: Vec<RobotId> = agents.iter().map(|a| a.robot()).collect();
        Ok(Self {
            world,
            cameras,
            units,
            agents,
            watch: CamerasWatch::new(&team, &ids),
        })
    }

    /// One frame's trip (module docs). Lockstep messages carry their own
    /// time; no clock is read.
    fn deliver(&mut self, state: Box<WorldState>, sample: &mut Sample) {
        let now = Now::same(state.time_s);
        let mut vectors: BTreeMap<RobotId, Vec<(String, UnitMotion)>> = BTreeMap::new();
        let mut views: Vec<UnitStatus> = Vec::new();
        for (k, (camera, unit)) in self.cameras.iter_mut().zip(&mut self.units).enumerate() {
            let Some(points) = camera
                .step(now, CameraInput::World(state.clone()))
                .messages
                .pop()
            else {
                continue;
            };
            if k == 0 {
                sample.image_points = image_points(&points);
            }
            // A frame the unit cannot use sends no vector, and a view
            // that drove nobody (as over processes).
            let made = unit.on_points(&points);
            if let Some(view) = view_of(&points, &made) {
                self.watch.on_view(view.clone());
                views.push(view);
            }
            for m in made.map(|f| f.motions).unwrap_or_default() {
                vectors
                    .entry(m.robot_id)
                    .or_default()
                    .push((points.camera_id.clone(), m));
            }
        }
        // Each unit hears the others' views (over processes: on
        // `unit/*/status`), for its next frame.
        for unit in &mut self.units {
            for view in &views {
                unit.on_peer_view(view);
            }
        }
        // Each agent answers once every unit's view and each vector for
        // it came (`AgentNode::with_lockstep_units`); the order does not
        // matter.
        for agent in &mut self.agents {
            let robot = agent.robot();
            let mut answers = Vec::new();
            for (camera, motion) in vectors.remove(&robot).unwrap_or_default() {
                let at = Now::same(motion.stamp_s);
                answers.extend(
                    agent
                        .step(at, AgentInput::Motion { camera, motion })
                        .messages,
                );
            }
            for view in &views {
                let at = Now::same(view.stamp_s);
                answers.extend(agent.step(at, AgentInput::UnitView(view.clone())).messages);
            }
            for actuation in answers {
                self.world
                    .step(now, WorldInput::Actuation { robot, actuation });
            }
        }
    }

    /// Every node's final status, as the processes would publish it.
    fn reports(&self) -> Vec<NodeStatus> {
        let mut reports = vec![self.world.status(None, true)];
        reports.extend(self.cameras.iter().map(|c| c.status(true)));
        reports.extend(self.units.iter().map(|u| u.status(true)));
        reports.extend(self.agents.iter().map(|a| a.status(true)));
        reports
    }
}

impl<C: WorldCamera> Lockstep for Units<C> {
    fn world(&mut self) -> &mut WorldNode {
        &mut self.world
    }

    fn deliver(&mut self, state: Box<WorldState>, sample: &mut Sample) {
        Units::deliver(self, state, sample)
    }
}
