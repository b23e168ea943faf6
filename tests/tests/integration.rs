//! Every integration test of the system as users run it, in one test
//! binary: one link against zenoh and OpenCV instead of one per file, two
//! lanes over all of them (a timed system at a time,
//! [`tests::one_system_at_a_time`], and beside it a lockstep or in-process
//! one at a lower priority, [`tests::lockstep_systems`]), and one fig5
//! lockstep run ([`tests::fig5_lockstep_run`]) shared by the tests that
//! read a finished run. Each module is one subject; `cargo test --release
//! --all-features --workspace --test integration MODULE::` runs one of
//! them (with the suite's features, so that nothing else recompiles).
//!
//! This binary runs for longer than 3 minutes (about 5 on 2 cores, with
//! many test threads: `scripts/test.sh` gives it 64, so that each lane
//! always has its next test waiting): it is every test that starts the
//! system's processes, and the timed ones run one at a time by design
//! ([`tests::one_system_at_a_time`]: their timing assertions must not
//! share the cores with another system at their own priority). Most of
//! that time is runs that must take it: real-time runs at 4x to 8x speed,
//! a fault and the watchdog stop after it, the sweep over processes.

mod base_station;
mod config_files;
mod controller_node;
mod estop;
mod faults;
mod foxglove;
mod lab;
mod orphans;
mod processes;
mod recording;
mod ros2;
mod serial;
mod teleop;
mod units;
mod vision;
