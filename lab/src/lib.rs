//! A lab's credentials and Zenoh configurations, as `rendezvous lab init`
//! writes them: one certificate authority, a certificate and key per node
//! (its common name is the node's name, the subject of the router's access
//! control), the router's configuration (TLS listener, mutual TLS, Zenoh's
//! own `access_control` with default deny) and one self-contained client
//! configuration per node (its certificate, key and the CA inline, so one
//! file is all a robot needs).
//!
//! Who may do what is one table, [`access`]: each node's publications,
//! subscriptions, liveliness tokens, liveliness watches, queryables and
//! queries. [`acl`] turns it into Zenoh's rules, one per node and kind of
//! traffic, for both directions a message crosses the router (a put enters
//! from the publisher and leaves to each subscriber; a subscriber's
//! declaration enters from it and leaves to each publisher, which only
//! sends while it knows a subscriber: publishers may learn every
//! subscription of the namespace).
//!
//! The live view (`rendezvous view --lab`) has a server certificate of its
//! own (`certs/view.pem`, for `wss://`) and a token its clients present
//! (`view-token`).
//!
//! Pure: the caller gives the time (certificate validity) and writes the
//! files ([`Lab::files`]); randomness is the key generator's and the
//! operating system's (the view's token).

use std::collections::BTreeMap;
use std::fmt;

use base64::Engine;
use protocol::{Keys, RobotId, Role};
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use thiserror::Error;

/// The port a lab router listens on by default.
pub const LAB_PORT: u16 = 7447;

/// The manifest's file name in a lab folder.
pub const MANIFEST: &str = "lab.toml";

/// How long the lab's router waits for a client that does not read before
/// it closes that client's session, microseconds (Zenoh's default: 5 s).
pub const ROUTER_WAIT_BEFORE_CLOSE_US: i64 = 500_000;

/// Why a lab cannot be made or read.
#[derive(Debug, Error)]
pub enum LabError {
    /// The robot list names a robot twice.
    #[error("robot {0} is listed twice")]
    DuplicateRobot(RobotId),
    /// No robots.
    #[error("a lab needs at least one robot (--robots 1,2,3)")]
    NoRobots,
    /// The lab already has this robot.
    #[error("the lab already has robot {0}")]
    RobotExists(RobotId),
    /// The lab has no such robot.
    #[error("the lab has no robot {0}")]
    NoSuchRobot(RobotId),
    /// The router endpoint is not `tls/HOST:PORT`.
    #[error("router endpoint `{0}`: expected tls/HOST:PORT, e.g. tls/192.168.1.10:7447")]
    RouterEndpoint(String),
    /// The namespace is not a key prefix.
    #[error(transparent)]
    Namespace(#[from] protocol::keys::NamespaceError),
    /// A file of the lab does not parse.
    #[error("{file}: {reason}")]
    File {
        /// The file, relative to the lab folder.
        file: String,
        /// What is wrong.
        reason: String,
    },
    /// The certificate library refused.
    #[error("certificate: {0}")]
    Certificate(#[from] rcgen::Error),
    /// A base station is not a list of the lab's robots.
    #[error("base station {name}: {reason}")]
    BaseStation {
        /// Its name.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// The ROS 2 topics do not make keys.
    #[error("ros2 ({field}): {reason}")]
    Ros2 {
        /// The manifest's field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A camera id of `--cameras` is not usable.
    #[error("camera `{id}`: {reason}")]
    Camera {
        /// The id.
        id: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// The operating system gave no random bytes.
    #[error("random bytes for the view's token: {0}")]
    Random(String),
}

/// The file of the live view's token in a lab folder.
pub const VIEW_TOKEN: &str = "view-token";

/// The bytes of the live view's token (64 hex digits).
const TOKEN_BYTES: usize = 32;

/// A fresh token for the live view: [`TOKEN_BYTES`] random bytes, in hex.
fn new_token() -> Result<String, LabError> {
    let mut bytes = [0u8; TOKEN_BYTES];
    getrandom::fill(&mut bytes).map_err(|e| LabError::Random(e.to_string()))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Whether `token` has the form of a view token (64 hex digits).
fn is_token(token: &str) -> bool {
    token.len() == 2 * TOKEN_BYTES && token.bytes().all(|b| b.is_ascii_hexdigit())
}

/// What `lab init` was given, kept in `lab.toml`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// The key namespace of the lab's system.
    pub namespace: String,
    /// The router's endpoint as the nodes reach it, `tls/HOST:PORT`.
    pub router: String,
    /// The robots, one agent each.
    pub robots: Vec<RobotId>,
    /// Certificates are valid from this UNIX time, seconds.
    pub valid_from_unix_s: i64,
    /// For this many days.
    pub valid_days: u32,
    /// The names and addresses the live view is reached at, beyond the
    /// router's host, `localhost` and `127.0.0.1` (the names of its
    /// certificate).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub view_hosts: Vec<String>,
    /// Base stations: one agent process for several robots
    /// (`robot-agent --ids`), each with one certificate.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub base_stations: Vec<BaseStation>,
    /// The ROS 2 velocity topics of the robots, for agents with a ROS 2
    /// driver (`--driver ros2-bridge` or `rmw-zenoh`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ros2: Option<Ros2Topics>,
    /// Several cameras with partial views: each camera's id, for its
    /// camera node (`camera-<id>`) and its control unit (`unit-<id>`,
    /// `controller-node run --camera <id>`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cameras: Vec<String>,
}

/// A base station: its name (the certificate's common name is
/// `base-<name>`) and its robots.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseStation {
    /// Letters, digits, `-` and `_`.
    pub name: String,
    /// Its robots, each a robot of the lab.
    pub robots: Vec<RobotId>,
}

/// How the agents reach their ROS 2 robots.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Ros2Link {
    /// Through `zenoh-bridge-ros2dds` (`--driver ros2-bridge`).
    Bridge,
    /// To robots on `rmw_zenoh` (`--driver rmw-zenoh`).
    RmwZenoh,
}

/// The robots' ROS 2 velocity topics, as the agents' flags give them.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ros2Topics {
    /// The bridge or rmw_zenoh.
    pub link: Ros2Link,
    /// The topic, `{id}` for the robot's id (`--topic`), e.g.
    /// `/robot{id}/cmd_vel`.
    pub topic: String,
    /// The bridge's `--namespace` (`--ros-namespace`).
    #[serde(default = "root_namespace")]
    pub ros_namespace: String,
    /// The ROS domain (`--domain`, rmw_zenoh).
    #[serde(default)]
    pub domain: u32,
    /// `TwistStamped` (`--stamped`; rmw_zenoh's key names the type).
    #[serde(default)]
    pub stamped: bool,
    /// The robots' `nav_msgs/Odometry` topic, `{id}` for the robot's id
    /// (`--odom-topic`), e.g. `/robot{id}/odom`; `None` when the agents
    /// read none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub odom_topic: Option<String>,
}

fn root_namespace() -> String {
    "/".into()
}

impl Ros2Topics {
    /// The Zenoh key robot `id`'s commands go out on.
    pub fn key(&self, id: RobotId) -> Result<String, LabError> {
        let topic = self.topic.replace("{id}", &id.to_string());
        let key = match self.link {
            Ros2Link::Bridge => protocol::agent_to_ros2::bridge_key(&self.ros_namespace, &topic),
            Ros2Link::RmwZenoh => {
                protocol::agent_to_ros2::rmw_zenoh_key(self.domain, &topic, self.stamped)
            }
        };
        key.map_err(|e| LabError::Ros2 {
            field: "topic",
            reason: e.to_string(),
        })
    }

    /// The Zenoh key expression robot `id`'s odometry comes back on, when
    /// the agents read it.
    pub fn odom_key(&self, id: RobotId) -> Result<Option<String>, LabError> {
        let Some(topic) = &self.odom_topic else {
            return Ok(None);
        };
        let topic = topic.replace("{id}", &id.to_string());
        let key = match self.link {
            Ros2Link::Bridge => protocol::agent_to_ros2::bridge_key(&self.ros_namespace, &topic),
            Ros2Link::RmwZenoh => {
                protocol::agent_to_ros2::rmw_zenoh_odometry_key(self.domain, &topic)
            }
        };
        key.map(Some).map_err(|e| LabError::Ros2 {
            field: "odom_topic",
            reason: e.to_string(),
        })
    }
}

impl Manifest {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), LabError> {
        Keys::new(&self.namespace)?;
        router_host_port(&self.router)?;
        if self.robots.is_empty() {
            return Err(LabError::NoRobots);
        }
        let mut seen = std::collections::BTreeSet::new();
        for &r in &self.robots {
            if !seen.insert(r) {
                return Err(LabError::DuplicateRobot(r));
            }
        }
        self.validate_base_stations(&seen)?;
        let mut cameras = std::collections::BTreeSet::new();
        for id in &self.cameras {
            let bad = |reason| LabError::Camera {
                id: id.clone(),
                reason,
            };
            if id.is_empty()
                || !id
                    .bytes()
                    .all(|c| c.is_ascii_alphanumeric() || c == b'-' || c == b'_' || c == b'.')
            {
                return Err(bad(
                    "use letters, digits, -, _ and . (e.g. --cameras cam0,cam1)",
                ));
            }
            if id == "0" {
                return Err(bad(
                    "0 is the centralised controller's name; give the camera another id",
                ));
            }
            if !cameras.insert(id) {
                return Err(bad("named twice"));
            }
        }
        if let Some(ros2) = &self.ros2 {
            if self.robots.len() > 1 && !ros2.topic.contains("{id}") {
                return Err(LabError::Ros2 {
                    field: "topic",
                    reason: format!(
                        "{}: the robots need a topic each; put {{id}} in it, e.g. /robot{{id}}/cmd_vel",
                        ros2.topic
                    ),
                });
            }
            if let Some(odom) = &ros2.odom_topic {
                if self.robots.len() > 1 && !odom.contains("{id}") {
                    return Err(LabError::Ros2 {
                        field: "odom_topic",
                        reason: format!(
                            "{odom}: the robots need a topic each; put {{id}} in it, e.g. /robot{{id}}/odom"
                        ),
                    });
                }
            }
            for &r in &self.robots {
                ros2.key(r)?;
                ros2.odom_key(r)?;
            }
        }
        Ok(())
    }

    /// Each base station named once, of the lab's robots (`robots`), and
    /// no robot in two.
    fn validate_base_stations(
        &self,
        robots: &std::collections::BTreeSet<RobotId>,
    ) -> Result<(), LabError> {
        let mut stations = std::collections::BTreeSet::new();
        let mut placed = BTreeMap::new();
        for b in &self.base_stations {
            let bad = |reason: String| LabError::BaseStation {
                name: b.name.clone(),
                reason,
            };
            if b.name.is_empty()
                || !b
                    .name
                    .bytes()
                    .all(|c| c.is_ascii_alphanumeric() || c == b'-' || c == b'_')
            {
                return Err(bad(
                    "a name of letters, digits, - and _ (e.g. rack1=1-20)".into()
                ));
            }
            if !stations.insert(&b.name) {
                return Err(bad("named twice".into()));
            }
            for &r in &b.robots {
                if !robots.contains(&r) {
                    return Err(bad(format!(
                        "robot {r} is not a robot of the lab (--robots)"
                    )));
                }
                if let Some(other) = placed.insert(r, &b.name) {
                    return Err(bad(format!(
                        "robot {r} is in base station {other} too (one process drives a robot)"
                    )));
                }
            }
        }
        Ok(())
    }

    /// Every node of the lab, in a fixed order.
    pub fn nodes(&self) -> Vec<Node> {
        let mut out = vec![
            Node::Controller,
            Node::Camera,
            Node::World,
            Node::Operator,
            Node::Recorder,
            Node::Observer,
            Node::Replay,
        ];
        if self.ros2.is_some() {
            out.push(Node::Ros2);
        }
        out.extend(self.robots.iter().map(|&r| Node::Agent(r)));
        out.extend(self.base_stations.iter().cloned().map(Node::BaseStation));
        for c in &self.cameras {
            out.push(Node::CameraOf(c.clone()));
            out.push(Node::Unit(c.clone()));
        }
        out
    }
}

/// `tls/HOST:PORT` split into the host and the port.
pub fn router_host_port(endpoint: &str) -> Result<(String, u16), LabError> {
    let bad = || LabError::RouterEndpoint(endpoint.to_string());
    let rest = endpoint.strip_prefix("tls/").ok_or_else(bad)?;
    let (host, port) = rest.rsplit_once(':').ok_or_else(bad)?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    let port: u16 = port.parse().map_err(|_| bad())?;
    if host.is_empty() || port == 0 {
        return Err(bad());
    }
    Ok((host.to_string(), port))
}

/// A node of a lab: the common name of its certificate and the file names
/// of its credentials are [`Node::name`].
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub enum Node {
    /// The controller.
    Controller,
    /// The camera (`cam0`).
    Camera,
    /// The simulated world (simulation only).
    World,
    /// A person's tools: `up` as an observer, `nodes`, `echo`, `hz`, a new target.
    Operator,
    /// `rendezvous record`.
    Recorder,
    /// Read-only tools: `view --observer`, `nodes`, `echo`, `hz` (it may
    /// not put the target or the stop, nor count as an operator's console).
    Observer,
    /// `rendezvous replay`: it may republish what a recording holds
    /// except what moves robots (the commands, the target, the stop).
    Replay,
    /// The ROS 2 side (`zenoh-bridge-ros2dds`, or the robots' `rmw_zenoh`
    /// sessions): it receives the agents' ROS 2 commands.
    Ros2,
    /// One robot's agent.
    Agent(RobotId),
    /// A base station: one agent process for several robots, with each
    /// robot's agent's rights.
    BaseStation(BaseStation),
    /// The camera node of one of several cameras (`camera-<id>`).
    CameraOf(String),
    /// That camera's control unit (`unit-<id>`, `controller-node run
    /// --camera <id>`): its frames in, the robots' motion vectors out.
    Unit(String),
}

impl Node {
    /// The name: `controller`, `camera`, `world`, `operator`, `recorder`,
    /// `observer`, `replay`, `ros2`, `agent-N`, `base-NAME`, `camera-ID`,
    /// `unit-ID`.
    pub fn name(&self) -> String {
        match self {
            Node::Controller => "controller".into(),
            Node::Camera => "camera".into(),
            Node::World => "world".into(),
            Node::Operator => "operator".into(),
            Node::Recorder => "recorder".into(),
            Node::Observer => "observer".into(),
            Node::Replay => "replay".into(),
            Node::Ros2 => "ros2".into(),
            Node::Agent(id) => format!("agent-{id}"),
            Node::BaseStation(b) => format!("base-{}", b.name),
            Node::CameraOf(id) => format!("camera-{id}"),
            Node::Unit(id) => format!("unit-{id}"),
        }
    }
}

impl fmt::Display for Node {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

/// What a node may do, as key expressions.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Access {
    /// It puts on these keys.
    pub publish: Vec<String>,
    /// It subscribes to these.
    pub subscribe: Vec<String>,
    /// Its liveliness tokens.
    pub token: Vec<String>,
    /// The liveliness it watches (subscribes to or queries).
    pub watch: Vec<String>,
    /// The queryables it declares (and answers).
    pub queryable: Vec<String>,
    /// The queries that may reach its queryables (a query's key may be
    /// wider than the queryable's: `<ns>/estop/latch/**`).
    pub asked: Vec<String>,
    /// What it queries.
    pub query: Vec<String>,
}

/// The one table of who may do what in the lab of `manifest`.
pub fn access(node: &Node, manifest: &Manifest) -> Result<Access, LabError> {
    let keys = Keys::new(&manifest.namespace)?;
    let ros2_keys = |ids: &[RobotId]| -> Result<Vec<String>, LabError> {
        match &manifest.ros2 {
            Some(r) => ids.iter().map(|&id| r.key(id)).collect(),
            None => Ok(vec![]),
        }
    };
    let odom_keys = |ids: &[RobotId]| -> Result<Vec<String>, LabError> {
        let mut out = Vec::new();
        if let Some(r) = &manifest.ros2 {
            for &id in ids {
                out.extend(r.odom_key(id)?);
            }
        }
        Ok(out)
    };
    Ok(match node {
        Node::Agent(id) => {
            let mut a = agent_access(*id, &keys);
            a.publish.extend(ros2_keys(&[*id])?);
            a.subscribe.extend(odom_keys(&[*id])?);
            a
        }
        // The union of its robots' agents' rights.
        Node::BaseStation(b) => {
            let mut a = Access::default();
            for &id in &b.robots {
                a.extend(agent_access(id, &keys));
            }
            a.publish.extend(ros2_keys(&b.robots)?);
            a.subscribe.extend(odom_keys(&b.robots)?);
            a.dedup();
            a
        }
        // The bridge (or the rmw_zenoh robots): the commands in, the
        // odometry out.
        Node::Ros2 => Access {
            subscribe: ros2_keys(&manifest.robots)?,
            publish: odom_keys(&manifest.robots)?,
            ..Access::default()
        },
        other => node_access(other, &keys),
    })
}

/// Robot `id`'s agent's rights in namespace `keys` (its ROS 2 keys aside).
fn agent_access(id: RobotId, keys: &Keys) -> Access {
    Access {
        publish: vec![
            keys.actuation(id),
            keys.node_status(Role::Agent, &id.to_string()),
        ],
        // The controller's commands, or the several cameras' units'
        // motion vectors.
        subscribe: vec![keys.cmd_vel(id), keys.estop(), keys.all_unit_motions(id)],
        token: vec![keys.alive(Role::Agent, &id.to_string())],
        // The operator's consoles (`--require-operator`).
        watch: vec![keys.all_alive(Role::Operator)],
        queryable: vec![keys.estop_latch(Role::Agent, &id.to_string())],
        asked: vec![keys.all_estop_latches()],
        query: vec![keys.all_estop_latches()],
    }
}

impl Access {
    /// `other`'s rights added to these.
    fn extend(&mut self, other: Access) {
        self.publish.extend(other.publish);
        self.subscribe.extend(other.subscribe);
        self.token.extend(other.token);
        self.watch.extend(other.watch);
        self.queryable.extend(other.queryable);
        self.asked.extend(other.asked);
        self.query.extend(other.query);
    }

    /// Each key once, in its first place.
    fn dedup(&mut self) {
        for list in [
            &mut self.publish,
            &mut self.subscribe,
            &mut self.token,
            &mut self.watch,
            &mut self.queryable,
            &mut self.asked,
            &mut self.query,
        ] {
            let mut seen = std::collections::BTreeSet::new();
            list.retain(|k| seen.insert(k.clone()));
        }
    }
}

/// Camera `id`'s node's rights.
fn camera_access(id: &str, keys: &Keys) -> Access {
    Access {
        publish: vec![
            keys.camera_points(id),
            keys.camera_image(id),
            keys.node_status(Role::Camera, id),
        ],
        // The simulated camera's view of the world.
        subscribe: vec![keys.world_state()],
        token: vec![keys.alive(Role::Camera, id)],
        ..Access::default()
    }
}

/// The rights of the nodes that are neither agents nor base stations.
fn node_access(node: &Node, keys: &Keys) -> Access {
    let ns = keys.namespace();
    match node {
        Node::Controller => Access {
            publish: vec![
                keys.all_cmd_vel(),
                keys.controller_status(),
                keys.node_status(Role::Controller, "0"),
            ],
            subscribe: vec![keys.all_camera_points(), keys.target(), keys.estop()],
            token: vec![keys.alive(Role::Controller, "0")],
            watch: vec![keys.all_alive(Role::Agent)],
            queryable: vec![keys.target(), keys.estop_latch(Role::Controller, "0")],
            asked: vec![keys.target(), keys.all_estop_latches()],
            query: vec![keys.all_estop_latches()],
        },
        Node::Camera => camera_access("cam0", keys),
        Node::CameraOf(id) => camera_access(id, keys),
        // Its camera's frames in, its vectors to every robot out; the
        // latches asked at its start.
        Node::Unit(id) => Access {
            publish: vec![
                format!("{ns}/robot/*/motion/{id}"),
                keys.node_status(Role::Controller, id),
                keys.unit_status(id),
            ],
            subscribe: vec![keys.camera_points(id), keys.estop()],
            token: vec![keys.alive(Role::Controller, id)],
            query: vec![keys.all_estop_latches()],
            ..Access::default()
        },
        Node::World => Access {
            publish: vec![keys.world_state(), keys.node_status(Role::World, "0")],
            subscribe: vec![keys.all_actuation()],
            token: vec![keys.alive(Role::World, "0")],
            watch: vec![format!("{ns}/alive/**")],
            ..Access::default()
        },
        // The target and the emergency stop are the operator's alone.
        Node::Operator => Access {
            publish: vec![keys.target(), keys.estop()],
            subscribe: vec![keys.everything()],
            // Its consoles (`up`, `view`): `alive/operator/console-<zid>`.
            token: vec![keys.all_alive(Role::Operator)],
            watch: vec![format!("{ns}/alive/**")],
            query: vec![
                keys.target(),
                keys.all_estop_latches(),
                ROUTER_METRICS.into(),
            ],
            ..Access::default()
        },
        Node::Recorder => Access {
            subscribe: vec![keys.everything()],
            token: vec![keys.alive(Role::Operator, "recorder")],
            ..Access::default()
        },
        // Reads everything, asks the target and the latches (to draw
        // them); puts nothing, declares no token.
        // ... and the router's metrics (the access control's denials).
        Node::Observer => Access {
            subscribe: vec![keys.everything()],
            watch: vec![format!("{ns}/alive/**")],
            query: vec![
                keys.target(),
                keys.all_estop_latches(),
                ROUTER_METRICS.into(),
            ],
            ..Access::default()
        },
        // What a recording holds, except what moves robots (the commands,
        // the target, the stop); it asks which agents are alive before
        // it starts.
        Node::Replay => Access {
            publish: vec![
                keys.world_state(),
                keys.all_camera_points(),
                keys.all_camera_images(),
                keys.controller_status(),
                keys.all_node_status(),
                keys.all_actuation(),
            ],
            watch: vec![keys.all_alive(Role::Agent)],
            ..Access::default()
        },
        Node::Agent(_) | Node::BaseStation(_) | Node::Ros2 => Access::default(),
    }
}

/// The router's metrics in its admin space (Zenoh's `stats` feature):
/// among them the messages its access control denied, per client
/// certificate. The ACL lets only the operator and the observer ask.
pub const ROUTER_METRICS: &str = "@/*/router/metrics";

/// Zenoh's `access_control` section for the lab: default deny, one subject
/// per node by certificate common name, its rules from [`access`].
pub fn acl(manifest: &Manifest) -> Result<Value, LabError> {
    let keys = Keys::new(&manifest.namespace)?;
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for node in manifest.nodes() {
        let name = node.name();
        let a = access(&node, manifest)?;
        let mut ids = Vec::new();
        let mut rule = |what: &str, messages: &[&str], flow: &str, key_exprs: &[String]| {
            if key_exprs.is_empty() {
                return;
            }
            let id = format!("{name}-{what}");
            rules.push(json!({
                "id": id,
                "messages": messages,
                "flows": [flow],
                "permission": "allow",
                "key_exprs": key_exprs,
            }));
            ids.push(id);
        };
        rule("put", &["put"], "ingress", &a.publish);
        // A client publisher sends only while it knows a matching
        // subscriber, and subscriptions are often wider than one key (the
        // recorder's `<ns>/**`): a publisher may learn every subscription
        // of the namespace (key names only; its puts are still checked).
        if !a.publish.is_empty() {
            // The namespace, and its keys outside it (a ROS 2 topic's).
            let mut learn = vec![keys.everything()];
            let inside = format!("{}/", keys.namespace());
            learn.extend(
                a.publish
                    .iter()
                    .filter(|k| !k.starts_with(&inside))
                    .cloned(),
            );
            rule(
                "learn-subscribers",
                &["declare_subscriber"],
                "egress",
                &learn,
            );
        }
        rule(
            "subscribe",
            &["declare_subscriber"],
            "ingress",
            &a.subscribe,
        );
        rule("receive", &["put"], "egress", &a.subscribe);
        rule("token", &["liveliness_token"], "ingress", &a.token);
        rule(
            "watch",
            &["declare_liveliness_subscriber", "liveliness_query"],
            "ingress",
            &a.watch,
        );
        rule(
            "see-tokens",
            &["liveliness_token", "reply"],
            "egress",
            &a.watch,
        );
        rule(
            "queryable",
            &["declare_queryable", "reply"],
            "ingress",
            &a.queryable,
        );
        rule("asked", &["query"], "egress", &a.asked);
        rule("query", &["query"], "ingress", &a.query);
        rule(
            "answers",
            &["reply", "declare_queryable"],
            "egress",
            &a.query,
        );
        subjects.push(json!({ "id": name, "cert_common_names": [name] }));
        policies.push(json!({ "id": name, "rules": ids, "subjects": [name] }));
    }
    Ok(json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }))
}

/// A certificate and its private key, PEM.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Credentials {
    /// The certificate.
    pub cert_pem: String,
    /// The private key.
    pub key_pem: String,
}

/// Certificate validity, from the manifest.
fn validity(params: &mut CertificateParams, m: &Manifest) -> Result<(), LabError> {
    let from = time::OffsetDateTime::from_unix_timestamp(m.valid_from_unix_s).map_err(|e| {
        LabError::File {
            file: MANIFEST.into(),
            reason: format!("valid_from_unix_s: {e}"),
        }
    })?;
    params.not_before = from;
    params.not_after = from + time::Duration::days(i64::from(m.valid_days));
    Ok(())
}

/// The CA's parameters: fixed by the namespace, so that an issuer can be
/// rebuilt from its key alone (`lab add-robot`).
fn ca_params(m: &Manifest) -> Result<CertificateParams, LabError> {
    let mut ca = CertificateParams::new(Vec::<String>::new())?;
    // It signs the lab's leaves and nothing that could sign others.
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    ca.distinguished_name.push(
        DnType::CommonName,
        format!("rendezvous lab CA ({})", m.namespace),
    );
    ca.distinguished_name
        .push(DnType::OrganizationName, "rendezvous");
    validity(&mut ca, m)?;
    Ok(ca)
}

/// A lab: what it was given, its CA and every node's credentials.
#[derive(Debug, Clone)]
pub struct Lab {
    /// `lab.toml`.
    pub manifest: Manifest,
    /// The CA.
    pub ca: Credentials,
    /// The router's credentials.
    pub router: Credentials,
    /// Each node's, by name.
    pub nodes: BTreeMap<String, Credentials>,
    /// The live view's server credentials (`wss://`).
    pub view: Credentials,
    /// The token the live view's clients present.
    pub view_token: String,
}

/// One file of a lab folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LabFile {
    /// Relative to the lab folder.
    pub path: String,
    /// Its contents.
    pub contents: String,
    /// Holds a private key: readable by its owner only (0600).
    pub secret: bool,
}

impl Lab {
    /// A new lab: a fresh CA and credentials for the router and every node.
    pub fn generate(manifest: Manifest) -> Result<Self, LabError> {
        manifest.validate()?;
        let ca_key = KeyPair::generate()?;
        let params = ca_params(&manifest)?;
        let ca_cert = params.self_signed(&ca_key)?;
        let ca = Credentials {
            cert_pem: ca_cert.pem(),
            key_pem: ca_key.serialize_pem(),
        };
        let mut lab = Lab {
            router: Credentials::default(),
            nodes: BTreeMap::new(),
            ca,
            manifest,
            view: Credentials::default(),
            view_token: new_token()?,
        };
        lab.router = lab.issue_router()?;
        lab.view = lab.issue_view()?;
        for node in lab.manifest.nodes() {
            let c = lab.issue(&node)?;
            lab.nodes.insert(node.name(), c);
        }
        Ok(lab)
    }

    /// Adds robot `id`: a certificate for `agent-<id>`, signed by the same CA.
    pub fn add_robot(&mut self, id: RobotId) -> Result<(), LabError> {
        if self.manifest.robots.contains(&id) {
            return Err(LabError::RobotExists(id));
        }
        self.manifest.robots.push(id);
        let c = self.issue(&Node::Agent(id))?;
        self.nodes.insert(Node::Agent(id).name(), c);
        Ok(())
    }

    /// Removes robot `id`: its subject leaves the access control (a client
    /// with its certificate, still signed by the CA, may connect but is
    /// denied every key: the ACL's default is deny) and its credentials
    /// leave the lab. The paths of its files, to delete.
    pub fn remove_robot(&mut self, id: RobotId) -> Result<Vec<String>, LabError> {
        if !self.manifest.robots.contains(&id) {
            return Err(LabError::NoSuchRobot(id));
        }
        self.manifest.robots.retain(|&r| r != id);
        let name = Node::Agent(id).name();
        self.nodes.remove(&name);
        Ok(vec![
            format!("certs/{name}.pem"),
            format!("keys/{name}.key"),
            format!("clients/{name}.json5"),
        ])
    }

    fn issuer(&self) -> Result<Issuer<'static, KeyPair>, LabError> {
        let key = KeyPair::from_pem(&self.ca.key_pem).map_err(|e| LabError::File {
            file: "ca/ca.key".into(),
            reason: e.to_string(),
        })?;
        Ok(Issuer::new(ca_params(&self.manifest)?, key))
    }

    /// The router's host, `extra`, `localhost` and `127.0.0.1`, each once.
    fn server_names(&self, extra: &[String]) -> Result<Vec<String>, LabError> {
        let (host, _) = router_host_port(&self.manifest.router)?;
        let mut names = vec![host];
        for name in extra
            .iter()
            .map(String::as_str)
            .chain(["localhost", "127.0.0.1"])
        {
            if !names.iter().any(|n| n == name) {
                names.push(name.to_string());
            }
        }
        Ok(names)
    }

    fn issue_router(&self) -> Result<Credentials, LabError> {
        let names = self.server_names(&[])?;
        self.leaf("router", names, ExtendedKeyUsagePurpose::ServerAuth)
    }

    /// The live view's server certificate: the router's names and the
    /// manifest's `view_hosts`.
    fn issue_view(&self) -> Result<Credentials, LabError> {
        let names = self.server_names(&self.manifest.view_hosts)?;
        self.leaf("view", names, ExtendedKeyUsagePurpose::ServerAuth)
    }

    fn issue(&self, node: &Node) -> Result<Credentials, LabError> {
        self.leaf(&node.name(), vec![], ExtendedKeyUsagePurpose::ClientAuth)
    }

    fn leaf(
        &self,
        common_name: &str,
        names: Vec<String>,
        usage: ExtendedKeyUsagePurpose,
    ) -> Result<Credentials, LabError> {
        let key = KeyPair::generate()?;
        let mut params = CertificateParams::new(names)?;
        params
            .distinguished_name
            .push(DnType::CommonName, common_name);
        params
            .distinguished_name
            .push(DnType::OrganizationName, "rendezvous");
        // ECDSA keys sign; they never encipher keys (RFC 5480, section 3).
        params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        params.extended_key_usages = vec![usage];
        params.use_authority_key_identifier_extension = true;
        validity(&mut params, &self.manifest)?;
        let cert = params.signed_by(&key, &self.issuer()?)?;
        Ok(Credentials {
            cert_pem: cert.pem(),
            key_pem: key.serialize_pem(),
        })
    }

    /// The router's Zenoh configuration: TLS on every interface at the
    /// router's port, mutual TLS against the lab's CA, the ACL, its admin
    /// space readable (only the operator and the observer may ask it, for
    /// its metrics: [`ROUTER_METRICS`]); a client
    /// that stops reading (a paused `rendezvous echo | less`) is cut off
    /// after [`ROUTER_WAIT_BEFORE_CLOSE_US`] instead of Zenoh's 5 s, so a
    /// lockstep run's blocking messages do not wait on it again and again.
    pub fn router_config(&self) -> Result<String, LabError> {
        let (_, port) = router_host_port(&self.manifest.router)?;
        let config = json!({
            "mode": "router",
            "listen": { "endpoints": [format!("tls/0.0.0.0:{port}")] },
            "scouting": { "multicast": { "enabled": false } },
            "transport": { "link": {
                "tls": {
                    "root_ca_certificate_base64": b64(&self.ca.cert_pem),
                    "listen_certificate_base64": b64(&self.router.cert_pem),
                    "listen_private_key_base64": b64(&self.router.key_pem),
                    "enable_mtls": true,
                },
                "tx": { "queue": { "congestion_control": { "block": {
                    "wait_before_close": ROUTER_WAIT_BEFORE_CLOSE_US,
                } } } },
            } },
            "access_control": acl(&self.manifest)?,
            "adminspace": { "enabled": true, "permissions": { "read": true, "write": false } },
        });
        Ok(header("router", &self.manifest) + &pretty(&config))
    }

    /// The client configuration of `node`: connects to the router over
    /// TLS with its own certificate.
    pub fn client_config(&self, node: &Node) -> Result<String, LabError> {
        let name = node.name();
        let c = self.nodes.get(&name).ok_or_else(|| LabError::File {
            file: format!("certs/{name}.pem"),
            reason: "missing".into(),
        })?;
        let config = json!({
            "mode": "client",
            "connect": { "endpoints": [self.manifest.router] },
            "scouting": { "multicast": { "enabled": false } },
            "transport": { "link": { "tls": {
                "root_ca_certificate_base64": b64(&self.ca.cert_pem),
                "connect_certificate_base64": b64(&c.cert_pem),
                "connect_private_key_base64": b64(&c.key_pem),
                "enable_mtls": true,
            } } },
        });
        Ok(header(&name, &self.manifest) + &pretty(&config))
    }

    /// Every file of the lab folder.
    pub fn files(&self) -> Result<Vec<LabFile>, LabError> {
        let manifest = toml::to_string(&self.manifest).map_err(|e| LabError::File {
            file: MANIFEST.into(),
            reason: e.to_string(),
        })?;
        let mut out = vec![
            LabFile {
                path: MANIFEST.into(),
                contents: format!(
                    "# Written by `rendezvous lab init`; `rendezvous lab add-robot N` adds a robot.\n{manifest}"
                ),
                secret: false,
            },
            file("ca/ca.pem", &self.ca.cert_pem, false),
            file("ca/ca.key", &self.ca.key_pem, true),
            file("certs/router.pem", &self.router.cert_pem, false),
            file("keys/router.key", &self.router.key_pem, true),
            file("router.json5", &self.router_config()?, true),
            file("certs/view.pem", &self.view.cert_pem, false),
            file("keys/view.key", &self.view.key_pem, true),
            file(VIEW_TOKEN, &format!("{}\n", self.view_token), true),
        ];
        for node in self.manifest.nodes() {
            let name = node.name();
            if let Some(c) = self.nodes.get(&name) {
                out.push(file(&format!("certs/{name}.pem"), &c.cert_pem, false));
                out.push(file(&format!("keys/{name}.key"), &c.key_pem, true));
                out.push(file(
                    &format!("clients/{name}.json5"),
                    &self.client_config(&node)?,
                    true,
                ));
            }
        }
        Ok(out)
    }

    /// Reads a lab back from its files (`read(path)` gives a file's
    /// contents, relative to the lab folder).
    pub fn load(mut read: impl FnMut(&str) -> Result<String, String>) -> Result<Self, LabError> {
        let mut get = |path: &str| {
            read(path).map_err(|reason| LabError::File {
                file: path.to_string(),
                reason,
            })
        };
        let text = get(MANIFEST)?;
        let manifest: Manifest = toml::from_str(&text).map_err(|e| LabError::File {
            file: MANIFEST.into(),
            reason: e.to_string(),
        })?;
        manifest.validate()?;
        let ca = Credentials {
            cert_pem: get("ca/ca.pem")?,
            key_pem: get("ca/ca.key")?,
        };
        let router = Credentials {
            cert_pem: get("certs/router.pem")?,
            key_pem: get("keys/router.key")?,
        };
        let mut nodes = BTreeMap::new();
        let mut missing = Vec::new();
        for node in manifest.nodes() {
            let name = node.name();
            let cert = format!("certs/{name}.pem");
            if !matches!(node, Node::Agent(_)) && read(&cert).is_err() {
                // A lab made before this identity (the observer, the
                // replay, ...): issued below.
                missing.push(node);
                continue;
            }
            let mut get = |path: &str| {
                read(path).map_err(|reason| LabError::File {
                    file: path.to_string(),
                    reason,
                })
            };
            nodes.insert(
                name.clone(),
                Credentials {
                    cert_pem: get(&cert)?,
                    key_pem: get(&format!("keys/{name}.key"))?,
                },
            );
        }
        // A lab made before the view's identity: issued below.
        let view = match (read("certs/view.pem"), read("keys/view.key")) {
            (Ok(cert_pem), Ok(key_pem)) => Some(Credentials { cert_pem, key_pem }),
            _ => None,
        };
        let token = read(VIEW_TOKEN).ok().map(|t| t.trim().to_string());
        if let Some(t) = &token {
            if !is_token(t) {
                return Err(LabError::File {
                    file: VIEW_TOKEN.into(),
                    reason: format!(
                        "not a token ({} hex digits); delete the file and run `rendezvous lab add-robot` or `view --lab` again for a new one",
                        2 * TOKEN_BYTES
                    ),
                });
            }
        }
        let mut lab = Lab {
            manifest,
            ca,
            router,
            nodes,
            view: Credentials::default(),
            view_token: String::new(),
        };
        // The CA key must still parse: add-robot signs with it.
        lab.issuer()?;
        lab.view = match view {
            Some(v) => v,
            None => lab.issue_view()?,
        };
        lab.view_token = match token {
            Some(t) => t,
            None => new_token()?,
        };
        for node in missing {
            let c = lab.issue(&node)?;
            lab.nodes.insert(node.name(), c);
        }
        Ok(lab)
    }
}

fn file(path: &str, contents: &str, secret: bool) -> LabFile {
    LabFile {
        path: path.to_string(),
        contents: contents.to_string(),
        secret,
    }
}

fn b64(pem: &str) -> String {
    base64::engine::general_purpose::STANDARD.encode(pem.as_bytes())
}

fn pretty(v: &Value) -> String {
    let mut s = serde_json::to_string_pretty(v).unwrap_or_default();
    s.push('\n');
    s
}

fn header(node: &str, m: &Manifest) -> String {
    format!(
        "// Zenoh configuration of `{node}` in the lab of namespace `{}` (router {}).\n\
         // Written by `rendezvous lab init`: it holds a private key, keep it 0600.\n",
        m.namespace, m.router
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest(robots: Vec<RobotId>) -> Manifest {
        Manifest {
            namespace: "lab1".into(),
            router: "tls/192.168.1.10:7447".into(),
            robots,
            valid_from_unix_s: 1_797_000_000,
            valid_days: 3650,
            view_hosts: vec!["operator-laptop.lab".into()],
            base_stations: vec![],
            ros2: None,
            cameras: vec![],
        }
    }

    /// The key expressions of rule `id` of `acl`.
    fn rule_keys(acl: &Value, id: &str) -> Vec<String> {
        let rules = acl["rules"].as_array().unwrap();
        let Some(r) = rules.iter().find(|r| r["id"] == id) else {
            return vec![];
        };
        r["key_exprs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|k| k.as_str().unwrap().to_string())
            .collect()
    }

    /// A base station has the union of its robots' agents' rights, each
    /// key once, and nothing of the lab's other robots.
    /// Several cameras: each id gets a camera node's certificate and a
    /// control unit's; a unit reads its camera's points and puts its own
    /// camera's motion vectors (to any robot), and only it does; every
    /// agent may receive them. Unusable ids are refused by name.
    #[test]
    fn each_camera_has_its_node_and_its_unit() {
        let mut m = manifest(vec![1, 2]);
        m.cameras = vec!["a".into(), "b".into()];
        let lab = Lab::generate(m.clone()).unwrap();
        for name in ["camera-a", "unit-a", "camera-b", "unit-b"] {
            assert!(lab.nodes.contains_key(name), "{name}");
        }
        let acl = acl(&m).unwrap();
        assert_eq!(
            rule_keys(&acl, "unit-a-put"),
            vec![
                "lab1/robot/*/motion/a",
                "lab1/node/controller/a/status",
                "lab1/unit/a/status"
            ]
        );
        assert_eq!(
            rule_keys(&acl, "unit-a-subscribe"),
            vec!["lab1/camera/a/points", "lab1/estop"]
        );
        assert_eq!(
            rule_keys(&acl, "unit-a-token"),
            vec!["lab1/alive/controller/a"]
        );
        assert_eq!(
            rule_keys(&acl, "camera-b-put"),
            vec![
                "lab1/camera/b/points",
                "lab1/camera/b/image",
                "lab1/node/camera/b/status"
            ]
        );
        let putters: Vec<&str> = acl["rules"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| r["id"].as_str().unwrap().ends_with("-put"))
            .filter(|r| r["key_exprs"].to_string().contains("/motion/"))
            .map(|r| r["id"].as_str().unwrap())
            .collect();
        assert_eq!(putters, vec!["unit-a-put", "unit-b-put"]);
        assert!(rule_keys(&acl, "agent-1-subscribe").contains(&"lab1/robot/1/motion/*".to_string()));
        for (bad, why) in [("a/b", "letters"), ("0", "centralised"), ("a", "twice")] {
            let mut m = manifest(vec![1]);
            m.cameras = vec!["a".into(), bad.into()];
            let e = m.validate().unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("camera `{bad}`")) && e.contains(why),
                "{e}"
            );
        }
    }

    #[test]
    fn a_base_station_has_its_robots_rights_and_no_others() {
        let mut m = manifest(vec![1, 2, 3]);
        m.base_stations = vec![BaseStation {
            name: "rack1".into(),
            robots: vec![1, 2],
        }];
        let lab = Lab::generate(m.clone()).unwrap();
        assert!(lab.nodes.contains_key("base-rack1"));
        assert!(lab
            .files()
            .unwrap()
            .iter()
            .any(|f| f.path == "clients/base-rack1.json5" && f.secret));
        let acl = acl(&m).unwrap();
        assert_eq!(
            rule_keys(&acl, "base-rack1-subscribe"),
            vec![
                "lab1/robot/1/cmd_vel",
                "lab1/estop",
                "lab1/robot/1/motion/*",
                "lab1/robot/2/cmd_vel",
                "lab1/robot/2/motion/*"
            ]
        );
        assert_eq!(
            rule_keys(&acl, "base-rack1-put"),
            vec![
                "lab1/robot/1/actuation",
                "lab1/node/agent/1/status",
                "lab1/robot/2/actuation",
                "lab1/node/agent/2/status"
            ]
        );
        assert_eq!(
            rule_keys(&acl, "base-rack1-token"),
            vec!["lab1/alive/agent/1", "lab1/alive/agent/2"]
        );
        assert_eq!(
            rule_keys(&acl, "base-rack1-queryable"),
            vec!["lab1/estop/latch/agent/1", "lab1/estop/latch/agent/2"]
        );
        let all: String = acl["rules"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| r["id"].as_str().unwrap().starts_with("base-rack1-"))
            .map(|r| r["key_exprs"].to_string())
            .collect();
        assert!(!all.contains("/3/"), "{all}");
        // The manifest keeps it (TOML) and reads it back.
        let text = toml::to_string(&m).unwrap();
        assert_eq!(toml::from_str::<Manifest>(&text).unwrap(), m);
        // Refused, with the reason.
        for (stations, says) in [
            (
                vec![("rack1", vec![4])],
                "robot 4 is not a robot of the lab",
            ),
            (
                vec![("a", vec![1]), ("b", vec![1, 2])],
                "robot 1 is in base station a too",
            ),
            (vec![("a", vec![1]), ("a", vec![2])], "named twice"),
            (vec![("rack 1", vec![1])], "letters, digits"),
        ] {
            let mut bad = manifest(vec![1, 2, 3]);
            bad.base_stations = stations
                .into_iter()
                .map(|(n, r)| BaseStation {
                    name: n.into(),
                    robots: r,
                })
                .collect();
            let e = bad.validate().unwrap_err().to_string();
            assert!(e.contains(says), "{e}");
        }
    }

    /// With ROS 2 robots, each agent may put on its own robot's ROS 2 key
    /// (the bridge's, or rmw_zenoh's with the type), the `ros2` identity
    /// receives them all, and nobody else puts there.
    #[test]
    fn ros2_agents_may_put_on_their_robots_ros2_keys() {
        let mut m = manifest(vec![1, 2]);
        m.ros2 = Some(Ros2Topics {
            link: Ros2Link::Bridge,
            topic: "/robot{id}/cmd_vel".into(),
            ros_namespace: "/".into(),
            domain: 0,
            stamped: false,
            odom_topic: None,
        });
        let acl = super::acl(&m).unwrap();
        assert_eq!(
            rule_keys(&acl, "agent-2-put"),
            vec![
                "lab1/robot/2/actuation",
                "lab1/node/agent/2/status",
                "robot2/cmd_vel"
            ]
        );
        assert_eq!(
            rule_keys(&acl, "ros2-subscribe"),
            vec!["robot1/cmd_vel", "robot2/cmd_vel"]
        );
        assert!(rule_keys(&acl, "ros2-put").is_empty());
        // The agent learns the ROS 2 side's subscription (outside the
        // namespace), or its publisher would never send.
        assert_eq!(
            rule_keys(&acl, "agent-2-learn-subscribers"),
            vec!["lab1/**", "robot2/cmd_vel"]
        );
        let putters: Vec<&str> = acl["rules"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| r["id"].as_str().unwrap().ends_with("-put"))
            .filter(|r| r["key_exprs"].to_string().contains("robot1/cmd_vel\""))
            .map(|r| r["id"].as_str().unwrap())
            .collect();
        assert_eq!(putters, vec!["agent-1-put"]);
        // rmw_zenoh: domain, topic, type and hash in the key.
        m.ros2 = Some(Ros2Topics {
            link: Ros2Link::RmwZenoh,
            topic: "/robot{id}/cmd_vel".into(),
            ros_namespace: "/".into(),
            domain: 7,
            stamped: true,
            odom_topic: None,
        });
        let acl = super::acl(&m).unwrap();
        let put = rule_keys(&acl, "agent-1-put");
        assert_eq!(
            put[2],
            protocol::agent_to_ros2::rmw_zenoh_key(7, "/robot1/cmd_vel", true).unwrap()
        );
        assert!(
            put[2].starts_with("7/robot1/cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/"),
            "{}",
            put[2]
        );
        // One topic for several robots is refused.
        m.ros2.as_mut().unwrap().topic = "/cmd_vel".into();
        let e = m.validate().unwrap_err().to_string();
        assert!(e.contains("put {id} in it"), "{e}");
    }

    /// With the odometry read back, each agent may subscribe to its own
    /// robot's odometry key only, and the `ros2` identity put them.
    #[test]
    fn ros2_agents_may_read_their_own_robots_odometry() {
        let mut m = manifest(vec![1, 2]);
        m.ros2 = Some(Ros2Topics {
            link: Ros2Link::Bridge,
            topic: "/robot{id}/cmd_vel".into(),
            ros_namespace: "/lab".into(),
            domain: 0,
            stamped: false,
            odom_topic: Some("/robot{id}/odom".into()),
        });
        m.validate().unwrap();
        let acl = super::acl(&m).unwrap();
        let sub = rule_keys(&acl, "agent-2-subscribe");
        assert!(sub.contains(&"lab/robot2/odom".to_string()), "{sub:?}");
        assert!(!sub.iter().any(|k| k.contains("robot1")), "{sub:?}");
        assert_eq!(
            rule_keys(&acl, "ros2-put"),
            vec!["lab/robot1/odom", "lab/robot2/odom"]
        );
        // rmw_zenoh: any type hash.
        let ros2 = m.ros2.as_mut().unwrap();
        ros2.link = Ros2Link::RmwZenoh;
        assert_eq!(
            ros2.odom_key(1).unwrap().as_deref(),
            Some("0/robot1/odom/nav_msgs::msg::dds_::Odometry_/*")
        );
        ros2.odom_topic = Some("/odom".into());
        let e = m.validate().unwrap_err().to_string();
        assert!(e.contains("/odom") && e.contains("put {id} in it"), "{e}");
    }

    /// The replay may republish what a recording holds except what moves
    /// robots: the commands, the target and the stop.
    #[test]
    fn the_replay_may_not_move_robots() {
        let acl = acl(&manifest(vec![1])).unwrap();
        let put = rule_keys(&acl, "replay-put");
        assert!(put.contains(&"lab1/camera/*/points".to_string()), "{put:?}");
        assert!(put.contains(&"lab1/world/state".to_string()), "{put:?}");
        for k in &put {
            assert!(
                !k.contains("cmd_vel") && !k.contains("target") && !k.contains("estop"),
                "{k}"
            );
        }
        assert_eq!(rule_keys(&acl, "replay-watch"), vec!["lab1/alive/agent/*"]);
        assert!(rule_keys(&acl, "replay-token").is_empty());
    }

    #[test]
    fn bad_input_is_refused_with_the_reason() {
        assert!(matches!(
            Lab::generate(manifest(vec![1, 2, 1])),
            Err(LabError::DuplicateRobot(1))
        ));
        assert!(matches!(
            Lab::generate(manifest(vec![])),
            Err(LabError::NoRobots)
        ));
        let mut m = manifest(vec![1]);
        m.router = "tcp/1.2.3.4:7447".into();
        assert!(matches!(Lab::generate(m), Err(LabError::RouterEndpoint(_))));
        assert_eq!(
            router_host_port("tls/[::1]:7447").unwrap(),
            ("::1".to_string(), 7447)
        );
        assert!(router_host_port("tls/host:0").is_err());
        assert!(router_host_port("tls/host").is_err());
    }

    /// Each agent may take only its own robot's commands and put only its
    /// own actuation; nobody but the controller puts commands, nobody but
    /// the operator the emergency stop.
    #[test]
    fn the_acl_gives_each_agent_its_own_robot_only() {
        let m = manifest(vec![1, 2]);
        let acl = acl(&m).unwrap();
        let rules = acl["rules"].as_array().unwrap();
        let keys_of = |id: &str| -> Vec<String> {
            let r = rules.iter().find(|r| r["id"] == id).unwrap();
            r["key_exprs"]
                .as_array()
                .unwrap()
                .iter()
                .map(|k| k.as_str().unwrap().to_string())
                .collect()
        };
        assert_eq!(
            keys_of("agent-2-subscribe"),
            vec![
                "lab1/robot/2/cmd_vel",
                "lab1/estop",
                "lab1/robot/2/motion/*"
            ]
        );
        assert_eq!(
            keys_of("agent-2-queryable"),
            vec!["lab1/estop/latch/agent/2"]
        );
        assert_eq!(
            keys_of("agent-2-put"),
            vec!["lab1/robot/2/actuation", "lab1/node/agent/2/status"]
        );
        assert_eq!(keys_of("agent-2-token"), vec!["lab1/alive/agent/2"]);
        // The rules that let a node put on a key that `key` accepts.
        let putters = |key: fn(&str) -> bool| -> Vec<&str> {
            rules
                .iter()
                .filter(|r| {
                    r["flows"][0] == "ingress"
                        && r["messages"].as_array().unwrap().iter().any(|m| m == "put")
                        && r["key_exprs"]
                            .as_array()
                            .unwrap()
                            .iter()
                            .any(|k| key(k.as_str().unwrap()))
                })
                .map(|r| r["id"].as_str().unwrap())
                .collect()
        };
        assert_eq!(putters(|k| k.contains("cmd_vel")), vec!["controller-put"]);
        // The emergency stop is the operator's alone.
        assert_eq!(putters(|k| k.ends_with("/estop")), vec!["operator-put"]);
        assert_eq!(acl["default_permission"], "deny");
        // The observer reads: it subscribes, watches and asks, and may
        // put, declare and answer nothing.
        let observer: Vec<&str> = acl["policies"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["id"] == "observer")
            .unwrap()["rules"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r.as_str().unwrap())
            .collect();
        assert_eq!(
            observer,
            [
                "observer-subscribe",
                "observer-receive",
                "observer-watch",
                "observer-see-tokens",
                "observer-query",
                "observer-answers"
            ]
        );
        assert_eq!(keys_of("observer-subscribe"), vec!["lab1/**"]);
        // ... and the router's metrics (the access control's denials),
        // which the operator may ask too; no one else.
        assert_eq!(
            keys_of("observer-query"),
            vec!["lab1/target", "lab1/estop/latch/**", "@/*/router/metrics"]
        );
        let askers: Vec<&str> = rules
            .iter()
            .filter(|r| r["key_exprs"].to_string().contains("router/metrics"))
            .map(|r| r["id"].as_str().unwrap())
            .collect();
        assert_eq!(
            askers,
            [
                "operator-query",
                "operator-answers",
                "observer-query",
                "observer-answers"
            ]
        );
        // One subject per node, by common name (the six tools, the
        // replay, two agents); every rule id unique.
        assert_eq!(acl["subjects"].as_array().unwrap().len(), 9);
        let mut ids: Vec<&str> = rules.iter().map(|r| r["id"].as_str().unwrap()).collect();
        let n = ids.len();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), n);
    }

    /// The view's certificate is a server's, for the router's names and the
    /// manifest's hosts, signed by the lab's CA; its token is 64 hex digits,
    /// new in each lab, and a secret file.
    #[test]
    fn the_view_has_a_server_certificate_and_a_token() {
        let lab = Lab::generate(manifest(vec![1])).unwrap();
        let other = Lab::generate(manifest(vec![1])).unwrap();
        assert!(is_token(&lab.view_token), "{}", lab.view_token);
        assert_ne!(lab.view_token, other.view_token);
        let files = lab.files().unwrap();
        let token = files.iter().find(|f| f.path == VIEW_TOKEN).unwrap();
        assert!(token.secret);
        assert_eq!(token.contents, format!("{}\n", lab.view_token));
        let der = base64::engine::general_purpose::STANDARD
            .decode(
                lab.view
                    .cert_pem
                    .lines()
                    .filter(|l| !l.starts_with("-----"))
                    .collect::<String>(),
            )
            .unwrap();
        // The names, as DER strings (dNSName and iPAddress entries).
        let has = |needle: &[u8]| der.windows(needle.len()).any(|w| w == needle);
        for name in ["operator-laptop.lab", "localhost"] {
            assert!(has(name.as_bytes()), "{name} missing from the certificate");
        }
        // The router's address and 127.0.0.1, as iPAddress entries
        // (context tag 7, 4 bytes).
        assert!(has(&[0x87, 4, 192, 168, 1, 10]));
        assert!(has(&[0x87, 4, 127, 0, 0, 1]));
        assert!(has(b"view"), "the common name");
        // serverAuth (1.3.6.1.5.5.7.3.1), as the router's.
        assert!(has(&[0x2b, 0x06, 0x01, 0x05, 0x05, 0x07, 0x03, 0x01]));
        // Issued by the lab's CA: the CA's common name is the issuer.
        assert!(has(b"rendezvous lab CA (lab1)"));
    }

    #[test]
    fn a_lab_round_trips_through_its_files_and_adds_a_robot() {
        let lab = Lab::generate(manifest(vec![1, 2])).unwrap();
        let files = lab.files().unwrap();
        let names: Vec<&str> = files.iter().map(|f| f.path.as_str()).collect();
        for want in [
            "lab.toml",
            "ca/ca.pem",
            "ca/ca.key",
            "router.json5",
            "clients/agent-2.json5",
            "keys/controller.key",
        ] {
            assert!(names.contains(&want), "{want} missing from {names:?}");
        }
        for f in &files {
            let private = f.contents.contains("PRIVATE KEY")
                || f.path.ends_with(".json5")
                || f.path == VIEW_TOKEN;
            assert_eq!(f.secret, private, "{}", f.path);
        }
        let map: BTreeMap<String, String> = files
            .iter()
            .map(|f| (f.path.clone(), f.contents.clone()))
            .collect();
        let mut back = Lab::load(|p| map.get(p).cloned().ok_or("missing".into())).unwrap();
        assert_eq!(back.manifest, lab.manifest);
        assert_eq!(back.ca, lab.ca);
        assert_eq!(back.nodes, lab.nodes);
        // The lab read back without the files whose paths hold `word`.
        let load_without = |word: &str| {
            let files: BTreeMap<String, String> = map
                .iter()
                .filter(|(p, _)| !p.contains(word))
                .map(|(p, c)| (p.clone(), c.clone()))
                .collect();
            Lab::load(|p| files.get(p).cloned().ok_or("missing".into())).unwrap()
        };
        // A lab made before the observer identity loads, and issues one
        // (written out with the lab's next files).
        let older = load_without("observer");
        assert!(older.nodes.contains_key("observer"));
        assert_eq!(back.view, lab.view);
        assert_eq!(back.view_token, lab.view_token);
        // A lab made before the view's identity loads, and issues one.
        let issued = load_without("view");
        assert!(issued.view.cert_pem.contains("BEGIN CERTIFICATE"));
        assert!(is_token(&issued.view_token));
        assert_ne!(issued.view_token, lab.view_token);
        // A damaged token is refused with the file's name.
        let mut bad = map.clone();
        bad.insert(VIEW_TOKEN.into(), "guess".into());
        let e = Lab::load(|p| bad.get(p).cloned().ok_or("missing".into())).unwrap_err();
        assert!(e.to_string().starts_with("view-token: not a token"), "{e}");
        assert!(older
            .files()
            .unwrap()
            .iter()
            .any(|f| f.path == "clients/observer.json5"));
        back.add_robot(5).unwrap();
        assert!(matches!(back.add_robot(5), Err(LabError::RobotExists(5))));
        // Removed: no subject, no rule, no files; the others keep theirs.
        let mut gone = back.clone();
        assert_eq!(
            gone.remove_robot(2).unwrap(),
            vec![
                "certs/agent-2.pem",
                "keys/agent-2.key",
                "clients/agent-2.json5"
            ]
        );
        assert!(matches!(
            gone.remove_robot(2),
            Err(LabError::NoSuchRobot(2))
        ));
        let left = gone.files().unwrap();
        assert!(left.iter().all(|f| !f.path.contains("agent-2")));
        let router = &left
            .iter()
            .find(|f| f.path == "router.json5")
            .unwrap()
            .contents;
        assert!(
            !router.contains("agent-2") && !router.contains("robot/2/"),
            "{router}"
        );
        assert!(router.contains("agent-1") && router.contains("robot/1/"));
        let after = back.files().unwrap();
        let get = |p: &str| after.iter().find(|f| f.path == p).map(|f| &f.contents);
        assert!(get("clients/agent-5.json5").is_some());
        // The CA and the other nodes' credentials are kept.
        assert_eq!(get("ca/ca.pem"), map.get("ca/ca.pem"));
        assert_eq!(get("keys/agent-1.key"), map.get("keys/agent-1.key"));
        assert!(get("router.json5")
            .unwrap()
            .contains("lab1/robot/5/cmd_vel"));
        // Configurations are JSON (a subset of JSON5) after the comment lines.
        let cfg = get("clients/agent-5.json5").unwrap();
        let body: String = cfg.lines().filter(|l| !l.starts_with("//")).collect();
        let v: Value = serde_json::from_str(&body).unwrap();
        assert_eq!(v["connect"]["endpoints"][0], "tls/192.168.1.10:7447");
        // The router cuts a client that stops reading after 500 ms (Zenoh
        // itself reads the file in tests/tests/lab.rs).
        let router = get("router.json5").unwrap();
        let body: String = router.lines().filter(|l| !l.starts_with("//")).collect();
        let v: Value = serde_json::from_str(&body).unwrap();
        assert_eq!(
            v["transport"]["link"]["tx"]["queue"]["congestion_control"]["block"]
                ["wait_before_close"],
            500_000
        );
    }
}
