//! ROS 2 on Zenoh, for robots that run ROS 2 (a TurtleBot, any
//! `diff_drive_controller`) with no ROS install on the agent's machine: the
//! key a ROS topic has on Zenoh through `zenoh-bridge-ros2dds` and through
//! `rmw_zenoh`, the serialized `geometry_msgs/msg/Twist` and `TwistStamped`
//! (the 4-byte encapsulation header `00 01 00 00`, then little-endian CDR,
//! XCDR1, alignment counted from the body), and the attachment `rmw_zenoh`
//! requires on every sample. Pure: no Zenoh. Facts and sources:
//! `docs/ROS2.md`.
//!
//! - Bridge key: the ROS topic without its leading `/`, under the bridge's
//!   namespace (`--namespace /lab` maps `/robot1/cmd_vel` to
//!   `lab/robot1/cmd_vel`). The bridge copies payloads into DDS unchanged,
//!   so this project's own 54-byte commands must never go there: the ROS
//!   keys are built only here, apart from [`crate::Keys`].
//! - `rmw_zenoh` key: `<domain>/<topic without slashes>/<mangled type>/<type
//!   hash>`, e.g. `0/robot1/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_9c45…`.
//! - `rmw_zenoh` attachment (rmw_zenoh_cpp 0.2.4 and later: Jazzy from
//!   0.2.4, Kilted, Rolling): the sequence number as i64 LE (from 1), the
//!   source time as i64 LE nanoseconds since the UNIX epoch, the GID length
//!   `0x10`, the 16-byte publisher GID: 33 bytes.
//! - Back from the robot: its `nav_msgs/msg/Odometry` ([`decode_odometry`]),
//!   on the bridge's key of its topic, or on `rmw_zenoh`'s with any type
//!   hash ([`rmw_zenoh_odometry_key`]).

use thiserror::Error;

/// The encapsulation header of little-endian CDR (`CDR_LE`).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// `geometry_msgs/msg/Twist` as DDS names it.
pub const TWIST_TYPE: &str = "geometry_msgs::msg::dds_::Twist_";
/// Its type hash (REP-2016), as `ros2 topic info -v` prints it.
pub const TWIST_HASH: &str =
    "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a";
/// `geometry_msgs/msg/TwistStamped` as DDS names it.
pub const TWIST_STAMPED_TYPE: &str = "geometry_msgs::msg::dds_::TwistStamped_";
/// Its type hash.
pub const TWIST_STAMPED_HASH: &str =
    "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64";
/// Length of a serialized Twist.
pub const TWIST_LEN: usize = 52;
/// Length of the rmw_zenoh attachment.
pub const ATTACHMENT_LEN: usize = 33;

/// Why a ROS name or a serialized message cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum Ros2Error {
    /// A topic or namespace that is not a ROS name.
    #[error("{what} {name:?}: {problem}")]
    Name {
        /// `topic` or `namespace`.
        what: &'static str,
        /// What was given.
        name: String,
        /// What is wrong and how to fix it.
        problem: &'static str,
    },
    /// Bytes that are not the message.
    #[error("{message}: {problem}")]
    Cdr {
        /// The message type.
        message: &'static str,
        /// What is wrong.
        problem: String,
    },
}

/// `geometry_msgs/msg/Twist`: linear and angular velocity, `x` forwards,
/// `z` up (REP-103), m/s and rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// `linear.{x, y, z}`.
    pub linear: [f64; 3],
    /// `angular.{x, y, z}`.
    pub angular: [f64; 3],
}

impl Twist {
    /// A ground robot's command: `linear.x = v`, `angular.z = omega`.
    pub fn planar(linear_mps: f64, angular_radps: f64) -> Self {
        Self {
            linear: [linear_mps, 0.0, 0.0],
            angular: [0.0, 0.0, angular_radps],
        }
    }
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, below 1e9.
    pub nanosec: u32,
}

impl Time {
    /// From nanoseconds since the UNIX epoch.
    pub fn from_unix_ns(ns: i64) -> Self {
        Self {
            sec: ns.div_euclid(1_000_000_000) as i32,
            nanosec: ns.rem_euclid(1_000_000_000) as u32,
        }
    }
}

fn check_name(what: &'static str, name: &str) -> Result<(), Ros2Error> {
    let err = |problem| Ros2Error::Name {
        what,
        name: name.to_string(),
        problem,
    };
    if !name.starts_with('/') {
        return Err(err("a ROS name here starts with '/', e.g. /robot1/cmd_vel"));
    }
    if name.len() > 1 && name.ends_with('/') {
        return Err(err("remove the trailing '/'"));
    }
    if name.contains("//") {
        return Err(err("empty segment ('//')"));
    }
    let ok = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '/';
    if !name.chars().all(ok) {
        return Err(err("only letters, digits, '_' and '/' are allowed"));
    }
    if name[1..]
        .split('/')
        .filter(|s| !s.is_empty())
        .any(|s| s.starts_with(|c: char| c.is_ascii_digit()))
    {
        return Err(err("a segment may not start with a digit"));
    }
    Ok(())
}

/// The key of ROS topic `topic` (e.g. `/robot1/cmd_vel`) through a
/// `zenoh-bridge-ros2dds` started with `--namespace namespace` (`/` when
/// none).
pub fn bridge_key(namespace: &str, topic: &str) -> Result<String, Ros2Error> {
    check_name("namespace", namespace)?;
    check_name("topic", topic)?;
    if topic == "/" {
        return Err(Ros2Error::Name {
            what: "topic",
            name: topic.into(),
            problem: "give the topic, e.g. /robot1/cmd_vel",
        });
    }
    Ok(if namespace == "/" {
        topic[1..].to_string()
    } else {
        format!("{}/{}", &namespace[1..], &topic[1..])
    })
}

/// The key `rmw_zenoh` publishes ROS topic `topic` on, in domain `domain`,
/// as a Twist or a TwistStamped.
pub fn rmw_zenoh_key(domain: u32, topic: &str, stamped: bool) -> Result<String, Ros2Error> {
    check_name("topic", topic)?;
    let (ty, hash) = if stamped {
        (TWIST_STAMPED_TYPE, TWIST_STAMPED_HASH)
    } else {
        (TWIST_TYPE, TWIST_HASH)
    };
    Ok(format!("{domain}/{}/{ty}/{hash}", topic.trim_matches('/')))
}

/// A little-endian CDR writer; alignment counts from the body (after the
/// encapsulation header).
struct Writer(Vec<u8>);

impl Writer {
    fn new(capacity: usize) -> Self {
        let mut v = Vec::with_capacity(capacity);
        v.extend_from_slice(&CDR_LE_HEADER);
        Self(v)
    }
    fn align(&mut self, n: usize) {
        while !(self.0.len() - CDR_LE_HEADER.len()).is_multiple_of(n) {
            self.0.push(0);
        }
    }
    fn f64(&mut self, x: f64) {
        self.align(8);
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn u32(&mut self, x: u32) {
        self.align(4);
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn i32(&mut self, x: i32) {
        self.align(4);
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        // The length counts the terminating NUL.
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
    }
    fn twist(&mut self, t: &Twist) {
        for x in t.linear.iter().chain(&t.angular) {
            self.f64(*x);
        }
    }
}

/// A serialized `geometry_msgs/msg/Twist` (52 bytes).
pub fn encode_twist(t: &Twist) -> Vec<u8> {
    let mut w = Writer::new(TWIST_LEN);
    w.twist(t);
    w.0
}

/// A serialized `geometry_msgs/msg/TwistStamped` (68 bytes with an empty
/// frame id).
pub fn encode_twist_stamped(stamp: Time, frame_id: &str, t: &Twist) -> Vec<u8> {
    let mut w = Writer::new(68 + frame_id.len());
    w.i32(stamp.sec);
    w.u32(stamp.nanosec);
    w.string(frame_id);
    w.twist(t);
    w.0
}

/// A little-endian CDR reader.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
    message: &'static str,
}

impl<'a> Reader<'a> {
    fn new(bytes: &'a [u8], message: &'static str) -> Result<Self, Ros2Error> {
        let r = Self {
            bytes,
            at: CDR_LE_HEADER.len(),
            message,
        };
        if bytes.len() < 4 || bytes[..4] != CDR_LE_HEADER {
            return Err(r.error(format!(
                "not little-endian CDR (header {:02x?}, want 00 01 00 00)",
                &bytes[..bytes.len().min(4)]
            )));
        }
        Ok(r)
    }
    fn error(&self, problem: String) -> Ros2Error {
        Ros2Error::Cdr {
            message: self.message,
            problem,
        }
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], Ros2Error> {
        while !(self.at - CDR_LE_HEADER.len()).is_multiple_of(n.min(8)) {
            self.at += 1;
        }
        let end = self.at + n;
        let s = self.bytes.get(self.at..end).ok_or_else(|| {
            self.error(format!(
                "{} bytes, truncated at byte {}",
                self.bytes.len(),
                self.at
            ))
        })?;
        self.at = end;
        Ok(s)
    }
    fn f64(&mut self) -> Result<f64, Ros2Error> {
        Ok(f64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    fn u32(&mut self) -> Result<u32, Ros2Error> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }
    fn twist(&mut self) -> Result<Twist, Ros2Error> {
        let mut t = Twist::default();
        for x in t.linear.iter_mut().chain(t.angular.iter_mut()) {
            *x = self.f64()?;
        }
        Ok(t)
    }
    fn end(&self) -> Result<(), Ros2Error> {
        if self.at == self.bytes.len() {
            Ok(())
        } else {
            Err(self.error(format!(
                "{} bytes left over after the message",
                self.bytes.len() - self.at
            )))
        }
    }
}

/// Parses a serialized Twist.
pub fn decode_twist(bytes: &[u8]) -> Result<Twist, Ros2Error> {
    let mut r = Reader::new(bytes, "geometry_msgs/msg/Twist")?;
    let t = r.twist()?;
    r.end()?;
    Ok(t)
}

/// Parses a serialized TwistStamped: its stamp, frame id and twist.
pub fn decode_twist_stamped(bytes: &[u8]) -> Result<(Time, String, Twist), Ros2Error> {
    let mut r = Reader::new(bytes, "geometry_msgs/msg/TwistStamped")?;
    let sec = r.u32()? as i32;
    let nanosec = r.u32()?;
    let frame_id = r.string("frame_id")?;
    let t = r.twist()?;
    r.end()?;
    Ok((Time { sec, nanosec }, frame_id, t))
}

impl<'a> Reader<'a> {
    fn take_bytes(&mut self, n: usize) -> Result<&'a [u8], Ros2Error> {
        let end = self.at + n;
        let s = self
            .bytes
            .get(self.at..end)
            .ok_or_else(|| self.error(format!("string of {n} bytes runs past the end")))?;
        self.at = end;
        Ok(s)
    }
}

/// `nav_msgs/msg/Odometry` as DDS names it.
pub const ODOMETRY_TYPE: &str = "nav_msgs::msg::dds_::Odometry_";

/// `nav_msgs/msg/Odometry`, without its covariances: the robot's pose in
/// `frame_id` (its odometry frame) and its body velocity in
/// `child_frame_id` (its base).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Odometry {
    /// `header.stamp`.
    pub stamp: Time,
    /// `header.frame_id`, e.g. `odom`.
    pub frame_id: String,
    /// `child_frame_id`, e.g. `base_link`.
    pub child_frame_id: String,
    /// `pose.pose.position.{x, y, z}`, metres.
    pub position: [f64; 3],
    /// `pose.pose.orientation.{x, y, z, w}`.
    pub orientation: [f64; 4],
    /// `twist.twist`.
    pub twist: Twist,
}

impl Odometry {
    /// The heading about `z` (REP-103 yaw) of the orientation quaternion.
    pub fn yaw(&self) -> f64 {
        let [x, y, z, w] = self.orientation;
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
    }

    /// The stamp in seconds since the UNIX epoch.
    pub fn stamp_s(&self) -> f64 {
        self.stamp.sec as f64 + self.stamp.nanosec as f64 * 1e-9
    }
}

/// Parses a serialized Odometry: `Header` (stamp, frame id), the child
/// frame id, `PoseWithCovariance` (position, orientation, 36 covariances),
/// `TwistWithCovariance` (twist, 36 covariances).
pub fn decode_odometry(bytes: &[u8]) -> Result<Odometry, Ros2Error> {
    let mut r = Reader::new(bytes, "nav_msgs/msg/Odometry")?;
    let sec = r.u32()? as i32;
    let nanosec = r.u32()?;
    let frame_id = r.string("header.frame_id")?;
    let child_frame_id = r.string("child_frame_id")?;
    let mut position = [0.0; 3];
    for x in &mut position {
        *x = r.f64()?;
    }
    let mut orientation = [0.0; 4];
    for x in &mut orientation {
        *x = r.f64()?;
    }
    for _ in 0..36 {
        r.f64()?;
    }
    let twist = r.twist()?;
    for _ in 0..36 {
        r.f64()?;
    }
    r.end()?;
    let odometry = Odometry {
        stamp: Time { sec, nanosec },
        frame_id,
        child_frame_id,
        position,
        orientation,
        twist,
    };
    let numbers = position
        .iter()
        .chain(&orientation)
        .chain(&twist.linear)
        .chain(&twist.angular);
    if numbers.clone().any(|x| !x.is_finite()) {
        return Err(r.error("a pose or velocity that is not a finite number".into()));
    }
    Ok(odometry)
}

/// The key expression of `rmw_zenoh`'s Odometry samples on ROS topic
/// `topic` in domain `domain`, whatever its type hash (the last chunk,
/// `*`: the hash of `nav_msgs/msg/Odometry` differs between distributions).
pub fn rmw_zenoh_odometry_key(domain: u32, topic: &str) -> Result<String, Ros2Error> {
    check_name("topic", topic)?;
    Ok(format!(
        "{domain}/{}/{ODOMETRY_TYPE}/*",
        topic.trim_matches('/')
    ))
}

impl<'a> Reader<'a> {
    fn string(&mut self, what: &str) -> Result<String, Ros2Error> {
        let n = self.u32()? as usize;
        let raw = self.take_bytes(n)?;
        let Some((&0, text)) = raw.split_last() else {
            return Err(self.error(format!("{what} is not NUL-terminated")));
        };
        Ok(std::str::from_utf8(text)
            .map_err(|_| self.error(format!("{what} is not UTF-8")))?
            .to_string())
    }
}

/// rmw_zenoh's attachment: `[sequence i64 LE][time ns i64 LE][0x10][gid]`.
pub fn rmw_attachment(sequence: i64, source_time_ns: i64, gid: [u8; 16]) -> [u8; ATTACHMENT_LEN] {
    let mut a = [0u8; ATTACHMENT_LEN];
    a[..8].copy_from_slice(&sequence.to_le_bytes());
    a[8..16].copy_from_slice(&source_time_ns.to_le_bytes());
    a[16] = 16;
    a[17..].copy_from_slice(&gid);
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace()
            .map(|b| u8::from_str_radix(b, 16).expect("hex"))
            .collect()
    }

    #[test]
    fn twist_bytes_are_the_cdr_layout() {
        // linear.x = 0.5, angular.z = 0.3 (INTEROP.md 1c).
        let want = hex("00 01 00 00 \
             00 00 00 00 00 00 E0 3F  00 00 00 00 00 00 00 00  00 00 00 00 00 00 00 00 \
             00 00 00 00 00 00 00 00  00 00 00 00 00 00 00 00  33 33 33 33 33 33 D3 3F");
        let b = encode_twist(&Twist::planar(0.5, 0.3));
        assert_eq!(b.len(), TWIST_LEN);
        assert_eq!(b, want);
        assert_eq!(decode_twist(&b).unwrap(), Twist::planar(0.5, 0.3));
    }

    #[test]
    fn twist_stamped_bytes_are_the_cdr_layout() {
        // sec 7, nanosec 500, frame "" (length 1, NUL at 12, pad to 16).
        let want = hex("00 01 00 00 \
             07 00 00 00  F4 01 00 00  01 00 00 00  00 00 00 00 \
             00 00 00 00 00 00 E0 3F  00 00 00 00 00 00 00 00  00 00 00 00 00 00 00 00 \
             00 00 00 00 00 00 00 00  00 00 00 00 00 00 00 00  33 33 33 33 33 33 D3 3F");
        let stamp = Time {
            sec: 7,
            nanosec: 500,
        };
        let b = encode_twist_stamped(stamp, "", &Twist::planar(0.5, 0.3));
        assert_eq!(b.len(), 68);
        assert_eq!(b, want);
        // "base_link": length 10, the string ends at body byte 22, pad to 24.
        let b = encode_twist_stamped(stamp, "base_link", &Twist::planar(0.5, 0.3));
        assert_eq!(b.len(), 76);
        assert_eq!(&b[4 + 8..4 + 12], &[10, 0, 0, 0]);
        assert_eq!(&b[4 + 12..4 + 22], b"base_link\0");
        assert_eq!(&b[4 + 22..4 + 24], &[0, 0]);
        assert_eq!(
            decode_twist_stamped(&b).unwrap(),
            (stamp, "base_link".to_string(), Twist::planar(0.5, 0.3))
        );
    }

    /// An Odometry serialized by CycloneDDS's own Python binding
    /// (`cyclonedds` 11.0.1, XCDR1, the types of tests/python/ros2_robot.py):
    /// stamp 1766400000.25 s, frames `odom` and `robot1/base_link`,
    /// position (0.5, -0.25, 0), yaw 0.6 rad, twist v 0.03, omega -0.2;
    /// its runs of zero bytes written as counts.
    fn cyclonedds_odometry() -> Vec<u8> {
        let hex = |s: &str| {
            let digits: Vec<u8> = s.bytes().filter(|c| c.is_ascii_hexdigit()).collect();
            digits
                .chunks(2)
                .map(|d| u8::from_str_radix(std::str::from_utf8(d).unwrap(), 16).unwrap())
                .collect::<Vec<u8>>()
        };
        let mut b = hex(
            "000100000020496980b2e60e050000006f646f6d0000000011000000726f626f\
             74312f626173655f6c696e6b0000000000000000000000000000e03f00000000\
             0000d0bf",
        );
        b.extend([0; 24]);
        b.extend(hex("33baba95cde9d23fba092fd41d92ee3f"));
        b.extend([0; 288]);
        b.extend(hex("b81e85eb51b89e3f"));
        b.extend([0; 32]);
        b.extend(hex("9a9999999999c9bf"));
        b.extend([0; 288]);
        b
    }

    #[test]
    fn odometry_decodes_what_cyclonedds_serialized() {
        let b = cyclonedds_odometry();
        assert_eq!(b.len(), 732);
        let o = decode_odometry(&b).unwrap();
        assert_eq!(
            o.stamp,
            Time {
                sec: 1_766_400_000,
                nanosec: 250_000_000
            }
        );
        assert_eq!(o.frame_id, "odom");
        assert_eq!(o.child_frame_id, "robot1/base_link");
        assert_eq!(o.position, [0.5, -0.25, 0.0]);
        assert!((o.yaw() - 0.6).abs() < 1e-12, "{}", o.yaw());
        assert_eq!(o.twist, Twist::planar(0.03, -0.2));
        assert!((o.stamp_s() - 1_766_400_000.25).abs() < 1e-6);
        // Truncated, or a stray byte: refused with the reason.
        let e = decode_odometry(&b[..700]).unwrap_err().to_string();
        assert!(e.contains("Odometry") && e.contains("truncated"), "{e}");
        let mut long = b.clone();
        long.push(0);
        assert!(decode_odometry(&long)
            .unwrap_err()
            .to_string()
            .contains("left over"));
        // A NaN position.
        let mut nan = b.clone();
        nan[4 + 48..4 + 56].copy_from_slice(&f64::NAN.to_le_bytes());
        assert!(decode_odometry(&nan)
            .unwrap_err()
            .to_string()
            .contains("finite"));
        assert_eq!(
            rmw_zenoh_odometry_key(0, "/robot1/odom").unwrap(),
            "0/robot1/odom/nav_msgs::msg::dds_::Odometry_/*"
        );
    }

    #[test]
    fn bad_bytes_are_refused_with_the_reason() {
        let b = encode_twist(&Twist::planar(0.1, 0.0));
        assert!(decode_twist(&b[..40])
            .unwrap_err()
            .to_string()
            .contains("truncated"));
        let mut be = b.clone();
        be[1] = 0;
        assert!(decode_twist(&be)
            .unwrap_err()
            .to_string()
            .contains("little-endian"));
        let mut long = b.clone();
        long.push(0);
        assert!(decode_twist(&long)
            .unwrap_err()
            .to_string()
            .contains("left over"));
        let mut s = encode_twist_stamped(Time::default(), "", &Twist::default());
        s[4 + 8] = 200;
        assert!(decode_twist_stamped(&s).is_err());
    }

    #[test]
    fn keys_follow_the_bridge_and_rmw_zenoh() {
        assert_eq!(
            bridge_key("/", "/robot1/cmd_vel").unwrap(),
            "robot1/cmd_vel"
        );
        assert_eq!(
            bridge_key("/lab/ros", "/robot1/cmd_vel").unwrap(),
            "lab/ros/robot1/cmd_vel"
        );
        assert_eq!(
            rmw_zenoh_key(0, "/robot1/cmd_vel", false).unwrap(),
            "0/robot1/cmd_vel/geometry_msgs::msg::dds_::Twist_/\
             RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
        );
        assert!(rmw_zenoh_key(3, "/diff_drive_controller/cmd_vel", true)
            .unwrap()
            .starts_with("3/diff_drive_controller/cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/RIHS01_5f0f"));
        for bad in [
            "robot1/cmd_vel",
            "/robot1//cmd_vel",
            "/robot1/cmd vel",
            "/robot1/",
            "/1robot",
        ] {
            assert!(bridge_key("/", bad).is_err(), "{bad}");
        }
        assert!(bridge_key("lab", "/cmd_vel").is_err());
    }

    #[test]
    fn the_attachment_is_33_bytes_in_rmw_zenoh_order() {
        let gid = [0xAB; 16];
        let a = rmw_attachment(1, 1_700_000_000_123_456_789, gid);
        assert_eq!(a.len(), 33);
        assert_eq!(&a[..8], &[1, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!(&a[8..16], &1_700_000_000_123_456_789i64.to_le_bytes());
        assert_eq!(a[16], 0x10);
        assert_eq!(&a[17..], &gid);
    }

    #[test]
    fn time_from_unix_ns() {
        assert_eq!(
            Time::from_unix_ns(1_700_000_000_123_456_789),
            Time {
                sec: 1_700_000_000,
                nanosec: 123_456_789
            }
        );
    }
}
