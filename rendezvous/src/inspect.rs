//! Introspection of a running system, as ROS users know it from `ros2 node
//! list`, `ros2 topic echo` and `ros2 topic hz`: `rendezvous nodes` (the
//! alive nodes, from their liveliness tokens), `rendezvous echo KEY` (every
//! message on a key decoded, one line each) and `rendezvous hz KEY` (rate
//! and gaps). Keys are relative to the namespace (`controller/status`,
//! `robot/*/cmd_vel`, `world/state`); all take the usual connection flags.
//! `rendezvous nodes --cameras` adds the camera graph of several cameras'
//! run: each control unit's latest view, the links and the paper's
//! conditions ([`cameras_report`]).

use protocol::transport::ZenohContext;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use protocol::transport::{run_node, shutdown_signal, ConnectArgs};
use protocol::Role;
use zenoh::handlers::RingChannel;

use viewing::message::decode_any;

/// `rendezvous nodes`.
#[derive(Debug, Clone, clap::Args)]
pub struct NodesOptions {
    /// How long to collect the answers, milliseconds.
    #[arg(long, default_value_t = 1000)]
    pub wait_ms: u64,
    /// Join a lab LAN with its read-only observer's credentials
    /// (`<lab>/clients/observer.json5`).
    #[arg(long, value_name = "DIR", conflicts_with = "zenoh_config")]
    pub lab: Option<std::path::PathBuf>,
    /// Also the camera graph of several cameras: each control unit's
    /// latest view heard in the wait (`unit/*/status`), the cameras that
    /// share two robots or more, and whether the graph is connected,
    /// covers the team, is a tree, neighbours share exactly two robots
    /// and no robot is in three views.
    #[arg(long)]
    pub cameras: bool,
    /// The team, for coverage (`--team 1,2,3,4`). Default: the simulated
    /// world's robots when one runs, else the robots some unit sees (then
    /// a robot no unit sees cannot be named).
    #[arg(long, value_delimiter = ',', requires = "cameras")]
    pub team: Vec<protocol::RobotId>,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// `rendezvous echo`.
#[derive(Debug, Clone, clap::Args)]
pub struct EchoOptions {
    /// The key under the namespace, e.g. `controller/status` or `robot/*/cmd_vel`.
    pub key: String,
    /// One JSON object a line: `{"key", "type", "message"}`.
    #[arg(long)]
    pub json: bool,
    /// Stop after this many messages.
    #[arg(long)]
    pub count: Option<u64>,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Join a lab LAN with its read-only observer's credentials
    /// (`<lab>/clients/observer.json5`).
    #[arg(long, value_name = "DIR", conflicts_with = "zenoh_config")]
    pub lab: Option<std::path::PathBuf>,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// `rendezvous hz`.
#[derive(Debug, Clone, clap::Args)]
pub struct HzOptions {
    /// The key under the namespace, e.g. `world/state`.
    pub key: String,
    /// Report every this many seconds.
    #[arg(long, default_value_t = 2.0)]
    pub window_s: f64,
    /// Stop after this many seconds (then print the whole run's figures).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Join a lab LAN with its read-only observer's credentials
    /// (`<lab>/clients/observer.json5`).
    #[arg(long, value_name = "DIR", conflicts_with = "zenoh_config")]
    pub lab: Option<std::path::PathBuf>,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// `--lab DIR`: the lab's observer credentials.
fn as_observer(lab: &Option<std::path::PathBuf>, connect: &mut ConnectArgs) -> Result<()> {
    if let Some(lab) = lab {
        connect.zenoh_config = Some(crate::lab_folder::observer_config(lab)?);
    }
    Ok(())
}

/// A key relative to the namespace, checked.
fn full_key(namespace: &str, key: &str) -> Result<String> {
    let key = key.trim_matches('/');
    anyhow::ensure!(
        !key.is_empty() && !key.contains("//"),
        "key `{key}`: give one under the namespace, e.g. controller/status"
    );
    Ok(format!("{namespace}/{key}"))
}

/// Ends at Ctrl-C or after `duration_s`.
async fn until_stopped(duration_s: Option<f64>) {
    let limit = async {
        match duration_s {
            Some(s) => tokio::time::sleep(Duration::from_secs_f64(s.max(0.0))).await,
            None => std::future::pending().await,
        }
    };
    tokio::select! {
        _ = limit => {}
        _ = shutdown_signal() => {}
    }
}

/// `rendezvous nodes`: the alive nodes by role and id.
pub fn nodes(mut o: NodesOptions) -> Result<()> {
    as_observer(&o.lab, &mut o.connect)?;
    let with_lab = o.lab.is_some();
    let wait = Duration::from_millis(o.wait_ms);
    run_node(&o.connect, |session, keys| async move {
        let started = Instant::now();
        let heard = match o.cameras {
            true => Some(listen_to_units(&session, &keys).await?),
            false => None,
        };
        let replies = session
            .liveliness()
            .get(format!("{}/alive/**", keys.namespace()))
            .timeout(wait)
            .await
            .zenoh_context("liveliness query")?;
        let mut alive: Vec<(Role, String)> = Vec::new();
        while let Ok(reply) = replies.recv_async().await {
            if let Ok(sample) = reply.result() {
                if let Some((role, id)) = keys.alive_of(sample.key_expr().as_str()) {
                    alive.push((role, id.to_string()));
                }
            }
        }
        alive.sort_by(|a, b| (a.0, natural(&a.1)).cmp(&(b.0, natural(&b.1))));
        alive.dedup();
        println!("{:<12} id", "role");
        for (role, id) in &alive {
            println!("{:<12} {id}", role.as_str());
        }
        eprintln!("{} node(s) alive under {}", alive.len(), keys.namespace());
        if let Some((heard, _subscribers)) = heard {
            tokio::time::sleep(wait.saturating_sub(started.elapsed())).await;
            let heard = heard.lock().map(|h| h.clone()).unwrap_or_default();
            let (team, from) = match (&o.team, &heard.world) {
                (t, _) if !t.is_empty() => (t.clone(), TeamFrom::Given),
                (_, Some(w)) => (w.clone(), TeamFrom::World),
                _ => (Vec::new(), TeamFrom::Seen),
            };
            print!("{}", cameras_report(&heard.units, &team, from));
        }
        if with_lab {
            print_denials(&session, wait).await;
        }
        Ok(())
    })
}

/// What `nodes --cameras` heard: each unit's latest view, and the world's
/// robots if a simulated world runs.
#[derive(Debug, Clone, Default)]
struct Heard {
    units: BTreeMap<String, protocol::UnitStatus>,
    world: Option<Vec<protocol::RobotId>>,
}

type Listening = (
    std::sync::Arc<std::sync::Mutex<Heard>>,
    Vec<zenoh::pubsub::Subscriber<()>>,
);

/// Subscribes to the units' views and the world's state (for its team).
async fn listen_to_units(session: &zenoh::Session, keys: &protocol::Keys) -> Result<Listening> {
    let heard = std::sync::Arc::new(std::sync::Mutex::new(Heard::default()));
    let mut subscribers = Vec::new();
    let h = heard.clone();
    subscribers.push(
        session
            .declare_subscriber(keys.all_unit_status())
            .callback(move |s| {
                // A message that does not decode is left out (a unit of
                // another build says nothing here).
                if let Ok(u) = protocol::decode::<protocol::UnitStatus>(&s.payload().to_bytes()) {
                    if let Ok(mut h) = h.lock() {
                        h.units.insert(u.camera_id.clone(), u);
                    }
                }
            })
            .await
            .zenoh_context("subscribe to the units' views")?,
    );
    let h = heard.clone();
    subscribers.push(
        session
            .declare_subscriber(keys.world_state())
            .callback(move |s| {
                if let Ok(w) = protocol::decode::<protocol::WorldState>(&s.payload().to_bytes()) {
                    if let Ok(mut h) = h.lock() {
                        h.world = Some(w.robots.iter().map(|r| r.pose.id).collect());
                    }
                }
            })
            .await
            .zenoh_context("subscribe to the world's state")?,
    );
    Ok((heard, subscribers))
}

/// Where the team of [`cameras_report`] comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TeamFrom {
    /// `--team`.
    Given,
    /// The simulated world's robots.
    World,
    /// Nobody said: the robots some unit sees.
    Seen,
}

fn ids(r: &[protocol::RobotId]) -> String {
    if r.is_empty() {
        return "-".into();
    }
    r.iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(" ")
}

fn yes(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "NO"
    }
}

/// The camera graph of the units' latest views (`G_c`: two cameras
/// linked when they share two robots or more), as `nodes --cameras`
/// prints it: a row per unit, the links, then each of the paper's
/// conditions (connected and covered: Proposition 1, local stability; a
/// tree, exactly two shared, no robot in three views: Corollary 1, global
/// convergence). `team` empty: the robots some unit sees.
pub fn cameras_report(
    units: &BTreeMap<String, protocol::UnitStatus>,
    team: &[protocol::RobotId],
    from: TeamFrom,
) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    if units.is_empty() {
        out.push_str(
            "camera graph: no control unit's view heard (one camera's centralised controller, \
             or no unit running)\n",
        );
        return out;
    }
    let cameras: Vec<String> = units.keys().cloned().collect();
    let mut team = team.to_vec();
    if team.is_empty() {
        team = units
            .values()
            .flat_map(|u| u.seen.iter().copied())
            .collect();
        team.sort_unstable();
        team.dedup();
    }
    let mut watch = system::cameras::CamerasWatch::new(&team, &cameras);
    for u in units.values() {
        watch.on_view(u.clone());
    }
    let s = watch.summary();
    let _ = writeln!(out, "camera graph (each control unit's latest view):");
    let _ = writeln!(
        out,
        "{:<12} {:>8} {:>10}  {:<20} driven",
        "camera", "frame", "V_j (m^2)", "seen"
    );
    for u in units.values() {
        let _ = writeln!(
            out,
            "{:<12} {:>8} {:>10.3e}  {:<20} {}",
            u.camera_id,
            u.frame,
            u.cost_m2,
            ids(&u.seen),
            ids(&u.driven)
        );
    }
    if s.links.is_empty() {
        let _ = writeln!(out, "links: none (no two cameras share two robots)");
    }
    for (a, b, shared) in &s.links {
        let _ = writeln!(out, "link {a} - {b}: shares {}", ids(shared));
    }
    let team_from = match from {
        TeamFrom::Given => "--team",
        TeamFrom::World => "the world's robots",
        TeamFrom::Seen => "the robots seen; give --team to check the others",
    };
    let _ = writeln!(out, "connected: {}", yes(s.connected));
    let _ = writeln!(
        out,
        "covered: {} (team {}: {team_from}){}",
        yes(s.covered),
        ids(&team),
        match s.uncovered.is_empty() {
            true => String::new(),
            false => format!("; no camera sees {}", ids(&s.uncovered)),
        }
    );
    let _ = writeln!(out, "tree: {}", yes(s.tree));
    let _ = writeln!(out, "exactly two shared: {}", yes(s.exactly_two_shared));
    let _ = writeln!(out, "no robot in three views: {}", yes(s.no_triple_overlap));
    let _ = writeln!(
        out,
        "V = {:.3e} m^2; locally stable (connected, covered): {}; globally convergent (and a tree, two shared, no triple): {}",
        s.cost_m2,
        yes(s.connected && s.covered),
        yes(s.connected && s.covered && s.tree && s.exactly_two_shared && s.no_triple_overlap)
    );
    out
}

/// The lab router's access-control denials (its metrics; the router needs
/// Zenoh's `stats`, which this build's routers have).
async fn print_denials(session: &zenoh::Session, wait: Duration) {
    let selector = format!(
        "{}?compression=false;descriptors=false;per_link=false;disconnected=true",
        lab::ROUTER_METRICS
    );
    let replies = match session.get(selector).timeout(wait).await {
        Ok(r) => r,
        Err(e) => {
            eprintln!("the router's metrics: {e}");
            return;
        }
    };
    let mut text = None;
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            text = Some(String::from_utf8_lossy(&sample.payload().to_bytes()).into_owned());
        }
    }
    let Some(text) = text else {
        eprintln!(
            "the router's metrics did not answer (a lab router of this version answers the observer)"
        );
        return;
    };
    let denied = denials(&text);
    println!();
    println!("denied by the lab's access control, since the router started:");
    if denied.is_empty() {
        println!("  nothing");
    }
    for d in &denied {
        let how = if d.direction == "rx" {
            "sent by it, dropped"
        } else {
            "not delivered to it"
        };
        println!(
            "  {:<16} {:>8} {:<10} ({how})",
            d.subject, d.count, d.message
        );
    }
}

/// Messages the lab router's access control denied, by the client's
/// certificate (`subject`), the message type and the direction (`rx`: the
/// client sent it; `tx`: the router would have sent it to the client).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Denial {
    /// The client's certificate common name (`agent-2`), or its Zenoh id
    /// when it has none.
    pub subject: String,
    /// `put`, `query`, `declare`, ...
    pub message: String,
    /// `rx` or `tx`, as the router sees it.
    pub direction: String,
    /// How many, since the router started.
    pub count: u64,
}

/// The access-control denials in the router's metrics (OpenMetrics text,
/// Zenoh 1.10's `stats`, asked per transport and with the disconnected
/// ones): the `_count` lines of the
/// `zenoh_{rx,tx}_network_message_dropped_payload_per_transport_bytes`
/// histograms whose `reason` is `access-control`, summed per subject
/// (`remote_cn`), message and direction. The totals without a transport
/// and lines it cannot read are skipped.
pub fn denials(metrics: &str) -> Vec<Denial> {
    let mut out: std::collections::BTreeMap<(String, String, String), u64> = Default::default();
    for line in metrics.lines() {
        let Some((name, labels, value)) = metric_line(line) else {
            continue;
        };
        let direction = match name.strip_prefix("zenoh_") {
            Some(n)
                if n.ends_with("_network_message_dropped_payload_per_transport_bytes_count") =>
            {
                &n[..2]
            }
            _ => continue,
        };
        let label = |k: &str| labels.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone());
        if label("reason").as_deref() != Some("access-control") {
            continue;
        }
        let Ok(count) = value.parse::<f64>() else {
            continue;
        };
        let subject = label("remote_cn")
            .filter(|c| !c.is_empty())
            .or_else(|| label("remote_zid"))
            .unwrap_or_else(|| "(unknown)".into());
        let key = (
            subject,
            label("message").unwrap_or_default(),
            direction.to_string(),
        );
        *out.entry(key).or_default() += count as u64;
    }
    out.into_iter()
        .filter(|(_, count)| *count > 0)
        .map(|((subject, message, direction), count)| Denial {
            subject,
            message,
            direction,
            count,
        })
        .collect()
}

/// A metric's labels, names and values.
type Labels = Vec<(String, String)>;

/// `name{k="v",...} value`: the name, the labels (unescaped) and the value.
fn metric_line(line: &str) -> Option<(&str, Labels, &str)> {
    if line.starts_with('#') {
        return None;
    }
    let (name, rest) = match line.find('{') {
        Some(i) => (&line[..i], &line[i + 1..]),
        None => {
            let (name, value) = line.split_once(' ')?;
            return Some((name, Vec::new(), value.split(' ').next()?));
        }
    };
    let mut labels = Vec::new();
    let mut chars = rest.char_indices();
    let end = loop {
        // `}` or `key="value"` then `,` or `}`.
        let (i, c) = chars.next()?;
        match c {
            '}' => break i,
            ',' | ' ' => continue,
            _ => {
                let start = i;
                let eq = rest[start..].find("=\"")? + start;
                let key = rest[start..eq].to_string();
                for _ in start..eq + 1 {
                    chars.next();
                }
                let mut value = String::new();
                loop {
                    let (_, c) = chars.next()?;
                    match c {
                        '"' => break,
                        '\\' => match chars.next()?.1 {
                            'n' => value.push('\n'),
                            other => value.push(other),
                        },
                        other => value.push(other),
                    }
                }
                labels.push((key, value));
            }
        }
    };
    let value = rest[end + 1..].trim().split(' ').next()?;
    Some((name, labels, value))
}

/// Ids sort as numbers where they are numbers (agent 2 before agent 10).
fn natural(id: &str) -> (u64, &str) {
    (id.parse().unwrap_or(u64::MAX), id)
}

/// How many messages `echo` and `hz` hold for a reader that falls behind
/// (then the oldest go).
const READER_RING: usize = 4096;

/// `rendezvous echo`: every message on a key, decoded (a reader that falls
/// more than [`READER_RING`] messages behind loses the oldest: it never
/// holds up the system).
pub fn echo(mut o: EchoOptions) -> Result<()> {
    as_observer(&o.lab, &mut o.connect)?;
    run_node(&o.connect, |session, keys| async move {
        let key = full_key(keys.namespace(), &o.key)?;
        let prefix = format!("{}/", keys.namespace());
        // A ring: a reader that falls behind (a paused pager) loses the
        // oldest messages here and never holds up the publishers.
        let sub = session
            .declare_subscriber(&key)
            .with(RingChannel::new(READER_RING))
            .await
            .zenoh_context(format_args!("subscribe {key}"))?;
        let stop = until_stopped(o.duration_s);
        tokio::pin!(stop);
        let (mut shown, mut undecodable) = (0u64, 0u64);
        while o.count.is_none_or(|c| shown < c) {
            let sample = tokio::select! {
                _ = &mut stop => break,
                s = sub.recv_async() => s.zenoh_context("zenoh")?,
            };
            let at = sample.key_expr().as_str();
            let rel = at.strip_prefix(&prefix).unwrap_or(at);
            match decode_any(&sample.payload().to_bytes()) {
                Ok((name, value, _)) => {
                    shown += 1;
                    if o.json {
                        let line =
                            serde_json::json!({ "key": rel, "type": name, "message": value });
                        println!("{line}");
                    } else {
                        println!("{rel} {name}: {value}");
                    }
                }
                Err(e) => {
                    undecodable += 1;
                    eprintln!("{rel}: undecodable ({e})");
                }
            }
        }
        eprintln!("{shown} message(s), {undecodable} undecodable");
        Ok(())
    })
}

/// The rate and gaps of a run of arrivals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rate {
    /// Messages counted.
    pub messages: u64,
    /// Messages per second between the first and the last.
    pub hz: f64,
    /// Shortest gap, seconds.
    pub min_gap_s: f64,
    /// Longest gap, seconds.
    pub max_gap_s: f64,
}

/// Rate and gaps of arrival times (seconds, increasing).
pub fn rate(times: &[f64]) -> Option<Rate> {
    let (first, last) = (*times.first()?, *times.last()?);
    let gaps = times.windows(2).map(|w| w[1] - w[0]);
    let (min, max) = gaps.fold((f64::INFINITY, 0.0f64), |(a, b), g| (a.min(g), b.max(g)));
    (times.len() >= 2 && last > first).then(|| Rate {
        messages: times.len() as u64,
        hz: (times.len() - 1) as f64 / (last - first),
        min_gap_s: min,
        max_gap_s: max,
    })
}

fn print_rate(label: &str, r: Option<Rate>) {
    match r {
        Some(r) => println!(
            "{label}: {:.2} Hz over {} messages, gaps {:.1} to {:.1} ms",
            r.hz,
            r.messages,
            r.min_gap_s * 1e3,
            r.max_gap_s * 1e3
        ),
        None => println!("{label}: fewer than two messages"),
    }
}

/// `rendezvous hz`: the rate of a key, per window and over the whole run.
pub fn hz(mut o: HzOptions) -> Result<()> {
    as_observer(&o.lab, &mut o.connect)?;
    anyhow::ensure!(
        o.window_s > 0.0 && o.window_s.is_finite(),
        "--window-s must be positive"
    );
    run_node(&o.connect, |session, keys| async move {
        let key = full_key(keys.namespace(), &o.key)?;
        let sub = session
            .declare_subscriber(&key)
            .with(RingChannel::new(READER_RING))
            .await
            .zenoh_context(format_args!("subscribe {key}"))
            .context("hz")?;
        let stop = until_stopped(o.duration_s);
        tokio::pin!(stop);
        let start = Instant::now();
        let mut window = tokio::time::interval(Duration::from_secs_f64(o.window_s));
        window.tick().await;
        let (mut all, mut recent) = (Vec::new(), Vec::new());
        loop {
            tokio::select! {
                _ = &mut stop => break,
                _ = window.tick() => {
                    print_rate(&format!("last {:.1} s", o.window_s), rate(&recent));
                    recent.clear();
                }
                s = sub.recv_async() => {
                    s.zenoh_context("zenoh")?;
                    let t = start.elapsed().as_secs_f64();
                    all.push(t);
                    recent.push(t);
                }
            }
        }
        print_rate("whole run", rate(&all));
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(
        camera: &str,
        frame: u64,
        seen: &[u32],
        driven: &[u32],
        cost: f64,
    ) -> (String, protocol::UnitStatus) {
        (
            camera.to_string(),
            protocol::UnitStatus {
                camera_id: camera.into(),
                frame,
                stamp_s: frame as f64 * 0.1,
                seen: seen.to_vec(),
                driven: driven.to_vec(),
                cost_m2: cost,
            },
        )
    }

    /// By hand: a and b share {2, 3} (a link), b and c share {4} alone
    /// (no link, and not exactly two), so c is cut off; robot 6 of the
    /// team is in nobody's view. Then a path a - b - c, each link of two
    /// robots, every robot seen, none in three views: every condition.
    #[test]
    fn the_camera_graph_report_by_hand() {
        let units: BTreeMap<_, _> = [
            view("a", 10, &[1, 2, 3], &[1, 2, 3], 0.01),
            view("b", 11, &[2, 3, 4], &[2, 3], 0.02),
            view("c", 9, &[4, 5], &[], 0.0),
        ]
        .into_iter()
        .collect();
        let got = cameras_report(&units, &[1, 2, 3, 4, 5, 6], TeamFrom::Given);
        let want = "\
camera graph (each control unit's latest view):
camera          frame  V_j (m^2)  seen                 driven
a                  10   1.000e-2  1 2 3                1 2 3
b                  11   2.000e-2  2 3 4                2 3
c                   9    0.000e0  4 5                  -
link a - b: shares 2 3
connected: NO
covered: NO (team 1 2 3 4 5 6: --team); no camera sees 6
tree: NO
exactly two shared: NO
no robot in three views: yes
V = 3.000e-2 m^2; locally stable (connected, covered): NO; globally convergent (and a tree, two shared, no triple): NO
";
        assert_eq!(got, want, "{got}");
        let path: BTreeMap<_, _> = [
            view("a", 1, &[1, 2, 3], &[1, 2, 3], 0.0),
            view("b", 1, &[2, 3, 4, 5], &[2, 3, 4, 5], 0.0),
            view("c", 1, &[4, 5, 6], &[4, 5, 6], 0.0),
        ]
        .into_iter()
        .collect();
        let got = cameras_report(&path, &[], TeamFrom::Seen);
        for line in [
            "link a - b: shares 2 3\n",
            "link b - c: shares 4 5\n",
            "connected: yes\n",
            "covered: yes (team 1 2 3 4 5 6: the robots seen; give --team to check the others)\n",
            "tree: yes\n",
            "exactly two shared: yes\n",
            "no robot in three views: yes\n",
            "globally convergent (and a tree, two shared, no triple): yes\n",
        ] {
            assert!(got.contains(line), "{line:?} in\n{got}");
        }
        // A triangle of links is no tree.
        let cycle: BTreeMap<_, _> = [
            view("a", 1, &[1, 2, 5, 6], &[], 0.0),
            view("b", 1, &[1, 2, 3, 4], &[], 0.0),
            view("c", 1, &[3, 4, 5, 6], &[], 0.0),
        ]
        .into_iter()
        .collect();
        let got = cameras_report(&cycle, &[], TeamFrom::World);
        assert!(
            got.contains("connected: yes\ncovered: yes") && got.contains("tree: NO\n"),
            "{got}"
        );
        assert!(cameras_report(&BTreeMap::new(), &[], TeamFrom::Seen)
            .contains("no control unit's view heard"));
    }

    #[test]
    fn rates_by_hand() {
        let r = rate(&[0.0, 0.1, 0.2, 0.5]).expect("a rate");
        assert_eq!(r.messages, 4);
        assert!((r.hz - 6.0).abs() < 1e-12);
        assert!((r.min_gap_s - 0.1).abs() < 1e-12 && (r.max_gap_s - 0.3).abs() < 1e-12);
        assert_eq!(rate(&[1.0]), None);
        assert_eq!(rate(&[]), None);
    }

    #[test]
    fn denials_are_read_from_the_routers_metrics() {
        // As Zenoh 1.10's stats encode them (labels abridged).
        let text = concat!(
            "# TYPE zenoh_rx_network_message_dropped_payload_per_transport_bytes histogram\n",
            "zenoh_rx_network_message_dropped_payload_per_transport_bytes_count{local_id=\"a1\",remote_zid=\"b2\",remote_cn=\"agent-2\",priority=\"data\",message=\"put\",protocol=\"tls\",reason=\"access-control\",disconnected=\"false\"} 3\n",
            "zenoh_rx_network_message_dropped_payload_per_transport_bytes_sum{local_id=\"a1\",remote_cn=\"agent-2\",message=\"put\",reason=\"access-control\"} 162\n",
            "zenoh_rx_network_message_dropped_payload_per_transport_bytes_count{remote_cn=\"agent-2\",priority=\"real_time\",message=\"put\",reason=\"access-control\",disconnected=\"true\"} 2\n",
            "zenoh_rx_network_message_dropped_payload_bytes_count{local_id=\"a1\",priority=\"data\",message=\"put\",reason=\"access-control\"} 5\n",
            "zenoh_tx_network_message_dropped_payload_per_transport_bytes_count{remote_zid=\"c3\",remote_cn=\"\",message=\"declare\",reason=\"access-control\"} 1\n",
            "zenoh_tx_network_message_dropped_payload_per_transport_bytes_count{remote_cn=\"camera\",message=\"put\",reason=\"congestion\"} 9\n",
            "zenoh_rx_network_message_dropped_payload_per_transport_bytes_count{remote_cn=\"we\\\"ird\",message=\"query\",reason=\"access-control\"} 0\n",
            "garbage line\n",
            "# EOF\n",
        );
        assert_eq!(
            super::denials(text),
            vec![
                super::Denial {
                    subject: "agent-2".into(),
                    message: "put".into(),
                    direction: "rx".into(),
                    count: 5,
                },
                super::Denial {
                    subject: "c3".into(),
                    message: "declare".into(),
                    direction: "tx".into(),
                    count: 1,
                },
            ]
        );
        let (_, labels, value) =
            super::metric_line("m{a=\"x\\\"y\",b=\"z\"} 4 1700000000").unwrap();
        assert_eq!(labels[0], ("a".into(), "x\"y".into()));
        assert_eq!((labels[1].1.as_str(), value), ("z", "4"));
    }

    #[test]
    fn keys_are_relative_to_the_namespace() {
        assert_eq!(
            full_key("ns/a", "/controller/status").unwrap(),
            "ns/a/controller/status"
        );
        assert!(full_key("ns", "").is_err());
        assert!(full_key("ns", "a//b").is_err());
    }
}
