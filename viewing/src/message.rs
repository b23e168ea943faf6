//! Any wire message of the system, decoded by its kind byte
//! ([`AnyMessage`]), with its JSON and the JSON Schema of its type: what
//! the recorder writes, the live view draws and `rendezvous echo` prints.

use protocol::{
    decode, Actuation, CameraImage, ControllerStatus, DecodeError, EmergencyStop, ImagePoints,
    NodeStatus, TargetImage, UnitMotion, UnitStatus, VelocityCommand, WorldState,
};
use serde_json::Value;

/// The JSON Schema of a message type, by name.
pub fn schema(name: &str) -> Option<Value> {
    let s = match name {
        "ImagePoints" => schemars::schema_for!(ImagePoints),
        "VelocityCommand" => schemars::schema_for!(VelocityCommand),
        "Actuation" => schemars::schema_for!(Actuation),
        "WorldState" => schemars::schema_for!(WorldState),
        "TargetImage" => schemars::schema_for!(TargetImage),
        "ControllerStatus" => schemars::schema_for!(ControllerStatus),
        "NodeStatus" => schemars::schema_for!(NodeStatus),
        "EmergencyStop" => schemars::schema_for!(EmergencyStop),
        "UnitMotion" => schemars::schema_for!(UnitMotion),
        "UnitStatus" => schemars::schema_for!(UnitStatus),
        _ => return None,
    };
    serde_json::to_value(s).ok()
}

/// Any wire message, decoded.
#[derive(Debug, Clone, PartialEq)]
pub enum AnyMessage {
    /// A camera's image points.
    Points(ImagePoints),
    /// A velocity command.
    Command(VelocityCommand),
    /// An agent's wheel speeds for the world.
    Actuation(Actuation),
    /// The simulated world's state.
    World(WorldState),
    /// The target image.
    Target(TargetImage),
    /// The controller's status.
    Status(ControllerStatus),
    /// A node's status.
    Node(NodeStatus),
    /// A camera's pixels.
    Image(CameraImage),
    /// The operator's emergency stop (or a latch's answer).
    Estop(EmergencyStop),
    /// A camera's control unit's motion vector for a robot.
    Motion(UnitMotion),
    /// A camera's control unit's view of a frame.
    Unit(UnitStatus),
}

impl AnyMessage {
    /// Decodes wire bytes of any message type (by its kind byte).
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        Ok(match bytes.get(1).copied().unwrap_or(0) {
            1 => Self::Points(decode(bytes)?),
            2 => Self::Command(decode(bytes)?),
            3 => Self::Actuation(decode(bytes)?),
            4 => Self::World(decode(bytes)?),
            5 => Self::Target(decode(bytes)?),
            6 => Self::Status(decode(bytes)?),
            8 => Self::Image(decode(bytes)?),
            9 => Self::Estop(decode(bytes)?),
            10 => Self::Motion(decode(bytes)?),
            11 => Self::Unit(decode(bytes)?),
            // 7, or any other kind: let the codec name the problem.
            _ => Self::Node(decode(bytes)?),
        })
    }

    /// The type's name.
    pub fn type_name(&self) -> &'static str {
        match self {
            Self::Points(_) => "ImagePoints",
            Self::Command(_) => "VelocityCommand",
            Self::Actuation(_) => "Actuation",
            Self::World(_) => "WorldState",
            Self::Target(_) => "TargetImage",
            Self::Status(_) => "ControllerStatus",
            Self::Node(_) => "NodeStatus",
            Self::Image(_) => "CameraImage",
            Self::Estop(_) => "EmergencyStop",
            Self::Motion(_) => "UnitMotion",
            Self::Unit(_) => "UnitStatus",
        }
    }

    /// The message as JSON.
    pub fn json(&self) -> Value {
        fn json<T: serde::Serialize>(m: &T) -> Value {
            serde_json::to_value(m).unwrap_or(Value::Null)
        }
        match self {
            Self::Points(m) => json(m),
            Self::Command(m) => json(m),
            Self::Actuation(m) => json(m),
            Self::World(m) => json(m),
            Self::Target(m) => json(m),
            Self::Status(m) => json(m),
            Self::Node(m) => json(m),
            Self::Estop(m) => json(m),
            Self::Motion(m) => json(m),
            Self::Unit(m) => json(m),
            // The pixels are left out: their size stands for them.
            Self::Image(m) => serde_json::json!({
                "camera_id": m.camera_id,
                "frame": m.frame,
                "capture_time_s": m.capture_time_s,
                "width": m.width,
                "height": m.height,
                "format": m.format,
                "bytes": m.data.len(),
            }),
        }
    }

    /// The message as JSON text ([`Self::json`]'s value, written straight
    /// from the message without building the value first; the same keys
    /// and numbers, in the fields' order).
    pub fn json_bytes(&self) -> serde_json::Result<Vec<u8>> {
        match self {
            Self::Points(m) => serde_json::to_vec(m),
            Self::Command(m) => serde_json::to_vec(m),
            Self::Actuation(m) => serde_json::to_vec(m),
            Self::World(m) => serde_json::to_vec(m),
            Self::Target(m) => serde_json::to_vec(m),
            Self::Status(m) => serde_json::to_vec(m),
            Self::Node(m) => serde_json::to_vec(m),
            Self::Estop(m) => serde_json::to_vec(m),
            Self::Motion(m) => serde_json::to_vec(m),
            Self::Unit(m) => serde_json::to_vec(m),
            Self::Image(_) => serde_json::to_vec(&self.json()),
        }
    }

    /// The message's own time (seconds), where it carries one.
    pub fn own_time_s(&self) -> Option<f64> {
        match self {
            Self::Points(m) => Some(m.capture_time_s),
            Self::Command(m) => Some(m.stamp_s),
            Self::World(m) => Some(m.time_s),
            Self::Status(m) => Some(m.capture_time_s),
            Self::Image(m) => Some(m.capture_time_s),
            Self::Estop(m) => Some(m.stamp_s),
            Self::Motion(m) => Some(m.stamp_s),
            Self::Unit(m) => Some(m.stamp_s),
            Self::Actuation(_) | Self::Target(_) | Self::Node(_) => None,
        }
    }
}

/// Decodes wire bytes of any message type: its type name, its JSON and its
/// own time (seconds) where it carries one.
pub fn decode_any(bytes: &[u8]) -> Result<(&'static str, Value, Option<f64>), DecodeError> {
    let m = AnyMessage::decode(bytes)?;
    Ok((m.type_name(), m.json(), m.own_time_s()))
}
