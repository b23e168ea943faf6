//! How a run's nodes reach one another ([`Transport`]): an embedded router
//! on a private unix socket (the default), an embedded TLS router with a
//! fresh lab's access control (`--secure`), a router already running
//! (`--connect`), or a lab's router with the lab's certificates (`--lab`).
//! Opening it gives the [`Router`]: the endpoint, each node's connection
//! flags, and the launcher's own session.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use lab::Lab;
use protocol::transport::{ConnectArgs, Mode};
use protocol::RobotId;
use system::nodes::Connection;
use zenoh::Session;

use super::run_dir::RunDir;
use super::UpOptions;

/// Where the run's router is, and with which credentials its nodes connect.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Transport {
    /// An embedded router listening on this unix socket.
    UnixSocket(PathBuf),
    /// An embedded TLS router on a free loopback port, with the access
    /// control of a fresh lab written to this folder.
    Tls(PathBuf),
    /// A router already running, plain.
    External(String),
    /// A lab's router (its own, or `--connect`'s), every node with its
    /// certificate from the lab folder.
    Lab {
        /// The router's endpoint.
        endpoint: String,
        /// The lab folder.
        dir: PathBuf,
    },
}

impl Transport {
    /// The transport `opt` asks for (`lab`: the loaded `--lab`).
    pub fn choose(opt: &UpOptions, lab: Option<&Lab>, run: &RunDir) -> Self {
        match (&opt.connect, lab, &opt.lab) {
            (Some(ep), Some(_), Some(dir)) => Self::Lab {
                endpoint: ep.clone(),
                dir: dir.clone(),
            },
            (None, Some(lab), Some(dir)) => Self::Lab {
                endpoint: lab.manifest.router.clone(),
                dir: dir.clone(),
            },
            (Some(ep), _, _) => Self::External(ep.clone()),
            _ if opt.secure => Self::Tls(run.dir.join("lab")),
            _ => Self::UnixSocket(std::env::temp_dir().join(format!(
                "rendezvous-{}-{}.sock",
                std::process::id(),
                run.number
            ))),
        }
    }

    /// Opens the router where the run embeds one (for `Tls`, after writing
    /// its lab for `robots` in `namespace`, with the base station that
    /// serves them all when `base_station`).
    pub async fn open(
        self,
        namespace: &str,
        robots: &[RobotId],
        base_station: bool,
    ) -> Result<Router> {
        let listen = |ep: &str, config: Option<PathBuf>| ConnectArgs {
            zenoh_config: config,
            mode: Some(Mode::Router),
            listen: vec![ep.to_string()],
            ..ConnectArgs::default()
        };
        let (endpoint, embedded) = match &self {
            Self::External(ep) | Self::Lab { endpoint: ep, .. } => (ep.clone(), None),
            Self::Tls(dir) => {
                let port = std::net::TcpListener::bind("127.0.0.1:0")
                    .and_then(|l| l.local_addr())
                    .context("a free port for the TLS router")?
                    .port();
                let ep = format!("tls/127.0.0.1:{port}");
                let manifest = lab::Manifest {
                    namespace: namespace.to_string(),
                    router: ep.clone(),
                    robots: robots.to_vec(),
                    valid_from_unix_s: 0,
                    valid_days: 2,
                    view_hosts: vec![],
                    base_stations: match base_station {
                        true => vec![lab::BaseStation {
                            name: station_name().to_string(),
                            robots: robots.to_vec(),
                        }],
                        false => vec![],
                    },
                    ros2: None,
                    cameras: vec![],
                };
                crate::lab_folder::init(dir, &manifest, false).context("the run's lab")?;
                let args = listen(&ep, Some(dir.join("router.json5")));
                (ep, Some(args.open().await.context("embedded TLS router")?))
            }
            Self::UnixSocket(socket) => {
                let _ = std::fs::remove_file(socket);
                let ep = format!("unixsock-stream/{}", socket.display());
                let args = listen(&ep, None);
                (ep, Some(args.open().await.context("embedded router")?))
            }
        };
        Ok(Router {
            transport: self,
            endpoint,
            embedded,
            namespace: namespace.to_string(),
        })
    }
}

/// An open transport.
pub(super) struct Router {
    transport: Transport,
    endpoint: String,
    embedded: Option<Session>,
    namespace: String,
}

impl Router {
    /// The lab folder the nodes take their certificates from, if any.
    fn lab_dir(&self) -> Option<PathBuf> {
        match &self.transport {
            Transport::Tls(dir) | Transport::Lab { dir, .. } => Some(dir.clone()),
            Transport::UnixSocket(_) | Transport::External(_) => None,
        }
    }

    /// Every node's connection flags: the endpoint, the namespace, its lab
    /// file, and exit with this process.
    pub fn connection(&self) -> Connection {
        Connection {
            endpoint: self.endpoint.clone(),
            namespace: self.namespace.clone(),
            exit_with_parent: true,
            lab: self.lab_dir(),
            peer_links: false,
        }
    }

    /// Whether the router runs in this process (its session is the
    /// router's own).
    pub fn embedded(&self) -> bool {
        self.embedded.is_some()
    }

    /// The launcher's own session: the embedded router's, or a client of
    /// the external one (with the operator's certificate in a lab).
    pub async fn session(&self) -> Result<Session> {
        if let Some(r) = &self.embedded {
            return Ok(r.clone());
        }
        ConnectArgs {
            zenoh_config: self
                .lab_dir()
                .map(|d| crate::lab_folder::client_config(&d, "operator")),
            mode: Some(Mode::Client),
            connect: vec![self.endpoint.clone()],
            namespace: self.namespace.clone(),
            ..ConnectArgs::default()
        }
        .open()
        .await
        .context("connect to the router")
    }

    /// Closes the embedded router and removes its socket.
    pub async fn close(self) {
        if let Some(r) = self.embedded {
            let _ = r.close().await;
        }
        if let Transport::UnixSocket(socket) = &self.transport {
            let _ = std::fs::remove_file(socket);
        }
    }
}

/// The run's key namespace: the lab's (a different `--namespace` is
/// refused), `--namespace`, or a fresh one.
pub(super) fn namespace(opt: &UpOptions, lab: Option<&Lab>, run: &RunDir) -> Result<String> {
    Ok(match (lab, &opt.namespace) {
        (Some(lab), Some(ns)) if *ns != lab.manifest.namespace => bail!(
            "--namespace {ns}: the lab's access control is for namespace `{}`",
            lab.manifest.namespace
        ),
        (Some(lab), _) => lab.manifest.namespace.clone(),
        (None, Some(ns)) => ns.clone(),
        (None, None) => format!(
            "rendezvous/run-{}-{}-{}",
            std::process::id(),
            run.number,
            run.stamp.replace(['.', ':'], "")
        ),
    })
}

/// What a lab run refuses: a base station (one certificate per robot
/// agent), and a scenario robot the lab has no certificate for.
/// The name of the lab base station the launcher's base-station process
/// runs as (its identity `base-<name>` is the process's node name,
/// `system::nodes::BASE_STATION`).
fn station_name() -> &'static str {
    system::nodes::BASE_STATION
        .strip_prefix("base-")
        .unwrap_or(system::nodes::BASE_STATION)
}

pub(super) fn check_lab(opt: &UpOptions, lab: Option<&Lab>, run: &RunDir) -> Result<()> {
    let agents = run.roles.contains(&system::nodes::NodeRole::Agents);
    if let (true, true, Some(lab)) = (run.scn.agent.base_station, agents, lab) {
        let name = station_name();
        let covers =
            lab.manifest.base_stations.iter().any(|b| {
                b.name == name && run.scn.robots.ids.iter().all(|id| b.robots.contains(id))
            });
        if !covers {
            let ids: Vec<String> = run.scn.robots.ids.iter().map(|i| i.to_string()).collect();
            bail!(
                "[agent] base_station: the lab has no base station `{name}` for robots {}; make the lab with \
                 `rendezvous lab init ... --base-station {name}={}` (its certificate is {})",
                ids.join(","),
                ids.join(","),
                system::nodes::BASE_STATION
            );
        }
    }
    if let (Some(lab), true) = (lab, agents) {
        if let Some(id) = run
            .scn
            .robots
            .ids
            .iter()
            .find(|id| !lab.manifest.robots.contains(id))
        {
            let dir = opt
                .lab
                .as_ref()
                .map(|d| d.display().to_string())
                .unwrap_or_default();
            bail!("robot {id} of the scenario is not in the lab {dir}: `rendezvous lab add-robot {id} --lab {dir}`");
        }
    }
    Ok(())
}
