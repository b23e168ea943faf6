//! A frame's pixels as JPEG ([`Jpeg`]), as the cameras with pixels give
//! them, and the operator's [`CameraImage`] message made from one: the one
//! place both camera shells build it.

use protocol::{CameraImage, ImageFormat, ImagePoints};

/// A frame's pixels as JPEG.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Jpeg {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The JPEG file's bytes.
    pub data: Vec<u8>,
}

impl Jpeg {
    /// The camera image of the frame whose points are `points` (same
    /// camera, frame number and capture time).
    pub fn into_image(self, points: &ImagePoints) -> CameraImage {
        CameraImage {
            camera_id: points.camera_id.clone(),
            frame: points.frame,
            capture_time_s: points.capture_time_s,
            width: self.width,
            height: self.height,
            format: ImageFormat::Jpeg,
            data: self.data,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{ImageObservations, ImageSize};

    #[test]
    fn an_image_carries_its_frames_identity_and_the_bytes() {
        let points = ImagePoints {
            camera_id: "cam7".into(),
            frame: 41,
            capture_time_s: 12.5,
            observations: ImageObservations {
                image_size: ImageSize::new(4, 3),
                robots: vec![],
                landmarks: vec![],
            },
        };
        let jpeg = Jpeg {
            width: 4,
            height: 3,
            data: vec![0xff, 0xd8, 0xff],
        };
        let image = jpeg.into_image(&points);
        assert_eq!(
            (image.camera_id.as_str(), image.frame, image.capture_time_s),
            ("cam7", 41, 12.5)
        );
        assert_eq!(
            (image.width, image.height, image.format),
            (4, 3, ImageFormat::Jpeg)
        );
        assert_eq!(image.data, vec![0xff, 0xd8, 0xff]);
    }
}
