//! The stop guard of a serial robot (feature `node`): a small process of
//! its own that stops the robot when its agent dies without stopping it
//! (SIGKILL, the OOM killer, an abort). The robots' firmware (the e-puck's,
//! the Khepera III's) has no command timeout: without the guard such a
//! robot keeps driving at its last speed, and no software on the
//! controller's machine can reach it.
//!
//! Each time the serial link opens the port ([`crate::serial_link`]) it
//! starts `robot-agent serial-guard` (the agent's own binary):
//! - its standard output is a duplicate of the port's descriptor, so it
//!   needs no open of its own (the port is opened for exclusive use, and
//!   opening some adapters resets or reconnects them);
//! - its standard input is a pipe from the agent;
//! - it is in a process group of its own, so a Ctrl-C or a kill of the
//!   agent's group does not reach it.
//!
//! The guard waits on the pipe:
//! - a release byte ([`Guard::release`]): the agent closed the port, or
//!   stopped the robot, itself; the guard exits without writing;
//! - the pipe closes without it (the agent is gone, whatever way): the guard
//!   writes the robot's stop command on the port, waits for its
//!   acknowledgement within the profile's reply timeout (past the
//!   acknowledgements of the commands the agent sent just before it died,
//!   still on their way), says so on standard error (the agent's log) and
//!   exits.

use std::io::{Read, Write};
use std::os::fd::{AsFd, OwnedFd};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, ChildStdin, ExitCode, Stdio};
use std::time::{Duration, Instant};

use crate::serial::{check_reply, next_reply_line, RobotProfile};

/// The guard's first argument on the agent's command line.
pub const SUBCOMMAND: &str = "serial-guard";

/// The byte that tells the guard to exit without writing.
const RELEASE: u8 = b'R';

/// How long [`Guard::release`] waits for the guard to exit.
const RELEASE_WAIT: Duration = Duration::from_millis(500);

/// A running guard, from the agent's side.
#[derive(Debug)]
pub struct Guard {
    child: Child,
    pipe: Option<ChildStdin>,
}

impl Guard {
    /// Starts `program serial-guard PATH PROFILE` holding `port` (the
    /// port's descriptor, duplicated), for the robot of `profile` on `path`.
    pub fn spawn(
        program: &Path,
        port: OwnedFd,
        path: &str,
        profile: &RobotProfile,
    ) -> std::io::Result<Self> {
        let profile = toml::to_string(profile)
            .map_err(|e| std::io::Error::other(format!("robot profile: {e}")))?;
        let mut child = std::process::Command::new(program)
            .arg(SUBCOMMAND)
            .arg(path)
            .arg(profile)
            .stdin(Stdio::piped())
            .stdout(Stdio::from(port))
            .stderr(Stdio::inherit())
            .process_group(0)
            .spawn()?;
        let pipe = child.stdin.take();
        Ok(Self { child, pipe })
    }

    /// Its process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The agent closed the port or stopped the robot itself: the guard
    /// exits without writing (waited for, at most half a second, then
    /// killed), so its copy of the port is closed when this returns.
    pub fn release(mut self) {
        if let Some(mut pipe) = self.pipe.take() {
            let _ = pipe.write_all(&[RELEASE]);
        }
        let until = Instant::now() + RELEASE_WAIT;
        while Instant::now() < until {
            if !matches!(self.child.try_wait(), Ok(None)) {
                return;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        // Not released: closing the pipe makes the guard stop the robot.
        // It is not waited for (it outlives this process when that dies).
        self.pipe.take();
    }
}

/// The guard's process: `args` are what follows [`SUBCOMMAND`] (the port's
/// path, for messages, and the robot profile's TOML); the port is standard
/// output, the agent's pipe standard input.
pub fn serve(args: &[String]) -> ExitCode {
    let [path, profile] = args else {
        eprintln!(
            "robot-agent {SUBCOMMAND}: started by robot-agent itself (PATH PROFILE), not by hand"
        );
        return ExitCode::from(2);
    };
    let profile = match RobotProfile::parse(profile) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("robot-agent {SUBCOMMAND}: {e}");
            return ExitCode::from(2);
        }
    };
    let mut pipe = std::io::stdin().lock();
    let mut byte = [0u8; 1];
    loop {
        match pipe.read(&mut byte) {
            Ok(0) => break,
            Ok(_) if byte[0] == RELEASE => return ExitCode::SUCCESS,
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(_) => break,
        }
    }
    // The agent is gone without releasing the guard.
    let command = profile.stop_command();
    let outcome = std::io::stdout()
        .as_fd()
        .try_clone_to_owned()
        .map(std::fs::File::from)
        .and_then(|port| stop(port, &command, profile.reply_timeout_ms));
    let shown = command.trim_end();
    match outcome {
        Ok(Ok(())) => {
            eprintln!("robot-agent {SUBCOMMAND}: {path}: the agent ended without stopping its robot; sent {shown:?}, acknowledged");
            ExitCode::SUCCESS
        }
        Ok(Err(why)) => {
            eprintln!("robot-agent {SUBCOMMAND}: {path}: the agent ended without stopping its robot; sent {shown:?}: {why}");
            ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("robot-agent {SUBCOMMAND}: {path}: the agent ended without stopping its robot; cannot send {shown:?}: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Writes `command` on `port` and waits up to `timeout_ms` for its
/// acknowledgement: the outer error when the port fails, the inner one
/// when the robot does not acknowledge.
fn stop(
    mut port: std::fs::File,
    command: &str,
    timeout_ms: u64,
) -> std::io::Result<Result<(), String>> {
    use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
    port.write_all(command.as_bytes())?;
    port.flush()?;
    let until = Instant::now() + Duration::from_millis(timeout_ms);
    let mut buffer = Vec::new();
    // The acknowledgements of commands the agent sent just before it died
    // may still be on their way: skipped, and said, until the stop's own.
    let mut stale = Vec::new();
    loop {
        while let Some(line) = next_reply_line(&mut buffer) {
            match check_reply(command, &line) {
                Ok(()) => return Ok(Ok(())),
                Err(e) if e.problem == "acknowledges another command" && stale.len() < 16 => {
                    stale.push(line);
                }
                Err(e) => return Ok(Err(e.to_string())),
            }
        }
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() || buffer.len() > 4096 {
            let skipped = if stale.is_empty() {
                String::new()
            } else {
                format!(" (only the agent's earlier commands' {stale:?})")
            };
            return Ok(Err(format!(
                "no acknowledgement within {timeout_ms} ms{skipped}"
            )));
        }
        let ms = u16::try_from(left.as_millis().max(1)).unwrap_or(u16::MAX);
        let mut fds = [PollFd::new(port.as_fd(), PollFlags::POLLIN)];
        match poll(&mut fds, PollTimeout::from(ms)) {
            Ok(0) => {}
            Ok(_) => {
                let mut chunk = [0u8; 64];
                match port.read(&mut chunk) {
                    Ok(0) => return Ok(Err("the port closed".into())),
                    Ok(n) => buffer.extend_from_slice(&chunk[..n]),
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => return Err(e),
                }
            }
            Err(nix::errno::Errno::EINTR) => {}
            Err(e) => return Err(e.into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::net::UnixStream;

    /// The port's end for [`stop`] and the firmware's end, as a socket pair.
    fn port_pair() -> (std::fs::File, UnixStream) {
        let (ours, firmware) = UnixStream::pair().expect("socket pair");
        (std::fs::File::from(OwnedFd::from(ours)), firmware)
    }

    #[test]
    fn the_stop_is_acknowledged_past_the_dead_agents_last_replies() {
        let (port, mut firmware) = port_pair();
        // The reply to the agent's last speed command is still on its way
        // when the guard sends the stop; the robot acknowledges both.
        firmware
            .write_all(b"d\r\nd,135,176\r\ns\r\n")
            .expect("write");
        assert_eq!(stop(port, "S\r", 200).expect("port"), Ok(()));
        let mut sent = [0u8; 2];
        firmware.read_exact(&mut sent).expect("read");
        assert_eq!(&sent, b"S\r");
    }

    #[test]
    fn only_other_commands_acknowledged_is_no_acknowledgement() {
        let (port, mut firmware) = port_pair();
        firmware.write_all(b"d\r\n").expect("write");
        let why = stop(port, "S\r", 100).expect("port").expect_err("no ack");
        assert!(why.contains("no acknowledgement within 100 ms"), "{why}");
        assert!(why.contains("\"d\""), "{why}");
    }
}
