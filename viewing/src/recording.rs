//! Recordings: MCAP files of everything published under one namespace.
//!
//! Each key (relative to the namespace, e.g. `camera/cam0/points`) gets two
//! channels: the message as JSON (`message_encoding = "json"`) with the JSON
//! Schema of its type (`schema encoding = "jsonschema"`, named
//! `rendezvous.<Type>`), which Foxglove's panels read without our code; and
//! the exact wire bytes on `raw/<key>` (`message_encoding =
//! "rendezvous-postcard"`), which `rendezvous replay` republishes. Log time
//! is the reception time (UNIX nanoseconds); publish time is the message's
//! own time where it has one.
//!
//! Writes stream: the writer keeps one chunk in memory (`CHUNK_BYTES`) and
//! the recorder flushes it once a second, so a recording cut off by a crash
//! or SIGKILL is readable up to its last complete chunk ([`read`] stops
//! there and says so).

use std::collections::{BTreeMap, HashMap};
use std::io::{BufWriter, Seek, Write};

use anyhow::{Context, Result};
use serde_json::Value;

use crate::message::{schema, AnyMessage};

/// Chunk size: about a second of a 6-robot lockstep run.
pub const CHUNK_BYTES: u64 = 256 * 1024;
/// Encoding name of the raw channels.
pub const RAW_ENCODING: &str = "rendezvous-postcard";
/// Prefix of the raw channels' topics.
pub const RAW_PREFIX: &str = "raw/";

/// What a recorder has written.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecordCounts {
    /// Messages written (each on its JSON and its raw channel).
    pub messages: u64,
    /// Messages that did not decode: written on the raw channel only.
    pub invalid: u64,
    /// Foxglove messages written (scene, transforms, image, annotations,
    /// plots).
    pub foxglove: u64,
}

/// An MCAP file being written.
pub struct McapRecorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channels: HashMap<(String, &'static str), (u16, u16)>,
    raw_only: HashMap<String, u16>,
    schemas: HashMap<&'static str, u16>,
    foxglove: HashMap<String, u16>,
    schemas_by_name: HashMap<String, u16>,
    sequence: u32,
    counts: RecordCounts,
}

impl<W: Write + Seek> std::fmt::Debug for McapRecorder<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapRecorder")
            .field("counts", &self.counts)
            .finish_non_exhaustive()
    }
}

impl McapRecorder<BufWriter<std::fs::File>> {
    /// Creates the file.
    pub fn create(path: &std::path::Path) -> Result<Self> {
        let file = std::fs::File::create(path)
            .with_context(|| format!("create recording {}", path.display()))?;
        Self::new(BufWriter::new(file))
    }
}

impl<W: Write + Seek> McapRecorder<W> {
    /// A recorder writing to `w`.
    pub fn new(w: W) -> Result<Self> {
        let writer = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("rendezvous ", env!("CARGO_PKG_VERSION")))
            .compression(None)
            .chunk_size(Some(CHUNK_BYTES))
            .create(w)?;
        Ok(Self {
            writer,
            channels: HashMap::new(),
            raw_only: HashMap::new(),
            schemas: HashMap::new(),
            foxglove: HashMap::new(),
            schemas_by_name: HashMap::new(),
            sequence: 0,
            counts: RecordCounts::default(),
        })
    }

    fn raw_channel(&mut self, topic: &str) -> Result<u16> {
        if let Some(id) = self.raw_only.get(topic) {
            return Ok(*id);
        }
        let id = self.writer.add_channel(
            0,
            &format!("{RAW_PREFIX}{topic}"),
            RAW_ENCODING,
            &BTreeMap::new(),
        )?;
        self.raw_only.insert(topic.to_string(), id);
        Ok(id)
    }

    /// Records one message received on `topic` (relative key) at
    /// `log_time_ns`; returns it decoded, or `None` if it did not decode.
    pub fn record(
        &mut self,
        topic: &str,
        bytes: &[u8],
        log_time_ns: u64,
    ) -> Result<Option<AnyMessage>> {
        self.sequence = self.sequence.wrapping_add(1);
        let sequence = self.sequence;
        let header = move |channel_id, publish_time| mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: log_time_ns,
            publish_time,
        };
        match AnyMessage::decode(bytes) {
            // Pixels: the wire bytes only (and `/camera/image` in
            // Foxglove's format), no JSON copy.
            Ok(m @ AnyMessage::Image(_)) => {
                let raw_id = self.raw_channel(topic)?;
                self.writer
                    .write_to_known_channel(&header(raw_id, log_time_ns), bytes)?;
                self.counts.messages += 1;
                Ok(Some(m))
            }
            Ok(m) => {
                let (name, own_time) = (m.type_name(), m.own_time_s());
                let key = (topic.to_string(), name);
                let (json_id, raw_id) = match self.channels.get(&key) {
                    Some(ids) => *ids,
                    None => {
                        let schema_id = match self.schemas.get(name) {
                            Some(id) => *id,
                            None => {
                                let text =
                                    serde_json::to_vec(&schema(name).unwrap_or(Value::Null))?;
                                let id = self.writer.add_schema(
                                    &format!("rendezvous.{name}"),
                                    "jsonschema",
                                    &text,
                                )?;
                                self.schemas.insert(name, id);
                                id
                            }
                        };
                        let mut meta = BTreeMap::new();
                        meta.insert("type".to_string(), name.to_string());
                        let json_id = self.writer.add_channel(schema_id, topic, "json", &meta)?;
                        let raw_id = self.raw_channel(topic)?;
                        self.channels.insert(key, (json_id, raw_id));
                        (json_id, raw_id)
                    }
                };
                let publish = own_time
                    .filter(|t| *t > 1.0e9) // UNIX seconds, not simulated time
                    .map(|t| (t * 1e9) as u64)
                    .unwrap_or(log_time_ns);
                let text = m.json_bytes()?;
                self.writer
                    .write_to_known_channel(&header(json_id, publish), &text)?;
                self.writer
                    .write_to_known_channel(&header(raw_id, publish), bytes)?;
                self.counts.messages += 1;
                Ok(Some(m))
            }
            Err(_) => {
                let raw_id = self.raw_channel(topic)?;
                self.writer
                    .write_to_known_channel(&header(raw_id, log_time_ns), bytes)?;
                self.counts.invalid += 1;
                Ok(None)
            }
        }
    }

    /// Records one Foxglove message (see [`crate::visual`]) on its own
    /// channel, with the schema it names.
    pub fn record_foxglove(&mut self, m: &crate::visual::Output) -> Result<()> {
        let id = match self.foxglove.get(&m.topic) {
            Some(id) => *id,
            None => {
                let schema_id = match self.schemas_by_name.get(&m.schema.name) {
                    Some(id) => *id,
                    None => {
                        let id = self.writer.add_schema(
                            &m.schema.name,
                            &m.schema.encoding,
                            &m.schema.data,
                        )?;
                        self.schemas_by_name.insert(m.schema.name.clone(), id);
                        id
                    }
                };
                let id =
                    self.writer
                        .add_channel(schema_id, &m.topic, &m.encoding, &BTreeMap::new())?;
                self.foxglove.insert(m.topic.clone(), id);
                id
            }
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: id,
                sequence: self.sequence,
                log_time: m.log_time_ns,
                publish_time: m.log_time_ns,
            },
            &m.data,
        )?;
        self.counts.foxglove += 1;
        Ok(())
    }

    /// Closes the current chunk and flushes it to the file.
    pub fn flush(&mut self) -> Result<()> {
        self.writer.flush()?;
        Ok(())
    }

    /// Writes the summary and the footer.
    pub fn finish(mut self) -> Result<RecordCounts> {
        self.writer.finish()?;
        Ok(self.counts)
    }
}

/// One recorded message.
#[derive(Debug, Clone, PartialEq)]
pub struct Recorded {
    /// Topic (relative key, `raw/` prefix on raw channels).
    pub topic: String,
    /// `json` or [`RAW_ENCODING`].
    pub encoding: String,
    /// Schema name (`rendezvous.<Type>`) of JSON channels.
    pub schema: Option<String>,
    /// Reception time, UNIX nanoseconds.
    pub log_time_ns: u64,
    /// The bytes.
    pub data: Vec<u8>,
}

/// A recording read back: its messages in file order, and why reading
/// stopped early if it did (a file cut off mid-chunk).
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// Messages.
    pub messages: Vec<Recorded>,
    /// The error that ended reading before the footer, if any.
    pub truncated: Option<String>,
    /// Schemas by name (JSON).
    pub schemas: BTreeMap<String, Value>,
}

impl Recording {
    /// The raw (wire) messages of keys under `prefix` (relative), in order.
    pub fn raw<'a>(&'a self, prefix: &'a str) -> impl Iterator<Item = (&'a str, &'a Recorded)> {
        self.messages.iter().filter_map(move |m| {
            let key = m.topic.strip_prefix(RAW_PREFIX)?;
            (m.encoding == RAW_ENCODING && key.starts_with(prefix)).then_some((key, m))
        })
    }

    /// Decoded messages of one type from the raw channels.
    pub fn decoded<M: protocol::Message>(&self, prefix: &str) -> Vec<(String, u64, M)> {
        self.raw(prefix)
            .filter_map(|(k, m)| {
                protocol::decode::<M>(&m.data)
                    .ok()
                    .map(|x| (k.to_string(), m.log_time_ns, x))
            })
            .collect()
    }
}

/// Reads a recording, complete or cut off: messages up to the last
/// complete chunk are returned, and `truncated` tells where it stopped.
pub fn read(bytes: &[u8]) -> Result<Recording> {
    let mut out = Recording::default();
    let stream = mcap::MessageStream::new_with_options(
        bytes,
        enumset::enum_set!(mcap::read::Options::IgnoreEndMagic),
    )
    .context("not an MCAP file")?;
    for m in stream {
        match m {
            Ok(m) => {
                let schema = m.channel.schema.as_ref().map(|s| {
                    if !out.schemas.contains_key(&s.name) {
                        if let Ok(v) = serde_json::from_slice(&s.data) {
                            out.schemas.insert(s.name.clone(), v);
                        }
                    }
                    s.name.clone()
                });
                out.messages.push(Recorded {
                    topic: m.channel.topic.clone(),
                    encoding: m.channel.message_encoding.clone(),
                    schema,
                    log_time_ns: m.log_time,
                    data: m.data.into_owned(),
                });
            }
            Err(e) => {
                out.truncated = Some(e.to_string());
                break;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{encode, Counters, NodeStatus};

    fn status(n: u64) -> NodeStatus {
        NodeStatus {
            role: protocol::Role::Camera,
            id: "cam0".into(),
            counters: Counters {
                sent: n,
                ..Counters::default()
            },
            detail: protocol::NodeDetail::Camera(protocol::CameraDetail {
                frames_detected: n,
                ..Default::default()
            }),
            problem: None,
            final_report: false,
        }
    }

    #[test]
    fn the_json_text_is_the_json_value() {
        let command = protocol::VelocityCommand {
            robot_id: 3,
            sequence: 7,
            frame: 5,
            stamp_s: 1.25,
            valid_for_s: 0.25,
            linear_mps: -0.012_345_678_9,
            angular_radps: 0.1,
        };
        for bytes in [encode(&status(42)), encode(&command)] {
            let m = AnyMessage::decode(&bytes).unwrap();
            let text: Value = serde_json::from_slice(&m.json_bytes().unwrap()).unwrap();
            assert_eq!(text, m.json());
        }
    }

    #[test]
    fn round_trip_and_truncation() {
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut rec = McapRecorder::new(&mut buf).unwrap();
        for n in 0..2000u64 {
            rec.record("node/camera/cam0/status", &encode(&status(n)), 1_000 + n)
                .unwrap();
            if n == 999 {
                rec.flush().unwrap();
            }
        }
        rec.record("junk", &[1, 99, 0], 5).unwrap();
        let counts = rec.finish().unwrap();
        assert_eq!(
            counts,
            RecordCounts {
                messages: 2000,
                invalid: 1,
                foxglove: 0,
            }
        );
        let bytes = buf.into_inner();
        let all = read(&bytes).unwrap();
        assert!(all.truncated.is_none());
        let back: Vec<(String, u64, NodeStatus)> = all.decoded("node/");
        assert_eq!(back.len(), 2000);
        assert_eq!(back[1234].2, status(1234));
        assert_eq!(back[1234].1, 1_000 + 1234);
        // The JSON channel holds the same message.
        let json: Vec<&Recorded> = all
            .messages
            .iter()
            .filter(|m| m.encoding == "json")
            .collect();
        assert_eq!(json.len(), 2000);
        let v: Value = serde_json::from_slice(&json[7].data).unwrap();
        assert_eq!(v["counters"]["sent"], 7);
        assert_eq!(json[7].schema.as_deref(), Some("rendezvous.NodeStatus"));
        assert_eq!(all.raw("junk").count(), 1);
        // Cut in the middle of the second chunk: the first 1000 survive.
        let cut = read(&bytes[..bytes.len() * 3 / 4]).unwrap();
        assert!(cut.truncated.is_some());
        let n = cut.decoded::<NodeStatus>("node/").len();
        assert!((1000..2000).contains(&n), "{n}");
    }
}
