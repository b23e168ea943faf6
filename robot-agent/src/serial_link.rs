//! A serial robot's link (feature `node`): the port at the profile's baud,
//! 8N1, owned by one thread per robot that writes the latest wheel command
//! ([`crate::serial::RobotProfile::speed_command`]) and reads the robot's
//! acknowledgement within the profile's reply timeout. A robot that does
//! not answer in time, a reply that is not the acknowledgement, or a port
//! that fails or disappears is reported ([`LinkState`]), sent the stop
//! command once without waiting (it may still hear), and the port closed;
//! the next command reopens it (at most every [`REOPEN_PERIOD`]) and is
//! preceded by the stop command: a robot that did not answer is driven
//! again only once it acknowledges a stop.
//!
//! Replies are matched to their command: whatever the robot sent before a
//! command is written (a second acknowledgement, one that came after its
//! command's timeout, a banner) is read out and dropped first
//! ([`LinkState::stale_bytes`]), so only what answers this command counts.
//!
//! With a guard program, every open of the port starts a stop guard
//! ([`crate::guard`]) holding it, released when the port closes or the
//! robot was stopped at the end; if this process dies instead, the guard
//! stops the robot.

use std::io::{Read, Write};
use std::os::fd::{AsRawFd, BorrowedFd};
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use tokio::sync::watch;

use crate::guard::Guard;
use crate::serial::{check_reply, next_reply_line, RobotProfile};

/// How often a closed port is tried again.
pub const REOPEN_PERIOD: Duration = Duration::from_millis(500);

/// What the link thread reports.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LinkState {
    /// The robot acknowledged the last command.
    pub up: bool,
    /// Why it is down.
    pub problem: Option<String>,
    /// Commands acknowledged.
    pub acknowledged: u64,
    /// Commands that failed (no reply in time, a bad reply, a port error).
    pub failures: u64,
    /// Times the port was opened.
    pub opens: u64,
    /// The process id of the stop guard holding the port now.
    pub guard_pid: Option<u32>,
    /// Bytes that were waiting before a command was written (they answer
    /// no command now) and were dropped.
    pub stale_bytes: u64,
}

enum Request {
    Speeds((i64, i64)),
    Stop(mpsc::Sender<Result<(), String>>),
}

/// The async side's handle on a link thread.
pub struct SerialLink {
    requests: mpsc::Sender<Request>,
    state: watch::Receiver<LinkState>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl SerialLink {
    /// Starts the thread of the robot on `path`; the port opens with the
    /// first command, each open with a stop guard run from `guard` (the
    /// `robot-agent` binary) when given. An error when no thread can be
    /// started.
    pub fn start(
        path: String,
        profile: RobotProfile,
        guard: Option<PathBuf>,
    ) -> std::io::Result<Self> {
        let (requests, rx) = mpsc::channel();
        let (tx, state) = watch::channel(LinkState::default());
        let thread = std::thread::Builder::new()
            .name(format!("serial {path}"))
            .spawn(move || Port::new(path, profile, tx, guard).serve(rx))?;
        Ok(Self {
            requests,
            state,
            thread: Some(thread),
        })
    }

    /// The latest wheel command, in the robot's units (older unsent ones
    /// are skipped).
    pub fn send(&self, units: (i64, i64)) {
        let _ = self.requests.send(Request::Speeds(units));
    }

    /// The link's state, to watch.
    pub fn state(&self) -> watch::Receiver<LinkState> {
        self.state.clone()
    }

    /// Sends the stop command; its acknowledgement (or why it failed)
    /// arrives on the receiver. `None` when the thread is gone.
    pub fn request_stop(&self) -> Option<mpsc::Receiver<Result<(), String>>> {
        let (tx, rx) = mpsc::channel();
        self.requests.send(Request::Stop(tx)).ok()?;
        Some(rx)
    }
}

impl Drop for SerialLink {
    fn drop(&mut self) {
        // Closing the channel ends the thread.
        let (tx, _) = mpsc::channel();
        self.requests = tx;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

struct Port {
    path: String,
    profile: RobotProfile,
    port: Option<Box<dyn serialport::SerialPort>>,
    last_open: Option<Instant>,
    state: watch::Sender<LinkState>,
    buffer: Vec<u8>,
    guard_program: Option<PathBuf>,
    guard: Option<Guard>,
    // The link is ending: a port that fails now is not reopened, and its
    // guard is left to stop the robot rather than released.
    ending: bool,
    // The last exchange failed: no speed is sent before a stop is
    // acknowledged.
    unanswered: bool,
}

impl Port {
    fn new(
        path: String,
        profile: RobotProfile,
        state: watch::Sender<LinkState>,
        guard_program: Option<PathBuf>,
    ) -> Self {
        Self {
            path,
            profile,
            port: None,
            last_open: None,
            state,
            buffer: Vec::with_capacity(64),
            guard_program,
            guard: None,
            ending: false,
            unanswered: false,
        }
    }

    /// Closes the port; its guard released (the port is ours again), or
    /// when the link ends on a failure, left to stop the robot.
    fn close(&mut self) {
        self.port = None;
        if let Some(g) = self.guard.take() {
            if !self.ending {
                g.release();
            }
        }
        self.state.send_modify(|s| s.guard_pid = None);
    }

    fn serve(mut self, requests: mpsc::Receiver<Request>) {
        // The robot acknowledged a stop (or zero speeds) last: it stands.
        let mut standing = true;
        while let Ok(mut request) = requests.recv() {
            // Only the newest wheel command matters.
            while let (Request::Speeds(_), Ok(next)) = (&request, requests.try_recv()) {
                request = next;
            }
            match request {
                Request::Speeds(units) => {
                    if self.unanswered {
                        // The robot did not answer last (it may still
                        // hear): the stop first, and it is driven again
                        // only once it acknowledges that.
                        let stop = self.profile.stop_command();
                        if self.exchange(&stop).is_err() {
                            standing = false;
                            continue;
                        }
                    }
                    let command = self.profile.speed_command(units);
                    let acknowledged = self.exchange(&command).is_ok();
                    standing = acknowledged && units == (0, 0);
                }
                Request::Stop(reply) => {
                    let command = self.profile.stop_command();
                    let result = self.exchange(&command);
                    standing = result.is_ok();
                    let _ = reply.send(result);
                }
            }
        }
        // The agent's side is gone (whatever way it ended, its own stop
        // included if that failed): a robot not known to stand gets the
        // stop command, once, before the port closes. (Like the real
        // firmware, the robot has no command timeout of its own.)
        self.ending = true;
        if !standing {
            let command = self.profile.stop_command();
            standing = self.exchange(&command).is_ok();
        }
        // A robot that stands needs no guard; one that does not answer its
        // stop keeps it (the guard tries once more as it exits).
        if standing {
            if let Some(g) = self.guard.take() {
                g.release();
            }
        }
    }

    /// Writes `command` and waits for its acknowledgement.
    fn exchange(&mut self, command: &str) -> Result<(), String> {
        let result = self.try_exchange(command);
        self.unanswered = result.is_err();
        self.state.send_modify(|s| match &result {
            Ok(()) => {
                s.up = true;
                s.problem = None;
                s.acknowledged += 1;
            }
            Err(e) => {
                s.up = false;
                s.problem = Some(e.clone());
                s.failures += 1;
            }
        });
        if result.is_err() {
            // The robot may still hear what it no longer answers (the
            // firmware has no command timeout): the stop command goes out
            // once, unacknowledged, before the port closes.
            let stop = self.profile.stop_command();
            if command != stop {
                if let Some(port) = self.port.as_mut() {
                    let _ = port.write_all(stop.as_bytes()).and_then(|()| port.flush());
                }
            }
            // Whatever went wrong, start again from a fresh port.
            self.close();
        }
        result
    }

    fn open(&mut self) -> Result<(), String> {
        if self.port.is_some() {
            return Ok(());
        }
        if self.last_open.is_some_and(|t| t.elapsed() < REOPEN_PERIOD) {
            // Keep the cause in the report.
            let cause = self.state.borrow().problem.clone().unwrap_or_default();
            let cause = cause
                .trim_end_matches(" (port closed, reopening)")
                .to_string();
            return Err(format!("{cause} (port closed, reopening)"));
        }
        self.last_open = Some(Instant::now());
        let port = serialport::new(&self.path, self.profile.baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::from_millis(self.profile.reply_timeout_ms))
            .open_native()
            .map_err(|e| format!("{}: cannot open: {e}", self.path))?;
        let _ = serialport::SerialPort::clear(&port, serialport::ClearBuffer::All);
        if let Some(program) = &self.guard_program {
            // No robot is driven without its guard.
            #[allow(unsafe_code)]
            // SAFETY: the descriptor is `port`'s own, open until `port` is
            // dropped below this borrow, which only duplicates it.
            let borrowed = unsafe { BorrowedFd::borrow_raw(port.as_raw_fd()) };
            let guard = borrowed
                .try_clone_to_owned()
                .and_then(|fd| Guard::spawn(program, fd, &self.path, &self.profile))
                .map_err(|e| {
                    format!(
                        "{}: cannot start its stop guard {}: {e}",
                        self.path,
                        program.display()
                    )
                })?;
            let pid = guard.pid();
            self.guard = Some(guard);
            self.state.send_modify(|s| s.guard_pid = Some(pid));
        }
        self.port = Some(Box::new(port));
        self.buffer.clear();
        self.state.send_modify(|s| s.opens += 1);
        Ok(())
    }

    /// Reads out and drops what the robot sent before this command.
    fn drain(&mut self) -> Result<(), String> {
        let mut stale = std::mem::take(&mut self.buffer).len() as u64;
        let path = &self.path;
        let port = self.port.as_mut().expect("opened");
        let mut chunk = [0u8; 64];
        loop {
            let waiting = port
                .bytes_to_read()
                .map_err(|e| format!("{path}: cannot poll the input: {e}"))?;
            if waiting == 0 {
                break;
            }
            let n = port
                .read(&mut chunk[..(waiting as usize).min(64)])
                .map_err(|e| format!("{path}: read failed: {e}"))?;
            if n == 0 {
                return Err(format!("{path}: the port closed"));
            }
            stale += n as u64;
        }
        if stale > 0 {
            self.state.send_modify(|s| s.stale_bytes += stale);
        }
        Ok(())
    }

    fn try_exchange(&mut self, command: &str) -> Result<(), String> {
        self.open()?;
        self.drain()?;
        let path = self.path.clone();
        let port = self.port.as_mut().expect("opened");
        port.write_all(command.as_bytes())
            .and_then(|()| port.flush())
            .map_err(|e| format!("{path}: write failed: {e}"))?;
        let deadline = Instant::now() + Duration::from_millis(self.profile.reply_timeout_ms);
        loop {
            if let Some(line) = next_reply_line(&mut self.buffer) {
                return check_reply(command, &line).map_err(|e| format!("{path}: {e}"));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(format!(
                    "{path}: no reply to {:?} within {} ms",
                    command.trim_end(),
                    self.profile.reply_timeout_ms
                ));
            }
            let port = self.port.as_mut().expect("opened");
            let _ = port.set_timeout(left);
            let mut chunk = [0u8; 64];
            match port.read(&mut chunk) {
                Ok(0) => return Err(format!("{path}: the port closed")),
                Ok(n) => self.buffer.extend_from_slice(&chunk[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                Err(e) => return Err(format!("{path}: read failed: {e}")),
            }
            if self.buffer.len() > 4096 {
                return Err(format!("{path}: 4 KiB without a line ending"));
            }
        }
    }
}
