//! The one module that builds key expressions. Every key lives under a
//! namespace (`rendezvous` by default, a unique one per test):
//!
//! | key | message |
//! |---|---|
//! | `<ns>/camera/<cam>/points` | [`crate::ImagePoints`] |
//! | `<ns>/robot/<id>/cmd_vel` | [`crate::VelocityCommand`] |
//! | `<ns>/robot/<id>/motion/<cam>` | [`crate::UnitMotion`] (one camera's control unit) |
//! | `<ns>/unit/<cam>/status` | [`crate::UnitStatus`] (that unit, each frame it used) |
//! | `<ns>/robot/<id>/actuation` | [`crate::Actuation`] |
//! | `<ns>/world/state` | [`crate::WorldState`] |
//! | `<ns>/controller/status` | [`crate::ControllerStatus`] |
//! | `<ns>/target` | [`crate::TargetImage`] (queryable, and put to replace) |
//! | `<ns>/estop` | [`crate::EmergencyStop`] (the operator's latched stop) |
//! | `<ns>/estop/latch/<role>/<id>` | [`crate::EmergencyStop`] (queryable: the node's latch) |
//! | `<ns>/alive/<role>/<id>` | liveliness tokens |
//! | `<ns>/node/<role>/<id>/status` | [`crate::NodeStatus`] |

use std::fmt;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::observation::RobotId;

/// The default namespace.
pub const DEFAULT_NAMESPACE: &str = "rendezvous";

/// The id prefix of an operator's console token ([`Keys::console`]).
pub const CONSOLE_PREFIX: &str = "console-";

/// A namespace that is not usable as a key prefix.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("namespace `{0}`: use letters, digits, `-`, `_` and `/`-separated non-empty chunks")]
pub struct NamespaceError(pub String);

/// A node's role, as it appears in liveliness and status keys (and, as
/// its discriminant 0..=4 in this order, in [`crate::NodeStatus`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// A camera node.
    Camera,
    /// The controller.
    Controller,
    /// A robot agent.
    Agent,
    /// The simulated world.
    World,
    /// The launcher or a recorder.
    Operator,
}

impl Role {
    /// Every role, in discriminant order.
    pub const ALL: [Role; 5] = [
        Role::Camera,
        Role::Controller,
        Role::Agent,
        Role::World,
        Role::Operator,
    ];

    /// The role whose key chunk is `chunk`.
    pub fn from_chunk(chunk: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.as_str() == chunk)
    }

    /// The key chunk.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Camera => "camera",
            Role::Controller => "controller",
            Role::Agent => "agent",
            Role::World => "world",
            Role::Operator => "operator",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Builds every key of one namespace.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    ns: String,
}

/// One chunk of a key (a robot's, a camera's or a node's id): letters,
/// digits, `-`, `_` or `.`, not empty.
pub fn valid_chunk(c: &str) -> bool {
    !c.is_empty()
        && c.chars()
            .all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_' || ch == '.')
}

impl Keys {
    /// Keys under `namespace`.
    pub fn new(namespace: &str) -> Result<Self, NamespaceError> {
        if namespace.split('/').all(valid_chunk) {
            Ok(Self {
                ns: namespace.to_string(),
            })
        } else {
            Err(NamespaceError(namespace.to_string()))
        }
    }

    /// The namespace.
    pub fn namespace(&self) -> &str {
        &self.ns
    }

    /// `<ns>/camera/<cam>/points`.
    pub fn camera_points(&self, camera: &str) -> String {
        format!("{}/camera/{camera}/points", self.ns)
    }

    /// `<ns>/camera/<cam>/image`: the compressed pixels of some frames.
    pub fn camera_image(&self, camera: &str) -> String {
        format!("{}/camera/{camera}/image", self.ns)
    }

    /// Every camera's images.
    pub fn all_camera_images(&self) -> String {
        format!("{}/camera/*/image", self.ns)
    }

    /// Every robot's commands.
    pub fn all_cmd_vel(&self) -> String {
        format!("{}/robot/*/cmd_vel", self.ns)
    }

    /// Every camera's points.
    pub fn all_camera_points(&self) -> String {
        format!("{}/camera/*/points", self.ns)
    }

    /// `<ns>/robot/<id>/cmd_vel`.
    pub fn cmd_vel(&self, robot: RobotId) -> String {
        format!("{}/robot/{robot}/cmd_vel", self.ns)
    }

    /// `<ns>/robot/<id>/motion/<cam>`: the motion vector of the control
    /// unit of camera `cam` for robot `id`.
    pub fn unit_motion(&self, robot: RobotId, camera: &str) -> String {
        format!("{}/robot/{robot}/motion/{camera}", self.ns)
    }

    /// Every unit's motion vectors for robot `id`.
    pub fn all_unit_motions(&self, robot: RobotId) -> String {
        format!("{}/robot/{robot}/motion/*", self.ns)
    }

    /// `<ns>/unit/<cam>/status`: camera `cam`'s control unit's view of
    /// each frame.
    pub fn unit_status(&self, camera: &str) -> String {
        format!("{}/unit/{camera}/status", self.ns)
    }

    /// Every unit's [`Keys::unit_status`].
    pub fn all_unit_status(&self) -> String {
        format!("{}/unit/*/status", self.ns)
    }

    /// The camera of a [`Keys::unit_status`] key of this namespace.
    pub fn unit_status_camera<'k>(&self, key: &'k str) -> Option<&'k str> {
        let camera = key
            .strip_prefix(&self.ns)?
            .strip_prefix("/unit/")?
            .strip_suffix("/status")?;
        valid_chunk(camera).then_some(camera)
    }

    /// The camera of a [`Keys::unit_motion`] key of this namespace.
    pub fn motion_camera<'k>(&self, key: &'k str) -> Option<&'k str> {
        let rest = key.strip_prefix(&self.ns)?.strip_prefix("/robot/")?;
        let (_robot, rest) = rest.split_once('/')?;
        let camera = rest.strip_prefix("motion/")?;
        valid_chunk(camera).then_some(camera)
    }

    /// `<ns>/robot/<id>/actuation`.
    pub fn actuation(&self, robot: RobotId) -> String {
        format!("{}/robot/{robot}/actuation", self.ns)
    }

    /// Every robot's actuation.
    pub fn all_actuation(&self) -> String {
        format!("{}/robot/*/actuation", self.ns)
    }

    /// `<ns>/world/state`.
    pub fn world_state(&self) -> String {
        format!("{}/world/state", self.ns)
    }

    /// `<ns>/controller/status`.
    pub fn controller_status(&self) -> String {
        format!("{}/controller/status", self.ns)
    }

    /// `<ns>/target`.
    pub fn target(&self) -> String {
        format!("{}/target", self.ns)
    }

    /// `<ns>/estop`: the operator's emergency stop.
    pub fn estop(&self) -> String {
        format!("{}/estop", self.ns)
    }

    /// `<ns>/estop/latch/<role>/<id>`: a node's latch, answered to queries.
    pub fn estop_latch(&self, role: Role, id: &str) -> String {
        format!("{}/estop/latch/{role}/{id}", self.ns)
    }

    /// Every node's latch.
    pub fn all_estop_latches(&self) -> String {
        format!("{}/estop/latch/**", self.ns)
    }

    /// `<ns>/alive/operator/console-<id>`: an operator's console (the
    /// launcher, the live view), which agents with `require_operator`
    /// need alive.
    pub fn console(&self, id: &str) -> String {
        self.alive(Role::Operator, &format!("{CONSOLE_PREFIX}{id}"))
    }

    /// `<ns>/alive/<role>/<id>`.
    pub fn alive(&self, role: Role, id: &str) -> String {
        format!("{}/alive/{role}/{id}", self.ns)
    }

    /// Every liveliness token of a role.
    pub fn all_alive(&self, role: Role) -> String {
        format!("{}/alive/{role}/*", self.ns)
    }

    /// `<ns>/node/<role>/<id>/status`.
    pub fn node_status(&self, role: Role, id: &str) -> String {
        format!("{}/node/{role}/{id}/status", self.ns)
    }

    /// Every node's status.
    pub fn all_node_status(&self) -> String {
        format!("{}/node/*/*/status", self.ns)
    }

    /// Everything under the namespace.
    pub fn everything(&self) -> String {
        format!("{}/**", self.ns)
    }

    /// The last chunk of a key (the id in `<ns>/alive/<role>/<id>`).
    pub fn last_chunk(key: &str) -> &str {
        key.rsplit('/').next().unwrap_or(key)
    }

    /// The role and id of a liveliness key `<ns>/alive/<role>/<id>` of this
    /// namespace.
    pub fn alive_of<'k>(&self, key: &'k str) -> Option<(Role, &'k str)> {
        let rest = key
            .strip_prefix(self.ns.as_str())?
            .strip_prefix("/alive/")?;
        let (role, id) = rest.split_once('/')?;
        if id.is_empty() || id.contains('/') {
            return None;
        }
        Some((Role::from_chunk(role)?, id))
    }

    /// The robot id in `<ns>/robot/<id>/...`.
    pub fn robot_of(&self, key: &str) -> Option<RobotId> {
        key.strip_prefix(&self.ns)?
            .strip_prefix("/robot/")?
            .split('/')
            .next()?
            .parse()
            .ok()
    }
}

/// A list of robot ids as people write it, `1-20` or `1,2,5-7`: distinct
/// ids, in the order given (a base station's robots).
pub fn parse_robot_ids(text: &str) -> Result<Vec<RobotId>, String> {
    let mut ids = Vec::new();
    for part in text.split(',') {
        let part = part.trim();
        let number = |s: &str| {
            s.trim()
                .parse::<RobotId>()
                .map_err(|_| format!("{s:?} is not a robot id; write e.g. 1-20 or 1,2,5-7"))
        };
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (number(a)?, number(b)?);
                if b < a {
                    return Err(format!("{part}: the range runs backwards"));
                }
                if b - a >= 10_000 {
                    return Err(format!("{part}: more than 10000 robots"));
                }
                ids.extend(a..=b);
            }
            None => ids.push(number(part)?),
        }
    }
    let mut sorted = ids.clone();
    sorted.sort_unstable();
    if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
        return Err(format!("robot {} is listed twice", w[0]));
    }
    Ok(ids)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_have_the_documented_shape() {
        let k = Keys::new("lab/run-1").expect("valid");
        assert_eq!(k.camera_points("cam0"), "lab/run-1/camera/cam0/points");
        assert_eq!(k.cmd_vel(3), "lab/run-1/robot/3/cmd_vel");
        assert_eq!(k.actuation(3), "lab/run-1/robot/3/actuation");
        assert_eq!(k.unit_motion(3, "cam1"), "lab/run-1/robot/3/motion/cam1");
        assert_eq!(k.all_unit_motions(3), "lab/run-1/robot/3/motion/*");
        assert_eq!(k.motion_camera(&k.unit_motion(3, "cam1")), Some("cam1"));
        for bad in [
            "lab/run-1/robot/3/motion/",
            "lab/run-1/robot/3/motion/a/b",
            "lab/run-2/robot/3/motion/cam1",
            "lab/run-1/robot/3/cmd_vel",
        ] {
            assert_eq!(k.motion_camera(bad), None, "{bad}");
        }
        assert_eq!(k.world_state(), "lab/run-1/world/state");
        assert_eq!(k.controller_status(), "lab/run-1/controller/status");
        assert_eq!(k.target(), "lab/run-1/target");
        assert_eq!(k.estop(), "lab/run-1/estop");
        assert_eq!(
            k.estop_latch(Role::Agent, "3"),
            "lab/run-1/estop/latch/agent/3"
        );
        assert_eq!(k.all_estop_latches(), "lab/run-1/estop/latch/**");
        assert_eq!(k.console("ab12"), "lab/run-1/alive/operator/console-ab12");
        assert_eq!(
            k.alive_of(&k.console("ab12")),
            Some((Role::Operator, "console-ab12"))
        );
        assert_eq!(k.alive(Role::Agent, "3"), "lab/run-1/alive/agent/3");
        assert_eq!(k.all_alive(Role::Agent), "lab/run-1/alive/agent/*");
        assert_eq!(k.robot_of("lab/run-1/robot/17/actuation"), Some(17));
        assert_eq!(k.robot_of("lab/run-1/robot/x/actuation"), None);
        assert_eq!(Keys::last_chunk("lab/run-1/alive/agent/3"), "3");
        assert_eq!(
            k.alive_of("lab/run-1/alive/agent/3"),
            Some((Role::Agent, "3"))
        );
        assert_eq!(
            k.alive_of(&k.alive(Role::Controller, "0")),
            Some((Role::Controller, "0"))
        );
        for bad in [
            "lab/run-1/alive/robot/3",
            "lab/run-2/alive/agent/3",
            "lab/run-1/alive/agent/",
            "lab/run-1/alive/agent/3/x",
            "lab/run-1/node/agent/3",
        ] {
            assert_eq!(k.alive_of(bad), None, "{bad}");
        }
    }

    #[test]
    fn bad_namespaces_are_refused() {
        for ns in ["", "a//b", "a/*", "a/**", "a b", "$x", "a/"] {
            assert!(Keys::new(ns).is_err(), "{ns}");
        }
    }
}
