//! `rendezvous lab init`, `add-robot` and `remove-robot`: the files of a lab
//! LAN deployment (see the `lab` crate for what they hold), written with
//! private keys readable by their owner only (0600, folders 0700).

use std::fs;
use std::io::Write;
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use lab::{Lab, LabFile, Manifest, LAB_PORT, MANIFEST};
use protocol::keys::DEFAULT_NAMESPACE;
use protocol::RobotId;

/// `rendezvous lab ...`.
#[derive(Debug, clap::Subcommand)]
pub enum LabCommand {
    /// Makes a lab: a CA, a certificate and key per node, the router's
    /// configuration (TLS, mutual TLS, access control) and one client
    /// configuration per node.
    Init(Box<InitOptions>),
    /// Adds a robot to a lab (its agent's certificate and configuration;
    /// the router's access control gains it: restart the router).
    AddRobot(AddRobotOptions),
    /// Removes a robot from a lab: its subject leaves the router's access
    /// control (its certificate, still signed by the CA, is then denied
    /// every key: restart the router) and its files are deleted.
    RemoveRobot(AddRobotOptions),
}

/// `rendezvous lab init`.
#[derive(Debug, Clone, clap::Args)]
pub struct InitOptions {
    /// The robot ids, comma-separated (e.g. 1,2,3,4).
    #[arg(long, value_delimiter = ',', required = true)]
    pub robots: Vec<RobotId>,
    /// The router as the nodes reach it (default: tls/<this host's name>:7447).
    #[arg(long, value_name = "tls/HOST:PORT")]
    pub router: Option<String>,
    /// The key namespace of the lab's system.
    #[arg(long, default_value = DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// The lab folder.
    #[arg(long, default_value = "lab")]
    pub out: PathBuf,
    /// Certificates are valid for this many days.
    #[arg(long, default_value_t = 825)]
    pub valid_days: u32,
    /// Replace an existing lab (a new CA: every node's files must be copied again).
    #[arg(long)]
    pub force: bool,
    /// A name or address the live view (`rendezvous view --lab`) is reached
    /// at, for its certificate, beyond the router's host, `localhost` and
    /// `127.0.0.1` (repeat for several; e.g. the operator's laptop).
    #[arg(long, value_name = "HOST")]
    pub view_host: Vec<String>,
    /// A base station, `NAME=IDS` or `IDS` (`rack1=1-20`, `1,2,5-7`): one
    /// agent process (`robot-agent --ids`) with one certificate,
    /// `base-NAME`, and the rights of its robots' agents (repeat for
    /// several; a bare `IDS` is its own name).
    #[arg(long, value_name = "[NAME=]IDS", value_parser = parse_base_station)]
    pub base_station: Vec<lab::BaseStation>,
    /// Several cameras with partial views: each camera's id gets a camera
    /// node's certificate (`camera-ID`) and a control unit's (`unit-ID`,
    /// `controller-node run --camera ID`: it may read that camera's
    /// points and put motion vectors of that camera to every robot).
    #[arg(long, value_name = "ID,...", value_delimiter = ',')]
    pub cameras: Vec<String>,
    /// The agents drive ROS 2 robots: through `zenoh-bridge-ros2dds`
    /// (`bridge`) or on `rmw_zenoh` (`rmw-zenoh`); each agent may then put
    /// on its robot's ROS 2 velocity key, and the `ros2` identity receive
    /// them.
    #[arg(long, value_name = "LINK", value_parser = ["bridge", "rmw-zenoh"], requires = "ros2_topic")]
    pub ros2: Option<String>,
    /// The ROS 2 velocity topic, `{id}` for the robot's id (the agents'
    /// `--topic`), e.g. `/robot{id}/cmd_vel`.
    #[arg(long, value_name = "TOPIC", requires = "ros2")]
    pub ros2_topic: Option<String>,
    /// The bridge's `--namespace` (the agents' `--ros-namespace`).
    #[arg(long, default_value = "/", requires = "ros2")]
    pub ros_namespace: String,
    /// The ROS domain (rmw-zenoh; the agents' `--domain`).
    #[arg(long, default_value_t = 0, requires = "ros2")]
    pub domain: u32,
    /// `TwistStamped` (the agents' `--stamped`).
    #[arg(long, requires = "ros2")]
    pub stamped: bool,
    /// The robots' `nav_msgs/Odometry` topic, `{id}` for the robot's id
    /// (the agents' `--odom-topic`), e.g. `/robot{id}/odom`: each agent may
    /// then read its robot's, and the `ros2` identity put them.
    #[arg(long, value_name = "TOPIC", requires = "ros2")]
    pub ros2_odom_topic: Option<String>,
}

/// `NAME=IDS` or `IDS` of `--base-station`.
fn parse_base_station(text: &str) -> Result<lab::BaseStation, String> {
    let (name, ids) = match text.split_once('=') {
        Some((name, ids)) => (name.trim().to_string(), ids),
        None => (text.trim().replace(',', "_"), text),
    };
    Ok(lab::BaseStation {
        name,
        robots: protocol::keys::parse_robot_ids(ids)?,
    })
}

impl InitOptions {
    /// The manifest these flags give (its validity start is set by [`init`]).
    fn manifest(&self) -> Manifest {
        Manifest {
            namespace: self.namespace.clone(),
            router: self.router.clone().unwrap_or_else(default_router),
            robots: self.robots.clone(),
            valid_from_unix_s: 0,
            valid_days: self.valid_days,
            view_hosts: self.view_host.clone(),
            base_stations: self.base_station.clone(),
            cameras: self.cameras.clone(),
            ros2: self.ros2.as_ref().map(|link| lab::Ros2Topics {
                link: match link.as_str() {
                    "bridge" => lab::Ros2Link::Bridge,
                    _ => lab::Ros2Link::RmwZenoh,
                },
                topic: self.ros2_topic.clone().unwrap_or_default(),
                ros_namespace: self.ros_namespace.clone(),
                domain: self.domain,
                stamped: self.stamped,
                odom_topic: self.ros2_odom_topic.clone(),
            }),
        }
    }
}

/// `rendezvous lab add-robot` and `remove-robot`.
#[derive(Debug, Clone, clap::Args)]
pub struct AddRobotOptions {
    /// The robot's id.
    pub id: RobotId,
    /// The lab folder.
    #[arg(long, default_value = "lab")]
    pub lab: PathBuf,
}

/// Runs a `lab` command.
pub fn lab(command: LabCommand) -> Result<()> {
    match command {
        LabCommand::Init(o) => {
            init(&o.out, &o.manifest(), o.force)?;
            println!("lab written to {}", o.out.display());
            println!(
                "router: rendezvous router --config {}",
                o.out.join("router.json5").display()
            );
            println!(
                "each node: its own {}/clients/<node>.json5 (--config); see the README, \"Deploying on a lab LAN\"",
                o.out.display()
            );
            Ok(())
        }
        LabCommand::AddRobot(o) => {
            add_robot(&o.lab, o.id)?;
            println!(
                "robot {} added: copy {} to it; restart the router (its access control changed)",
                o.id,
                o.lab
                    .join(format!("clients/agent-{}.json5", o.id))
                    .display()
            );
            Ok(())
        }
        LabCommand::RemoveRobot(o) => {
            remove_robot(&o.lab, o.id)?;
            println!(
                "robot {} removed: restart the router (its access control changed); its agent is denied from then on",
                o.id
            );
            Ok(())
        }
    }
}

/// `tls/<hostname>:7447`.
fn default_router() -> String {
    let host = fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .ok()
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "localhost".into());
    format!("tls/{host}:{LAB_PORT}")
}

/// Writes a new lab in `out`, for what `manifest` says (its
/// `valid_from_unix_s` is set here, from the clock).
pub fn init(out: &Path, manifest: &Manifest, force: bool) -> Result<Lab> {
    if out.join(MANIFEST).exists() && !force {
        bail!(
            "{} already holds a lab ({MANIFEST}); `rendezvous lab add-robot N --lab {}` adds a robot, \
             --force replaces the whole lab with a new CA",
            out.display(),
            out.display()
        );
    }
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let manifest = Manifest {
        // A day back, for clocks a little behind.
        valid_from_unix_s: now - 86_400,
        ..manifest.clone()
    };
    let lab = Lab::generate(manifest)?;
    if force {
        for dir in ["ca", "certs", "keys", "clients"] {
            let d = out.join(dir);
            if d.exists() {
                fs::remove_dir_all(&d).with_context(|| format!("cannot remove {}", d.display()))?;
            }
        }
    }
    write(out, &lab.files()?)?;
    Ok(lab)
}

/// Adds robot `id` to the lab in `dir`.
pub fn add_robot(dir: &Path, id: RobotId) -> Result<Lab> {
    let mut lab = load(dir)?;
    lab.add_robot(id)?;
    write(dir, &lab.files()?)?;
    Ok(lab)
}

/// Removes robot `id` from the lab in `dir`: the files rewritten, its own
/// deleted.
pub fn remove_robot(dir: &Path, id: RobotId) -> Result<Lab> {
    let mut lab = load(dir)?;
    let gone = lab.remove_robot(id)?;
    write(dir, &lab.files()?)?;
    for path in gone {
        let p = dir.join(&path);
        match fs::remove_file(&p) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(e).with_context(|| format!("cannot remove {}", p.display())),
        }
    }
    Ok(lab)
}

/// Reads the lab in `dir`.
pub fn load(dir: &Path) -> Result<Lab> {
    if !dir.join(MANIFEST).exists() {
        bail!(
            "{} is not a lab (no {MANIFEST}); make one with `rendezvous lab init --robots 1,2 --out {}`",
            dir.display(),
            dir.display()
        );
    }
    let lab = Lab::load(|p| fs::read_to_string(dir.join(p)).map_err(|e| e.to_string()))
        .with_context(|| format!("lab {}", dir.display()))?;
    Ok(lab)
}

fn write(out: &Path, files: &[LabFile]) -> Result<()> {
    mkdir(out)?;
    for f in files {
        let path = out.join(&f.path);
        if let Some(parent) = path.parent() {
            mkdir(parent)?;
        }
        let mode = if f.secret { 0o600 } else { 0o644 };
        let mut file = fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .mode(mode)
            .open(&path)
            .with_context(|| format!("cannot write {}", path.display()))?;
        // An existing file keeps its mode through open(): set it.
        file.set_permissions(fs::Permissions::from_mode(mode))?;
        file.write_all(f.contents.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

fn mkdir(dir: &Path) -> Result<()> {
    fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .with_context(|| format!("cannot create the folder {}", dir.display()))
}

/// The live view's identity in the lab in `dir`: its server credentials
/// and its clients' token. A lab made before the view had them gains
/// them here, written to the folder.
pub fn view_identity(dir: &Path) -> Result<(lab::Credentials, String)> {
    let lab = load(dir)?;
    let written = ["certs/view.pem", "keys/view.key", lab::VIEW_TOKEN]
        .iter()
        .all(|f| dir.join(f).is_file());
    if !written {
        write(dir, &lab.files()?)?;
        eprintln!(
            "lab {}: issued the view's certificate and token ({})",
            dir.display(),
            dir.join(lab::VIEW_TOKEN).display()
        );
    }
    Ok((lab.view, lab.view_token))
}

/// The client configuration of node `name` in a lab folder.
pub fn client_config(dir: &Path, name: &str) -> PathBuf {
    dir.join("clients").join(format!("{name}.json5"))
}

/// The lab's operator client configuration (`--lab DIR` of the operator's
/// tools), or an error that says how to make it.
pub fn operator_config(lab: &Path) -> anyhow::Result<PathBuf> {
    identity_config(lab, "operator", "rendezvous lab init")
}

/// The lab's read-only observer client configuration (`--lab DIR` of
/// `nodes`, `echo`, `hz`; `view --observer`).
pub fn observer_config(lab: &Path) -> anyhow::Result<PathBuf> {
    // A lab made before the observer gains its files with any `lab
    // add-robot` (or `lab init --force`, a new CA).
    identity_config(
        lab,
        "observer",
        "rendezvous lab init; a lab made before the observer gets its files from `rendezvous lab add-robot`",
    )
}

fn identity_config(lab: &Path, name: &str, how: &str) -> anyhow::Result<PathBuf> {
    let file = client_config(lab, name);
    anyhow::ensure!(
        file.is_file(),
        "--lab {}: no {} ({how})",
        lab.display(),
        file.display()
    );
    Ok(file)
}
