//! Integration tests across the rendezvous crates.
//!
//! Not built yet: this crate holds no functionality so far (see the open issues).
