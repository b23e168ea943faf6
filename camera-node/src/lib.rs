//! Camera node: turns images (real or simulated) into image-point observations.
//!
//! Not built yet: this crate holds no functionality so far (see the open issues).
