//! A run as people see it, with no network and no clock: the system's
//! messages in, what a person looks at out.
//!
//! - [`message`]: any wire message decoded by its kind byte, its JSON and
//!   its type's JSON Schema;
//! - [`visual`]: Foxglove's view (floor scene, frame tree, camera image and
//!   annotations, plots), which `rendezvous view` serves live and the
//!   recorder writes;
//! - [`recording`]: MCAP files of everything under a namespace, written
//!   and read;
//! - [`plot`]: the paper's figure panels from a recording;
//! - [`palette`]: the robots' colours, the same in all of them;
//! - [`handshake`]: the WebSocket subprotocol names reconciled between
//!   Foxglove clients and the SDK's server (the live view's proxy);
//! - [`resubscribe`]: a subscription the SDK's server refused in a race,
//!   asked again for the client (the live view's proxy).
//!
//! Modules depend downwards only: `plot` -> `recording` -> `visual` ->
//! `message`, and `palette` below `plot` and `visual`.

pub mod handshake;
pub mod message;
pub mod palette;
pub mod plot;
pub mod recording;
pub mod resubscribe;
pub mod visual;
