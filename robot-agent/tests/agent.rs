//! The agent's safety logic: the driver never sees a stale, out-of-order or
//! non-finite command, the watchdog stops within its timeout plus one tick,
//! and clamping keeps the curvature.

use std::cell::RefCell;
use std::rc::Rc;

use protocol::{VelocityCommand, WheelSpeeds};
use robot_agent::{Agent, AgentConfig, Clocks, DiffDrive, Rejection, SimDriver};

fn cmd(sequence: u64, stamp_s: f64, v: f64, w: f64) -> VelocityCommand {
    VelocityCommand {
        robot_id: 7,
        sequence,
        frame: sequence,
        stamp_s,
        valid_for_s: 0.5,
        linear_mps: v,
        angular_radps: w,
    }
}

fn body(w: WheelSpeeds) -> (f64, f64) {
    DiffDrive::KHEPERA_III.body(w)
}

#[test]
fn watchdog_stops_within_timeout_plus_one_tick() {
    let mut agent = Agent::new(AgentConfig::khepera(7));
    let log: Rc<RefCell<Vec<(f64, WheelSpeeds)>>> = Rc::default();
    let sink = log.clone();
    let now = Rc::new(RefCell::new(0.0));
    let t = now.clone();
    let mut driver = SimDriver::new(7, move |_, w| sink.borrow_mut().push((*t.borrow(), w)));
    agent
        .on_command(&cmd(1, 0.0, 0.02, 0.1), 0.0)
        .expect("valid");
    let tick = 0.02;
    for k in 0..40 {
        let now_s = k as f64 * tick;
        *now.borrow_mut() = now_s;
        agent.drive(now_s, &mut driver).expect("sim driver");
    }
    let log = log.borrow();
    let last_moving = log
        .iter()
        .filter(|(_, w)| *w != WheelSpeeds::STOP)
        .map(|(t, _)| *t)
        .fold(0.0, f64::max);
    let first_stop = log
        .iter()
        .find(|(_, w)| *w == WheelSpeeds::STOP)
        .map(|(t, _)| *t)
        .expect("stopped");
    assert!(last_moving <= 0.25 + 1e-9, "moved at {last_moving}");
    assert!(
        first_stop <= 0.25 + tick + 1e-9,
        "stopped only at {first_stop}"
    );
    assert!(log
        .iter()
        .filter(|(t, _)| *t > first_stop)
        .all(|(_, w)| *w == WheelSpeeds::STOP));
    assert_eq!(agent.counters().watchdog_stops, 1);
    let (v, w) = body(log[0].1);
    assert!((v - 0.02).abs() < 1e-12 && (w - 0.1).abs() < 1e-12);
}

#[test]
fn bad_commands_never_reach_the_driver() {
    let mut agent = Agent::new(AgentConfig::khepera(7));
    agent
        .on_command(&cmd(5, 1.0, 0.01, 0.0), 1.0)
        .expect("valid");
    let good = agent.tick(1.0);
    // Out of order, repeated, stale, non-finite, other robot: all refused,
    // and the wheels keep the last valid command.
    assert!(matches!(
        agent.on_command(&cmd(4, 1.0, 0.02, 0.0), 1.01),
        Err(Rejection::OutOfOrder { .. })
    ));
    assert!(matches!(
        agent.on_command(&cmd(5, 1.0, 0.02, 0.0), 1.01),
        Err(Rejection::OutOfOrder { .. })
    ));
    assert!(matches!(
        agent.on_command(&cmd(6, 0.0, 0.02, 0.0), 1.01),
        Err(Rejection::Stale { .. })
    ));
    assert!(matches!(
        agent.on_command(&cmd(7, 1.0, f64::NAN, 0.0), 1.01),
        Err(Rejection::Invalid { .. })
    ));
    assert!(matches!(
        agent.on_command(&cmd(8, 1.0, 0.0, f64::INFINITY), 1.01),
        Err(Rejection::Invalid { .. })
    ));
    let mut other = cmd(9, 1.0, 0.02, 0.0);
    other.robot_id = 8;
    assert!(matches!(
        agent.on_command(&other, 1.01),
        Err(Rejection::WrongRobot { .. })
    ));
    let mut zero_validity = cmd(10, 1.0, 0.02, 0.0);
    zero_validity.valid_for_s = 0.0;
    assert!(matches!(
        agent.on_command(&zero_validity, 1.01),
        Err(Rejection::Invalid { .. })
    ));
    assert_eq!(agent.tick(1.02), good);
    let c = agent.counters();
    assert_eq!(
        (
            c.accepted,
            c.out_of_order,
            c.stale,
            c.invalid,
            c.wrong_robot
        ),
        (1, 2, 1, 3, 1)
    );
}

/// A command stamped more than 1 s (the default `max_clock_ahead_s`)
/// ahead of the robot's clock (a skewed clock: the staleness check would
/// mean nothing) is refused and counted, with the fix in its message; one
/// within is taken, runs no longer than its validity after its arrival, and
/// the offset is reported.
#[test]
fn commands_from_a_clock_ahead_are_refused() {
    let mut config = AgentConfig::khepera(7);
    config.watchdog_timeout_s = 10.0;
    let mut agent = Agent::new(config);
    for (sequence, ahead) in [(1, 10.0), (2, 1.2)] {
        // Valid for 0.5 s.
        let refused = agent.on_command(&cmd(sequence, 100.0 + ahead, 0.02, 0.0), 100.0);
        let Err(r @ Rejection::Ahead { .. }) = refused else {
            panic!("{refused:?}")
        };
        assert!(
            r.to_string().contains(&format!("{ahead:.3} s ahead")),
            "{r}"
        );
        assert!(r.to_string().contains("synchronise"), "{r}");
        assert_eq!(agent.tick(100.0), WheelSpeeds::STOP);
        assert!((agent.clock_offset_s().unwrap() - ahead).abs() < 1e-9);
    }
    let c = agent.counters();
    assert_eq!((c.ahead, c.stale, c.accepted), (2, 0, 0));
    // 0.4 and 0.9 s ahead: taken, and stopped 0.5 s after its arrival (not
    // at its stamp's expiry, 0.9 or 1.4 s after).
    for (sequence, ahead, at) in [(3, 0.4, 100.0), (4, 0.9, 101.0)] {
        agent
            .on_command(&cmd(sequence, at + ahead, 0.02, 0.0), at)
            .expect("within the tolerance");
        assert!((agent.clock_offset_s().unwrap() - ahead).abs() < 1e-9);
        assert_ne!(agent.tick(at + 0.49), WheelSpeeds::STOP);
        assert_eq!(agent.tick(at + 0.51), WheelSpeeds::STOP);
    }
}

/// The watchdog and the expiry run on the monotonic clock from the
/// command's arrival: a UNIX clock stepped back 10 s (NTP) after a command
/// neither keeps the robot driving nor lets a stale stamp through; a clock
/// stepped forward does not stop it early.
#[test]
fn a_clock_step_neither_keeps_a_robot_driving_nor_stops_it_early() {
    let mut agent = Agent::new(AgentConfig::khepera(7));
    let at = |unix_s, mono_s| Clocks { unix_s, mono_s };
    agent
        .on_command_at(&cmd(1, 1000.0, 0.02, 0.0), at(1000.0, 5.0))
        .expect("valid");
    // The UNIX clock steps back 10 s; the monotonic one goes on.
    assert_ne!(agent.tick(5.2), WheelSpeeds::STOP);
    assert_eq!(agent.tick(5.26), WheelSpeeds::STOP, "watchdog, 250 ms");
    assert_eq!(agent.counters().watchdog_stops, 1);
    // The controller's clock stepped too: its next command agrees with the
    // robot's clock again.
    agent
        .on_command_at(&cmd(2, 990.3, 0.02, 0.0), at(990.3, 5.3))
        .expect("the clocks agree");
    // A step forward of 30 s on the robot's UNIX clock alone: the command
    // already running keeps running until its own validity on the
    // monotonic clock.
    assert_ne!(agent.tick(5.5), WheelSpeeds::STOP);
    // A command stamped before the step, arriving after it, is stale.
    let stale = agent.on_command_at(&cmd(3, 990.4, 0.02, 0.0), at(1020.4, 5.4));
    assert!(matches!(stale, Err(Rejection::Stale { .. })), "{stale:?}");
    assert_eq!(agent.tick(5.56), WheelSpeeds::STOP, "watchdog of command 2");
}

#[test]
fn expired_command_stops_even_with_a_long_watchdog() {
    let mut config = AgentConfig::khepera(7);
    config.watchdog_timeout_s = 10.0;
    let mut agent = Agent::new(config);
    agent
        .on_command(&cmd(1, 0.0, 0.02, 0.0), 0.1)
        .expect("valid");
    assert_ne!(agent.tick(0.45), WheelSpeeds::STOP);
    assert_eq!(agent.tick(0.51), WheelSpeeds::STOP);
}

#[test]
fn restarted_controller_is_obeyed_after_a_watchdog_stop() {
    let mut agent = Agent::new(AgentConfig::khepera(7));
    agent
        .on_command(&cmd(100, 0.0, 0.02, 0.0), 0.0)
        .expect("valid");
    assert_eq!(agent.tick(1.0), WheelSpeeds::STOP);
    agent
        .on_command(&cmd(1, 1.0, 0.01, 0.0), 1.0)
        .expect("numbering restarts after a stop");
    assert_ne!(agent.tick(1.05), WheelSpeeds::STOP);
}

#[test]
fn clamping_keeps_curvature() {
    let mut config = AgentConfig::khepera(7);
    config.max_angular_radps = Some(0.5);
    let mut agent = Agent::new(config);
    // 0.06 m/s, 0.4 rad/s: the linear cap 0.03 halves both.
    agent
        .on_command(&cmd(1, 0.0, 0.06, 0.4), 0.0)
        .expect("valid");
    let (v, w) = body(agent.tick(0.0));
    assert!(
        (v - 0.03).abs() < 1e-12 && (w - 0.2).abs() < 1e-12,
        "{v} {w}"
    );
    // 0.01 m/s, -2 rad/s: the angular cap 0.5 quarters both.
    agent
        .on_command(&cmd(2, 0.0, 0.01, -2.0), 0.0)
        .expect("valid");
    let (v, w) = body(agent.tick(0.0));
    assert!(
        (v - 0.0025).abs() < 1e-12 && (w + 0.5).abs() < 1e-12,
        "{v} {w}"
    );
}

/// One forged command with a huge sequence number neither moves the robot
/// nor locks out the controller it follows: refused as a jump, counted, and
/// the controller's next command is obeyed at once. After a watchdog stop
/// a restarted controller (numbering from 1) is obeyed.
#[test]
fn a_forged_sequence_jump_locks_nobody_out() {
    let mut agent = Agent::new(AgentConfig::khepera(7));
    for k in 1..=10 {
        agent
            .on_command(
                &cmd(k, 1.0 + 0.1 * k as f64, 0.02, 0.0),
                1.0 + 0.1 * k as f64,
            )
            .expect("the controller's commands");
    }
    let following = agent.tick(2.0);
    assert!(matches!(
        agent.on_command(&cmd(u64::MAX - 1, 2.0, -0.2, 3.0), 2.0),
        Err(Rejection::SequenceJump { last: 10, .. })
    ));
    assert!(matches!(
        agent.on_command(
            &cmd(
                10 + robot_agent::agent::MAX_SEQUENCE_JUMP + 1,
                2.0,
                -0.2,
                3.0
            ),
            2.0
        ),
        Err(Rejection::SequenceJump { .. })
    ));
    assert_eq!(
        agent.tick(2.0),
        following,
        "the forged command was not applied"
    );
    agent
        .on_command(&cmd(11, 2.05, 0.01, 0.0), 2.05)
        .expect("the controller's next command is obeyed");
    // A jump of exactly the limit is the controller's own (lost commands).
    agent
        .on_command(
            &cmd(11 + robot_agent::agent::MAX_SEQUENCE_JUMP, 2.1, 0.01, 0.0),
            2.1,
        )
        .expect("within the limit");
    assert_eq!(agent.counters().sequence_jumps, 2);
    // The controller dies; the watchdog stops the robot and forgets the
    // numbering; a restarted controller starts from 1 and is obeyed.
    assert_eq!(agent.tick(2.5), WheelSpeeds::STOP);
    agent
        .on_command(&cmd(1, 2.6, 0.02, 0.0), 2.6)
        .expect("a restarted controller");
}

/// Huge finite commands (omega about 1e308) drive the wheels at most at
/// their limit, never NaN or infinite, with and without caps.
#[test]
fn huge_commands_give_finite_wheel_speeds_within_the_caps() {
    for (cap_v, cap_w) in [(None, None), (Some(0.03), None), (Some(0.03), Some(0.5))] {
        let mut config = AgentConfig::khepera(7);
        config.max_linear_mps = cap_v;
        config.max_angular_radps = cap_w;
        let mut agent = Agent::new(config);
        for (k, (v, w)) in [
            (1e308, 1e308),
            (-f64::MAX, 1e308),
            (0.0, -1e308),
            (1e308, 0.0),
        ]
        .into_iter()
        .enumerate()
        {
            agent
                .on_command(&cmd(k as u64 + 1, 0.0, v, w), 0.0)
                .expect("finite: valid");
            let wheels = agent.tick(0.0);
            assert!(
                wheels.left_radps.is_finite() && wheels.right_radps.is_finite(),
                "{v} {w}: {wheels:?}"
            );
            let limit = DiffDrive::KHEPERA_III.max_wheel_radps;
            assert!(
                wheels.left_radps.abs().max(wheels.right_radps.abs()) <= limit * (1.0 + 1e-12),
                "{v} {w}: {wheels:?}"
            );
            let (bv, bw) = body(wheels);
            if let Some(m) = cap_v {
                assert!(bv.abs() <= m * (1.0 + 1e-12), "{v} {w}: v {bv}");
            }
            if let Some(m) = cap_w {
                assert!(bw.abs() <= m * (1.0 + 1e-12), "{v} {w}: omega {bw}");
            }
        }
    }
}

/// Every limit of the configuration is checked, and the error names it.
#[test]
fn bad_settings_are_refused_by_name() {
    assert_eq!(AgentConfig::khepera(7).validate(), Ok(()));
    let base = AgentConfig::khepera(7);
    let cases: Vec<(AgentConfig, &str)> = vec![
        (
            AgentConfig {
                max_linear_mps: Some(-0.03),
                ..base
            },
            "max_linear_mps",
        ),
        (
            AgentConfig {
                max_linear_mps: Some(f64::NAN),
                ..base
            },
            "max_linear_mps",
        ),
        (
            AgentConfig {
                max_linear_mps: Some(0.0),
                ..base
            },
            "max_linear_mps",
        ),
        (
            AgentConfig {
                max_angular_radps: Some(-1.0),
                ..base
            },
            "max_angular_radps",
        ),
        (
            AgentConfig {
                max_angular_radps: Some(f64::INFINITY),
                ..base
            },
            "max_angular_radps",
        ),
        (
            AgentConfig {
                watchdog_timeout_s: f64::INFINITY,
                ..base
            },
            "watchdog_timeout_s",
        ),
        (
            AgentConfig {
                watchdog_timeout_s: 0.0,
                ..base
            },
            "watchdog_timeout_s",
        ),
        (
            AgentConfig {
                watchdog_timeout_s: 10.5,
                ..base
            },
            "watchdog_timeout_s",
        ),
        (
            AgentConfig {
                drive: DiffDrive {
                    wheel_base_m: -0.08,
                    ..base.drive
                },
                ..base
            },
            "drive.wheel_base_m",
        ),
        (
            AgentConfig {
                drive: DiffDrive {
                    max_wheel_radps: f64::NAN,
                    ..base.drive
                },
                ..base
            },
            "drive.max_wheel_radps",
        ),
    ];
    for (config, field) in cases {
        let e = config.validate().expect_err(field);
        assert_eq!(e.field, field, "{e}");
        assert!(e.to_string().starts_with(field), "{e}");
    }
}
