//! The launcher's image work (feature `opencv`): the target from a photo or
//! a camera (`rendezvous target capture`), a rendered scenario's target
//! image for `up`, and a preview frame of a scenario (`rendezvous render`).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use camera_node::markers::MarkerConfig;
use camera_node::step::{Rendered, WorldCamera};
use camera_node::vision::capture::{FrameSource, Grab, SourceSpec};
use camera_node::vision::detect::{read_image, Detector};
use camera_node::vision::load_config;
use camera_node::vision::render::{RenderOptions, Renderer, Scene};
use camera_node::vision::Frame;
use opencv::core::Vector;
use opencv::imgcodecs;
use protocol::{CameraDetail, ImageObservations, WorldState};
use system::nodes::camera_file;
use system::target::{check_target_image, marker, target_view};
use system::Scenario;

/// `rendezvous target capture`.
#[derive(Debug, Clone, clap::Args)]
pub struct CaptureOptions {
    /// Where to write the target (observation-file JSON).
    #[arg(long, default_value = "target.json")]
    pub out: PathBuf,
    /// A photo of the robots in the desired formation.
    #[arg(long, conflicts_with = "source")]
    pub image: Option<PathBuf>,
    /// Or a live source to take the photo from (index, device, URL).
    #[arg(long)]
    pub source: Option<String>,
    /// Frames to discard first (auto exposure settling).
    #[arg(long, default_value_t = 10)]
    pub skip: u32,
    /// Camera configuration (markers, ids), the TOML every camera command
    /// takes as `--camera-config`.
    #[arg(long = "camera-config", value_name = "CAMERA.toml")]
    pub config: Option<PathBuf>,
    /// Robots that must be in the target (e.g. `1,2,3,4`); empty: any.
    #[arg(long, value_delimiter = ',')]
    pub robots: Vec<u32>,
    /// Also save the photo used here.
    #[arg(long)]
    pub save_image: Option<PathBuf>,
}

/// `rendezvous render`.
#[derive(Debug, Clone, clap::Args)]
pub struct RenderPreview {
    /// Scenario file.
    pub scenario: PathBuf,
    /// The frame to write (PNG).
    #[arg(long, default_value = "frame.png")]
    pub out: PathBuf,
    /// Render the target camera's view of the target formation (default:
    /// the run camera at the start, robots at their initial poses).
    #[arg(long)]
    pub target: bool,
    /// Also write the true projections of the marker points (JSON).
    #[arg(long)]
    pub truth: Option<PathBuf>,
}

fn write_png(path: &Path, frame: &Frame) -> Result<()> {
    if !imgcodecs::imwrite(path, frame, &Vector::new())? {
        bail!("could not write {}", path.display());
    }
    Ok(())
}

/// Checks a target observation: four landmarks, and every robot (or the
/// listed ones) with its heading.
pub fn check_target(obs: &ImageObservations, config: &MarkerConfig, robots: &[u32]) -> Result<()> {
    let landmarks: Vec<u32> = (0..config.dictionary.count())
        .filter_map(|m| match config.role(m) {
            Some(camera_node::MarkerRole::Landmark(id)) => Some(id),
            _ => None,
        })
        .collect();
    let missing: Vec<u32> = landmarks
        .iter()
        .copied()
        .filter(|id| obs.landmark(*id).is_none())
        .collect();
    if !missing.is_empty() {
        bail!("landmarks {missing:?} are not in the picture; all four workspace corners must be visible");
    }
    for &r in robots {
        match obs.robot(r) {
            None => bail!("robot {r} is not in the picture"),
            Some(o) if o.front.is_none() => bail!("robot {r}'s front point is outside the picture"),
            Some(_) => {}
        }
    }
    if obs.robots.len() < 2 {
        bail!(
            "{} robot(s) seen; a formation needs at least two",
            obs.robots.len()
        );
    }
    Ok(())
}

/// `rendezvous target capture`: the target image from a photo or a camera.
pub fn target_capture(o: &CaptureOptions) -> Result<()> {
    let config = load_config(o.config.as_deref())?;
    let mut detector = Detector::new(config.clone())?;
    let frame = match (&o.image, &o.source) {
        (Some(p), None) => read_image(p)?,
        (None, Some(s)) => {
            let spec: SourceSpec = s.parse().map_err(anyhow::Error::msg)?;
            let mut src = FrameSource::open(&spec)?;
            let mut last = None;
            for _ in 0..=o.skip {
                match src.grab()? {
                    Grab::Frame(f) => last = Some(f),
                    Grab::End => break,
                }
            }
            last.with_context(|| format!("{s} gave no frame"))?
        }
        _ => bail!("give --image PHOTO or --source CAMERA"),
    };
    let (obs, stats) = detector.detect(&frame)?;
    check_target(&obs, &config, &o.robots)?;
    if let Some(p) = &o.save_image {
        write_png(p, &frame)?;
    }
    std::fs::write(&o.out, serde_json::to_string_pretty(&obs)?)
        .with_context(|| format!("write {}", o.out.display()))?;
    eprintln!(
        "{}: {} robots ({:?}), {} landmarks, {} markers decoded ({} unknown)",
        o.out.display(),
        obs.robots.len(),
        obs.robots.iter().map(|r| r.id).collect::<Vec<_>>(),
        obs.landmarks.len(),
        stats.markers,
        stats.unknown
    );
    Ok(())
}

fn render_options(scn: &Scenario) -> RenderOptions {
    RenderOptions {
        marker_height_m: scn.marker.height_m,
        robot_radius_m: scn.world.robot_radius_m,
        blur_sigma_px: scn.camera.render.blur_px,
        noise_sigma: scn.camera.render.noise,
        lighting: scn.camera.render.lighting,
        seed: scn.seed,
    }
}

/// The camera configuration of a scenario, parsed.
pub fn scenario_camera_config(scn: &Scenario) -> Result<MarkerConfig> {
    MarkerConfig::from_toml(&camera_file(scn)).context("the scenario's marker settings")
}

/// A rendered scenario's target: the target camera's rendered frame
/// (saved as `target.png` in `run_dir`) through the detector.
pub fn rendered_target(scn: &Scenario, run_dir: &Path) -> Result<ImageObservations> {
    let config = scenario_camera_config(scn)?;
    let view = target_view(scn);
    let mut renderer = Renderer::new(config.clone(), render_options(scn))?;
    let frame = renderer
        .render(&Scene {
            camera: &view.camera,
            intrinsics: &view.intrinsics,
            robots: &view.robots,
            landmarks: &view.landmarks,
            time_s: 0.0,
        })?
        .clone();
    write_png(&run_dir.join("target.png"), &frame)?;
    let (obs, _) = Detector::new(config)?.detect(&frame)?;
    check_target_image(scn, &obs)?;
    Ok(obs)
}

/// The true projections of a scenario's marker points (the virtual
/// camera, noise-free): what a rendered frame's detector should find.
fn truth_camera(scn: &Scenario) -> camera_node::VirtualCamera {
    camera_node::VirtualCamera::new(
        camera_node::VirtualCameraConfig {
            marker: marker(scn),
            ..Default::default()
        },
        0,
    )
}

/// `rendezvous render`: one frame of a scenario, and optionally its truth.
pub fn render_preview(o: &RenderPreview) -> Result<()> {
    let text = std::fs::read_to_string(&o.scenario)
        .with_context(|| format!("read {}", o.scenario.display()))?;
    let scn =
        Scenario::parse(&text).with_context(|| format!("scenario {}", o.scenario.display()))?;
    let config = scenario_camera_config(&scn)?;
    let (camera, intrinsics, robots, landmarks) = if o.target {
        let v = target_view(&scn);
        (v.camera, v.intrinsics, v.robots, v.landmarks)
    } else {
        let mut sim = sim_world::simulation::Simulation::new(&scn.world_setup()?)?;
        let first = sim
            .take_frame()
            .context("the scenario has no frame at t = 0")?;
        let state = sim.world_state(&first, false);
        (
            state.camera,
            state.intrinsics,
            state.robots.iter().map(|r| r.pose).collect(),
            state.landmarks,
        )
    };
    let mut renderer = Renderer::new(config.clone(), render_options(&scn))?;
    let frame = renderer
        .render(&Scene {
            camera: &camera,
            intrinsics: &intrinsics,
            robots: &robots,
            landmarks: &landmarks,
            time_s: 0.0,
        })?
        .clone();
    write_png(&o.out, &frame)?;
    if let Some(t) = &o.truth {
        let truth = truth_camera(&scn).observe(&camera, &intrinsics, &robots, &landmarks);
        std::fs::write(t, serde_json::to_string_pretty(&truth)?)?;
    }
    eprintln!("{}", o.out.display());
    Ok(())
}

/// The rendered camera, counting per frame the markers it did not detect
/// (of those whose points the true camera puts in its image) and keeping
/// the first failure.
struct Counting {
    camera: Rendered,
    truth: camera_node::VirtualCamera,
    missing: Vec<u32>,
    failure: Option<String>,
}

impl Counting {
    /// Camera `k`'s (its noise from the scenario's seed plus `k`, as the
    /// launcher seeds camera `k`'s node).
    fn new(scn: &Scenario, config: MarkerConfig, k: u64) -> Result<Self> {
        let mut options = render_options(scn);
        options.seed = options.seed.wrapping_add(k);
        Ok(Self {
            camera: Rendered::new(
                Renderer::new(config.clone(), options)?,
                Detector::new(config)?,
            ),
            truth: truth_camera(scn),
            missing: Vec::new(),
            failure: None,
        })
    }
}

impl WorldCamera for Counting {
    fn observe(&mut self, state: &WorldState) -> Result<ImageObservations, String> {
        let result = self.camera.observe(state);
        match &result {
            Ok(obs) => {
                let poses: Vec<_> = state.robots.iter().map(|r| r.pose).collect();
                let inside =
                    self.truth
                        .observe(&state.camera, &state.intrinsics, &poses, &state.landmarks);
                let expected = inside.robots.len() + inside.landmarks.len();
                let seen = obs.robots.len() + obs.landmarks.len();
                self.missing.push(expected.saturating_sub(seen) as u32);
            }
            Err(e) => {
                self.failure.get_or_insert_with(|| e.clone());
            }
        }
        result
    }
    fn detail(&self) -> CameraDetail {
        self.camera.detail()
    }
    fn kind(&self) -> &'static str {
        "rendered"
    }
}

/// Runs a rendered scenario in-process: every frame rendered and detected
/// (with several cameras, each camera's frame of its own view), the same
/// node steps as every other run (`system::runner`). Also returns, per
/// frame (and camera), how many of the markers in the image were not
/// detected.
pub fn run_local_rendered(scn: &Scenario) -> Result<(system::RunResult, Vec<u32>)> {
    let dir = std::env::temp_dir().join(format!("rendezvous-local-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let target = rendered_target(scn, &dir)?;
    let _ = std::fs::remove_dir_all(&dir);
    let config = scenario_camera_config(scn)?;
    let cameras = if scn.cameras.is_empty() {
        let camera = Counting::new(scn, config, 0)?;
        let (result, camera) = system::runner::run_local_keeping(scn, &target, camera)?;
        (result, vec![camera])
    } else {
        let mut made = Vec::new();
        for k in 0..=scn.cameras.len() {
            made.push(Counting::new(scn, config.clone(), k as u64)?);
        }
        let mut made = made.into_iter();
        system::runner::run_several_keeping(scn, &target, |_| {
            made.next().ok_or(system::RunError::RenderedNeedsCamera)
        })?
    };
    let (result, cameras) = cameras;
    let mut missing = Vec::new();
    for camera in cameras {
        if let Some(f) = camera.failure {
            bail!("frame failed: {f}");
        }
        missing.extend(camera.missing);
    }
    Ok((result, missing))
}
