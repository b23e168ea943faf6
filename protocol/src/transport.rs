//! The Zenoh side shared by every node binary (feature `node`): the one set
//! of connection flags, session opening with laptop-safe defaults, the
//! project's QoS per message kind, strict decoding of samples, logging and
//! shutdown signals.
//!
//! Defaults, when no `--config` file is given: client mode connecting to a
//! router on `tcp/127.0.0.1:7447` (the `rendezvous router` default), multicast
//! scouting off, nothing listening beyond loopback. A node on a lab LAN gets
//! `--connect tcp/<router>:7447`.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Sample;
use zenoh::Session;

use crate::codec::{decode, encode, DecodeError, Message};
use crate::keys::{Keys, DEFAULT_NAMESPACE};

/// The router endpoint a node connects to by default.
pub const DEFAULT_ROUTER: &str = "tcp/127.0.0.1:7447";

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Talks to peers directly (and to routers).
    Peer,
    /// Talks through one router.
    Client,
    /// Routes for clients (`rendezvous router`).
    Router,
}

impl Mode {
    fn as_json(self) -> &'static str {
        match self {
            Mode::Peer => "\"peer\"",
            Mode::Client => "\"client\"",
            Mode::Router => "\"router\"",
        }
    }
}

/// Connection flags, flattened into every node binary.
#[derive(Debug, Clone, clap::Args)]
pub struct ConnectArgs {
    /// Zenoh configuration file (JSON5); the flags below override it.
    #[arg(long = "config", value_name = "FILE.json5")]
    pub zenoh_config: Option<PathBuf>,
    /// Session mode (default: client, or what the file says).
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Endpoint to connect to, e.g. tcp/192.168.1.10:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Endpoint to listen on, e.g. tcp/127.0.0.1:7448 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Key namespace shared by one system's nodes.
    #[arg(long, default_value = DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// How long a client waits for its router at start-up, milliseconds.
    #[arg(long, default_value_t = 10_000)]
    pub connect_timeout_ms: u64,
}

impl Default for ConnectArgs {
    fn default() -> Self {
        Self {
            zenoh_config: None,
            mode: None,
            connect: Vec::new(),
            listen: Vec::new(),
            namespace: DEFAULT_NAMESPACE.to_string(),
            connect_timeout_ms: 10_000,
        }
    }
}

fn zerr(what: &str) -> impl FnOnce(zenoh::Error) -> anyhow::Error + '_ {
    move |e| anyhow!("{what}: {e}")
}

fn json_list(items: &[String]) -> String {
    let quoted: Vec<String> = items.iter().map(|i| format!("{i:?}")).collect();
    format!("[{}]", quoted.join(","))
}

impl ConnectArgs {
    /// The keys of this namespace.
    pub fn keys(&self) -> Result<Keys> {
        Keys::new(&self.namespace).context("--namespace")
    }

    /// The Zenoh configuration these flags describe.
    pub fn zenoh_config(&self) -> Result<zenoh::Config> {
        let mut config = match &self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path)
                .zenoh_context(format_args!("--config {}", path.display()))?,
            None => {
                let mut c = zenoh::Config::default();
                c.insert_json5("scouting/multicast/enabled", "false")
                    .map_err(zerr("scouting"))?;
                c.insert_json5("mode", Mode::Client.as_json())
                    .map_err(zerr("mode"))?;
                c
            }
        };
        if let Some(mode) = self.mode {
            config
                .insert_json5("mode", mode.as_json())
                .map_err(zerr("--mode"))?;
        }
        // The mode in force: the flag's, else the config's (client without
        // a file, set above; Zenoh's own default, peer, in a file without one).
        let mode = self
            .mode
            .unwrap_or(match config.get_json("mode").as_deref() {
                Ok("\"client\"") => Mode::Client,
                Ok("\"router\"") => Mode::Router,
                _ => Mode::Peer,
            });
        let connect =
            if self.connect.is_empty() && self.zenoh_config.is_none() && mode == Mode::Client {
                vec![DEFAULT_ROUTER.to_string()]
            } else {
                self.connect.clone()
            };
        if !connect.is_empty() {
            config
                .insert_json5("connect/endpoints", &json_list(&connect))
                .map_err(zerr("--connect"))?;
        }
        let listen =
            if self.listen.is_empty() && self.zenoh_config.is_none() && mode != Mode::Client {
                vec!["tcp/127.0.0.1:0".to_string()]
            } else {
                self.listen.clone()
            };
        if !listen.is_empty() {
            config
                .insert_json5("listen/endpoints", &json_list(&listen))
                .map_err(zerr("--listen"))?;
        }
        if mode == Mode::Client {
            config
                .insert_json5("connect/timeout_ms", &self.connect_timeout_ms.to_string())
                .map_err(zerr("connect timeout"))?;
        }
        Ok(config)
    }

    /// Opens the session.
    pub async fn open(&self) -> Result<Session> {
        let config = self.zenoh_config()?;
        zenoh::open(config).await.map_err(|e| {
            anyhow!("cannot open the Zenoh session ({e}); is the router running? (--connect)")
        })
    }
}

/// What a publisher does when the network cannot take a message at once.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// Drop it: the next one supersedes it (real time: a late command is
    /// worse than none).
    Latest,
    /// Wait until it can be sent (lockstep: every frame must arrive, or the
    /// run is not reproducible).
    Every,
}

impl Delivery {
    fn congestion(self) -> CongestionControl {
        match self {
            Delivery::Latest => CongestionControl::Drop,
            Delivery::Every => CongestionControl::Block,
        }
    }
}

/// Declares a publisher with the given QoS.
async fn publisher(
    session: &Session,
    key: String,
    express: bool,
    priority: Priority,
    congestion: CongestionControl,
) -> Result<Publisher<'static>> {
    // A declared key expression travels as a small id, and the router's
    // access control checks it once, not on every message.
    let key = session
        .declare_keyexpr(key)
        .await
        .map_err(zerr("declare key expression"))?;
    session
        .declare_publisher(key)
        .express(express)
        .priority(priority)
        .congestion_control(congestion)
        .await
        .map_err(zerr("declare publisher"))
}

/// A publisher for velocity commands, real-time priority. In lockstep
/// (`Every`) express: each command leaves at once, the cycle waits on it.
/// In real time (`Latest`) batched: a frame's commands (one per robot, 100
/// or 200 at once) leave in a few batches instead of as many writes, which
/// overflowed the one-batch real-time queue and dropped commands.
pub async fn command_publisher(
    session: &Session,
    key: String,
    delivery: Delivery,
) -> Result<Publisher<'static>> {
    publisher(
        session,
        key,
        matches!(delivery, Delivery::Every),
        Priority::RealTime,
        delivery.congestion(),
    )
    .await
}

/// A publisher for point sets, world states and actuation: express, high
/// data priority.
pub async fn data_publisher(
    session: &Session,
    key: String,
    delivery: Delivery,
) -> Result<Publisher<'static>> {
    publisher(
        session,
        key,
        true,
        Priority::DataHigh,
        delivery.congestion(),
    )
    .await
}

/// The emergency stop's publisher: express, real-time priority, and it
/// blocks rather than drop (in either clock: a stop must arrive).
pub async fn estop_publisher(session: &Session, keys: &Keys) -> Result<Publisher<'static>> {
    publisher(
        session,
        keys.estop(),
        true,
        Priority::RealTime,
        CongestionControl::Block,
    )
    .await
}

/// How long a starting node waits for the latches' answers.
pub const LATCH_QUERY_WAIT: Duration = Duration::from_millis(500);

/// Asks every node's emergency-stop latch (`<ns>/estop/latch/**`) for at
/// most `limit`: an engaged answer if any (a node started while the stop
/// is latched starts stopped), else `None`. Answers that do not decode are
/// skipped (and logged).
pub async fn latched_estop(
    session: &Session,
    keys: &Keys,
    limit: Duration,
) -> Result<Option<crate::EmergencyStop>> {
    // Other sessions' latches only (this node's own is not served yet),
    // and each answer as it comes (not consolidated until the end).
    let replies = session
        .get(keys.all_estop_latches())
        .allowed_destination(zenoh::sample::Locality::Remote)
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(limit)
        .await
        .map_err(zerr("query the emergency-stop latches"))?;
    let until = tokio::time::Instant::now() + limit + Duration::from_millis(200);
    while let Ok(Ok(reply)) = tokio::time::timeout_at(until, replies.recv_async()).await {
        let Ok(sample) = reply.result() else { continue };
        match decode_sample::<crate::EmergencyStop>(sample) {
            Ok(stop) if stop.engaged => return Ok(Some(stop)),
            Ok(_) => {}
            Err(e) => tracing::warn!(key = %sample.key_expr(), "dropped a latch answer: {e}"),
        }
    }
    Ok(None)
}

/// A publisher for status reports: default priority, never blocking.
pub async fn status_publisher(session: &Session, key: String) -> Result<Publisher<'static>> {
    publisher(session, key, false, Priority::Data, CongestionControl::Drop).await
}

/// Encodes and publishes a message.
pub async fn put<M: Message>(publisher: &Publisher<'_>, message: &M) -> Result<()> {
    publisher
        .put(encode(message))
        .await
        .zenoh_context(format_args!("put {}", M::NAME))
}

/// Decodes a sample's payload, strictly.
pub fn decode_sample<M: Message>(sample: &Sample) -> Result<M, DecodeError> {
    decode(&sample.payload().to_bytes())
}

/// A step's time ([`crate::step::Now`]) from the shell's clocks: the UNIX
/// clock, and the monotonic one counted from `origin`.
pub fn now_since(origin: std::time::Instant) -> crate::step::Now {
    crate::step::Now {
        unix_s: unix_time_s(),
        mono_s: origin.elapsed().as_secs_f64(),
    }
}

/// A sample as a step's input: `input(message)`, or `invalid(why)` when
/// it does not decode (`why` names the message and the problem, e.g.
/// `dropped VelocityCommand: ...`).
pub fn decoded<M: Message, I>(
    sample: &Sample,
    input: impl FnOnce(M) -> I,
    invalid: impl FnOnce(String) -> I,
) -> I {
    match decode_sample::<M>(sample) {
        Ok(m) => input(m),
        Err(e) => invalid(format!("dropped {}: {e}", M::NAME)),
    }
}

/// Logs to stderr, filtered by `RUST_LOG` (default `info`, zenoh at `warn`).
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new("info,zenoh=warn,zenoh_transport=warn")
    });
    // A second initialisation (tests) is harmless.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() -> Result<()> {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = signal(SignalKind::terminate()).context("SIGTERM handler")?;
    let mut int = signal(SignalKind::interrupt()).context("SIGINT handler")?;
    tokio::select! {
        _ = term.recv() => {},
        _ = int.recv() => {},
    }
    Ok(())
}

/// Seconds since the UNIX epoch: the system clock of real-time runs.
pub fn unix_time_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// How often nodes publish their status.
pub const STATUS_PERIOD: Duration = Duration::from_secs(1);

/// Resolves when standard input reaches its end: the parent that holds its
/// other end has exited (even when killed with SIGKILL).
pub async fn parent_gone() {
    use tokio::io::AsyncReadExt;
    let mut stdin = tokio::io::stdin();
    let mut buf = [0u8; 64];
    loop {
        match stdin.read(&mut buf).await {
            Ok(0) | Err(_) => return,
            Ok(_) => {}
        }
    }
}

/// Resolves on SIGINT, SIGTERM, or (with `exit_with_parent`) when the parent is gone.
pub async fn shutdown_requested(exit_with_parent: bool) {
    let parent = async {
        if exit_with_parent {
            parent_gone().await
        } else {
            std::future::pending::<()>().await
        }
    };
    tokio::select! {
        r = shutdown_signal() => {
            if let Err(e) = r {
                tracing::error!("cannot watch signals: {e:#}");
                std::future::pending::<()>().await;
            }
        }
        _ = parent => tracing::info!("parent gone, shutting down"),
    }
}

/// Runs a node's async main on a multi-thread runtime (Zenoh needs one) and
/// shuts the runtime down without waiting for blocked readers (standard
/// input) longer than a second.
pub fn block_on<T>(future: impl std::future::Future<Output = Result<T>>) -> Result<T> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("tokio runtime")?;
    let result = runtime.block_on(future);
    runtime.shutdown_timeout(Duration::from_secs(1));
    result
}

/// Waits until `publisher` has at least one matching subscriber, polling,
/// for at most `limit`. True when matched. Nodes call this before declaring
/// their liveliness token, so that "alive" also means "my messages reach
/// their readers" (the lockstep world starts on the tokens).
pub async fn wait_matched(publisher: &Publisher<'_>, limit: Duration) -> bool {
    let until = tokio::time::Instant::now() + limit;
    loop {
        if let Ok(status) = publisher.matching_status().await {
            if status.matching() {
                return true;
            }
        }
        if tokio::time::Instant::now() >= until {
            return false;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// How long a node waits for its readers before declaring itself alive anyway.
pub const READERS_WAIT: Duration = Duration::from_secs(30);

/// A node binary's whole life: opens the session of `connect`, runs `node`
/// on it with the namespace's keys, closes the session, and shuts the
/// runtime down.
pub fn run_node<T, F, Fut>(connect: &ConnectArgs, node: F) -> Result<T>
where
    F: FnOnce(Session, Keys) -> Fut,
    Fut: std::future::Future<Output = Result<T>>,
{
    block_on(async {
        let keys = connect.keys()?;
        let session = connect.open().await?;
        let result = node(session.clone(), keys).await;
        let _ = session.close().await;
        result
    })
}

/// Maps a binary's result to its exit code, printing the error chain:
/// 0 when it did its work, 1 on an error.
pub fn exit_code(result: Result<()>) -> std::process::ExitCode {
    run_exit_code(result.map(|()| true))
}

/// The exit code of a run that can end without reaching its goal (a
/// world or a scenario that did not converge): 0 when it reached it, 2
/// when it ran to its end without, 1 on an error (printed with its chain).
pub fn run_exit_code(result: Result<bool>) -> std::process::ExitCode {
    match result {
        Ok(true) => std::process::ExitCode::SUCCESS,
        Ok(false) => std::process::ExitCode::from(2),
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Zenoh's results as anyhow's, saying what failed: Zenoh's error is a
/// boxed `dyn Error`, which anyhow's `Context` does not take.
pub trait ZenohContext<T> {
    /// The error as `what: <Zenoh's message>`.
    fn zenoh_context(self, what: impl std::fmt::Display) -> Result<T>;
}

impl<T> ZenohContext<T> for zenoh::Result<T> {
    fn zenoh_context(self, what: impl std::fmt::Display) -> Result<T> {
        self.map_err(|e| anyhow!("{what}: {e}"))
    }
}
