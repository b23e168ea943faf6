//! `rendezvous record` and `rendezvous replay`: the Zenoh side of
//! recordings (the file side is [`crate::recording`]).
//!
//! The recorder ([`LiveRecording`]) subscribes to everything under the
//! namespace with a callback that only copies each sample into a channel;
//! a writer thread takes what has arrived every 5 ms, writes it, draws the
//! Foxglove channels, and flushes a chunk every second. It declares
//! `alive/operator/recorder` once subscribed (the launcher starts the nodes
//! after it), and `rendezvous record` finishes the file on SIGINT, SIGTERM,
//! `--duration-s` or a closed standard input. `rendezvous up` runs it on
//! its embedded router's own session. Replay republishes the raw wire bytes of the
//! chosen keys with their recorded spacing (or as fast as possible).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use protocol::transport::{shutdown_requested, ConnectArgs, Delivery, ZenohContext};
use protocol::{Keys, Role};

use viewing::recording::{read, McapRecorder, RecordCounts, Recording};
use viewing::visual::{Counts as VisualCounts, Visualizer};

/// `rendezvous record`.
#[derive(Debug, Clone, clap::Args)]
pub struct RecordOptions {
    /// The MCAP file to write.
    #[arg(long, default_value = "run.mcap")]
    pub out: PathBuf,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Exit when standard input closes (the launcher died).
    #[arg(long)]
    pub exit_with_parent: bool,
    #[command(flatten)]
    pub view: ViewArgs,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Drawn camera images per second, unless told otherwise.
pub const DEFAULT_IMAGE_HZ: f64 = 5.0;

/// What the Foxglove channels draw (recorder and live view).
#[derive(Debug, Clone, clap::Args)]
pub struct ViewArgs {
    /// Leave out the Foxglove channels (scene, transforms, image,
    /// annotations, plots).
    #[arg(long)]
    pub no_foxglove: bool,
    /// Drawn camera images per second at most; 0 for none.
    #[arg(long, default_value_t = DEFAULT_IMAGE_HZ)]
    pub image_hz: f64,
    /// The robots' radius in the floor scene, metres.
    #[arg(long, default_value_t = 0.0625)]
    pub robot_radius_m: f64,
}

impl ViewArgs {
    /// The visualizer's options; refuses a negative or non-finite rate.
    pub fn options(&self) -> Result<viewing::visual::Options> {
        anyhow::ensure!(
            self.image_hz.is_finite() && self.image_hz >= 0.0,
            "--image-hz must be 0 or more (0: no images)"
        );
        anyhow::ensure!(
            self.robot_radius_m.is_finite() && self.robot_radius_m > 0.0,
            "--robot-radius-m must be positive"
        );
        Ok(viewing::visual::Options {
            image_hz: self.image_hz,
            robot_radius_m: self.robot_radius_m,
            ..viewing::visual::Options::default()
        })
    }
}

/// `rendezvous replay`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayOptions {
    /// The recording.
    pub recording: PathBuf,
    /// Only these roles' topics: camera, world, controller (its status and
    /// the robots' commands), robot (the robots' actuation), node, target.
    /// Without it, every role's but the commands and the target.
    #[arg(long, value_delimiter = ',')]
    pub only: Option<Vec<String>>,
    /// With the robots' commands and the target too (they move robots).
    #[arg(long)]
    pub commands: bool,
    /// Replay even where agents are alive (a replay into a live system
    /// drives its robots: the recorded camera drives its controller, the
    /// recorded commands its agents).
    #[arg(long)]
    pub into_live_agents: bool,
    /// As fast as possible instead of with the recorded timing.
    #[arg(long)]
    pub fast: bool,
    /// Playback speed: recorded seconds per wall second (0.5: half speed).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Wait this long for subscribers before the first message, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub wait_readers_s: f64,
    /// Exit when standard input closes (the launcher died).
    #[arg(long)]
    pub exit_with_parent: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// The wall clock, UNIX nanoseconds (a shell's reception time).
pub(crate) fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// What the subscriber's callback hands the writer thread.
enum ToWriter {
    Message(String, Vec<u8>, u64),
    /// The recording is over: finish the file.
    End,
}

/// Messages waiting for the writer above which it stops drawing images.
const PRESSURE_BACKLOG: usize = 256;

/// Wire bytes waiting for the writer above which a message is dropped
/// (and counted) rather than held: a writer that falls far behind never
/// takes the machine's memory.
const BACKLOG_LIMIT_BYTES: usize = 256 << 20;

/// What the callback and the writer share: messages and bytes waiting,
/// messages dropped at [`BACKLOG_LIMIT_BYTES`].
#[derive(Debug, Default)]
struct Backlog {
    messages: std::sync::atomic::AtomicUsize,
    bytes: std::sync::atomic::AtomicUsize,
    dropped: std::sync::atomic::AtomicU64,
}

/// How long the writer sleeps between taking what has arrived: the
/// receive path never wakes it (a send to a receiver that is not waiting
/// is a push, no system call), so a message costs the receiving thread
/// one copy and one push.
const BATCH_PERIOD: Duration = Duration::from_millis(5);

/// How often the writer closes a chunk (what a crash can lose).
const FLUSH_PERIOD: Duration = Duration::from_secs(1);

/// Wire bytes held for drawing at the end, at most (above it the writer
/// draws the held messages and draws live from then on).
const DEFER_LIMIT_BYTES: usize = 64 << 20;

/// When the writer draws the Foxglove channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Drawing {
    /// As the messages arrive (a live recording, `rendezvous record`).
    Live,
    /// After the run, from the messages as received (a lockstep run, whose
    /// cycle waits on every wake-up: drawing beside it cost fig6 about a
    /// fifth of its cycles even at idle priority); the same channels, and
    /// no image dropped under pressure.
    AtTheEnd,
}

/// Messages held for drawing at the end: each one's wire bytes and
/// reception time, and their bytes in all.
type Held = (Vec<(Vec<u8>, u64)>, usize);

/// The Foxglove side of the writer: the visualizer and, when drawing at
/// the end, the messages held for it.
struct Draw {
    view: Visualizer,
    held: Option<Held>,
}

impl Draw {
    /// Draws one decoded message into `recorder`.
    fn draw(
        view: &mut Visualizer,
        recorder: &mut McapRecorder<std::io::BufWriter<std::fs::File>>,
        m: &viewing::message::AnyMessage,
        t: u64,
        pressure: bool,
    ) -> Result<()> {
        for out in view.on_message(m, t, pressure) {
            recorder.record_foxglove(&out)?;
        }
        Ok(())
    }

    /// Draws every held message, in the order received.
    fn draw_held(
        &mut self,
        recorder: &mut McapRecorder<std::io::BufWriter<std::fs::File>>,
    ) -> Result<()> {
        let Some((held, _)) = self.held.take() else {
            return Ok(());
        };
        for (bytes, t) in held {
            if let Ok(m) = viewing::message::AnyMessage::decode(&bytes) {
                Self::draw(&mut self.view, recorder, &m, t, false)?;
            }
        }
        Ok(())
    }

    /// One recorded message (its wire bytes and decoding).
    fn on(
        &mut self,
        recorder: &mut McapRecorder<std::io::BufWriter<std::fs::File>>,
        (bytes, m): (Vec<u8>, &viewing::message::AnyMessage),
        t: u64,
        pressure: bool,
    ) -> Result<()> {
        match &mut self.held {
            Some((held, size)) if *size + bytes.len() <= DEFER_LIMIT_BYTES => {
                *size += bytes.len();
                held.push((bytes, t));
                Ok(())
            }
            Some(_) => {
                self.draw_held(recorder)?;
                Self::draw(&mut self.view, recorder, m, t, pressure)
            }
            None => Self::draw(&mut self.view, recorder, m, t, pressure),
        }
    }
}

/// The writer thread: owns the file, so that no write or flush runs on a
/// receiving thread, and draws the Foxglove channels (so that an image
/// never holds up reception); takes what has arrived every
/// [`BATCH_PERIOD`] and returns the counts at [`ToWriter::End`].
fn writer(
    mut recorder: McapRecorder<std::io::BufWriter<std::fs::File>>,
    view: Option<(Visualizer, Drawing)>,
    rx: std::sync::mpsc::Receiver<ToWriter>,
    backlog: std::sync::Arc<Backlog>,
) -> Result<(RecordCounts, Option<VisualCounts>)> {
    use std::sync::atomic::Ordering;
    use std::sync::mpsc::TryRecvError;
    background_priority();
    let mut draw = view.map(|(view, when)| Draw {
        view,
        held: (when == Drawing::AtTheEnd).then(|| (Vec::new(), 0)),
    });
    let mut flushed = std::time::Instant::now();
    'taking: loop {
        loop {
            match rx.try_recv() {
                Ok(ToWriter::Message(topic, bytes, t)) => {
                    let waiting = backlog.messages.fetch_sub(1, Ordering::Relaxed);
                    backlog.bytes.fetch_sub(bytes.len(), Ordering::Relaxed);
                    let decoded = recorder.record(&topic, &bytes, t)?;
                    if let (Some(draw), Some(m)) = (&mut draw, decoded) {
                        draw.on(&mut recorder, (bytes, &m), t, waiting > PRESSURE_BACKLOG)?;
                    }
                }
                Ok(ToWriter::End) | Err(TryRecvError::Disconnected) => break 'taking,
                Err(TryRecvError::Empty) => break,
            }
        }
        if flushed.elapsed() >= FLUSH_PERIOD {
            recorder.flush()?;
            flushed = std::time::Instant::now();
        }
        std::thread::sleep(BATCH_PERIOD);
    }
    if let Some(draw) = &mut draw {
        draw.draw_held(&mut recorder)?;
    }
    Ok((recorder.finish()?, draw.map(|d| d.view.counts())))
}

/// Puts the calling thread in Linux's `SCHED_IDLE` class: it runs on
/// what the run's own threads leave of the CPU and never preempts them (a
/// lockstep run leaves most of it: its cycle waits on wake-ups, not on
/// work). Where the class is refused the thread keeps its priority.
fn background_priority() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: sched_setscheduler reads `param` (a valid, initialised
    // struct) and changes only the calling thread (pid 0).
    #[allow(unsafe_code)]
    let refused = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } != 0;
    if refused {
        tracing::debug!("the writer thread keeps its priority (SCHED_IDLE refused)");
    }
}

/// A recording under way on a session: every sample under the namespace,
/// handed by the subscriber's callback (on the thread that received it)
/// to the writer thread. The launcher runs one on its embedded router's
/// own session, where a message reaches it without crossing a socket;
/// `rendezvous record` runs one as a client.
pub(crate) struct LiveRecording {
    sub: zenoh::pubsub::Subscriber<()>,
    tx: std::sync::mpsc::Sender<ToWriter>,
    thread: std::thread::JoinHandle<Result<(RecordCounts, Option<VisualCounts>)>>,
    token: zenoh::liveliness::LivelinessToken,
    backlog: std::sync::Arc<Backlog>,
    out: PathBuf,
}

impl LiveRecording {
    /// Creates `out`, subscribes, and declares `alive/operator/recorder`.
    pub async fn start(
        session: &zenoh::Session,
        keys: &Keys,
        out: &std::path::Path,
        view: Option<(Visualizer, Drawing)>,
    ) -> Result<Self> {
        let recorder = McapRecorder::create(out)?;
        let (tx, rx) = std::sync::mpsc::channel();
        let backlog = std::sync::Arc::new(Backlog::default());
        let waiting = backlog.clone();
        let thread = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || writer(recorder, view, rx, waiting))?;
        let prefix = format!("{}/", keys.namespace());
        let to_writer = tx.clone();
        let queue = backlog.clone();
        let sub = session
            .declare_subscriber(keys.everything())
            .callback(move |s: zenoh::sample::Sample| {
                use std::sync::atomic::Ordering::Relaxed;
                let t = now_ns();
                let len = s.payload().len();
                if queue.bytes.fetch_add(len, Relaxed) + len > BACKLOG_LIMIT_BYTES {
                    queue.bytes.fetch_sub(len, Relaxed);
                    queue.dropped.fetch_add(1, Relaxed);
                    return;
                }
                let key = s.key_expr().as_str();
                let topic = key.strip_prefix(&prefix).unwrap_or(key).to_string();
                queue.messages.fetch_add(1, Relaxed);
                // A closed channel means the writer failed; its error is
                // reported when the recording finishes.
                let _ = to_writer.send(ToWriter::Message(
                    topic,
                    s.payload().to_bytes().into_owned(),
                    t,
                ));
            })
            .await
            .zenoh_context("subscribe")?;
        let token = session
            .liveliness()
            .declare_token(keys.alive(Role::Operator, "recorder"))
            .await
            .zenoh_context("liveliness")?;
        tracing::info!(file = %out.display(), "recording");
        Ok(Self {
            sub,
            tx,
            thread,
            token,
            backlog,
            out: out.to_path_buf(),
        })
    }

    /// Stops subscribing, lets the writer take what has arrived, finishes
    /// the file; what was written, as `rendezvous record` prints it.
    pub async fn finish(self) -> Result<String> {
        let _ = self.token.undeclare().await;
        let _ = self.sub.undeclare().await;
        let _ = self.tx.send(ToWriter::End);
        let thread = self.thread;
        let (counts, view) = tokio::task::spawn_blocking(move || thread.join())
            .await?
            .map_err(|_| anyhow!("the writer thread panicked"))??;
        let dropped = self
            .backlog
            .dropped
            .load(std::sync::atomic::Ordering::Relaxed);
        Ok(written(&self.out, (counts, dropped), view))
    }
}

/// What the recorder wrote, as lines.
fn written(
    out: &std::path::Path,
    (counts, dropped): (RecordCounts, u64),
    view: Option<VisualCounts>,
) -> String {
    let mut text = format!(
        "{}: {} messages, {} undecodable, {dropped} dropped behind the writer\n",
        out.display(),
        counts.messages,
        counts.invalid
    );
    if let Some(v) = view {
        text.push_str(&format!(
            "{}: {} Foxglove messages, {} images drawn, {} images dropped under pressure\n",
            out.display(),
            counts.foxglove,
            v.images,
            v.images_dropped
        ));
    }
    text
}

/// The recording's stop: told to, or after `duration_s`.
async fn stop_or_limit(exit_with_parent: bool, duration_s: Option<f64>) {
    let stop = shutdown_requested(exit_with_parent);
    let limit = async {
        match duration_s {
            Some(s) => tokio::time::sleep(Duration::from_secs_f64(s.max(0.0))).await,
            None => std::future::pending().await,
        }
    };
    tokio::select! {
        _ = stop => {}
        _ = limit => {}
    }
}

/// Runs the recorder until it is told to stop; prints what it wrote.
pub fn record(o: RecordOptions) -> Result<()> {
    let out = o.out.clone();
    let exit_with_parent = o.exit_with_parent;
    let duration = o.duration_s;
    let view = (!o.view.no_foxglove)
        .then(|| {
            o.view
                .options()
                .map(|v| (Visualizer::new(v), Drawing::Live))
        })
        .transpose()?;
    protocol::transport::run_node(&o.connect, |session, keys| async move {
        let recording = LiveRecording::start(&session, &keys, &out, view).await?;
        stop_or_limit(exit_with_parent, duration).await;
        eprint!("{}", recording.finish().await?);
        Ok(())
    })
}

/// The roles `--only` knows: the first chunk of a relative key, except
/// the robots' commands (`robot/<id>/cmd_vel`) and the control units'
/// motion vectors (`robot/<id>/motion/<cam>`), the controller's.
pub const REPLAY_ROLES: [&str; 6] = ["camera", "world", "controller", "robot", "node", "target"];

/// The role a relative key belongs to for `--only`.
fn replay_role(key: &str) -> &str {
    if drives_a_robot(key) {
        return "controller";
    }
    key.split('/').next().unwrap_or("")
}

/// `robot/<id>/cmd_vel` or `robot/<id>/motion/<cam>`.
fn drives_a_robot(key: &str) -> bool {
    let chunks: Vec<&str> = key.split('/').collect();
    matches!(
        chunks.as_slice(),
        ["robot", _, "cmd_vel"] | ["robot", _, "motion", _]
    )
}

/// Whether a relative key moves robots when republished: the commands,
/// the units' motion vectors and the target.
fn moves_robots(key: &str) -> bool {
    key == "target" || drives_a_robot(key)
}

/// The robots whose agents are alive in `keys`' namespace now (a
/// liveliness query, answered within a second).
async fn live_agents(session: &zenoh::Session, keys: &Keys) -> Result<Vec<String>> {
    let replies = session
        .liveliness()
        .get(keys.all_alive(protocol::Role::Agent))
        .timeout(Duration::from_secs(1))
        .await
        .zenoh_context("query live agents")?;
    let mut alive = Vec::new();
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            if let Some((_, id)) = keys.alive_of(sample.key_expr().as_str()) {
                alive.push(id.to_string());
            }
        }
    }
    alive.sort();
    alive.dedup();
    Ok(alive)
}

/// The recording's messages a replay sends: `--only`'s roles, or all
/// but the commands and the target (unless `--commands`); never the
/// emergency stop (a replayed resume would release the robots of a live
/// lab).
fn selected(o: &ReplayOptions, rec: &Recording) -> Result<Vec<(String, u64, Vec<u8>)>> {
    if let Some(only) = &o.only {
        for r in only {
            anyhow::ensure!(
                REPLAY_ROLES.contains(&r.as_str()),
                "--only: unknown role `{r}` ({})",
                REPLAY_ROLES.join(", ")
            );
        }
    }
    let wanted = |key: &str| {
        key.split('/').next() != Some("estop")
            && match &o.only {
                None => o.commands || !moves_robots(key),
                Some(only) => only.iter().any(|r| replay_role(key) == r.as_str()),
            }
    };
    let messages: Vec<(String, u64, Vec<u8>)> = rec
        .raw("")
        .filter(|(k, _)| wanted(k))
        .map(|(k, m)| (k.to_string(), m.log_time_ns, m.data.clone()))
        .collect();
    anyhow::ensure!(
        !messages.is_empty(),
        "nothing to replay (check --only; the commands and the target need --commands or --only controller,target)"
    );
    Ok(messages)
}

/// A publisher per key of `messages`, each waited for (at most `wait` in
/// all) to reach a reader.
async fn publishers_for(
    session: &zenoh::Session,
    keys: &Keys,
    messages: &[(String, u64, Vec<u8>)],
    wait: Duration,
) -> Result<std::collections::HashMap<String, zenoh::pubsub::Publisher<'static>>> {
    let mut publishers = std::collections::HashMap::new();
    for (k, _, _) in messages {
        if !publishers.contains_key(k) {
            let key = format!("{}/{k}", keys.namespace());
            let p = protocol::transport::data_publisher(session, key, Delivery::Every).await?;
            publishers.insert(k.clone(), p);
        }
    }
    let deadline = tokio::time::Instant::now() + wait;
    for p in publishers.values() {
        let left = deadline.saturating_duration_since(tokio::time::Instant::now());
        protocol::transport::wait_matched(p, left).await;
    }
    Ok(publishers)
}

/// Republishes a recording; returns the number of messages sent.
pub fn replay(o: ReplayOptions) -> Result<u64> {
    let bytes =
        std::fs::read(&o.recording).with_context(|| format!("read {}", o.recording.display()))?;
    let rec = read(&bytes).with_context(|| format!("{}", o.recording.display()))?;
    if let Some(t) = &rec.truncated {
        tracing::warn!("recording cut off ({t}); replaying what it holds");
    }
    let messages = selected(&o, &rec)?;
    let fast = o.fast;
    anyhow::ensure!(
        o.speed > 0.0 && o.speed.is_finite(),
        "--speed must be positive"
    );
    let speed = o.speed;
    let wait = Duration::from_secs_f64(o.wait_readers_s.max(0.0));
    let exit_with_parent = o.exit_with_parent;
    let into_live_agents = o.into_live_agents;
    protocol::transport::run_node(&o.connect, |session, keys: Keys| async move {
        if !into_live_agents {
            let alive = live_agents(&session, &keys).await?;
            anyhow::ensure!(
                alive.is_empty(),
                "agents are alive in namespace {} (robots {}): a replay into a live system drives its robots; \
                 stop the agents, use another --namespace, or give --into-live-agents",
                keys.namespace(),
                alive.join(", ")
            );
        }
        let publishers = publishers_for(&session, &keys, &messages, wait).await?;
        let start = tokio::time::Instant::now();
        let t0 = messages[0].1;
        let mut sent = 0u64;
        let stop = shutdown_requested(exit_with_parent);
        tokio::pin!(stop);
        for (k, t, data) in &messages {
            if !fast {
                let due =
                    start + Duration::from_secs_f64(t.saturating_sub(t0) as f64 * 1e-9 / speed);
                tokio::select! {
                    _ = &mut stop => break,
                    _ = tokio::time::sleep_until(due) => {}
                }
            }
            publishers[k]
                .put(data.clone())
                .await
                .zenoh_context(format_args!("put {k}"))?;
            sent += 1;
        }
        eprintln!("replayed {sent} messages");
        Ok(sent)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The commands and the units' motion vectors are the controller's and
    /// move robots; the robots' other keys are the robots'.
    #[test]
    fn what_drives_a_robot_is_the_controllers() {
        for key in ["robot/3/cmd_vel", "robot/3/motion/cam1"] {
            assert_eq!(replay_role(key), "controller", "{key}");
            assert!(moves_robots(key), "{key}");
        }
        for key in [
            "robot/3/actuation",
            "robot/3/motion",
            "robot/3/motion/a/b",
            "robot/3/cmd_vel/x",
        ] {
            assert_eq!(replay_role(key), "robot", "{key}");
            assert!(!moves_robots(key), "{key}");
        }
        assert!(moves_robots("target"));
        assert_eq!(replay_role("world/state"), "world");
        assert!(!moves_robots("world/state"));
    }
}
