//! The end of a run: `summary.json` from the world's report and every
//! node's final status, and the figure panels drawn from the recording.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use protocol::{NodeStatus, Role};
use serde::Serialize;
use sim_world::WorldReport;
use system::{Scenario, Summary};

use super::progress::Outcome;

/// What `up` leaves in `summary.json`: the run's summary (when a world
/// ran), how it was run, every node's final report and what went wrong.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    /// Ground truth and the nodes' counts (absent without a world).
    #[serde(flatten)]
    pub summary: Option<Summary>,
    /// `lockstep` or `realtime`.
    pub clock: &'static str,
    /// The key namespace.
    pub namespace: String,
    /// The world's loop wall time (start-up excluded), seconds.
    pub loop_wall_time_s: Option<f64>,
    /// Every node's last report, by `<role>-<id>`.
    pub nodes: BTreeMap<String, NodeStatus>,
    /// What went wrong (empty for a clean run).
    pub failures: Vec<String>,
    /// Stopped by Ctrl-C.
    pub interrupted: bool,
    /// Figure files drawn from the recording.
    pub figures: Option<usize>,
    /// Why the figures could not be drawn.
    pub figure_error: Option<String>,
    /// Several cameras: the camera graph at the end and how often its
    /// conditions failed over the run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cameras: Option<system::cameras::CamerasSummary>,
}

impl RunSummary {
    /// The summary of a run that ended with `outcome`, the nodes'
    /// `reports` and the world's report file (when a world ran).
    pub(super) fn new(
        world_report: &Path,
        with_world: bool,
        mut reports: BTreeMap<String, NodeStatus>,
        mut outcome: Outcome,
        clock: &'static str,
        namespace: String,
    ) -> Self {
        let world: Option<WorldReport> = std::fs::read_to_string(world_report)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
        if with_world && world.is_none() && outcome.failures.is_empty() && !outcome.interrupted {
            outcome.failures.push("the world wrote no summary".into());
        }
        let summary = world.as_ref().map(|w| {
            let mut all: Vec<NodeStatus> = reports
                .values()
                .filter(|r| r.role != Role::World)
                .cloned()
                .collect();
            all.push(w.status.clone());
            Summary::new(w.ground_truth.clone(), &all)
        });
        if let Some(w) = &world {
            reports.insert("world-0".into(), w.status.clone());
        }
        Self {
            summary,
            clock,
            namespace,
            loop_wall_time_s: world.as_ref().map(|w| w.loop_wall_time_s),
            nodes: reports,
            failures: outcome.failures,
            interrupted: outcome.interrupted,
            figures: None,
            figure_error: None,
            cameras: None,
        }
    }

    /// Draws the paper's panels from `recording` into `dir/figures`,
    /// noting how many files or why not.
    pub(super) fn draw_figures(&mut self, recording: &Path, scn: &Scenario, dir: &Path) {
        let drawn = std::fs::read(recording)
            .map_err(anyhow::Error::from)
            .and_then(|b| viewing::recording::read(&b))
            .and_then(|rec| {
                let target = scn.target_poses();
                let series = viewing::plot::Series::from_recording(&rec, Some(&target));
                viewing::plot::plot_series(&series, &dir.join("figures"))
            });
        match drawn {
            Ok(files) => self.figures = Some(files.len()),
            Err(e) => self.figure_error = Some(format!("{e:#}")),
        }
    }

    /// Writes `summary.json` into `dir` and prints it.
    pub(super) fn write(&self, dir: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)?;
        std::fs::write(dir.join("summary.json"), &text)?;
        println!("{text}");
        Ok(())
    }

    /// A clean run: no failure, and converged (with a world) or ended
    /// cleanly, Ctrl-C included (a subset run's way to end).
    pub(super) fn ok(&self, with_world: bool) -> bool {
        let converged = self.summary.as_ref().is_some_and(Summary::converged);
        let clean = self.failures.is_empty() && (!self.interrupted || !with_world);
        clean && (converged || !with_world)
    }
}
