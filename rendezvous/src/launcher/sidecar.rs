//! The launcher's own processes beside the nodes, outside the run: the
//! recorder (started first and waited for, so that it sees everything;
//! stopped last, once every node's final messages are out) and the live
//! view (its death ends nothing). Also the nodes' child processes: each
//! started with its log, torn down with SIGTERM, then SIGKILL.

use protocol::transport::ZenohContext;
use std::path::Path;
use std::process::{ExitStatus, Stdio};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use protocol::{Keys, Role};
use system::nodes::NodeCommand;
use tokio::process::{Child, Command};
use tokio::time::Instant;
use zenoh::Session;

/// A child process with its stdin a pipe from here (`--exit-with-parent`)
/// and its output in `log`, killed if dropped.
fn spawn(program: &Path, args: &[String], log: &Path) -> Result<Child> {
    let log =
        std::fs::File::create(log).with_context(|| format!("cannot create {}", log.display()))?;
    Command::new(program)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(log.try_clone()?)
        .stderr(log)
        .kill_on_drop(true)
        .spawn()
        .with_context(|| format!("cannot start {}", program.display()))
}

fn terminate(child: &Child) {
    if let Some(pid) = child.id() {
        let _ = kill(Pid::from_raw(pid as i32), Signal::SIGTERM);
    }
}

/// The recorder or the live view.
pub(super) struct Sidecar {
    name: String,
    child: Child,
    grace: Duration,
}

impl Sidecar {
    /// Starts `cmd` (this binary) with its log in `logs/`; given `grace`
    /// to finish when stopped.
    pub fn start(exe: &Path, cmd: &NodeCommand, logs: &Path, grace: Duration) -> Result<Self> {
        let log = logs.join(format!("{}.log", cmd.name));
        let child = spawn(exe, &cmd.args, &log).with_context(|| format!("the {}", cmd.name))?;
        Ok(Self {
            name: cmd.name.clone(),
            child,
            grace,
        })
    }

    /// Starts the recorder and waits (at most 30 s) for its liveliness
    /// token, which it declares once subscribed.
    pub async fn start_recorder(
        exe: &Path,
        cmd: &NodeCommand,
        logs: &Path,
        session: &Session,
        keys: &Keys,
    ) -> Result<Self> {
        let watch = session
            .liveliness()
            .declare_subscriber(keys.alive(Role::Operator, &cmd.name))
            .history(true)
            .await
            .zenoh_context("zenoh")?;
        let me = Self::start(exe, cmd, logs, Duration::from_secs(20))?;
        match tokio::time::timeout(Duration::from_secs(30), watch.recv_async()).await {
            Ok(Ok(_)) => Ok(me),
            _ => bail!("the {0} did not come up (see logs/{0}.log)", cmd.name),
        }
    }

    /// SIGTERM, then SIGKILL after the grace time; what went wrong, if it
    /// did not end cleanly.
    pub async fn stop(mut self) -> Result<(), String> {
        terminate(&self.child);
        match tokio::time::timeout(self.grace, self.child.wait()).await {
            Ok(Ok(s)) if s.success() => Ok(()),
            Ok(Ok(s)) => Err(format!(
                "the {0} exited with {s} (see logs/{0}.log)",
                self.name
            )),
            _ => {
                let _ = self.child.kill().await;
                Err(format!(
                    "the {} did not finish within {} s",
                    self.name,
                    self.grace.as_secs()
                ))
            }
        }
    }
}

/// One of the run's nodes.
pub(super) struct Node {
    /// Its name in logs (`world`, `agent-3`).
    pub name: String,
    /// Its role.
    pub role: Role,
    child: Child,
}

/// Starts every command of `plan` from `bins`, adding each one's line to
/// `lines`; on a missing binary, stops those started and says how to
/// build it. A scripted teleop (`teleop`, the first of the plan) is
/// waited for (at most 30 s, its liveliness on `session`) before the
/// others start: in lockstep it answers the world's first frame.
pub(super) async fn start_nodes(
    plan: &[NodeCommand],
    (bins, logs): (&Path, &Path),
    (session, keys): (&Session, &Keys),
    lines: &mut String,
) -> Result<Vec<Node>> {
    let mut nodes: Vec<Node> = Vec::new();
    for cmd in plan {
        let waited = cmd.role == Role::Operator && cmd.name == crate::teleop::TELEOP_TOKEN;
        let watch = match waited {
            true => Some(
                session
                    .liveliness()
                    .declare_subscriber(keys.alive(Role::Operator, &cmd.name))
                    .history(true)
                    .await
                    .zenoh_context("zenoh")?,
            ),
            false => None,
        };
        let path = bins.join(cmd.program);
        if !path.exists() {
            teardown(&mut nodes).await;
            bail!(
                "{} not found (build with `cargo build --release --bins`, or pass --bin-dir)",
                path.display()
            );
        }
        lines.push_str(&cmd.shell_line(bins));
        lines.push('\n');
        let child = spawn(&path, &cmd.args, &logs.join(format!("{}.log", cmd.name)))?;
        nodes.push(Node {
            name: cmd.name.clone(),
            role: cmd.role,
            child,
        });
        if let Some(watch) = watch {
            let up = tokio::time::timeout(Duration::from_secs(30), watch.recv_async()).await;
            if !matches!(up, Ok(Ok(_))) {
                teardown(&mut nodes).await;
                bail!("the {0} did not come up (see logs/{0}.log)", cmd.name);
            }
        }
    }
    Ok(nodes)
}

/// The first node that has exited, taken out of `nodes`, with its status.
pub(super) fn take_ended(nodes: &mut Vec<Node>) -> Option<(Node, ExitStatus)> {
    let (i, status) = nodes
        .iter_mut()
        .enumerate()
        .find_map(|(i, n)| n.child.try_wait().ok().flatten().map(|s| (i, s)))?;
    Some((nodes.remove(i), status))
}

/// SIGTERM every node, wait up to 5 s, then SIGKILL what is left.
pub(super) async fn teardown(nodes: &mut Vec<Node>) {
    for n in nodes.iter() {
        terminate(&n.child);
    }
    let until = Instant::now() + Duration::from_secs(5);
    for n in nodes.iter_mut() {
        if tokio::time::timeout_at(until, n.child.wait())
            .await
            .is_err()
        {
            let _ = n.child.kill().await;
        }
    }
    nodes.clear();
}
