//! `rendezvous stop` and `rendezvous resume`: the operator's latched
//! emergency stop. `stop` puts an engaged [`EmergencyStop`] on
//! `<ns>/estop` (every agent stops its robot at once and holds it stopped,
//! whatever the controller sends, until a resume); `resume` a released
//! one. Both then ask every latch (`<ns>/estop/latch/**`) until each alive
//! agent and the controller confirm, and say who did not. In a lab only
//! the operator's certificate may (`--lab`: its credentials).

use protocol::transport::ZenohContext;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context as _, Result};
use protocol::transport::{decode_sample, estop_publisher, unix_time_s, ConnectArgs};
use protocol::{EmergencyStop, Keys, Role};
use zenoh::Session;

/// `rendezvous stop` / `rendezvous resume`.
#[derive(Debug, Clone, clap::Args)]
pub struct EstopOptions {
    /// Why, for every node's log (default: the command, the user and the host).
    #[arg(long)]
    pub reason: Option<String>,
    /// Join a lab LAN with its operator's credentials
    /// (`<lab>/clients/operator.json5`): only the operator may stop and resume.
    #[arg(long, value_name = "DIR", conflicts_with = "zenoh_config")]
    pub lab: Option<PathBuf>,
    /// How long to wait for every alive agent and the controller to confirm,
    /// milliseconds.
    #[arg(long, default_value_t = 2000)]
    pub wait_ms: u64,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// The default reason: `rendezvous stop by USER on HOST`.
fn default_reason(engaged: bool) -> String {
    let user = std::env::var("USER").unwrap_or_else(|_| "someone".into());
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "this machine".into());
    let verb = if engaged { "stop" } else { "resume" };
    format!("rendezvous {verb} by {user} on {host}")
}

/// Puts the stop (`engaged`) or the resume on `session`.
pub async fn send(session: &Session, keys: &Keys, engaged: bool, reason: &str) -> Result<()> {
    let publisher = estop_publisher(session, keys).await?;
    let message = EmergencyStop {
        engaged,
        stamp_s: unix_time_s(),
        reason: reason.chars().take(200).collect(),
    };
    protocol::transport::put(&publisher, &message).await
}

/// Every latch's answer, by its key's `<role>/<id>`.
async fn latches(session: &Session, keys: &Keys) -> Result<BTreeMap<String, EmergencyStop>> {
    let prefix = format!("{}/estop/latch/", keys.namespace());
    let replies = session
        .get(keys.all_estop_latches())
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(Duration::from_millis(500))
        .await
        .zenoh_context("query the latches")?;
    let mut out = BTreeMap::new();
    while let Ok(reply) = replies.recv_async().await {
        let Ok(sample) = reply.result() else { continue };
        let key = sample.key_expr().as_str();
        if let (Some(node), Ok(stop)) = (
            key.strip_prefix(&prefix),
            decode_sample::<EmergencyStop>(sample),
        ) {
            out.insert(node.to_string(), stop);
        }
    }
    Ok(out)
}

/// The alive agents and controllers, as `<role>/<id>`.
async fn alive(session: &Session, keys: &Keys) -> Result<Vec<String>> {
    let mut out = Vec::new();
    for role in [Role::Agent, Role::Controller] {
        let replies = session
            .liveliness()
            .get(keys.all_alive(role))
            .timeout(Duration::from_millis(500))
            .await
            .zenoh_context("liveliness query")?;
        while let Ok(reply) = replies.recv_async().await {
            if let Ok(sample) = reply.result() {
                if let Some((role, id)) = keys.alive_of(sample.key_expr().as_str()) {
                    out.push(format!("{role}/{id}"));
                }
            }
        }
    }
    out.sort();
    out.dedup();
    Ok(out)
}

/// `rendezvous stop` (`engaged`) or `rendezvous resume`: true when every
/// alive agent and the controller confirmed within `--wait-ms`.
pub fn estop(mut o: EstopOptions, engaged: bool) -> Result<bool> {
    if let Some(lab) = &o.lab {
        o.connect.zenoh_config = Some(crate::lab_folder::operator_config(lab)?);
    }
    let reason = o.reason.clone().unwrap_or_else(|| default_reason(engaged));
    protocol::transport::run_node(&o.connect, |session, keys| async move {
        send(&session, &keys, engaged, &reason)
            .await
            .context("the emergency stop")?;
        let what = if engaged { "stopped" } else { "resumed" };
        let until = tokio::time::Instant::now() + Duration::from_millis(o.wait_ms);
        loop {
            let alive = alive(&session, &keys).await?;
            let latches = latches(&session, &keys).await?;
            let missing: Vec<&String> = alive
                .iter()
                .filter(|n| latches.get(*n).is_none_or(|l| l.engaged != engaged))
                .collect();
            if missing.is_empty() || tokio::time::Instant::now() >= until {
                for (node, l) in &latches {
                    let state = if l.engaged { "latched" } else { "released" };
                    eprintln!("{node}: {state}");
                }
                if alive.is_empty() && latches.is_empty() {
                    eprintln!(
                        "{what} (`{}`), but no agent or controller is alive in namespace {}",
                        reason,
                        keys.namespace()
                    );
                } else if missing.is_empty() {
                    eprintln!("{what}: all {} confirmed", latches.len());
                } else {
                    let names: Vec<&str> = missing.iter().map(|s| s.as_str()).collect();
                    eprintln!(
                        "NOT CONFIRMED within {} ms: {} (alive, but its latch did not answer {what})",
                        o.wait_ms,
                        names.join(", ")
                    );
                }
                return Ok(missing.is_empty());
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
}
