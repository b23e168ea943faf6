//! Robot agent: applies velocity commands to one robot safely.
//!
//! Not built yet: this crate holds no functionality so far (see the open issues).
