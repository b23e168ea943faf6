//! `rendezvous teleop --robot ID`: a person drives one robot (a
//! formation's leader, `[leader]` in the controller's file) from the
//! terminal, or a ROS 2 `geometry_msgs/Twist` topic does.
//!
//! - **Keys** ([`robot_agent::teleop`]): the arrows or `w a s d x`, space
//!   to stop, `q` or Ctrl-C to quit. On a terminal, standard input is put
//!   in raw mode (and restored); from a pipe, the same characters are read
//!   as they come, so a script can drive it.
//! - **A ROS 2 topic** (`--twist-key`): each `Twist` (CDR, as
//!   zenoh-bridge-ros2dds puts a topic, e.g. `teleop/cmd_vel` for
//!   `teleop_twist_keyboard --ros-args -r cmd_vel:=/teleop/cmd_vel`) sets
//!   the velocity; one older than `--twist-timeout-ms` stops the robot
//!   (a ROS 2 teleop publishes while keys are held).
//!
//! - **A script** (`--script FILE`, the scenario's `[teleop]` section as
//!   a file: `keys = [[time_s, key], ...]`): the keys at their times, a
//!   simulated run's stand-in for the person. The launcher runs it for a
//!   scenario with a leader and `[teleop]`. With `--clock lockstep` the
//!   times are the world's and it answers every world frame with one
//!   command for it (as the in-process runner does, so both runs end at
//!   the same poses); in real time they count from its start.
//!
//! The velocity goes out on the robot's command key at `--rate-hz`, each
//! command valid for `--valid-ms`: the agent keeps its watchdog, so a
//! teleop that dies leaves the robot stopped within that time. On quitting
//! (or at the end of a piped input) it sends a stop.

use std::io::Read as _;
use std::time::Duration;

use anyhow::{Context as _, Result};
use protocol::transport::{command_publisher, put, unix_time_s, ConnectArgs, Delivery};
use protocol::RobotId;
use robot_agent::teleop::{Key, Teleop, TeleopConfig, TeleopScript};
use tokio::sync::mpsc;

/// `rendezvous teleop`.
#[derive(Debug, Clone, clap::Args)]
pub struct TeleopOptions {
    /// The robot to drive.
    #[arg(long)]
    pub robot: RobotId,
    /// Take the velocity from this Zenoh key (a ROS 2 `Twist` topic through
    /// zenoh-bridge-ros2dds) instead of the keys.
    #[arg(long, value_name = "KEY")]
    pub twist_key: Option<String>,
    /// A `Twist` older than this stops the robot, milliseconds.
    #[arg(long, default_value_t = 500)]
    pub twist_timeout_ms: u64,
    /// Linear step per key, m/s.
    #[arg(long, default_value_t = robot_agent::teleop::DEFAULT_LINEAR_STEP_MPS)]
    pub linear_step_mps: f64,
    /// Turn-rate step per key, rad/s.
    #[arg(long, default_value_t = robot_agent::teleop::DEFAULT_ANGULAR_STEP_RADPS)]
    pub angular_step_radps: f64,
    /// Linear cap, m/s.
    #[arg(long, default_value_t = robot_agent::teleop::DEFAULT_MAX_LINEAR_MPS)]
    pub max_linear_mps: f64,
    /// Turn-rate cap, rad/s.
    #[arg(long, default_value_t = robot_agent::teleop::DEFAULT_MAX_ANGULAR_RADPS)]
    pub max_angular_radps: f64,
    /// Commands per second.
    #[arg(long, default_value_t = robot_agent::teleop::DEFAULT_RATE_HZ)]
    pub rate_hz: f64,
    /// How long each command is valid, milliseconds.
    #[arg(long, default_value_t = 250.0)]
    pub valid_ms: f64,
    /// Play the keys of this file (TOML: `keys = [[time_s, "up"], ...]`,
    /// optional `linear_step_mps`, `angular_step_radps`) instead of reading
    /// them.
    #[arg(long, value_name = "FILE", conflicts_with = "twist_key")]
    pub script: Option<std::path::PathBuf>,
    /// A script's clock: `lockstep` answers each world frame at its time.
    #[arg(long, value_enum, default_value = "realtime")]
    pub clock: protocol::Clock,
    /// Exit when standard input closes (the launcher died).
    #[arg(long)]
    pub exit_with_parent: bool,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// What reaches the teleop's loop.
enum Input {
    Key(Key),
    Twist(f64, f64),
    Quit,
}

/// The keys in `bytes` (escape sequences for the arrows), a quit as
/// [`Input::Quit`].
fn parse_keys(bytes: &[u8], out: &mut Vec<Input>) {
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            0x1b if bytes.get(i + 1) == Some(&b'[') && i + 2 < bytes.len() => {
                let key = match bytes[i + 2] {
                    b'A' => Some(Key::Up),
                    b'B' => Some(Key::Down),
                    b'C' => Some(Key::Right),
                    b'D' => Some(Key::Left),
                    _ => None,
                };
                out.extend(key.map(Input::Key));
                i += 3;
                continue;
            }
            // q, Ctrl-C, Ctrl-D.
            b'q' | b'Q' | 0x03 | 0x04 => out.push(Input::Quit),
            b => out.extend(Key::of_char(b as char).map(Input::Key)),
        }
        i += 1;
    }
}

/// Standard input in raw mode while it lives (a terminal only).
struct RawMode(Option<nix::sys::termios::Termios>);

impl RawMode {
    fn new() -> Self {
        use nix::sys::termios::{cfmakeraw, tcgetattr, tcsetattr, SetArg};
        let stdin = std::io::stdin();
        let Ok(saved) = tcgetattr(&stdin) else {
            return Self(None);
        };
        let mut raw = saved.clone();
        cfmakeraw(&mut raw);
        // Output keeps its newlines.
        raw.output_flags |= nix::sys::termios::OutputFlags::OPOST;
        match tcsetattr(&stdin, SetArg::TCSANOW, &raw) {
            Ok(()) => Self(Some(saved)),
            Err(_) => Self(None),
        }
    }
}

impl Drop for RawMode {
    fn drop(&mut self) {
        if let Some(saved) = &self.0 {
            let _ = nix::sys::termios::tcsetattr(
                std::io::stdin(),
                nix::sys::termios::SetArg::TCSANOW,
                saved,
            );
        }
    }
}

/// Reads keys from standard input on a thread of its own.
fn read_keys(tx: mpsc::UnboundedSender<Input>) {
    std::thread::spawn(move || {
        let mut stdin = std::io::stdin();
        let mut buf = [0u8; 64];
        loop {
            match stdin.read(&mut buf) {
                Ok(0) | Err(_) => {
                    let _ = tx.send(Input::Quit);
                    return;
                }
                Ok(n) => {
                    let mut keys = Vec::new();
                    parse_keys(&buf[..n], &mut keys);
                    for k in keys {
                        if tx.send(k).is_err() {
                            return;
                        }
                    }
                }
            }
        }
    });
}

/// Where the velocity comes from.
enum Source {
    /// Keys on standard input (a terminal in raw mode, or a pipe).
    Keys,
    /// A ROS 2 `Twist` key.
    Twist(String),
    /// A script, on the world's clock (lockstep) or its own.
    Script(TeleopScript, protocol::Clock),
}

/// The script file: the scenario's `[teleop]`.
fn read_script(path: &std::path::Path) -> Result<(TeleopScript, system::scenario::TeleopSpec)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("read {}", path.display()))?;
    let spec: system::scenario::TeleopSpec =
        toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
    let script = TeleopScript::new(&spec.keys).with_context(|| format!("{}", path.display()))?;
    Ok((script, spec))
}

/// `rendezvous teleop`: true when it quit cleanly (a stop sent).
pub fn teleop(o: TeleopOptions) -> Result<bool> {
    if !(o.rate_hz > 0.0 && o.rate_hz.is_finite()) {
        anyhow::bail!("--rate-hz {}: give a positive rate, e.g. 20", o.rate_hz);
    }
    let valid_s = o.valid_ms / 1000.0;
    if !(valid_s > 0.0 && valid_s.is_finite()) {
        anyhow::bail!("--valid-ms {}: give a positive time, e.g. 250", o.valid_ms);
    }
    if 1.0 / o.rate_hz >= valid_s {
        anyhow::bail!(
            "--rate-hz {} sends a command every {:.0} ms, not within --valid-ms {}: \
             the robot would stop between commands; raise the rate or the validity",
            o.rate_hz,
            1000.0 / o.rate_hz,
            o.valid_ms
        );
    }
    let mut config = TeleopConfig {
        linear_step_mps: o.linear_step_mps,
        angular_step_radps: o.angular_step_radps,
        max_linear_mps: o.max_linear_mps,
        max_angular_radps: o.max_angular_radps,
        ..TeleopConfig::new(o.robot, valid_s)
    };
    let source = match (&o.script, &o.twist_key) {
        (Some(path), _) => {
            let (script, spec) = read_script(path)?;
            config.linear_step_mps = spec.linear_step_mps;
            config.angular_step_radps = spec.angular_step_radps;
            Source::Script(script, o.clock)
        }
        (None, Some(key)) => Source::Twist(key.clone()),
        (None, None) => Source::Keys,
    };
    let (tx, rx) = mpsc::unbounded_channel();
    let _raw = match source {
        Source::Keys => {
            let raw = RawMode::new();
            read_keys(tx.clone());
            raw
        }
        _ => RawMode(None),
    };
    let connect = o.connect.clone();
    protocol::transport::run_node(&connect, |session, keys| async move {
        drive(&o, Teleop::new(config), source, (tx, rx), (&session, &keys)).await
    })
}

/// The teleop's loop until its input ends or it is told to stop; then a
/// stop.
/// The teleop's liveliness name (`alive/operator/teleop`), declared once
/// it is subscribed to what it answers.
pub const TELEOP_TOKEN: &str = "teleop";

async fn drive(
    o: &TeleopOptions,
    mut teleop: Teleop,
    mut source: Source,
    (tx, mut rx): (mpsc::UnboundedSender<Input>, mpsc::UnboundedReceiver<Input>),
    (session, keys): (&zenoh::Session, &protocol::Keys),
) -> Result<bool> {
    let lockstep = matches!(source, Source::Script(_, protocol::Clock::Lockstep));
    let delivery = if lockstep {
        Delivery::Every
    } else {
        Delivery::Latest
    };
    let publisher = command_publisher(session, keys.cmd_vel(o.robot), delivery)
        .await
        .context("the command publisher")?;
    let _twists = match &source {
        Source::Twist(key) => Some(twist_subscriber(session, key, tx.clone()).await?),
        _ => None,
    };
    let frames = match lockstep {
        true => Some(
            session
                .declare_subscriber(keys.world_state())
                .await
                .map_err(|e| anyhow::anyhow!("subscribe the world's frames: {e}"))?,
        ),
        false => None,
    };
    // Listening (the launcher starts the world once it sees this).
    let _alive = session
        .liveliness()
        .declare_token(keys.alive(protocol::Role::Operator, TELEOP_TOKEN))
        .await
        .map_err(|e| anyhow::anyhow!("declare the teleop's liveliness: {e}"))?;
    match &source {
        Source::Twist(key) => eprintln!("teleop of robot {}: the velocity from {key}", o.robot),
        Source::Script(..) => eprintln!("teleop of robot {}: a script of keys", o.robot),
        Source::Keys => eprintln!(
            "teleop of robot {}: arrows or w/x (speed), a/d (turn), space (stop), q (quit)",
            o.robot
        ),
    }
    let stop = protocol::transport::shutdown_requested(o.exit_with_parent);
    tokio::pin!(stop);
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / o.rate_hz));
    let timeout = Duration::from_millis(o.twist_timeout_ms);
    let started = tokio::time::Instant::now();
    let mut last_twist: Option<tokio::time::Instant> = None;
    let mut shown = (f64::NAN, f64::NAN);
    loop {
        tokio::select! {
            _ = &mut stop => break,
            input = rx.recv() => match input {
                Some(Input::Key(k)) => teleop.key(k),
                Some(Input::Twist(v, w)) => {
                    teleop.set(v, w);
                    last_twist = Some(tokio::time::Instant::now());
                }
                Some(Input::Quit) | None => break,
            },
            sample = next_frame(frames.as_ref()) => {
                // Lockstep: one command per world frame, at its time.
                let Some(sample) = sample else { break };
                let Ok(state) = protocol::transport::decode_sample::<protocol::WorldState>(&sample) else {
                    continue;
                };
                if let Source::Script(script, _) = &mut source {
                    script.play(state.time_s, &mut teleop);
                }
                put(&publisher, &teleop.command_for(state.time_s, state.tick)).await?;
            }
            _ = tick.tick(), if !lockstep => {
                match &mut source {
                    Source::Script(script, _) => {
                        script.play(started.elapsed().as_secs_f64(), &mut teleop)
                    }
                    _ if last_twist.is_some_and(|t| t.elapsed() > timeout) => {
                        teleop.set(0.0, 0.0);
                        last_twist = None;
                    }
                    _ => {}
                }
                put(&publisher, &teleop.command(unix_time_s())).await?;
            }
        }
        let now = teleop.velocity();
        if now != shown && matches!(source, Source::Keys) {
            eprint!("\rv = {:+.3} m/s, omega = {:+.3} rad/s   ", now.0, now.1);
            shown = now;
        }
    }
    if !lockstep {
        put(&publisher, &teleop.stop(unix_time_s())).await?;
    }
    eprintln!("\nteleop of robot {}: stopped", o.robot);
    Ok(true)
}

/// The next world frame (never, without a subscriber; None once it
/// closes).
async fn next_frame(
    frames: Option<
        &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    >,
) -> Option<zenoh::sample::Sample> {
    match frames {
        Some(f) => f.recv_async().await.ok(),
        None => std::future::pending().await,
    }
}

/// The `Twist`s on `key`, decoded, into the loop.
async fn twist_subscriber(
    session: &zenoh::Session,
    key: &str,
    tx: mpsc::UnboundedSender<Input>,
) -> Result<zenoh::pubsub::Subscriber<()>> {
    session
        .declare_subscriber(key.to_string())
        .callback(
            move |s| match protocol::agent_to_ros2::decode_twist(&s.payload().to_bytes()) {
                Ok(t) => {
                    let _ = tx.send(Input::Twist(t.linear[0], t.angular[2]));
                }
                Err(e) => tracing::warn!("a Twist that does not decode: {e}"),
            },
        )
        .await
        .map_err(|e| anyhow::anyhow!("subscribe {key}: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrows_and_letters_are_keys() {
        let mut out = Vec::new();
        parse_keys(b"\x1b[A\x1b[Dw dq", &mut out);
        let keys: Vec<Option<Key>> = out
            .iter()
            .map(|i| match i {
                Input::Key(k) => Some(*k),
                _ => None,
            })
            .collect();
        assert_eq!(
            keys,
            [
                Some(Key::Up),
                Some(Key::Left),
                Some(Key::Up),
                Some(Key::Stop),
                Some(Key::Right),
                None
            ]
        );
        assert!(matches!(out[5], Input::Quit));
    }
}
