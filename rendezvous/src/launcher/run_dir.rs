//! A run's directory, prepared before anything starts: the scenario read
//! and checked, `runs/<time>-<name>/` created with `logs/`, the scenario
//! copied in, every node's settings and files written from it, and the
//! target image (rendered and detected for a rendered scenario).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{bail, Context, Result};
use system::nodes::{NodeFiles, NodeRole, NodeSettings};
use system::scenario::CameraMode;
use system::target::target_image;
use system::Scenario;

use super::UpOptions;

/// How many runs this process has started: each run's number, for its
/// socket and its namespace.
static RUNS: AtomicU64 = AtomicU64::new(0);

/// A prepared run: what the scenario asks for and where it is written.
pub(super) struct RunDir {
    /// The scenario.
    pub scn: Scenario,
    /// The groups of nodes this run starts (`--only`).
    pub roles: Vec<NodeRole>,
    /// Whether the world is one of them.
    pub with_world: bool,
    /// The run directory.
    pub dir: PathBuf,
    /// Its `logs/`.
    pub logs: PathBuf,
    /// The nodes' files in it.
    pub files: NodeFiles,
    /// Every node's settings.
    pub settings: NodeSettings,
    /// This process's run number (runs of one sweep, side by side).
    pub number: u64,
    /// The start time, as in the directory's name.
    pub stamp: String,
}

impl RunDir {
    /// Reads the scenario of `opt`, creates the directory and writes every
    /// node's files.
    pub fn prepare(opt: &UpOptions) -> Result<Self> {
        let text = std::fs::read_to_string(&opt.scenario)
            .with_context(|| format!("cannot read {}", opt.scenario.display()))?;
        let mut scn = Scenario::parse(&text)
            .with_context(|| format!("scenario {}", opt.scenario.display()))?;
        if opt.positioning {
            scn = scn
                .for_positioning()
                .with_context(|| format!("scenario {}", opt.scenario.display()))?;
        }
        let roles = roles(&opt.only)?;
        let number = RUNS.fetch_add(1, Ordering::Relaxed);
        let stamp = chrono::Utc::now().format("%Y%m%dT%H%M%S%.3fZ").to_string();
        let dir = new_run_dir(&opt.runs_dir, &format!("{stamp}-{}", scn.name))?;
        let logs = dir.join("logs");
        std::fs::create_dir_all(&logs)
            .with_context(|| format!("cannot create {}", logs.display()))?;
        std::fs::write(dir.join("scenario.toml"), &text)?;
        let settings = NodeSettings::from_scenario(&scn)?;
        let target = if scn.camera.mode == CameraMode::Rendered {
            rendered_target(&scn, &dir)?
        } else {
            target_image(&scn).context("target image")?
        };
        let files = NodeFiles::in_dir(&dir);
        settings.write_files(&files, &target)?;
        Ok(Self {
            with_world: roles.contains(&NodeRole::World),
            scn,
            roles,
            dir,
            logs,
            files,
            settings,
            number,
            stamp,
        })
    }
}

/// The groups `--only` names (all of them by default).
fn roles(only: &Option<Vec<String>>) -> Result<Vec<NodeRole>> {
    match only {
        None => Ok(NodeRole::ALL.to_vec()),
        Some(names) => names
            .iter()
            .map(|r| {
                NodeRole::parse(r).with_context(|| {
                    format!("--only: unknown role `{r}` (world, camera, controller, agents)")
                })
            })
            .collect(),
    }
}

/// Creates `runs_dir/NAME`, or `NAME-2`, `NAME-3`, ... when a run of the
/// same scenario started in the same millisecond has it.
fn new_run_dir(runs_dir: &Path, name: &str) -> Result<PathBuf> {
    std::fs::create_dir_all(runs_dir)
        .with_context(|| format!("cannot create {}", runs_dir.display()))?;
    let mut dir = runs_dir.join(name);
    for k in 2..=1000u32 {
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                dir = runs_dir.join(format!("{name}-{k}"));
            }
            Err(e) => return Err(e).with_context(|| format!("cannot create {}", dir.display())),
        }
    }
    bail!("{}: 1000 runs named {name} already", runs_dir.display())
}

/// A rendered scenario's target image, rendered and detected.
#[cfg(feature = "opencv")]
fn rendered_target(scn: &Scenario, run_dir: &Path) -> Result<protocol::ImageObservations> {
    crate::vision::rendered_target(scn, run_dir).context("rendered target image")
}

/// Without OpenCV there is no rendered camera.
#[cfg(not(feature = "opencv"))]
fn rendered_target(_: &Scenario, _: &Path) -> Result<protocol::ImageObservations> {
    bail!(
        "camera.mode = \"rendered\" needs the OpenCV build: \
         `cargo build --release --bins --all-features` (see the README)"
    )
}
