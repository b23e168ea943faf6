//! Frame sources: a camera by index (`0`) or device path (`/dev/video2`), a
//! video file, a folder of images (played in name order), or a stream URL
//! (`http://phone:8080/video`, `rtsp://drone/live`): whatever OpenCV's
//! `VideoCapture` opens. Live sources (cameras, streams) can be lost and
//! reopened; files and folders end.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use opencv::core::{Mat, Vector};
use opencv::prelude::*;
use opencv::videoio;

use super::detect::read_image;
use super::VisionError;

/// Where frames come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SourceSpec {
    /// A camera by index.
    Index(i32),
    /// A camera by device path.
    Device(PathBuf),
    /// A folder of image files.
    Folder(PathBuf),
    /// A video file (or an image-sequence pattern such as `img_%04d.png`).
    File(PathBuf),
    /// A network stream.
    Url(String),
}

impl FromStr for SourceSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.is_empty() {
            return Err("empty source; give a camera index, device, file, folder or URL".into());
        }
        if let Ok(i) = s.parse::<i32>() {
            return Ok(SourceSpec::Index(i));
        }
        if s.contains("://") {
            return Ok(SourceSpec::Url(s.into()));
        }
        let p = PathBuf::from(s);
        if s.starts_with("/dev/") {
            Ok(SourceSpec::Device(p))
        } else if p.is_dir() {
            Ok(SourceSpec::Folder(p))
        } else {
            Ok(SourceSpec::File(p))
        }
    }
}

impl std::fmt::Display for SourceSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SourceSpec::Index(i) => write!(f, "{i}"),
            SourceSpec::Device(p) | SourceSpec::Folder(p) | SourceSpec::File(p) => {
                write!(f, "{}", p.display())
            }
            SourceSpec::Url(u) => f.write_str(u),
        }
    }
}

impl SourceSpec {
    /// True for cameras and streams: losing them is a fault to report and
    /// recover from, not the end of the input.
    pub fn is_live(&self) -> bool {
        matches!(
            self,
            SourceSpec::Index(_) | SourceSpec::Device(_) | SourceSpec::Url(_)
        )
    }
}

/// What one grab gave.
#[derive(Debug)]
pub enum Grab {
    /// A frame.
    Frame(Mat),
    /// A file or folder has no more frames.
    End,
}

enum Inner {
    Video(videoio::VideoCapture),
    Folder { files: Vec<PathBuf>, next: usize },
}

/// An open frame source.
pub struct FrameSource {
    spec: SourceSpec,
    inner: Inner,
}

impl std::fmt::Debug for FrameSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrameSource")
            .field("spec", &self.spec)
            .finish_non_exhaustive()
    }
}

const IMAGE_EXTENSIONS: [&str; 7] = ["png", "jpg", "jpeg", "bmp", "tif", "tiff", "webp"];

fn source_error(spec: &SourceSpec, problem: impl Into<String>) -> VisionError {
    VisionError::Source {
        source_name: spec.to_string(),
        problem: problem.into(),
    }
}

impl FrameSource {
    /// Opens a source; a stream or camera gets 3 s to open and 3 s per read.
    pub fn open(spec: &SourceSpec) -> Result<Self, VisionError> {
        let timeouts = Vector::<i32>::from_slice(&[
            videoio::CAP_PROP_OPEN_TIMEOUT_MSEC,
            3000,
            videoio::CAP_PROP_READ_TIMEOUT_MSEC,
            3000,
        ]);
        let inner = match spec {
            SourceSpec::Index(i) => Inner::Video(videoio::VideoCapture::new(*i, videoio::CAP_ANY)?),
            SourceSpec::Device(p) => {
                if !p.exists() {
                    return Err(source_error(
                        spec,
                        "no such device (is the camera plugged in?)",
                    ));
                }
                Inner::Video(videoio::VideoCapture::from_file(
                    p.display().to_string(),
                    videoio::CAP_V4L2,
                )?)
            }
            SourceSpec::Url(u) => Inner::Video(videoio::VideoCapture::from_file_with_params(
                u,
                videoio::CAP_FFMPEG,
                &timeouts,
            )?),
            SourceSpec::File(p) => {
                if !p.exists() && !p.display().to_string().contains('%') {
                    return Err(source_error(spec, "no such file"));
                }
                Inner::Video(videoio::VideoCapture::from_file(
                    p.display().to_string(),
                    videoio::CAP_ANY,
                )?)
            }
            SourceSpec::Folder(dir) => {
                let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
                    .map_err(|e| source_error(spec, e.to_string()))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| is_image_name(p))
                    .collect();
                files.sort();
                if files.is_empty() {
                    return Err(source_error(
                        spec,
                        format!(
                            "no image files ({}) in the folder",
                            IMAGE_EXTENSIONS.join(", ")
                        ),
                    ));
                }
                Inner::Folder { files, next: 0 }
            }
        };
        if let Inner::Video(cap) = &inner {
            if !cap.is_opened()? {
                return Err(source_error(
                    spec,
                    "OpenCV could not open it (unplugged, busy, unreachable, or not a video)",
                ));
            }
        }
        Ok(Self {
            spec: spec.clone(),
            inner,
        })
    }

    /// The source as given.
    pub fn spec(&self) -> &SourceSpec {
        &self.spec
    }

    /// The next frame. An error means a live source was lost (reopen it)
    /// or a file is unreadable.
    pub fn grab(&mut self) -> Result<Grab, VisionError> {
        match &mut self.inner {
            Inner::Video(cap) => {
                let mut frame = Mat::default();
                let ok = cap.read(&mut frame)?;
                if ok && !frame.empty() {
                    Ok(Grab::Frame(frame))
                } else if self.spec.is_live() {
                    Err(source_error(&self.spec, "stopped delivering frames"))
                } else {
                    Ok(Grab::End)
                }
            }
            Inner::Folder { files, next } => {
                let Some(path) = files.get(*next) else {
                    return Ok(Grab::End);
                };
                *next += 1;
                read_image(path).map(Grab::Frame)
            }
        }
    }
}

fn is_image_name(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}
