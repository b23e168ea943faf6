//! The rendezvous launcher and inspection CLI.
//!
//! Not built yet: this crate holds no functionality so far (see the open issues).
