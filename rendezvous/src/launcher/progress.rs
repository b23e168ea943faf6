//! The supervisor of a running system: what the launcher watches
//! ([`Watch`]: the controller's status, the world's state, every node's
//! report and liveliness), what it has seen ([`Progress`], also the
//! progress line), and the loop ([`supervise`]) that ends the run when a
//! node exits, the world leaves a subset run, the time is up or Ctrl-C
//! comes; Enter on standard input latches the emergency stop meanwhile.

use protocol::transport::ZenohContext;
use std::collections::{BTreeMap, BTreeSet};
use std::io::IsTerminal;
use std::time::Duration;

use anyhow::Result;
use protocol::transport::decode_sample;
use protocol::{ControllerStatus, Keys, NodeStatus, Role, UnitStatus, WorldState};
use tokio::time::{interval, sleep, Instant};
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::sample::{Sample, SampleKind};
use zenoh::Session;

use super::sidecar::{take_ended, Node};

/// What the launcher has seen of the run.
#[derive(Debug, Default)]
pub(super) struct Progress {
    name: String,
    agents: usize,
    estopped: bool,
    sim_t: f64,
    step: u8,
    err: f64,
    stall: String,
    motion: String,
    /// The controller has every robot at its start pose (`rendezvous
    /// start`).
    positioned: bool,
    alive: BTreeSet<(Role, String)>,
    world_seen: bool,
    /// Every node's last report, by `<role>-<id>`.
    pub reports: BTreeMap<String, NodeStatus>,
    /// Several cameras: the units' views and the camera graph.
    pub cameras: Option<system::cameras::CamerasWatch>,
}

impl Progress {
    /// Nothing seen yet of scenario `name` with `agents` robots.
    pub fn new(name: &str, agents: usize) -> Self {
        Self {
            name: name.into(),
            agents,
            err: f64::NAN,
            ..Self::default()
        }
    }

    fn on_status(&mut self, st: &ControllerStatus) {
        self.estopped = st.estopped;
        self.step = st.step;
        self.err = st.formation_error_percent.unwrap_or(f64::NAN);
        self.stall = stall_note(st);
        self.motion = motion_note(st);
        self.positioned |= st.positioning.is_some_and(|p| p.done);
    }

    fn on_report(&mut self, r: NodeStatus) {
        self.reports.insert(format!("{}-{}", r.role, r.id), r);
    }

    fn on_alive(&mut self, role: Role, id: &str, put: bool) {
        self.world_seen |= role == Role::World;
        if put {
            self.alive.insert((role, id.to_string()));
        } else {
            self.alive.remove(&(role, id.to_string()));
        }
    }

    /// A world was seen and is gone.
    fn world_left(&self) -> bool {
        self.world_seen && !self.alive.iter().any(|(r, _)| *r == Role::World)
    }

    /// The progress line.
    pub fn line(&self) -> String {
        let agents = self.alive.iter().filter(|(r, _)| *r == Role::Agent).count();
        let held = if self.estopped { "  E-STOPPED" } else { "" };
        // Several cameras: no controller status; the units' graph and cost.
        if let Some(c) = self.cameras.as_ref().map(|c| c.summary()) {
            let seen: Vec<String> = c
                .seen
                .iter()
                .map(|(id, robots)| format!("{id} {robots:?}"))
                .collect();
            let graph = match (c.connected, c.covered) {
                (true, true) => "connected, covered".to_string(),
                _ if !c.covered => format!("robots {:?} uncovered", c.uncovered),
                _ => "NOT connected".to_string(),
            };
            return format!(
                "[{}] t = {:7.1} s  V = {:.2e} m^2  {}  ({graph})  robots alive {agents}/{}{held}",
                self.name,
                self.sim_t,
                c.cost_m2,
                seen.join("  "),
                self.agents
            );
        }
        format!(
            "[{}] t = {:7.1} s  step {}{}  formation error {:7.3}%  robots alive {agents}/{}{held}{}",
            self.name, self.sim_t, self.step, self.motion, self.err, self.agents, self.stall
        )
    }
}

/// The progress line's note of a travelling formation: its phase, the
/// path's time and the centre it is bound for; or of the way to the start
/// poses (empty without either).
pub(crate) fn motion_note(st: &ControllerStatus) -> String {
    if let Some(p) = st.positioning {
        return match p.done {
            true => "  at the start poses".into(),
            false => format!(
                "  to the start poses: {} to go, worst {:.1} cm, {:.0} deg",
                p.remaining,
                100.0 * p.worst_distance_m,
                p.worst_heading_deg
            ),
        };
    }
    let Some(m) = st.motion else {
        return String::new();
    };
    let [x, y] = m.centre_m;
    match m.phase {
        protocol::MotionPhase::Forming => {
            format!("  forming, moving off in {:.0} s", -m.path_time_s)
        }
        protocol::MotionPhase::Moving => {
            format!("  moving {:.0} s, centre ({x:.3}, {y:.3}) m", m.path_time_s)
        }
        protocol::MotionPhase::Done => format!("  path done, centre ({x:.3}, {y:.3}) m"),
    }
}

/// The progress line's stall note: how long, and who holds whom back
/// (empty while the formation error falls).
pub(crate) fn stall_note(st: &ControllerStatus) -> String {
    let Some(s) = st.stalled_s else {
        return String::new();
    };
    let held: Vec<String> = st
        .robots
        .iter()
        .filter_map(|r| r.held_by.map(|b| format!("{} by {b}", r.id)))
        .collect();
    if held.is_empty() {
        format!("  STALLED {s:.0} s")
    } else {
        format!("  STALLED {s:.0} s, held back: {}", held.join(", "))
    }
}

type Sub = Subscriber<FifoChannelHandler<Sample>>;

/// The launcher's subscriptions, and its operator's console token.
pub(super) struct Watch {
    status: Sub,
    world: Sub,
    nodes: Sub,
    units: Sub,
    alive: Sub,
    _console: LivelinessToken,
}

impl Watch {
    /// Subscribes through `session` and declares the console.
    pub async fn open(session: &Session, keys: &Keys) -> Result<Self> {
        let sub = |key: String| async move {
            session.declare_subscriber(key).await.zenoh_context("zenoh")
        };
        Ok(Self {
            status: sub(keys.controller_status()).await?,
            world: sub(keys.world_state()).await?,
            nodes: sub(keys.all_node_status()).await?,
            units: sub(keys.all_unit_status()).await?,
            alive: session
                .liveliness()
                .declare_subscriber(format!("{}/alive/**", keys.namespace()))
                .history(true)
                .await
                .zenoh_context("zenoh")?,
            _console: session
                .liveliness()
                .declare_token(keys.console(&session.zid().to_string()))
                .await
                .zenoh_context("the console's liveliness token")?,
        })
    }

    /// The final reports the nodes publish as they shut down (300 ms).
    pub async fn final_reports(&self, progress: &mut Progress) {
        let until = Instant::now() + Duration::from_millis(300);
        while let Ok(Ok(s)) = tokio::time::timeout_at(until, self.nodes.recv_async()).await {
            if let Ok(r) = decode_sample::<NodeStatus>(&s) {
                progress.on_report(r);
            }
        }
    }
}

/// How a run ended.
#[derive(Debug, Default)]
pub(super) struct Outcome {
    /// What went wrong (empty for a clean run).
    pub failures: Vec<String>,
    /// Stopped by Ctrl-C.
    pub interrupted: bool,
}

/// What the supervisor is told.
pub(super) struct Supervision<'a> {
    /// The session the emergency stop is sent through.
    pub session: &'a Session,
    /// The run's keys.
    pub keys: &'a Keys,
    /// Give up after this many wall seconds.
    pub limit_s: f64,
    /// The run has a world (without one, it ends when the world it served leaves).
    pub with_world: bool,
    /// Read standard input for the emergency stop.
    pub keys_on_stdin: bool,
}

/// Watches the run until it ends; see the module's text.
pub(super) async fn supervise(
    nodes: &mut Vec<Node>,
    watch: &Watch,
    progress: &mut Progress,
    how: Supervision<'_>,
) -> Outcome {
    let mut out = Outcome::default();
    let mut key_lines = how.keys_on_stdin.then(stdin_lines);
    if key_lines.is_some() && std::io::stdin().is_terminal() {
        eprintln!(
            "Enter: emergency stop of every robot (latched); r Enter: resume; Ctrl-C: end the run"
        );
    }
    let tty = std::io::stderr().is_terminal();
    let mut ticker = interval(Duration::from_millis(if tty { 250 } else { 10_000 }));
    let deadline = Instant::now() + Duration::from_secs_f64(how.limit_s);
    let sigint = protocol::transport::shutdown_signal();
    tokio::pin!(sigint);
    loop {
        // A node that exited ends the run: the world when it is done, any other as a failure.
        if let Some((n, status)) = take_ended(nodes) {
            if n.role != Role::World || !(status.success() || status.code() == Some(2)) {
                let name = &n.name;
                out.failures
                    .push(format!("{name} exited with {status} (see logs/{name}.log)"));
            }
            break;
        }
        // A subset run ends when the world it served has left, and a run
        // to the start poses without a world (real robots) once the
        // controller has them all there (the world ends its own).
        if !how.with_world && progress.world_left() {
            eprintln!("the world left; stopping");
            break;
        }
        if !how.with_world && progress.positioned {
            eprintln!("every robot is at its start pose; stopping");
            break;
        }
        tokio::select! {
            _ = &mut sigint => { out.interrupted = true; break; }
            _ = tokio::time::sleep_until(deadline) => {
                out.failures.push(format!("timed out after {:.0} s", how.limit_s));
                break;
            }
            s = watch.status.recv_async() => if let Ok(Ok(st)) = s.map(|s| decode_sample::<ControllerStatus>(&s)) {
                progress.on_status(&st);
            },
            s = watch.world.recv_async() => if let Ok(Ok(w)) = s.map(|s| decode_sample::<WorldState>(&s)) {
                progress.sim_t = w.time_s;
            },
            s = watch.nodes.recv_async() => if let Ok(Ok(r)) = s.map(|s| decode_sample::<NodeStatus>(&s)) {
                progress.on_report(r);
            },
            s = watch.units.recv_async() => if let Ok(Ok(v)) = s.map(|s| decode_sample::<UnitStatus>(&s)) {
                if let Some(c) = progress.cameras.as_mut() {
                    c.on_view(v);
                }
            },
            s = watch.alive.recv_async() => if let Ok(s) = s {
                if let Some((role, id)) = how.keys.alive_of(s.key_expr().as_str()) {
                    progress.on_alive(role, id, s.kind() == SampleKind::Put);
                }
            },
            line = async { key_lines.as_mut().expect("guarded").recv().await }, if key_lines.is_some() => match line {
                None => key_lines = None,
                Some(line) => on_key(&line, how.session, how.keys).await,
            },
            _ = ticker.tick() => {
                let line = progress.line();
                if tty { eprint!("\r{line}   "); } else { eprintln!("{line}"); }
            }
            _ = sleep(Duration::from_millis(50)) => {}
        }
    }
    if tty {
        eprintln!();
    }
    out
}

/// Lines typed on standard input, read on a thread of their own (the
/// channel closes at its end).
fn stdin_lines() -> tokio::sync::mpsc::UnboundedReceiver<String> {
    let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::stdin().lock().lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// A typed line's emergency stop: `r` or `resume` releases, anything else
/// (Enter alone) latches.
fn key_engages(line: &str) -> bool {
    !matches!(line.trim(), "r" | "R" | "resume")
}

/// Sends the emergency stop a typed line asks for, and says so.
async fn on_key(line: &str, session: &Session, keys: &Keys) {
    let engage = key_engages(line);
    let reason = if engage {
        "Enter in rendezvous up"
    } else {
        "r in rendezvous up"
    };
    match crate::estop::send(session, keys, engage, reason).await {
        Ok(()) if engage => eprintln!(
            "\nEMERGENCY STOP: every robot stopped and held (r Enter, or `rendezvous resume`, releases it)"
        ),
        Ok(()) => eprintln!("\nemergency stop released"),
        Err(e) => eprintln!("\nthe emergency stop could not be sent: {e:#}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enter_latches_and_r_releases() {
        assert!(key_engages(""));
        assert!(key_engages("stop"));
        assert!(!key_engages(" r "));
        assert!(!key_engages("resume"));
    }

    #[test]
    fn the_progress_line_counts_alive_agents_and_forgets_the_gone() {
        let mut p = Progress::new("fig5", 4);
        p.on_alive(Role::Agent, "1", true);
        p.on_alive(Role::Agent, "2", true);
        p.on_alive(Role::World, "0", true);
        p.on_alive(Role::Agent, "2", false);
        p.sim_t = 12.3;
        assert_eq!(
            p.line(),
            "[fig5] t =    12.3 s  step 0  formation error     NaN%  robots alive 1/4"
        );
        assert!(!p.world_left());
        p.on_alive(Role::World, "0", false);
        assert!(p.world_left());
    }

    /// Several cameras: the line shows each unit's robots, the graph's
    /// state and `V`, not the centralised controller's step.
    #[test]
    fn the_progress_line_of_several_cameras_shows_the_graph() {
        let mut p = Progress::new("two-cameras", 4);
        let cams = ["left".to_string(), "right".to_string()];
        p.cameras = Some(system::cameras::CamerasWatch::new(&[1, 2, 3, 4], &cams));
        let view = |camera: &str, seen: Vec<u32>, cost: f64| UnitStatus {
            camera_id: camera.into(),
            frame: 1,
            stamp_s: 0.1,
            driven: seen.clone(),
            seen,
            cost_m2: cost,
        };
        let c = p.cameras.as_mut().expect("cameras");
        c.on_view(view("left", vec![1, 2, 3], 0.001));
        c.on_view(view("right", vec![2, 3, 4], 0.0005));
        p.sim_t = 5.0;
        assert_eq!(
            p.line(),
            "[two-cameras] t =     5.0 s  V = 1.50e-3 m^2  left [1, 2, 3]  right [2, 3, 4]  \
             (connected, covered)  robots alive 0/4"
        );
        let c = p.cameras.as_mut().expect("cameras");
        c.on_view(view("right", vec![3], 0.0));
        assert!(p.line().contains("(robots [4] uncovered)"), "{}", p.line());
    }

    #[test]
    fn the_progress_line_says_where_a_travelling_formation_is() {
        let mut st: ControllerStatus = serde_json::from_value(serde_json::json!({
            "frame": 1, "capture_time_s": 0.1, "step": 1, "homography": null,
            "target_homography": null, "scale": null, "rotation": null,
            "formation_error_percent": 0.25, "distance_error_percent": null,
            "robots": [], "missing": [], "unknown": [], "offline": [], "error": null,
            "stalled_s": null, "estopped": false,
            "motion": {"phase": "moving", "path_time_s": 12.4, "centre_m": [0.5, 0.75], "rotation_rad": 0.0},
            "counters": {"received": 0, "invalid": 0, "dropped": 0, "sent": 0}
        }))
        .expect("a status");
        let mut p = Progress::new("moving-circle", 4);
        p.on_status(&st);
        assert_eq!(
            p.line(),
            "[moving-circle] t =     0.0 s  step 1  moving 12 s, centre (0.500, 0.750) m  \
             formation error   0.250%  robots alive 0/4"
        );
        st.motion.as_mut().expect("motion").phase = protocol::MotionPhase::Forming;
        st.motion.as_mut().expect("motion").path_time_s = -40.0;
        assert_eq!(motion_note(&st), "  forming, moving off in 40 s");
        st.motion = None;
        assert_eq!(motion_note(&st), "");
        st.positioning = Some(protocol::PositioningStatus {
            done: false,
            remaining: 2,
            worst_distance_m: 0.0321,
            worst_heading_deg: 40.2,
        });
        assert_eq!(
            motion_note(&st),
            "  to the start poses: 2 to go, worst 3.2 cm, 40 deg"
        );
        p.on_status(&st);
        assert!(!p.positioned);
        st.positioning.as_mut().expect("positioning").done = true;
        assert_eq!(motion_note(&st), "  at the start poses");
        p.on_status(&st);
        assert!(p.positioned);
    }
}
