//! The OpenCV subcommands of `camera-node` (features `node` and
//! `opencv`): `capture`, `rendered`, `detect` and `print-markers`.
//! Argument parsing and file reading only; the work is in [`crate::vision`]
//! and [`crate::node`].

use std::path::PathBuf;
use std::time::Duration;

use crate::node::{self, CaptureOptions};
use crate::step::Rendered;
use crate::vision::capture::SourceSpec;
use crate::vision::detect::Detector;
use crate::vision::load_config;
use crate::vision::render::{RenderOptions, Renderer};
use crate::vision::sheets::{markers_for, write_sheets};
use anyhow::{bail, ensure, Result};
use clap::Subcommand;
use protocol::transport::{shutdown_requested, ConnectArgs, Delivery};

/// The OpenCV subcommands.
#[derive(Debug, Subcommand)]
pub enum VisionCommand {
    /// A real camera: capture frames, detect ArUco markers, publish points.
    Capture(CaptureArgs),
    /// The simulated world rendered to images, then detected like a real
    /// camera's frames.
    Rendered(RenderedArgs),
    /// Detect the markers of one image and print its observations.
    Detect(DetectArgs),
    /// Write printable A4 sheets (SVG and 300 dpi PNG) of the markers.
    PrintMarkers(PrintMarkersArgs),
}

/// `camera-node capture`.
#[derive(Debug, Clone, clap::Args)]
pub struct CaptureArgs {
    /// Camera index (`0`), device (`/dev/video2`), video file, folder of
    /// images, or stream URL (`http://phone:8080/video`).
    #[arg(long)]
    pub source: String,
    /// Camera configuration (markers, landmark and robot ids); defaults
    /// apply without it.
    #[arg(long = "camera-config", value_name = "CAMERA.toml")]
    pub config: Option<PathBuf>,
    /// Camera id in the key `<ns>/camera/<id>/points`.
    #[arg(long, default_value = "cam0")]
    pub camera_id: String,
    /// Frame rate for video files and folders (0: as fast as possible).
    #[arg(long, default_value_t = 10.0)]
    pub file_fps: f64,
    /// Play a file or folder again from the start when it ends.
    #[arg(long = "loop")]
    pub repeat: bool,
    /// Milliseconds between attempts to reopen a lost camera.
    #[arg(long, default_value_t = 500)]
    pub retry_ms: u64,
    /// Exit when standard input closes (the launcher died).
    #[arg(long)]
    pub exit_with_parent: bool,
    #[allow(missing_docs)] // flattened: its flags carry their own help
    #[command(flatten)]
    pub images: ImageArgs,
    #[allow(missing_docs)] // flattened: its flags carry their own help
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// `camera-node rendered`.
#[derive(Debug, Clone, clap::Args)]
pub struct RenderedArgs {
    /// Camera configuration; defaults apply without it.
    #[arg(long = "camera-config", value_name = "CAMERA.toml")]
    pub config: Option<PathBuf>,
    /// Camera id in the key `<ns>/camera/<id>/points`.
    #[arg(long, default_value = "cam0")]
    pub camera_id: String,
    /// Robot marker height (top of the robot), metres.
    #[arg(long, default_value_t = 0.0)]
    pub marker_height_m: f64,
    /// Robot body radius, metres.
    #[arg(long, default_value_t = 0.065)]
    pub robot_radius_m: f64,
    /// Gaussian blur, pixels.
    #[arg(long, default_value_t = 0.0)]
    pub blur_px: f64,
    /// Pixel noise, grey levels.
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Brightness change amplitude (0.3: +-30 %).
    #[arg(long, default_value_t = 0.0)]
    pub lighting: f64,
    /// Seed of the pixel noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Lockstep world: every frame must arrive.
    #[arg(long)]
    pub lockstep: bool,
    /// Exit when standard input closes (the launcher died).
    #[arg(long)]
    pub exit_with_parent: bool,
    #[allow(missing_docs)] // flattened: its flags carry their own help
    #[command(flatten)]
    pub images: ImageArgs,
    #[allow(missing_docs)] // flattened: its flags carry their own help
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// `camera-node detect`.
#[derive(Debug, Clone, clap::Args)]
pub struct DetectArgs {
    /// The image (PNG, JPEG, ...).
    pub image: PathBuf,
    /// Camera configuration; defaults apply without it.
    #[arg(long = "camera-config", value_name = "CAMERA.toml")]
    pub config: Option<PathBuf>,
    /// Print the observation file (JSON, the controller's format).
    #[arg(long)]
    pub json: bool,
}

/// `camera-node print-markers`.
#[derive(Debug, Clone, clap::Args)]
pub struct PrintMarkersArgs {
    /// Output folder.
    #[arg(long, default_value = "markers")]
    pub out: PathBuf,
    /// Camera configuration (dictionary, sizes, ids); defaults apply.
    #[arg(long = "camera-config", value_name = "CAMERA.toml")]
    pub config: Option<PathBuf>,
    /// Robot ids to print, e.g. `1,2,3,4`.
    #[arg(long, value_delimiter = ',', default_value = "1,2,3,4,5,6")]
    pub robots: Vec<u32>,
    /// Robot marker side (black square), millimetres; overrides the
    /// configuration.
    #[arg(long)]
    pub robot_size_mm: Option<f64>,
    /// Landmark marker side, millimetres; overrides the configuration.
    #[arg(long)]
    pub landmark_size_mm: Option<f64>,
}

/// Runs one OpenCV subcommand.
pub fn run(command: VisionCommand) -> Result<()> {
    match command {
        VisionCommand::Capture(a) => capture(a),
        VisionCommand::Rendered(a) => rendered(a),
        VisionCommand::Detect(a) => detect(a),
        VisionCommand::PrintMarkers(a) => print_markers(a),
    }
}

/// `camera-node capture`.
fn capture(a: CaptureArgs) -> Result<()> {
    let CaptureArgs {
        source,
        config,
        camera_id,
        file_fps,
        repeat,
        retry_ms,
        exit_with_parent,
        images,
        connect,
    } = a;
    let images = images.options()?;
    let spec: SourceSpec = source.parse().map_err(anyhow::Error::msg)?;
    ensure!(
        file_fps >= 0.0 && file_fps.is_finite(),
        "--file-fps must be 0 or positive"
    );
    let detector = Detector::new(load_config(config.as_deref())?)?;
    let options = CaptureOptions {
        file_fps: (file_fps > 0.0).then_some(file_fps),
        repeat,
        retry: Duration::from_millis(retry_ms.max(10)),
        images,
    };
    protocol::transport::run_node(&connect, |session, keys| async move {
        node::run_capture(
            &session,
            &keys,
            &camera_id,
            spec,
            detector,
            options,
            shutdown_requested(exit_with_parent),
        )
        .await
        .map(|_| ())
    })
}

/// `camera-node rendered`.
fn rendered(a: RenderedArgs) -> Result<()> {
    let RenderedArgs {
        config,
        camera_id,
        marker_height_m,
        robot_radius_m,
        blur_px,
        noise,
        lighting,
        seed,
        lockstep,
        exit_with_parent,
        images,
        connect,
    } = a;
    let images = images.options()?;
    for (name, v) in [
        ("--marker-height-m", marker_height_m),
        ("--robot-radius-m", robot_radius_m),
        ("--blur-px", blur_px),
        ("--noise", noise),
        ("--lighting", lighting),
    ] {
        ensure!(
            v >= 0.0 && v.is_finite(),
            "{name} must be zero or positive, got {v}"
        );
    }
    ensure!(
        lighting < 1.0,
        "--lighting must be below 1 (1 would black out the frame)"
    );
    let config = load_config(config.as_deref())?;
    let renderer = Renderer::new(
        config.clone(),
        RenderOptions {
            marker_height_m,
            robot_radius_m,
            blur_sigma_px: blur_px,
            noise_sigma: noise,
            lighting,
            seed,
        },
    )?;
    let detector = Detector::new(config)?;
    let delivery = if lockstep {
        Delivery::Every
    } else {
        Delivery::Latest
    };
    protocol::transport::run_node(&connect, |session, keys| async move {
        node::run_world_camera(
            &session,
            &keys,
            &camera_id,
            Rendered::new(renderer, detector),
            delivery,
            images,
            shutdown_requested(exit_with_parent),
        )
        .await
        .map(|_| ())
    })
}

/// `camera-node detect`.
fn detect(a: DetectArgs) -> Result<()> {
    let DetectArgs {
        image,
        config,
        json,
    } = a;
    let mut detector = Detector::new(load_config(config.as_deref())?)?;
    let (obs, stats) = detector.detect_file(&image)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&obs)?);
    } else {
        println!(
            "{}: {}x{}, {} markers ({} unknown, {} duplicated)",
            image.display(),
            obs.image_size.width,
            obs.image_size.height,
            stats.markers,
            stats.unknown,
            stats.duplicates
        );
        for r in &obs.robots {
            let front = r
                .front
                .map(|f| format!("front ({:.2}, {:.2})", f.u, f.v))
                .unwrap_or_else(|| "no front point".into());
            println!(
                "  robot {:>3}: ({:.2}, {:.2}) {front}",
                r.id, r.pixel.u, r.pixel.v
            );
        }
        for l in &obs.landmarks {
            println!(
                "  landmark {:>3}: ({:.2}, {:.2})",
                l.id, l.pixel.u, l.pixel.v
            );
        }
    }
    Ok(())
}

/// `camera-node print-markers`.
fn print_markers(a: PrintMarkersArgs) -> Result<()> {
    let PrintMarkersArgs {
        out,
        config,
        robots,
        robot_size_mm,
        landmark_size_mm,
    } = a;
    let mut config = load_config(config.as_deref())?;
    if let Some(s) = robot_size_mm {
        ensure!(s > 0.0 && s.is_finite(), "--robot-size-mm must be positive");
        config.robot_size_m = s / 1000.0;
    }
    if let Some(s) = landmark_size_mm {
        ensure!(
            s > 0.0 && s.is_finite(),
            "--landmark-size-mm must be positive"
        );
        config.landmark_size_m = s / 1000.0;
    }
    let markers = markers_for(&config, &robots);
    let missing: Vec<u32> = robots
        .iter()
        .copied()
        .filter(|r| config.robot_marker(*r).is_none())
        .collect();
    if !missing.is_empty() {
        bail!("robots {missing:?} have no marker in the configuration ([robots] markers)");
    }
    let files = write_sheets(&config, &markers, &out, "markers")?;
    for f in files {
        println!("{}", f.display());
    }
    println!(
        "Print at 100 % (no \"fit to page\"); check that a landmark's black square measures {:.0} mm.",
        config.landmark_size_m * 1000.0
    );
    Ok(())
}

/// The frames' pixels for the recorder and the live view.
#[derive(Debug, Clone, clap::Args)]
pub struct ImageArgs {
    /// JPEG images per second at most on `<ns>/camera/<id>/image`
    /// (dropped under congestion); 0 for none.
    #[arg(long, default_value_t = 5.0)]
    image_hz: f64,
    /// Their JPEG quality, 1-100.
    #[arg(long, default_value_t = 80)]
    jpeg_quality: i32,
}

impl ImageArgs {
    fn options(&self) -> Result<node::ImageOptions> {
        ensure!(
            self.image_hz >= 0.0 && self.image_hz.is_finite(),
            "--image-hz must be 0 or more (0: no images)"
        );
        ensure!(
            (1..=100).contains(&self.jpeg_quality),
            "--jpeg-quality must be 1 to 100"
        );
        Ok(node::ImageOptions {
            hz: self.image_hz,
            jpeg_quality: self.jpeg_quality,
        })
    }
}
