//! Serial lab robots in the loop, emulated at their wire format: each agent
//! runs `--driver serial` on a pseudo-terminal; at the other end a fake
//! robot firmware (a thread of this test) reads the real text commands
//! (Khepera III `D,l<left>,l<right>\n`, e-puck `D,<left>,<right>\r`, `S\r`),
//! answers `d` after a millisecond as the robots do at 115200 baud, turns
//! its units into wheel speeds with the robot's own constants (written here,
//! not taken from the profile) and feeds the simulated world as its
//! actuation. fig5 converges in real time (4x) for both robots; with a
//! Khepera III that stops answering for 1 s (its agent reports it, the
//! controller stops it) and a pseudo-terminal that closes and comes back
//! (the agent reopens it).

use std::io::{Read, Write};
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use protocol::codec::encode;
use protocol::transport::decode_sample;
use protocol::{Actuation, Keys, NodeStatus, WheelSpeeds};
use tests::{
    agent_commands, agent_id, client_connect, converged_run, next_world_state,
    one_system_at_a_time, scenario, scenario_path, spawn_without_agents, start_router, temp_dir,
    unique, with_driver, Guard,
};
use zenoh::Wait;

/// The robots' own numbers: rim speed per unit (m/s) and wheel radius (m).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Robot {
    /// 6.2953e-6 m/s per unit, 21 mm wheels.
    Khepera3,
    /// 1000 steps per turn of a 41 mm wheel, i.e. pi * 0.041 / 1000 m.
    Epuck,
}

impl Robot {
    fn radps(self, units: i64) -> f64 {
        match self {
            Robot::Khepera3 => units as f64 * 6.2953e-6 / 0.021,
            Robot::Epuck => units as f64 * std::f64::consts::TAU / 1000.0,
        }
    }

    /// The wheel units of a speed command line, or None for another line.
    fn parse(self, line: &str) -> Option<(i64, i64)> {
        let rest = line.strip_prefix("D,")?;
        let (l, r) = rest.split_once(',')?;
        match self {
            Robot::Khepera3 => Some((
                l.strip_prefix('l')?.parse().ok()?,
                r.strip_prefix('l')?.parse().ok()?,
            )),
            Robot::Epuck => Some((l.parse().ok()?, r.parse().ok()?)),
        }
    }
}

/// What a firmware saw and how it behaves.
#[derive(Default)]
struct Firmware {
    commands: AtomicU64,
    stops: AtomicU64,
    bad: Mutex<Vec<String>>,
    last: Mutex<Option<(i64, i64)>>,
    /// Executes commands but sends no acknowledgement.
    silent: AtomicBool,
    /// Closes its pseudo-terminal and opens a new one behind the same path.
    reopen: AtomicBool,
    /// Commands received on the pseudo-terminal opened after the first.
    after_reopen: AtomicU64,
    quit: AtomicBool,
}

/// A pseudo-terminal whose slave is reachable at `link` (a symlink).
fn open_pty(link: &Path) -> (std::fs::File, OwnedFd) {
    let pty = nix::pty::openpty(None, None).expect("openpty");
    let name = nix::unistd::ttyname(&pty.slave).expect("ttyname");
    let _ = std::fs::remove_file(link);
    std::os::unix::fs::symlink(&name, link).expect("symlink");
    let flags = nix::fcntl::fcntl(&pty.master, nix::fcntl::FcntlArg::F_GETFL).expect("flags");
    let flags = nix::fcntl::OFlag::from_bits_truncate(flags) | nix::fcntl::OFlag::O_NONBLOCK;
    nix::fcntl::fcntl(&pty.master, nix::fcntl::FcntlArg::F_SETFL(flags)).expect("nonblock");
    // The slave stays open here so that the master never sees a hang-up
    // between the agent's opens.
    (std::fs::File::from(pty.master), pty.slave)
}

/// The firmware thread of robot `id` on `link`.
fn firmware(
    robot: Robot,
    id: u32,
    link: PathBuf,
    state: Arc<Firmware>,
    world: zenoh::pubsub::Publisher<'static>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let (mut master, mut slave) = open_pty(&link);
        let mut buffer = Vec::new();
        let mut sequence = 0;
        let mut wheels = WheelSpeeds::STOP;
        let mut last_feed = Instant::now();
        let mut reopened = false;
        while !state.quit.load(Ordering::Relaxed) {
            if state.reopen.swap(false, Ordering::Relaxed) {
                // The robot is unplugged: the port goes away for 300 ms.
                drop(master);
                drop(slave);
                let _ = std::fs::remove_file(&link);
                std::thread::sleep(Duration::from_millis(300));
                (master, slave) = open_pty(&link);
                buffer.clear();
                reopened = true;
            }
            let mut chunk = [0u8; 256];
            match master.read(&mut chunk) {
                Ok(n) if n > 0 => buffer.extend_from_slice(&chunk[..n]),
                _ => std::thread::sleep(Duration::from_millis(1)),
            }
            while let Some(end) = buffer.iter().position(|&b| b == b'\n' || b == b'\r') {
                let line: Vec<u8> = buffer.drain(..=end).collect();
                let line = String::from_utf8_lossy(&line[..line.len() - 1]).to_string();
                if line.is_empty() {
                    continue;
                }
                let reply = if line == "S" && robot == Robot::Epuck {
                    state.stops.fetch_add(1, Ordering::Relaxed);
                    wheels = WheelSpeeds::STOP;
                    *state.last.lock().unwrap() = Some((0, 0));
                    "s\r\n"
                } else if let Some((l, r)) = robot.parse(&line) {
                    state.commands.fetch_add(1, Ordering::Relaxed);
                    if reopened {
                        state.after_reopen.fetch_add(1, Ordering::Relaxed);
                    }
                    if (l, r) == (0, 0) {
                        state.stops.fetch_add(1, Ordering::Relaxed);
                    }
                    *state.last.lock().unwrap() = Some((l, r));
                    wheels = WheelSpeeds {
                        left_radps: robot.radps(l),
                        right_radps: robot.radps(r),
                    };
                    "d\r\n"
                } else {
                    state.bad.lock().unwrap().push(line.clone());
                    continue;
                };
                if !state.silent.load(Ordering::Relaxed) {
                    // A 10-byte reply at 115200 baud, and the robot's turnaround.
                    std::thread::sleep(Duration::from_millis(1));
                    let _ = master.write_all(reply.as_bytes());
                }
            }
            // The robot runs its wheels; the world hears of them every 20 ms.
            if last_feed.elapsed() >= Duration::from_millis(20) {
                last_feed = Instant::now();
                sequence += 1;
                let a = Actuation {
                    robot_id: id,
                    sequence,
                    frame: None,
                    wheels,
                };
                let _ = world.put(encode(&a)).wait();
            }
        }
        let _ = std::fs::remove_file(&link);
    })
}

/// fig5 in real time through serial robots of kind `robot`; `during` runs
/// while the system is up (with the test's session and keys).
async fn run_fig5<F, Fut>(robot: Robot, protocol: &str, reply_timeout_ms: Option<u64>, during: F)
where
    F: FnOnce(zenoh::Session, Keys, Arc<Vec<(u32, Arc<Firmware>)>>) -> Fut,
    Fut: std::future::Future<Output = ()>,
{
    let dir = temp_dir(&format!("serial-{protocol}"));
    let (_router, endpoint) = start_router(&dir).expect("router");
    let ns = unique("serial");
    let keys = Keys::new(&ns).expect("keys");
    let session = client_connect(&endpoint, &ns)
        .open()
        .await
        .expect("session");
    let scn = scenario("fig5");
    let mut firmwares = Vec::new();
    let mut threads = Vec::new();
    for &id in &scn.robots.ids {
        let state = Arc::new(Firmware::default());
        let world = session
            .declare_publisher(keys.actuation(id))
            .await
            .expect("publisher");
        let link = dir.join(format!("robot{id}.tty"));
        threads.push(firmware(robot, id, link.clone(), state.clone(), world));
        firmwares.push((id, state));
    }
    let firmwares = Arc::new(firmwares);
    let runs = dir.join("runs");
    let mut up = spawn_without_agents(
        &scenario_path("fig5"),
        &endpoint,
        &ns,
        4.0,
        &runs,
        &dir.join("up.log"),
    )
    .expect("up starts");
    let mut agents = Vec::new();
    for cmd in agent_commands(&scn, &endpoint, &ns, 4.0, &dir) {
        let id = agent_id(&cmd);
        let port = dir.join(format!("robot{id}.tty")).display().to_string();
        let extra = match reply_timeout_ms {
            None => vec!["--port".into(), port, "--protocol".into(), protocol.into()],
            Some(ms) => {
                // The shipped profile with another reply timeout.
                let shipped = std::fs::read_to_string(format!(
                    "{}/../config/robots/{protocol}.toml",
                    env!("CARGO_MANIFEST_DIR")
                ))
                .expect("shipped profile");
                let text: String = shipped
                    .lines()
                    .map(|l| match l.starts_with("reply_timeout_ms") {
                        true => format!("reply_timeout_ms = {ms}\n"),
                        false => format!("{l}\n"),
                    })
                    .collect();
                let file = dir.join(format!("{protocol}-{id}.toml"));
                std::fs::write(&file, text).expect("profile");
                vec![
                    "--port".into(),
                    port,
                    "--profile".into(),
                    file.display().to_string(),
                ]
            }
        };
        let args = with_driver(&cmd.args, "serial", &extra);
        let log = dir.join(format!("{}.log", cmd.name));
        agents.push((
            id,
            Guard::spawn(&cmd.name, cmd.program, &args, &log).expect("agent"),
        ));
    }
    during(session.clone(), keys.clone(), firmwares.clone()).await;
    let summary = converged_run(
        &mut up,
        &dir.join("up.log"),
        &runs,
        Duration::from_secs(240),
    );
    eprintln!(
        "{protocol}: converged at {} s, final formation error {} %, controller frame errors {} ({})",
        summary["convergence_time_s"],
        summary["final_formation_error_percent"],
        summary["nodes"]["controller-0"]["detail"]["controller"]["frame_errors"],
        summary["nodes"]["controller-0"]["problem"]
    );
    // Every agent stops its robot when it is stopped (SIGTERM).
    for (id, agent) in &mut agents {
        agent.signal(nix::sys::signal::Signal::SIGTERM);
        let until = Instant::now() + Duration::from_secs(10);
        while agent.child.try_wait().expect("wait").is_none() {
            assert!(Instant::now() < until, "agent {id} did not exit");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
    for (id, f) in firmwares.iter() {
        let commands = f.commands.load(Ordering::Relaxed);
        eprintln!("{protocol} robot {id}: {commands} commands over the pty");
        assert!(commands > 300, "robot {id}: {commands} commands");
        assert!(
            f.bad.lock().unwrap().is_empty(),
            "{:?}",
            f.bad.lock().unwrap()
        );
        assert_eq!(
            *f.last.lock().unwrap(),
            Some((0, 0)),
            "robot {id} left moving"
        );
        f.quit.store(true, Ordering::Relaxed);
    }
    for t in threads {
        t.join().expect("firmware thread");
    }
}

#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn fig5_converges_through_e_pucks_on_serial_ports() {
    let _serial = one_system_at_a_time();
    // 300 ms for a reply, not the shipped 100: on the 2-core CI machine,
    // beside the other test lanes, this test's process (the fake firmware)
    // was measured stalling over 100 ms at once for all four robots,
    // which a 100 ms timeout reports as four silent robots again and again
    // (fig5 then did not converge in one fresh-clone run). The Khepera
    // test has the same 300 ms since a fresh-clone run of 2026-12-19 saw
    // the same there.
    run_fig5(Robot::Epuck, "epuck", Some(300), |_, _, _| async {}).await;
}

/// Khepera IIIs; robot 1 stops answering for 1 s, robot 2's port goes away
/// and comes back.
#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn fig5_converges_through_khepera_iiis_that_go_silent_and_unplugged() {
    let _serial = one_system_at_a_time();
    // 300 ms for a reply, not the shipped 100: this test's process (the
    // fake firmware) was measured stalling over 100 ms for all four robots
    // at once beside the other CI lanes (four robots reported silent at
    // the same instants, four times; fig5 ended at 0.54 %, unconverged,
    // in the fresh-clone run of 2026-12-19).
    run_fig5(
        Robot::Khepera3,
        "khepera3",
        Some(300),
        |session, keys, firmwares| async move {
            let status = session
                .declare_subscriber(keys.node_status(protocol::Role::Agent, "1"))
                .await
                .expect("subscribe");
            let states = session
                .declare_subscriber(keys.world_state())
                .await
                .expect("subscribe");
            // Under way first.
            let until = Instant::now() + Duration::from_secs(90);
            loop {
                let (w, _) = next_world_state(&states, Duration::from_secs(60))
                    .await
                    .expect("world state");
                if w.time_s > 8.0 && w.robots.iter().any(|r| r.linear_mps > 0.005) {
                    break;
                }
                assert!(Instant::now() < until, "robots never moved");
            }
            let f1 = &firmwares[0].1;
            f1.silent.store(true, Ordering::Relaxed);
            let silent_from = Instant::now();
            // The agent reports the robot lost, and robot 1 is stopped.
            let mut reported = None;
            let mut stopped = None;
            let mut driven_again = None;
            while silent_from.elapsed() < Duration::from_secs(1) {
                if let Ok(Some(sample)) = status.try_recv() {
                    let st: NodeStatus = decode_sample(&sample).expect("status");
                    if st
                        .problem
                        .as_deref()
                        .is_some_and(|p| p.contains("no reply"))
                    {
                        reported.get_or_insert(silent_from.elapsed());
                    }
                }
                if let Ok(Some(sample)) = states.try_recv() {
                    let w: protocol::WorldState = decode_sample(&sample).expect("state");
                    let r1 = w.robots.iter().find(|r| r.pose.id == 1).expect("robot 1");
                    if r1.linear_mps == 0.0 && r1.angular_radps == 0.0 {
                        stopped.get_or_insert(silent_from.elapsed());
                    } else if let Some(at) = stopped {
                        // A frame to take the stop in.
                        if silent_from.elapsed() > at + Duration::from_millis(100) {
                            driven_again.get_or_insert(silent_from.elapsed());
                        }
                    }
                }
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
            f1.silent.store(false, Ordering::Relaxed);
            eprintln!("silent robot 1: reported after {reported:?}, stopped after {stopped:?}");
            assert!(
                reported.is_some(),
                "the agent never reported the silent robot"
            );
            // The link sends the stop command once when a reply does not
            // come (the robot may still hear): stopped within a reply
            // timeout and a frame, not only once the controller sees it
            // offline (0.66 s before that). Measured 0.35 s on an idle
            // machine, 0.50 s with the whole suite beside it.
            let stopped = stopped.expect("robot 1 was not stopped while silent");
            assert!(stopped < Duration::from_millis(700), "{stopped:?}");
            // Nor driven again while it does not answer.
            assert_eq!(
                driven_again, None,
                "robot 1 driven again while silent (stopped after {stopped:?})"
            );
            // Robot 2 unplugged and plugged back.
            firmwares[1].1.reopen.store(true, Ordering::Relaxed);
            let f2 = firmwares[1].1.clone();
            let until = Instant::now() + Duration::from_secs(10);
            while f2.after_reopen.load(Ordering::Relaxed) < 50 {
                assert!(Instant::now() < until, "agent 2 never reopened its port");
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        },
    )
    .await;
}

/// The serial link's thread ends without the agent's own stop (the agent's
/// loop failed before it, or its stop went unacknowledged): the robot,
/// which like the real firmware has no command timeout, still gets the
/// stop command before the port closes. A robot that stands is not sent
/// one. The firmware here answers every line (`d`, `s`) at once.
#[test]
fn a_serial_link_that_ends_without_its_stop_stops_the_robot() {
    use robot_agent::serial::RobotProfile;
    use robot_agent::serial_link::SerialLink;

    let dir = temp_dir("serial-drop");
    for (speeds, want_stop) in [((300, -300), true), ((0, 0), false)] {
        let link = dir.join(format!("tty-{}", speeds.0));
        let firmware = Recorder::answering(&link);
        let profile = RobotProfile::epuck();
        let serial = SerialLink::start(link.to_string_lossy().into_owned(), profile, None).unwrap();
        serial.send(speeds);
        let mut state = serial.state();
        let until = Instant::now() + Duration::from_secs(10);
        while state.borrow_and_update().acknowledged < 1 {
            assert!(
                Instant::now() < until,
                "no acknowledgement: {:?}",
                firmware.lines()
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        // Dropped without `request_stop`: the thread's own end.
        drop(serial);
        let seen = firmware.stop();
        let speed_line = format!("D,{},{}", speeds.0, speeds.1);
        if want_stop {
            assert_eq!(seen, vec![speed_line, "S".to_string()], "moving robot");
        } else {
            assert_eq!(seen, vec![speed_line], "a standing robot gets no stop");
        }
    }
}

/// Replies are matched to their command: a robot that acknowledged its
/// first command twice (a retransmission) and then goes silent does not
/// have the second command acknowledged by the leftover `d`; the leftover
/// bytes are counted.
#[test]
fn a_leftover_acknowledgement_does_not_answer_the_next_command() {
    use robot_agent::serial::RobotProfile;
    use robot_agent::serial_link::SerialLink;

    let dir = temp_dir("serial-leftover");
    let link = dir.join("tty");
    // The first command acknowledged twice, the second time after a
    // pause; then silent.
    let firmware = Recorder::start(&link, |n, _| match n {
        0 => vec![
            (Duration::ZERO, b"d\r\n".to_vec()),
            (Duration::from_millis(20), b"d\r\n".to_vec()),
        ],
        _ => Vec::new(),
    });
    let serial = SerialLink::start(
        link.to_string_lossy().into_owned(),
        RobotProfile::epuck(),
        None,
    )
    .expect("link");
    let mut state = serial.state();
    type State = robot_agent::serial_link::LinkState;
    let wait = |state: &mut tokio::sync::watch::Receiver<State>,
                what: &str,
                done: &dyn Fn(&State) -> bool| {
        let until = Instant::now() + Duration::from_secs(10);
        loop {
            let s = state.borrow_and_update().clone();
            if done(&s) {
                return s;
            }
            assert!(Instant::now() < until, "{what}: {s:?}");
            std::thread::sleep(Duration::from_millis(5));
        }
    };
    serial.send((300, 300));
    wait(&mut state, "first acknowledged", &|s| s.acknowledged == 1);
    // The second acknowledgement is in by now.
    std::thread::sleep(Duration::from_millis(60));
    serial.send((200, 200));
    let s = wait(&mut state, "second answered or failed", &|s| {
        s.acknowledged + s.failures >= 2
    });
    drop(serial);
    let seen = firmware.stop();
    assert_eq!(
        (s.acknowledged, s.failures, s.up),
        (1, 1, false),
        "the silent robot's second command counted as acknowledged: {s:?}"
    );
    assert!(
        s.problem.as_deref().is_some_and(|p| p.contains("no reply")),
        "{s:?}"
    );
    // The first reply's "\n" and the whole second one.
    assert_eq!(s.stale_bytes, 4, "the leftover \\n d\\r\\n: {s:?}");
    assert_eq!(&seen[..2], ["D,300,300", "D,200,200"], "{seen:?}");
}

/// What a fake firmware writes back to the `n`th line (from 0): each
/// reply after its pause.
type Replies = fn(usize, &str) -> Vec<(Duration, Vec<u8>)>;

/// A fake e-puck on a pseudo-terminal: it records every line it gets with
/// the time it came, and answers by its rule.
pub(crate) struct Recorder {
    lines: Arc<Mutex<Vec<(Instant, String)>>>,
    quit: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Recorder {
    /// One that answers every line at once with its lower-case letter
    /// (`d`, `s`), as the firmware does.
    pub(crate) fn answering(link: &Path) -> Self {
        Self::start(link, |_, line| match line.chars().next() {
            Some(c) => vec![(
                Duration::ZERO,
                format!("{}\r\n", c.to_ascii_lowercase()).into_bytes(),
            )],
            None => Vec::new(),
        })
    }

    fn start(link: &Path, replies: Replies) -> Self {
        let (mut master, slave) = open_pty(link);
        let lines: Arc<Mutex<Vec<(Instant, String)>>> = Arc::default();
        let quit = Arc::new(AtomicBool::new(false));
        let thread = {
            let (lines, quit) = (lines.clone(), quit.clone());
            std::thread::spawn(move || {
                let _slave = slave;
                let mut pending = Vec::new();
                let until = Instant::now() + Duration::from_secs(120);
                while !quit.load(Ordering::SeqCst) && Instant::now() < until {
                    let mut chunk = [0u8; 64];
                    match master.read(&mut chunk) {
                        Ok(n) if n > 0 => pending.extend_from_slice(&chunk[..n]),
                        _ => std::thread::sleep(Duration::from_millis(1)),
                    }
                    while let Some(end) = pending.iter().position(|&b| b == b'\r') {
                        let line: Vec<u8> = pending.drain(..=end).collect();
                        let line = String::from_utf8_lossy(&line[..end]).into_owned();
                        let n = lines.lock().unwrap().len();
                        lines.lock().unwrap().push((Instant::now(), line.clone()));
                        for (pause, bytes) in replies(n, &line) {
                            std::thread::sleep(pause);
                            let _ = master.write_all(&bytes);
                        }
                    }
                }
            })
        };
        Self {
            lines,
            quit,
            thread: Some(thread),
        }
    }

    pub(crate) fn lines(&self) -> Vec<(Instant, String)> {
        self.lines.lock().unwrap().clone()
    }

    /// Stops the firmware: the lines it got.
    fn stop(mut self) -> Vec<String> {
        self.halt();
        self.lines().into_iter().map(|(_, l)| l).collect()
    }

    fn halt(&mut self) {
        self.quit.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.halt();
    }
}

/// A line that stops an e-puck.
pub(crate) fn is_stop(line: &str) -> bool {
    line == "S" || line == "D,0,0"
}

/// Processes whose command line holds `needle`.
fn processes_with(needle: &str) -> Vec<u32> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let cmdline = std::fs::read(entry.path().join("cmdline")).unwrap_or_default();
        if String::from_utf8_lossy(&cmdline).contains(needle) {
            found.push(pid);
        }
    }
    found
}

/// Fault rows of the agent's end, measured at the firmware: an e-puck
/// driven by `robot-agent --driver serial` (while the test keeps sending
/// commands, as a controller would) is stopped when its agent gets SIGTERM
/// (the agent's own stop) and when it gets SIGKILL (its stop guard's: the
/// firmware has no command timeout, so without the guard it would drive
/// on). Each within 500 ms of the signal; nothing drives the robot after;
/// the guard exits.
#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn an_agent_killed_or_terminated_leaves_its_serial_robot_stopped() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("serial-kill");
    let (_router, endpoint) = start_router(&dir).expect("router");
    let ns = unique("serial-kill");
    let keys = Keys::new(&ns).expect("keys");
    let session = client_connect(&endpoint, &ns)
        .open()
        .await
        .expect("session");
    let commands = session
        .declare_publisher(keys.cmd_vel(1))
        .await
        .expect("publisher");
    let scn = scenario("fig5");
    let agent = agent_commands(&scn, &endpoint, &ns, 1.0, &dir)
        .into_iter()
        .find(|c| agent_id(c) == 1)
        .expect("agent 1");
    let mut sequence = 0;
    let mut send = || {
        sequence += 1;
        let cmd = protocol::VelocityCommand {
            robot_id: 1,
            sequence,
            frame: sequence,
            stamp_s: protocol::transport::unix_time_s(),
            valid_for_s: 0.5,
            linear_mps: 0.02,
            angular_radps: 0.1,
        };
        commands.put(encode(&cmd)).wait().expect("put");
    };
    for (signal, guard_acts) in [
        (nix::sys::signal::Signal::SIGTERM, false),
        (nix::sys::signal::Signal::SIGKILL, true),
    ] {
        let link = dir.join(format!("epuck-{signal}.tty"));
        let firmware = Recorder::answering(&link);
        let port = link.display().to_string();
        let extra = [
            "--port".into(),
            port.clone(),
            "--protocol".into(),
            "epuck".into(),
        ];
        let args = with_driver(&agent.args, "serial", &extra);
        let log = dir.join(format!("agent-{signal}.log"));
        let mut process = Guard::spawn("agent-1", agent.program, &args, &log).expect("agent");
        // Driving: the firmware has taken moving commands.
        let until = Instant::now() + Duration::from_secs(30);
        while firmware
            .lines()
            .iter()
            .filter(|(_, l)| l.starts_with("D,") && !is_stop(l))
            .count()
            < 10
        {
            assert!(
                Instant::now() < until,
                "{signal}: the robot never drove: {:?}\n{}",
                firmware.lines(),
                std::fs::read_to_string(&log).unwrap_or_default()
            );
            send();
            tokio::time::sleep(Duration::from_millis(33)).await;
        }
        let guard_pids = processes_with(&port);
        assert!(
            guard_pids.iter().any(|&p| p != process.child.id()),
            "{signal}: no stop guard runs for {port}"
        );
        let signalled = Instant::now();
        process.signal(signal);
        // The controller goes on sending for a second.
        while signalled.elapsed() < Duration::from_secs(1) {
            send();
            tokio::time::sleep(Duration::from_millis(33)).await;
        }
        let lines = firmware.lines();
        let after: Vec<&(Instant, String)> =
            lines.iter().filter(|(t, _)| *t >= signalled).collect();
        let stopped = after
            .iter()
            .find(|(_, l)| is_stop(l))
            .map(|(t, _)| t.duration_since(signalled));
        eprintln!("{signal}: stopped {stopped:?} after the signal; lines after: {after:?}");
        let stopped = stopped.unwrap_or_else(|| {
            panic!(
                "{signal}: the robot was never stopped: {after:?}\n{}",
                std::fs::read_to_string(&log).unwrap_or_default()
            )
        });
        assert!(
            stopped < Duration::from_millis(500),
            "{signal}: {stopped:?}"
        );
        let last = &lines.last().expect("lines").1;
        assert!(is_stop(last), "{signal}: driven after its stop: {after:?}");
        // The guard is gone, released or done.
        let until = Instant::now() + Duration::from_secs(5);
        while !processes_with(&port).is_empty() {
            assert!(
                Instant::now() < until,
                "{signal}: the stop guard outlives its agent"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        assert_eq!(
            text.contains("serial-guard"),
            guard_acts,
            "{signal}: whether the guard stopped the robot:\n{text}"
        );
        if guard_acts {
            assert!(text.contains("acknowledged"), "{text}");
        }
        let _ = process.wait_for_exit(Duration::from_secs(5));
    }
}

/// The hardware demo in one command: `rendezvous up
/// scenarios/fig5-serial-fake.toml` starts an emulated e-puck firmware on a
/// pseudo-terminal per robot and the serial agents on them (real time, as
/// the launcher says), and the run converges with no collision; every agent
/// drove its robot through the serial driver and stopped it, and every
/// firmware understood every line and ended with its wheels stopped.
#[test]
fn the_serial_fake_scenario_runs_the_serial_path_in_one_command() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("serial-fake");
    let runs = dir.join("runs");
    let up = tests::Up::start(
        &scenario_path("fig5-serial-fake"),
        &runs,
        &["--speed", "8", "--no-keys", "--no-record"],
    );
    let log = up.log.clone();
    let summary = up.finish(Duration::from_secs(240));
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(text.contains("serial robots run in real time"), "{text}");
    assert_eq!(summary["converged"], true, "{summary}");
    assert_eq!(summary["collisions"], 0, "{summary}");
    assert_eq!(summary["clock"], "realtime", "{summary}");
    let run = tests::run_dir(&runs);
    let commands = std::fs::read_to_string(run.join("commands.txt")).expect("commands.txt");
    for id in 1..=4 {
        let agent = std::fs::read_to_string(run.join(format!("logs/agent-{id}.log"))).unwrap();
        assert!(
            agent.contains("Serial { port:") && agent.contains("protocol: Epuck"),
            "agent {id}: {agent}"
        );
        assert!(agent.contains("robot stopped"), "agent {id}: {agent}");
        let firmware =
            std::fs::read_to_string(run.join(format!("logs/firmware-{id}.log"))).unwrap();
        assert!(
            firmware.contains(&format!(
                "fake firmware of robot {id} down: wheels at 0 0 rad/s, 0 lines it did not understand"
            )),
            "firmware {id}: {firmware}"
        );
        assert!(
            commands.contains(&format!("fake-firmware --id {id} --link")),
            "{commands}"
        );
        // Its link is gone with it.
        assert!(!run.join(format!("robot{id}.tty")).exists());
    }
}
