//! `robot-agent fake-firmware` (feature `node`): a serial robot emulated
//! behind a pseudo-terminal, for a demo or a test of the real serial path
//! without a robot (`[agent] driver = "serial-fake"` in a scenario).
//!
//! It opens a pseudo-terminal, links its device at `--link` (the serial
//! agent's `--port`), answers each command line as the robot's firmware
//! would ([`crate::firmware::Firmware`]) and, every 20 ms, puts the wheel
//! speeds it runs as the robot's actuation, which the simulated world moves
//! the robot by: the world sees the robot's own wheels, not the agent's
//! intent. It has no watchdog of its own, as the robots have none: a robot
//! whose agent stops talking keeps its last speed, and the agent's stop
//! guard is what stops it. Never a physical device.

use std::io::{Read, Write};
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context as _, Result};
use clap::Parser;
use protocol::transport::{data_publisher, shutdown_requested, ConnectArgs, Delivery};
use protocol::{Actuation, RobotId, WheelSpeeds};

use crate::firmware::Firmware;
use crate::serial::{RobotProfile, SerialProtocol};

/// The subcommand's name on the agent's command line.
pub const SUBCOMMAND: &str = "fake-firmware";

/// How often the world hears of the wheels.
const FEED: Duration = Duration::from_millis(20);

/// `robot-agent fake-firmware`.
#[derive(Debug, Parser)]
#[command(
    name = "robot-agent fake-firmware",
    about = "A serial robot emulated on a pseudo-terminal"
)]
pub struct FakeFirmwareArgs {
    /// The robot's id (its actuation key).
    #[arg(long)]
    pub id: RobotId,
    /// Where the pseudo-terminal's device is linked (the agent's `--port`).
    #[arg(long)]
    pub link: PathBuf,
    /// The robot's protocol: khepera3 or epuck.
    #[arg(long)]
    pub protocol: SerialProtocol,
    /// Exit when standard input closes (the launcher died).
    #[arg(long)]
    pub exit_with_parent: bool,
    #[allow(missing_docs)] // flattened: its flags carry their own help
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Runs `robot-agent fake-firmware ARGS` (`args`: what follows the
/// subcommand).
pub fn serve(args: &[String]) -> std::process::ExitCode {
    let parsed = FakeFirmwareArgs::parse_from(
        std::iter::once(format!("robot-agent {SUBCOMMAND}")).chain(args.iter().cloned()),
    );
    protocol::transport::exit_code(run(parsed))
}

fn run(a: FakeFirmwareArgs) -> Result<()> {
    protocol::transport::init_logging();
    let firmware = Firmware::new(RobotProfile::default_for(a.protocol));
    let (master, slave) = open_pty(&a.link)?;
    let wheels = Arc::new(Mutex::new(WheelSpeeds::STOP));
    let quit = Arc::new(AtomicBool::new(false));
    let port = {
        let (wheels, quit) = (wheels.clone(), quit.clone());
        std::thread::spawn(move || answer(master, firmware, &wheels, &quit))
    };
    let (id, link, exit_with_parent) = (a.id, a.link.clone(), a.exit_with_parent);
    let result = protocol::transport::run_node(&a.connect, |session, keys| async move {
        let world = data_publisher(&session, keys.actuation(id), Delivery::Latest).await?;
        tracing::info!("fake firmware of robot {id} on {}", link.display());
        let stop = shutdown_requested(exit_with_parent);
        tokio::pin!(stop);
        let mut feed = tokio::time::interval(FEED);
        for sequence in 1.. {
            tokio::select! {
                _ = &mut stop => break,
                _ = feed.tick() => {}
            }
            let a = Actuation {
                robot_id: id,
                sequence,
                frame: None,
                wheels: *wheels.lock().unwrap_or_else(|e| e.into_inner()),
            };
            world
                .put(protocol::encode(&a))
                .await
                .map_err(|e| anyhow::anyhow!("put the actuation: {e}"))?;
        }
        Ok(())
    });
    quit.store(true, Ordering::Relaxed);
    if let Ok(firmware) = port.join() {
        let w = firmware.wheels();
        tracing::info!(
            "fake firmware of robot {id} down: wheels at {} {} rad/s, {} lines it did not understand",
            w.left_radps,
            w.right_radps,
            firmware.unknown_lines
        );
    }
    drop(slave);
    let _ = std::fs::remove_file(&a.link);
    result
}

/// A pseudo-terminal whose device is linked at `link`; its master
/// non-blocking. The slave stays open here, so that the master sees no
/// hang-up between the agent's opens.
fn open_pty(link: &Path) -> Result<(std::fs::File, OwnedFd)> {
    use nix::fcntl::{fcntl, FcntlArg, OFlag};
    let pty = nix::pty::openpty(None, None).context("openpty")?;
    let name = nix::unistd::ttyname(&pty.slave).context("the pseudo-terminal's name")?;
    let _ = std::fs::remove_file(link);
    std::os::unix::fs::symlink(&name, link)
        .with_context(|| format!("--link {}", link.display()))?;
    let flags = OFlag::from_bits_truncate(fcntl(&pty.master, FcntlArg::F_GETFL)?);
    fcntl(&pty.master, FcntlArg::F_SETFL(flags | OFlag::O_NONBLOCK))?;
    Ok((std::fs::File::from(pty.master), pty.slave))
}

/// Reads command lines from the port and answers them until `quit`; the
/// firmware at the end.
fn answer(
    mut port: std::fs::File,
    mut firmware: Firmware,
    wheels: &Mutex<WheelSpeeds>,
    quit: &AtomicBool,
) -> Firmware {
    let mut buffer = Vec::new();
    let mut chunk = [0u8; 256];
    while !quit.load(Ordering::Relaxed) {
        match port.read(&mut chunk) {
            Ok(n) if n > 0 => buffer.extend_from_slice(&chunk[..n]),
            _ => std::thread::sleep(Duration::from_millis(1)),
        }
        while let Some(end) = buffer.iter().position(|&b| b == b'\n' || b == b'\r') {
            let line: Vec<u8> = buffer.drain(..=end).collect();
            let line = String::from_utf8_lossy(&line[..end]).to_string();
            if line.trim().is_empty() {
                continue;
            }
            let reply = firmware.on_line(&line);
            *wheels.lock().unwrap_or_else(|e| e.into_inner()) = firmware.wheels();
            if let Some(reply) = reply {
                let _ = port.write_all(reply.as_bytes());
            }
        }
        if buffer.len() > 4096 {
            buffer.clear();
        }
    }
    firmware
}
