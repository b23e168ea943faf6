//! The shared harness of the process tests: the release binaries (built
//! once per test run), children that are killed when dropped, unique
//! namespaces and private router sockets, and bounded waits.

use protocol::transport::ZenohContext;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

/// The workspace root.
pub fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The directory of the release binaries. They are built once, before the
/// tests, by `scripts/test.sh` (one `cargo build --release --bins --tests`
/// with the test binaries, so that both use the same dependencies);
/// a missing binary or one older than the sources fails the test with the
/// command to run, rather than testing stale code.
pub fn binaries() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let target = std::env::var("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|_| workspace().join("target"));
        let dir = target.join("release");
        // Each binary against the sources it is built from (not the tests').
        let all = [
            "protocol",
            "camera-node",
            "controller-node",
            "robot-agent",
            "sim-world",
            "system",
            "viewing",
            "lab",
            "rendezvous",
        ];
        let sources: [(&str, &[&str]); 5] = [
            ("sim-world", &["protocol", "sim-world"]),
            ("camera-node", &["protocol", "camera-node"]),
            ("controller-node", &["protocol", "controller-node"]),
            ("robot-agent", &["protocol", "robot-agent"]),
            ("rendezvous", &all),
        ];
        for (bin, crates) in sources {
            let newest_source = crates
                .iter()
                .filter_map(|c| newest(&workspace().join(c).join("src"), 0))
                .max()
                .unwrap_or(std::time::SystemTime::UNIX_EPOCH);
            let built = std::fs::metadata(dir.join(bin)).and_then(|m| m.modified());
            match built {
                Ok(t) if t >= newest_source => {}
                Ok(_) => panic!("{bin} is older than its sources: run `{BUILD}` first"),
                Err(_) => panic!("{} missing: run `{BUILD}` first", dir.join(bin).display()),
            }
        }
        dir
    })
}

/// The build that makes the binaries and the tests together (scripts/test.sh).
const BUILD: &str = "cargo build --release --all-features --bins --tests";

/// The newest modification time of the Rust sources below `dir`.
fn newest(dir: &Path, depth: usize) -> Option<std::time::SystemTime> {
    let mut best = None;
    for entry in std::fs::read_dir(dir).ok()?.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with('.') || name == "target" || name == "runs" {
            continue;
        }
        let t = if path.is_dir() {
            if depth > 4 {
                continue;
            }
            newest(&path, depth + 1)
        } else if name.ends_with(".rs") || name == "Cargo.toml" {
            entry.metadata().and_then(|m| m.modified()).ok()
        } else {
            None
        };
        best = best.max(t);
    }
    best
}

/// A child process killed (SIGKILL) and reaped when dropped.
pub struct Guard {
    /// Its name, for messages.
    pub name: String,
    /// The process.
    pub child: Child,
}

impl Guard {
    /// Starts `program` from the release binaries with `args`; its output
    /// goes to `log`. Standard input is a pipe held by the guard (for
    /// `--exit-with-parent`).
    pub fn spawn(name: &str, program: &str, args: &[String], log: &Path) -> Result<Self> {
        Self::spawn_env(name, program, args, &[], log)
    }

    /// [`Guard::spawn`] with environment variables.
    pub fn spawn_env(
        name: &str,
        program: &str,
        args: &[String],
        env: &[(&str, &str)],
        log: &Path,
    ) -> Result<Self> {
        let file = std::fs::File::create(log).with_context(|| format!("log {}", log.display()))?;
        let child = command(program)
            .args(args)
            .envs(env.iter().copied())
            .stdin(Stdio::piped())
            .stdout(file.try_clone()?)
            .stderr(file)
            .spawn()
            .with_context(|| format!("start {program}"))?;
        Ok(Self {
            name: name.into(),
            child,
        })
    }

    /// The process id.
    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    /// Sends a signal.
    pub fn signal(&self, signal: nix::sys::signal::Signal) {
        let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(self.pid()), signal);
    }

    /// Waits for the exit, at most `limit`.
    pub fn wait_for_exit(&mut self, limit: Duration) -> Result<std::process::ExitStatus> {
        let until = Instant::now() + limit;
        loop {
            if let Some(s) = self.child.try_wait()? {
                return Ok(s);
            }
            if Instant::now() > until {
                bail!("{} still running after {limit:?}", self.name);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A router process listening on a unix socket in `dir`, once the socket
/// exists (at most 20 s); with its endpoint for `--connect`.
pub fn start_router(dir: &Path) -> Result<(Guard, String)> {
    let socket = dir.join("router.sock");
    let endpoint = format!("unixsock-stream/{}", socket.display());
    let router = Guard::spawn(
        "router",
        "rendezvous",
        &["router".into(), "--listen".into(), endpoint.clone()],
        &dir.join("router.log"),
    )?;
    let until = Instant::now() + Duration::from_secs(20);
    while !socket.exists() {
        anyhow::ensure!(Instant::now() < until, "router socket never appeared");
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok((router, endpoint))
}

/// A unique name per test and process: namespace and file names.
pub fn unique(prefix: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "{prefix}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// A fresh temporary directory, removed when the test that made it passes
/// (kept, with its logs, when the test panics).
pub fn temp_dir(name: &str) -> Scratch {
    let d = std::env::temp_dir().join(unique(name));
    std::fs::create_dir_all(&d).expect("temp dir");
    Scratch(d)
}

/// A test's temporary directory; see [`temp_dir`]. Dereferences to its path.
#[derive(Debug)]
pub struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept for inspection: {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// The connection of a node started by a test: client of the router at
/// `endpoint`, in `namespace`, exiting with the test.
pub fn connection(endpoint: &str, namespace: &str) -> system::nodes::Connection {
    system::nodes::Connection {
        peer_links: false,
        endpoint: endpoint.to_string(),
        namespace: namespace.to_string(),
        exit_with_parent: true,
        lab: None,
    }
}

/// Connection flags for a node: client of the router at `endpoint`, in `namespace`.
pub fn client_args(endpoint: &str, namespace: &str) -> Vec<String> {
    connection(endpoint, namespace).args("test")
}

/// The same connection as [`client_args`], for a session the test opens itself.
pub fn client_connect(endpoint: &str, namespace: &str) -> protocol::transport::ConnectArgs {
    protocol::transport::ConnectArgs {
        mode: Some(protocol::transport::Mode::Client),
        connect: vec![endpoint.to_string()],
        namespace: namespace.to_string(),
        ..protocol::transport::ConnectArgs::default()
    }
}

/// A scenario file of the repository.
pub fn scenario_path(name: &str) -> PathBuf {
    workspace().join("scenarios").join(format!("{name}.toml"))
}

/// A parsed scenario of the repository.
pub fn scenario(name: &str) -> system::Scenario {
    let text = std::fs::read_to_string(scenario_path(name)).expect("scenario file");
    system::Scenario::parse(&text).expect("valid scenario")
}

/// Who may run beside whom: a whole system takes it alone, short processes
/// share it. The integration tests of this crate are one binary, so the
/// lock covers all of them.
static SYSTEMS: std::sync::RwLock<()> = std::sync::RwLock::new(());

/// A test that runs a system of processes takes this so that it runs
/// alone: its timing assertions (the watchdog bound, real-time
/// convergence) must not compete for the two cores with another system
/// of processes, nor with a short process test.
pub fn one_system_at_a_time() -> std::sync::RwLockWriteGuard<'static, ()> {
    SYSTEMS
        .write()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A test that starts only short processes (a router, one node, a CLI
/// call) and asserts no timing takes this: such tests overlap one another,
/// but never a test holding [`one_system_at_a_time`].
///
/// A test whose systems assert no wall-clock timing (lockstep runs over
/// processes, in-process runs, the sweep: deterministic, however slowly
/// they go) takes [`lockstep_systems`] instead: those run one at a time,
/// beside a timed test, with their processes at a lower priority (nice
/// 10). A timed system mostly waits on its clock (under half of two cores
/// on average); the scheduler serves it first whenever it has work, so its
/// timing bounds see the machine it would see alone, and the lockstep run
/// takes the rest.
pub fn short_processes() -> std::sync::RwLockReadGuard<'static, ()> {
    SYSTEMS
        .read()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

static LOCKSTEP: std::sync::Mutex<()> = std::sync::Mutex::new(());

std::thread_local! {
    /// This test's processes start at a lower priority ([`lockstep_systems`]).
    static LOW_PRIORITY: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Held by a test that runs lockstep or in-process systems only (see
/// [`short_processes`]): one such test at a time, beside at most one test
/// holding [`one_system_at_a_time`]; every process it starts from this
/// thread ([`Guard::spawn`], [`run_to_end`]) runs under `nice -n 10`.
pub fn lockstep_systems() -> LockstepGuard {
    let guard = LOCKSTEP
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    LOW_PRIORITY.with(|low| low.set(true));
    LockstepGuard { _guard: guard }
}

/// See [`lockstep_systems`]; the priority is back to normal when dropped.
pub struct LockstepGuard {
    _guard: std::sync::MutexGuard<'static, ()>,
}

impl Drop for LockstepGuard {
    fn drop(&mut self) {
        LOW_PRIORITY.with(|low| low.set(false));
    }
}

/// The command that starts `program` from the release binaries: under
/// `nice -n 10` in a test holding [`lockstep_systems`] (`nice` execs the
/// program, so the child's id is the program's).
fn command(program: &str) -> Command {
    let path = binaries().join(program);
    if LOW_PRIORITY.with(|low| low.get()) {
        let mut c = Command::new("nice");
        c.arg("-n").arg("10").arg(path);
        c
    } else {
        Command::new(path)
    }
}

/// Runs `program ARGS` from the release binaries to its end, at most
/// `limit` (then it is killed and the test fails), and returns its standard
/// output; a non-zero exit fails the test with its standard error.
pub fn run_to_end(program: &str, args: &[String], limit: Duration) -> String {
    let (status, stdout, stderr) = run_status(program, args, limit);
    assert!(status.success(), "{program} {args:?}: {status}; {stderr}");
    stdout
}

/// Runs `program ARGS` to its end, at most `limit` (then it is killed and
/// the test fails): its exit status, standard output and standard error.
pub fn run_status(
    program: &str,
    args: &[String],
    limit: Duration,
) -> (std::process::ExitStatus, String, String) {
    let dir = temp_dir("run");
    let (out, err) = (dir.join("stdout"), dir.join("stderr"));
    let mut child = command(program)
        .args(args)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out).expect("stdout file"))
        .stderr(std::fs::File::create(&err).expect("stderr file"))
        .spawn()
        .unwrap_or_else(|e| panic!("{program} does not start: {e}"));
    let until = Instant::now() + limit;
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        if Instant::now() > until {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{program} {args:?} still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let stderr = std::fs::read_to_string(&err).unwrap_or_default();
    let stdout = std::fs::read_to_string(&out).expect("stdout");
    let _ = std::fs::remove_dir_all(&dir);
    (status, stdout, stderr)
}

/// The one run directory `rendezvous up --runs-dir runs` left in `runs`.
pub fn run_dir(runs: &Path) -> PathBuf {
    std::fs::read_dir(runs)
        .unwrap_or_else(|e| panic!("{}: {e}", runs.display()))
        .flatten()
        .map(|e| e.path())
        .find(|p| p.is_dir())
        .unwrap_or_else(|| panic!("no run directory in {}", runs.display()))
}

/// The run directory of one `rendezvous up scenarios/fig5.toml` in lockstep
/// with its recording: the same run that a user's first command makes,
/// made once per test binary by the first test that asks and then read by
/// every test that checks a finished fig5 run (its end against the
/// in-process run, its recording against the nodes' counters, its
/// Foxglove channels). They only read it. The caller holds
/// [`lockstep_systems`]. It lives under the target directory
/// (`tmp/shared-fig5-PID`), where a later test run removes it.
pub fn fig5_lockstep_run() -> &'static Path {
    static RUN: OnceLock<PathBuf> = OnceLock::new();
    RUN.get_or_init(|| {
        let tmp = std::env::var("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|_| workspace().join("target"))
            .join("tmp");
        // Earlier test runs' copies, their processes gone.
        for entry in std::fs::read_dir(&tmp).into_iter().flatten().flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            if let Some(pid) = name.strip_prefix("shared-fig5-") {
                if !Path::new("/proc").join(pid).exists() {
                    let _ = std::fs::remove_dir_all(entry.path());
                }
            }
        }
        let runs = tmp.join(format!("shared-fig5-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&runs);
        up_to_end(
            &scenario_path("fig5"),
            &runs,
            &["--record", "--timeout-s", "240"],
        )
    })
}

/// A `rendezvous up SCENARIO --runs-dir RUNS EXTRA...` a test started
/// (lockstep unless EXTRA says otherwise), its output in `RUNS/up.log`.
pub struct Up {
    /// The process.
    pub guard: Guard,
    /// Its runs directory (one run directory in it).
    pub runs: PathBuf,
    /// Its log.
    pub log: PathBuf,
}

impl Up {
    /// Starts it.
    pub fn start(scenario: &Path, runs: &Path, extra: &[&str]) -> Self {
        Self::start_as("up", scenario, runs, extra)
    }

    /// Starts `rendezvous <command>` (`up`, or `start`: the way to the
    /// start poses) the same way.
    pub fn start_as(command: &str, scenario: &Path, runs: &Path, extra: &[&str]) -> Self {
        std::fs::create_dir_all(runs).expect("runs directory");
        let log = runs.join("up.log");
        let mut args: Vec<String> = vec![
            command.into(),
            scenario.display().to_string(),
            "--runs-dir".into(),
            runs.display().to_string(),
        ];
        args.extend(extra.iter().map(|a| a.to_string()));
        let guard =
            Guard::spawn("rendezvous", "rendezvous", &args, &log).expect("rendezvous starts");
        Self {
            guard,
            runs: runs.to_path_buf(),
            log,
        }
    }

    /// Waits for its end (at most `limit`); a failed run fails the test
    /// with its log. Its summary.
    pub fn finish(mut self, limit: Duration) -> serde_json::Value {
        let status = self.guard.wait_for_exit(limit).expect("rendezvous ends");
        assert!(
            status.success(),
            "{status}; {}",
            std::fs::read_to_string(&self.log).unwrap_or_default()
        );
        read_summary(&self.runs)
    }
}

/// Runs `rendezvous up` ([`Up`]) to its end, at most `limit`; its summary.
pub fn run_up(scenario: &Path, runs: &Path, extra: &[&str], limit: Duration) -> serde_json::Value {
    Up::start(scenario, runs, extra).finish(limit)
}

/// [`run_up`] for at most 300 s; the run directory.
pub fn up_to_end(scenario: &Path, runs: &Path, extra: &[&str]) -> PathBuf {
    run_up(scenario, runs, extra, Duration::from_secs(300));
    run_dir(runs)
}

/// The `summary.json` of the one run in `runs`.
pub fn read_summary(runs: &Path) -> serde_json::Value {
    summary_of(&run_dir(runs))
}

/// The `summary.json` of the run directory `dir`.
pub fn summary_of(dir: &Path) -> serde_json::Value {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The port a process writes to `file` once it serves (`--port-file`),
/// waited for at most `limit`; its `log` in the failure.
pub fn wait_for_port_file(file: &Path, log: &Path, limit: Duration) -> u16 {
    let until = Instant::now() + limit;
    loop {
        if let Some(p) = std::fs::read_to_string(file)
            .ok()
            .and_then(|t| t.trim().parse().ok())
        {
            return p;
        }
        assert!(
            Instant::now() < until,
            "it never served ({}): {}",
            file.display(),
            std::fs::read_to_string(log).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A loopback TCP port free at the time of the call.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

/// Waits (at most `limit`) until something accepts TCP connections on
/// `127.0.0.1:port`.
pub fn wait_for_port(port: u16, limit: Duration) -> Result<()> {
    let until = Instant::now() + limit;
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        anyhow::ensure!(Instant::now() < until, "nothing listens on port {port}");
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}

/// `rendezvous up SCENARIO` in real time at `speed` with only the world,
/// the camera and the controller, as clients of the router at `endpoint`
/// in `namespace`, unrecorded, its run directory under `runs`: the agents
/// are the test's own (`agent_commands`).
pub fn spawn_without_agents(
    scenario: &Path,
    endpoint: &str,
    namespace: &str,
    speed: f64,
    runs: &Path,
    log: &Path,
) -> Result<Guard> {
    Guard::spawn(
        "up",
        "rendezvous",
        &[
            "up".into(),
            scenario.display().to_string(),
            "--clock".into(),
            "realtime".into(),
            "--speed".into(),
            speed.to_string(),
            "--connect".into(),
            endpoint.into(),
            "--namespace".into(),
            namespace.into(),
            "--only".into(),
            "world,camera,controller".into(),
            "--no-record".into(),
            "--runs-dir".into(),
            runs.display().to_string(),
            "--timeout-s".into(),
            "150".into(),
        ],
        log,
    )
}

/// The agents' command lines of `scn` in real time at `speed`, as clients
/// of the router at `endpoint` in `namespace` (`dir` for node files).
pub fn agent_commands(
    scn: &system::Scenario,
    endpoint: &str,
    namespace: &str,
    speed: f64,
    dir: &Path,
) -> Vec<system::nodes::NodeCommand> {
    let settings = system::nodes::NodeSettings::from_scenario(scn).expect("scenario settings");
    let launch = system::nodes::Launch {
        clock: system::nodes::Clock::Realtime,
        speed,
        connection: connection(endpoint, namespace),
    };
    settings.commands(
        &system::nodes::NodeFiles::in_dir(dir),
        &launch,
        &[system::nodes::NodeRole::Agents],
    )
}

/// An agent command line with its `--driver` replaced by `driver` and
/// `extra` flags added.
pub fn with_driver(args: &[String], driver: &str, extra: &[String]) -> Vec<String> {
    let mut args = args.to_vec();
    let at = args
        .iter()
        .position(|a| a == "--driver")
        .expect("an agent command line has --driver");
    args[at + 1] = driver.to_string();
    args.extend(extra.iter().cloned());
    args
}

/// The next world state on `states` within `limit`, and when it came.
pub async fn next_world_state(
    states: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    limit: Duration,
) -> Result<(protocol::WorldState, Instant)> {
    let sample = tokio::time::timeout(limit, states.recv_async())
        .await
        .map_err(|_| anyhow::anyhow!("no world state within {limit:?}"))?
        .zenoh_context("zenoh")?;
    Ok((protocol::transport::decode_sample(&sample)?, Instant::now()))
}

/// Waits (at most `limit`) for a `rendezvous up` to end, checks it
/// succeeded (else its log `log`), and that the run in `runs` converged
/// without a collision; its summary.
pub fn converged_run(
    up: &mut Guard,
    log: &Path,
    runs: &Path,
    limit: Duration,
) -> serde_json::Value {
    let status = up.wait_for_exit(limit).expect("up ends");
    assert!(
        status.success(),
        "{status}: {}",
        std::fs::read_to_string(log).unwrap_or_default()
    );
    let summary = read_summary(runs);
    assert_eq!(
        summary["converged"],
        serde_json::Value::Bool(true),
        "{summary}"
    );
    assert_eq!(summary["collisions"].as_u64(), Some(0), "{summary}");
    summary
}

/// The robot id of an agent's command (`agent-3`).
pub fn agent_id(command: &system::nodes::NodeCommand) -> u32 {
    command
        .name
        .trim_start_matches("agent-")
        .parse()
        .expect("an agent-N command")
}

/// What a Foxglove WebSocket client subscribed to every channel received.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ViewTraffic {
    /// Message-data frames.
    pub messages: u64,
    /// Their payload bytes.
    pub bytes: u64,
    /// From the first to the last message, seconds.
    pub seconds: f64,
}

/// Connects to a Foxglove WebSocket server on `127.0.0.1:port`
/// (subprotocol `foxglove.sdk.v1`), subscribes to every channel it
/// advertises and counts what arrives, until `until` or 3 s without a
/// message after the first one. Written from the ws-protocol spec, not the
/// server's code.
pub async fn watch_view(port: u16, until: Instant) -> Result<ViewTraffic> {
    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    use tokio_tungstenite::tungstenite::Message;
    let mut req = format!("ws://127.0.0.1:{port}/").into_client_request()?;
    req.headers_mut().insert(
        "sec-websocket-protocol",
        tokio_tungstenite::tungstenite::http::HeaderValue::from_static("foxglove.sdk.v1"),
    );
    let (mut ws, _) = tokio_tungstenite::connect_async(req).await?;
    let mut out = ViewTraffic::default();
    let mut first: Option<Instant> = None;
    let mut last = Instant::now();
    let mut next_sub = 1u64;
    loop {
        let mut left = until.saturating_duration_since(Instant::now());
        if first.is_some() {
            left = left.min(Duration::from_secs(3));
        }
        let Ok(Some(Ok(m))) = tokio::time::timeout(left, ws.next()).await else {
            break;
        };
        match m {
            Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(t.as_str())?;
                if v["op"] == "advertise" {
                    let subs: Vec<serde_json::Value> = v["channels"]
                        .as_array()
                        .into_iter()
                        .flatten()
                        .map(|c| {
                            next_sub += 1;
                            serde_json::json!({"id": next_sub, "channelId": c["id"]})
                        })
                        .collect();
                    let m = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                    ws.send(Message::Text(m.to_string().into())).await?;
                }
            }
            Message::Binary(b) if b.first() == Some(&1) && b.len() >= 13 => {
                let now = Instant::now();
                first.get_or_insert(now);
                last = now;
                out.messages += 1;
                out.bytes += (b.len() - 13) as u64;
            }
            _ => {}
        }
    }
    out.seconds = first.map_or(0.0, |f| (last - f).as_secs_f64());
    Ok(out)
}

/// `rendezvous record --out FILE` as a client of the router at `endpoint`
/// in `namespace`, once its liveliness token shows it subscribed (at most
/// 30 s), watched through `session`.
pub async fn start_recorder(
    session: &zenoh::Session,
    endpoint: &str,
    namespace: &str,
    file: &Path,
    log: &Path,
) -> Result<Guard> {
    // The launcher's recorder command (`system::nodes`), connected as
    // the tests' clients are; the robots drawn at the default size.
    let args = system::nodes::recorder_command(file, 0.0625, &connection(endpoint, namespace)).args;
    let keys = protocol::Keys::new(namespace)?;
    let token = session
        .liveliness()
        .declare_subscriber(keys.alive(protocol::Role::Operator, "recorder"))
        .history(true)
        .await
        .zenoh_context("zenoh")?;
    let recorder = Guard::spawn("recorder", "rendezvous", &args, log)?;
    tokio::time::timeout(Duration::from_secs(30), token.recv_async())
        .await
        .context("the recorder never came up")?
        .zenoh_context("zenoh")?;
    Ok(recorder)
}

/// What arrived on a key, each with the time it came.
pub type Arrivals<M> = std::sync::Arc<std::sync::Mutex<Vec<(Instant, M)>>>;

/// Every message of type `M` on `key` (a wildcard is fine), with its
/// arrival time, for as long as the returned subscriber lives; samples
/// that do not decode are skipped.
pub async fn record_arrivals<M: protocol::Message + Send + 'static>(
    session: &zenoh::Session,
    key: String,
) -> (zenoh::pubsub::Subscriber<()>, Arrivals<M>) {
    let seen: Arrivals<M> = Default::default();
    let sink = seen.clone();
    let subscriber = session
        .declare_subscriber(key.clone())
        .callback(move |s| {
            if let Ok(m) = protocol::transport::decode_sample::<M>(&s) {
                sink.lock().unwrap().push((Instant::now(), m));
            }
        })
        .await
        .unwrap_or_else(|e| panic!("subscribe {key}: {e}"));
    (subscriber, seen)
}

/// A controller's commands as the fault tests send them: to each of
/// `robots`, 0.02 m/s and `angular_radps`, valid 0.5 s, stamped with the
/// UNIX clock, 30 times a second, until the task is aborted.
pub fn send_commands(
    session: zenoh::Session,
    keys: protocol::Keys,
    robots: Vec<u32>,
    angular_radps: f64,
) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        let mut publishers = Vec::new();
        for &id in &robots {
            publishers.push(
                session
                    .declare_publisher(keys.cmd_vel(id))
                    .await
                    .expect("publisher"),
            );
        }
        for sequence in 1.. {
            for (&id, p) in robots.iter().zip(&publishers) {
                let cmd = protocol::VelocityCommand {
                    robot_id: id,
                    sequence,
                    frame: sequence,
                    stamp_s: protocol::transport::unix_time_s(),
                    valid_for_s: 0.5,
                    linear_mps: 0.02,
                    angular_radps,
                };
                let _ = p.put(protocol::encode(&cmd)).await;
            }
            tokio::time::sleep(Duration::from_millis(33)).await;
        }
    })
}
