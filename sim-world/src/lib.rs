//! Simulated world of unicycle robots and a flying camera.
//!
//! Not built yet: this crate holds no functionality so far (see the open issues).
