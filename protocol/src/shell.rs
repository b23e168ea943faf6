//! The part of every node's loop that is not the node's own ([`NodeShell`]):
//! its status publisher and the periodic status, its liveliness token
//! (declared at once, or once its publishers reach their readers, or while
//! its robot answers), the final status before the token goes, and what a
//! step's [`Outputs`] ask of it besides its messages ([`NodeShell::carry`]). Each
//! node's shell keeps what is particular to it: its subscriptions, its
//! step's calls and its publications.

use std::time::Duration;

use anyhow::Result;
use tokio::time::{interval, Instant, Interval};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Publisher;
use zenoh::Session;

use crate::keys::{Keys, Role};
use crate::node_status::NodeStatus;
use crate::step::{Level, Outputs};
use crate::transport::{put, status_publisher, wait_matched, ZenohContext, STATUS_PERIOD};

/// What [`NodeShell::tick`] says is due.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShellTick {
    /// The periodic status: publish [`NodeShell::report`].
    Status,
    /// Time to look whether the publishers reach their readers
    /// ([`NodeShell::alive_once_matched`]); only while not yet alive and
    /// watching.
    Readers,
}

/// A node's status, liveliness and shutdown scaffolding.
pub struct NodeShell {
    session: Session,
    status: Publisher<'static>,
    alive_key: String,
    token: Option<LivelinessToken>,
    ticker: Interval,
    readers: Option<(Interval, Instant)>,
}

impl NodeShell {
    /// The shell of node `<role>/<id>`: its status publisher; not alive yet.
    pub async fn open(session: &Session, keys: &Keys, role: Role, id: &str) -> Result<Self> {
        Ok(Self {
            session: session.clone(),
            status: status_publisher(session, keys.node_status(role, id)).await?,
            alive_key: keys.alive(role, id),
            token: None,
            ticker: interval(STATUS_PERIOD),
            readers: None,
        })
    }

    /// Declares the node alive (its liveliness token), if it is not.
    pub async fn declare_alive(&mut self) -> Result<()> {
        if self.token.is_none() {
            let token = self
                .session
                .liveliness()
                .declare_token(self.alive_key.clone())
                .await
                .zenoh_context("liveliness")?;
            self.token = Some(token);
        }
        Ok(())
    }

    /// Withdraws the node's liveliness (its peers see it gone).
    pub async fn withdraw(&mut self) {
        if let Some(t) = self.token.take() {
            let _ = t.undeclare().await;
        }
    }

    /// Whether the node is declared alive.
    pub fn is_alive(&self) -> bool {
        self.token.is_some()
    }

    /// Waits (at most `limit`) for every one of `publishers` to reach a
    /// reader, then declares the node alive; whether they all did.
    pub async fn alive_after_readers(
        &mut self,
        publishers: &[&Publisher<'_>],
        limit: Duration,
    ) -> Result<bool> {
        let until = Instant::now() + limit;
        let mut all = true;
        for p in publishers {
            all &= wait_matched(p, until.saturating_duration_since(Instant::now())).await;
        }
        self.declare_alive().await?;
        Ok(all)
    }

    /// From now on [`NodeShell::tick`] also says when to look at the
    /// readers, every 20 ms until alive; `give_up_after` later the node is
    /// declared alive anyway.
    pub fn watch_readers(&mut self, give_up_after: Duration) {
        self.readers = Some((
            interval(Duration::from_millis(20)),
            Instant::now() + give_up_after,
        ));
    }

    /// Without waiting: declares the node alive if every one of
    /// `publishers` reaches a reader, or the watch's time is up. `Some`
    /// once declared (`Some(false)`: declared without every reader).
    pub async fn alive_once_matched<'a>(
        &mut self,
        publishers: impl IntoIterator<Item = &'a Publisher<'static>>,
    ) -> Result<Option<bool>> {
        if self.is_alive() {
            return Ok(None);
        }
        let mut all = true;
        for p in publishers {
            all &= wait_matched(p, Duration::ZERO).await;
        }
        let late = self
            .readers
            .as_ref()
            .is_some_and(|(_, by)| Instant::now() >= *by);
        if !(all || late) {
            return Ok(None);
        }
        self.declare_alive().await?;
        self.readers = None;
        Ok(Some(all))
    }

    /// What is due next: the periodic status, or (while watching the
    /// readers and not yet alive) a look at them.
    pub async fn tick(&mut self) -> ShellTick {
        match &mut self.readers {
            Some((check, _)) if self.token.is_none() => tokio::select! {
                _ = self.ticker.tick() => ShellTick::Status,
                _ = check.tick() => ShellTick::Readers,
            },
            _ => {
                self.ticker.tick().await;
                ShellTick::Status
            }
        }
    }

    /// Carries out what a step's outputs ask of the shell, once the node's
    /// own shell has published their messages: the log lines (with the
    /// node's name), the liveliness declared or withdrawn, the status
    /// published. The end, if any, is handed back.
    pub async fn carry<M>(&mut self, out: Outputs<M>) -> Result<Option<Result<(), String>>> {
        for line in &out.log {
            match line.level {
                Level::Info => tracing::info!(node = %self.alive_key, "{}", line.text),
                Level::Warn => tracing::warn!(node = %self.alive_key, "{}", line.text),
            }
        }
        match out.alive {
            Some(true) => self.declare_alive().await?,
            Some(false) => self.withdraw().await,
            None => {}
        }
        if let Some(s) = &out.status {
            self.report(s).await?;
        }
        Ok(out.end)
    }

    /// Publishes a status report.
    pub async fn report(&self, status: &NodeStatus) -> Result<()> {
        put(&self.status, status).await
    }

    /// The node's end: its final status published, then its liveliness
    /// withdrawn.
    pub async fn finish(mut self, status: &NodeStatus) -> Result<()> {
        let reported = self.report(status).await;
        self.withdraw().await;
        reported
    }
}
