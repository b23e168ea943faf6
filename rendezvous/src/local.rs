//! `rendezvous local`: one scenario in one process. The virtual camera
//! projects the ground truth; a rendered scenario (OpenCV build) renders and
//! detects every frame. Either way the world, camera, controller and agents
//! are the node steps the processes run (`system::runner`); several cameras
//! (`[[cameras]]`) are a virtual camera and a control unit each
//! (`system::several`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use system::scenario::CameraMode;
use system::Scenario;

/// `rendezvous local`.
#[derive(Debug, Clone, clap::Args)]
pub struct LocalOptions {
    /// Scenario file (TOML), e.g. scenarios/fig5.toml.
    pub scenario: PathBuf,
    /// Also write the trajectory (one JSON object per camera frame, one per line) here.
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
    /// Not the trial: drive the robots from `[robots] poses` (or `random`)
    /// to `[robots] start`, and end once every one is within 2 cm and 5
    /// degrees of its pose (as `rendezvous start`).
    #[arg(long)]
    pub start: bool,
}

/// Runs it; true when it converged.
pub fn local(o: &LocalOptions) -> Result<bool> {
    let text = std::fs::read_to_string(&o.scenario)
        .with_context(|| format!("read {}", o.scenario.display()))?;
    let mut scn =
        Scenario::parse(&text).with_context(|| format!("scenario {}", o.scenario.display()))?;
    if o.start {
        scn = scn
            .for_positioning()
            .with_context(|| format!("scenario {}", o.scenario.display()))?;
    }
    let started = Instant::now();
    let (mut result, extra) = match scn.camera.mode {
        CameraMode::Virtual => (system::run_local(&scn)?, None),
        CameraMode::Rendered => rendered(&scn)?,
    };
    result.summary.wall_time_s = Some(started.elapsed().as_secs_f64());
    if let Some(path) = &o.trajectory {
        let mut text = String::new();
        for sample in &result.trajectory {
            text.push_str(&serde_json::to_string(sample)?);
            text.push('\n');
        }
        std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let mut v = serde_json::to_value(&result.summary)?;
    // Several cameras: the camera graph and V(t), as `up` writes them.
    if let Some(cameras) = &result.cameras {
        v["cameras"] = serde_json::to_value(cameras)?;
    }
    if let Some(missing) = extra {
        v["frames_with_missed_markers"] = missing.iter().filter(|m| **m > 0).count().into();
        v["missed_markers"] = missing.iter().sum::<u32>().into();
    }
    println!("{}", serde_json::to_string_pretty(&v)?);
    Ok(result.summary.converged())
}

#[cfg(feature = "opencv")]
fn rendered(scn: &Scenario) -> Result<(system::RunResult, Option<Vec<u32>>)> {
    crate::vision::run_local_rendered(scn).map(|(r, m)| (r, Some(m)))
}

#[cfg(not(feature = "opencv"))]
fn rendered(_: &Scenario) -> Result<(system::RunResult, Option<Vec<u32>>)> {
    anyhow::bail!(
        "camera.mode = \"rendered\" needs the OpenCV build: \
         `cargo build --release --bins --all-features` (see the README)"
    )
}
