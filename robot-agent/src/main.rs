//! `robot-agent`: one robot's agent node.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{ensure, Context, Result};
use clap::{Parser, ValueEnum};
use protocol::transport::{init_logging, shutdown_requested};
use protocol::Clock;
use robot_agent::node::{self, AgentClock, Output};
use robot_agent::{AgentConfig, DiffDrive};

use robot_agent::cli::{Cli, Driver};

/// The serial robot's profile: `--profile`, else the shipped one of
/// `--protocol`; both given must agree.
fn profile(cli: &Cli) -> Result<robot_agent::serial::RobotProfile> {
    use robot_agent::serial::RobotProfile;
    let profile = match (&cli.profile, cli.protocol) {
        (Some(path), protocol) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| anyhow::anyhow!("--profile {}: {e}", path.display()))?;
            let p = RobotProfile::parse(&text)
                .map_err(|e| anyhow::anyhow!("--profile {}: {e}", path.display()))?;
            if let Some(want) = protocol {
                ensure!(
                    p.protocol == want,
                    "--protocol {want:?} but --profile {} is for {:?}; give one of them",
                    path.display(),
                    p.protocol
                );
            }
            p
        }
        (None, Some(protocol)) => RobotProfile::default_for(protocol),
        (None, None) => {
            anyhow::bail!("--driver serial needs --protocol khepera3|epuck or --profile FILE")
        }
    };
    Ok(profile)
}

/// Where robot `id`'s wheel speeds go, from the driver flags; errors name
/// the flag.
fn output(cli: &Cli, id: u32) -> Result<Output> {
    Ok(match cli.driver {
        Driver::Sim => Output::Sim,
        Driver::Serial => {
            ensure!(
                matches!(cli.clock, Clock::Realtime),
                "--driver serial: a serial robot runs in real time; use --clock realtime \
                 (in lockstep the agent's clock is the commands' stamps, so its watchdog \
                 would never stop a robot whose commands stop, and the firmware has no \
                 command timeout of its own)"
            );
            let port = cli.port.as_deref().ok_or_else(|| {
                anyhow::anyhow!("--driver serial needs --port, e.g. /dev/ttyUSB0")
            })?;
            ensure!(
                cli.ids.is_none() || port.contains("{id}"),
                "--port {port}: a base station's robots need a port each; put {{id}} in it, e.g. /dev/robot{{id}}"
            );
            Output::Serial {
                port: port.replace("{id}", &id.to_string()),
                profile: profile(cli)?,
                // This binary is the port's stop guard.
                guard: Some(std::env::current_exe().map_err(|e| {
                    anyhow::anyhow!("--driver serial: the stop guard is this binary, but its path is unknown: {e}")
                })?),
            }
        }
        Driver::Ros2Bridge | Driver::RmwZenoh => {
            let name = cli.driver.to_possible_value().expect("a flag value");
            let name = name.get_name();
            ensure!(
                matches!(cli.clock, Clock::Realtime),
                "--driver {name}: a ROS 2 robot runs in real time; use --clock realtime"
            );
            let topic = cli.topic.as_deref().ok_or_else(|| {
                anyhow::anyhow!("--driver {name} needs --topic, e.g. /robot{id}/cmd_vel")
            })?;
            ensure!(
                cli.ids.is_none() || topic.contains("{id}"),
                "--topic {topic}: a base station's robots need a topic each; put {{id}} in it, e.g. /robot{{id}}/cmd_vel"
            );
            let topic = &topic.replace("{id}", &id.to_string());
            let rmw_zenoh = matches!(cli.driver, Driver::RmwZenoh);
            let key = if rmw_zenoh {
                protocol::agent_to_ros2::rmw_zenoh_key(cli.domain, topic, cli.stamped)
            } else {
                protocol::agent_to_ros2::bridge_key(&cli.ros_namespace, topic)
            }
            .map_err(|e| anyhow::anyhow!("--topic / --ros-namespace: {e}"))?;
            let odometry = match cli.odom_topic.as_deref() {
                None => None,
                Some(odom) => {
                    ensure!(
                        cli.ids.is_none() || odom.contains("{id}"),
                        "--odom-topic {odom}: a base station's robots need a topic each; put {{id}} in it, e.g. /robot{{id}}/odom"
                    );
                    let odom = &odom.replace("{id}", &id.to_string());
                    Some(
                        if rmw_zenoh {
                            protocol::agent_to_ros2::rmw_zenoh_odometry_key(cli.domain, odom)
                        } else {
                            protocol::agent_to_ros2::bridge_key(&cli.ros_namespace, odom)
                        }
                        .map_err(|e| anyhow::anyhow!("--odom-topic / --ros-namespace: {e}"))?,
                    )
                }
            };
            Output::Ros2 {
                key,
                stamped: cli.stamped,
                rmw_zenoh,
                odometry,
            }
        }
    })
}

/// The numeric flags in range, each error naming its flag: a negative cap
/// would reverse the robot, a NaN one cap nothing, an infinite watchdog
/// never fire, and a tick longer than the watchdog delay the stop.
fn check_flags(cli: &Cli) -> Result<()> {
    let positive = |flag: &str, value: f64| {
        ensure!(
            value.is_finite() && value > 0.0,
            "{flag} {value}: must be a positive finite number"
        );
        Ok(())
    };
    if let Some(v) = cli.max_linear_mps {
        positive("--max-linear-mps", v)?;
    }
    if let Some(v) = cli.max_angular_radps {
        positive("--max-angular-radps", v)?;
    }
    positive("--watchdog-ms", cli.watchdog_ms)?;
    positive("--max-clock-ahead-ms", cli.max_clock_ahead_ms)?;
    ensure!(
        cli.max_clock_ahead_ms <= 10_000.0,
        "--max-clock-ahead-ms {}: at most 10000 ms; synchronise the clocks (NTP, chrony) instead",
        cli.max_clock_ahead_ms
    );
    ensure!(
        cli.watchdog_ms <= robot_agent::MAX_WATCHDOG_S * 1000.0,
        "--watchdog-ms {}: at most {} ms; a robot that heard nothing for longer must stop",
        cli.watchdog_ms,
        robot_agent::MAX_WATCHDOG_S * 1000.0
    );
    ensure!(cli.tick_ms > 0, "--tick-ms 0: must be positive");
    ensure!(
        cli.tick_ms as f64 <= cli.watchdog_ms,
        "--tick-ms {}: longer than --watchdog-ms {}, it would delay the watchdog's stop; \
         give a tick at most the watchdog (the default 20 ms)",
        cli.tick_ms,
        cli.watchdog_ms
    );
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    init_logging();
    check_flags(&cli)?;
    let robots = cli
        .robots()
        .into_iter()
        .map(|id| {
            let output = output(&cli, id)?;
            let drive = match &output {
                Output::Serial { profile, .. } => profile.drive(),
                _ => DiffDrive::KHEPERA_III,
            };
            let config = AgentConfig {
                robot_id: id,
                drive,
                max_linear_mps: cli.max_linear_mps,
                max_angular_radps: cli.max_angular_radps,
                watchdog_timeout_s: cli.watchdog_ms / 1000.0,
                max_clock_ahead_s: cli.max_clock_ahead_ms / 1000.0,
                require_operator: cli.require_operator,
                motion_gains: robot_agent::combine::MotionGains {
                    k_v: cli.motion_k_v,
                    k_w: cli.motion_k_w,
                },
            };
            config
                .validate()
                .map_err(|e| anyhow::anyhow!("robot {id}: {e}"))?;
            Ok((config, output))
        })
        .collect::<Result<Vec<_>>>()?;
    let clock = match cli.clock {
        Clock::Realtime => AgentClock::Realtime {
            tick: Duration::from_millis(cli.tick_ms),
        },
        Clock::Lockstep => AgentClock::Lockstep {
            units: cli.lockstep_units.clone(),
        },
    };
    let safety = match &cli.safety {
        Some(path) => Some(safety_settings(path)?),
        None => None,
    };
    let exit_with_parent = cli.exit_with_parent;
    let inject = cli.inject_panic;
    protocol::transport::run_node(&cli.connect, |session, keys| async move {
        node::run_all(
            &session,
            &keys,
            robots,
            clock,
            node::AgentOptions { safety, inject },
            shutdown_requested(exit_with_parent),
        )
        .await
        .map(|_| ())
    })
}

/// `--safety FILE`: the safety filter's settings (TOML, the fields of
/// `safety::SafetyConfig`; those left out take their defaults).
fn safety_settings(path: &std::path::Path) -> Result<safety::SafetyConfig> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("--safety {}", path.display()))?;
    robot_agent::avoid::settings_from_toml(&text)
        .map_err(|e| anyhow::anyhow!("--safety {}: {e}", path.display()))
}

/// The threads printing panics' backtraces, joined before the process ends.
static BACKTRACES: std::sync::Mutex<Vec<std::thread::JoinHandle<()>>> =
    std::sync::Mutex::new(Vec::new());

/// A panic is reported at once, and its backtrace (when `RUST_BACKTRACE`
/// asks for one) resolved and printed by another thread: resolving the
/// symbols takes about 200 ms, and the unwinding that stops the robot
/// (its sink's drop guard) waits for the hook.
fn report_panics_at_once() {
    std::panic::set_hook(Box::new(|info| {
        let thread = std::thread::current();
        let message = info.payload_as_str().unwrap_or("(no message)");
        let location = info.location().map(|l| l.to_string()).unwrap_or_default();
        eprintln!(
            "thread '{}' panicked at {location}:\n{message}",
            thread.name().unwrap_or("?")
        );
        let backtrace = std::backtrace::Backtrace::capture();
        if backtrace.status() == std::backtrace::BacktraceStatus::Captured {
            if let Ok(t) = std::thread::Builder::new()
                .name("panic backtrace".into())
                // Resolved before taking the standard error's lock, which
                // the agent's own logging needs meanwhile.
                .spawn(move || {
                    let text = backtrace.to_string();
                    eprintln!("stack backtrace of that panic:\n{text}");
                })
            {
                BACKTRACES.lock().unwrap_or_else(|e| e.into_inner()).push(t);
            }
        }
    }));
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some(robot_agent::guard::SUBCOMMAND) {
        return robot_agent::guard::serve(&args[2..]);
    }
    if args.get(1).map(String::as_str) == Some(robot_agent::firmware_node::SUBCOMMAND) {
        return robot_agent::firmware_node::serve(&args[2..]);
    }
    if args.get(1).map(String::as_str) == Some(robot_agent::ros2_fake_node::SUBCOMMAND) {
        return robot_agent::ros2_fake_node::serve(&args[2..]);
    }
    report_panics_at_once();
    let code = protocol::transport::exit_code(run(Cli::parse()));
    let printing = std::mem::take(&mut *BACKTRACES.lock().unwrap_or_else(|e| e.into_inner()));
    for t in printing {
        let _ = t.join();
    }
    code
}

#[cfg(test)]
mod tests {
    /// clap's own consistency checks on every subcommand (a flag declared
    /// twice, say, panics here rather than in a user's debug build).
    #[test]
    fn the_command_line_is_consistent() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }

    fn output(args: &[&str]) -> Result<super::Output, String> {
        use clap::Parser;
        let cli = super::Cli::try_parse_from(["robot-agent", "--id", "1"].iter().chain(args))
            .map_err(|e| e.to_string())?;
        super::output(&cli, 1).map_err(|e| e.to_string())
    }

    #[test]
    fn driver_flags_give_the_robot_key_or_name_the_problem() {
        use super::Output;
        assert_eq!(output(&[]).unwrap(), Output::Sim);
        assert_eq!(
            output(&["--driver", "ros2-bridge", "--topic", "/robot1/cmd_vel"]).unwrap(),
            Output::Ros2 {
                key: "robot1/cmd_vel".into(),
                stamped: false,
                rmw_zenoh: false,
                odometry: None,
            }
        );
        assert_eq!(
            output(&[
                "--driver",
                "ros2-bridge",
                "--topic",
                "/cmd_vel",
                "--ros-namespace",
                "/lab/robot1",
                "--stamped",
                "--odom-topic",
                "/odom"
            ])
            .unwrap(),
            Output::Ros2 {
                key: "lab/robot1/cmd_vel".into(),
                stamped: true,
                rmw_zenoh: false,
                odometry: Some("lab/robot1/odom".into()),
            }
        );
        let Output::Ros2 { odometry, .. } = output(&[
            "--driver",
            "rmw-zenoh",
            "--topic",
            "/robot1/cmd_vel",
            "--odom-topic",
            "/robot1/odom",
        ])
        .unwrap() else {
            panic!("a ROS output")
        };
        assert_eq!(
            odometry.as_deref(),
            Some("0/robot1/odom/nav_msgs::msg::dds_::Odometry_/*")
        );
        let Output::Ros2 { key, rmw_zenoh, .. } = output(&[
            "--driver",
            "rmw-zenoh",
            "--topic",
            "/robot1/cmd_vel",
            "--domain",
            "7",
        ])
        .unwrap() else {
            panic!("a ROS output")
        };
        assert!(rmw_zenoh);
        assert!(key.starts_with("7/robot1/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_9c45"));
        let e = output(&["--driver", "rmw-zenoh"]).unwrap_err();
        assert!(e.contains("needs --topic"), "{e}");
        let e = output(&[
            "--driver",
            "ros2-bridge",
            "--topic",
            "/robot1/cmd_vel",
            "--clock",
            "lockstep",
        ])
        .unwrap_err();
        assert!(e.contains("real time"), "{e}");
        let e = output(&["--driver", "ros2-bridge", "--topic", "robot1/cmd_vel"]).unwrap_err();
        assert!(e.contains("starts with '/'"), "{e}");
        let e = output(&["--driver", "can-bus"]).unwrap_err();
        assert!(e.contains("invalid value"), "{e}");
        // Serial: a port and a protocol or a profile.
        let Output::Serial { port, profile, .. } = output(&[
            "--driver",
            "serial",
            "--port",
            "/dev/ttyUSB0",
            "--protocol",
            "epuck",
        ])
        .unwrap() else {
            panic!("a serial output")
        };
        assert_eq!(port, "/dev/ttyUSB0");
        assert_eq!(profile, robot_agent::serial::RobotProfile::epuck());
        let e = output(&["--driver", "serial", "--protocol", "epuck"]).unwrap_err();
        assert!(e.contains("needs --port"), "{e}");
        let e = output(&["--driver", "serial", "--port", "/dev/x"]).unwrap_err();
        assert!(e.contains("--protocol"), "{e}");
        let e = output(&[
            "--driver",
            "serial",
            "--port",
            "/dev/x",
            "--protocol",
            "rs485",
        ])
        .unwrap_err();
        assert!(e.contains("khepera3 or epuck"), "{e}");
        let e = output(&[
            "--driver",
            "serial",
            "--port",
            "/dev/x",
            "--profile",
            "/nonexistent.toml",
        ])
        .unwrap_err();
        assert!(e.contains("--profile /nonexistent.toml"), "{e}");
        let shipped = format!(
            "{}/../config/robots/khepera3.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let e = output(&[
            "--driver",
            "serial",
            "--port",
            "/dev/x",
            "--profile",
            &shipped,
            "--protocol",
            "epuck",
        ])
        .unwrap_err();
        assert!(e.contains("give one of them"), "{e}");
    }

    /// Every numeric flag out of range is refused before anything starts,
    /// the error naming the flag; a serial robot refuses lockstep.
    #[test]
    fn bad_flags_are_refused_by_name() {
        use clap::Parser;
        // Each parses (clap takes it) and is refused by the check.
        let check = |args: &[&str]| {
            let cli = super::Cli::try_parse_from(["robot-agent", "--id", "1"].iter().chain(args))
                .unwrap_or_else(|e| panic!("{args:?} parses: {e}"));
            super::check_flags(&cli).map_err(|e| e.to_string())
        };
        assert_eq!(check(&[]), Ok(()));
        assert_eq!(
            check(&[
                "--max-linear-mps",
                "0.03",
                "--watchdog-ms",
                "10000",
                "--tick-ms",
                "50"
            ]),
            Ok(())
        );
        for (args, flag) in [
            (&["--max-linear-mps=-0.03"][..], "--max-linear-mps"),
            (&["--max-linear-mps", "NaN"][..], "--max-linear-mps"),
            (&["--max-linear-mps", "0"][..], "--max-linear-mps"),
            (&["--max-angular-radps=-1"][..], "--max-angular-radps"),
            (&["--max-angular-radps", "inf"][..], "--max-angular-radps"),
            (&["--watchdog-ms", "inf"][..], "--watchdog-ms"),
            (&["--watchdog-ms", "NaN"][..], "--watchdog-ms"),
            (&["--watchdog-ms", "0"][..], "--watchdog-ms"),
            (&["--watchdog-ms=-250"][..], "--watchdog-ms"),
            (&["--watchdog-ms", "10001"][..], "--watchdog-ms"),
            (&["--tick-ms", "0"][..], "--tick-ms"),
            (&["--tick-ms", "300"][..], "--tick-ms"),
            (&["--max-clock-ahead-ms", "NaN"][..], "--max-clock-ahead-ms"),
            (&["--max-clock-ahead-ms", "inf"][..], "--max-clock-ahead-ms"),
            (&["--max-clock-ahead-ms=-1"][..], "--max-clock-ahead-ms"),
            (
                &["--max-clock-ahead-ms", "20000"][..],
                "--max-clock-ahead-ms",
            ),
        ] {
            let e = check(args).expect_err(flag);
            assert!(e.contains(flag), "{args:?}: {e}");
        }
        let e = output(&[
            "--driver",
            "serial",
            "--port",
            "/dev/x",
            "--protocol",
            "epuck",
            "--clock",
            "lockstep",
        ])
        .unwrap_err();
        assert!(
            e.contains("--driver serial") && e.contains("real time"),
            "{e}"
        );
    }

    #[test]
    fn a_base_station_serves_the_listed_robots() {
        use clap::Parser;
        let parse = |args: &[&str]| {
            super::Cli::try_parse_from(["robot-agent"].iter().chain(args))
                .map_err(|e| e.to_string())
        };
        assert_eq!(
            parse(&["--ids", "1-3,7"]).unwrap().robots(),
            vec![1, 2, 3, 7]
        );
        assert_eq!(parse(&["--id", "4"]).unwrap().robots(), vec![4]);
        for (bad, why) in [
            (&["--ids", "1-3,2"][..], "listed twice"),
            (&["--ids", "5-2"][..], "backwards"),
            (&["--ids", "a"][..], "not a robot id"),
            (&["--id", "1", "--ids", "2"][..], "cannot be used with"),
            (&[][..], "required"),
        ] {
            let e = parse(bad).unwrap_err();
            assert!(e.contains(why), "{bad:?}: {e}");
        }
        // With a ROS driver each robot gets its own topic.
        let cli = parse(&[
            "--ids",
            "1-2",
            "--driver",
            "ros2-bridge",
            "--topic",
            "/robot{id}/cmd_vel",
            "--odom-topic",
            "/robot{id}/odom",
        ])
        .unwrap();
        assert_eq!(
            super::output(&cli, 2).unwrap(),
            super::Output::Ros2 {
                key: "robot2/cmd_vel".into(),
                stamped: false,
                rmw_zenoh: false,
                odometry: Some("robot2/odom".into()),
            }
        );
        let one_odometry = parse(&[
            "--ids",
            "1-2",
            "--driver",
            "ros2-bridge",
            "--topic",
            "/robot{id}/cmd_vel",
            "--odom-topic",
            "/odom",
        ])
        .unwrap();
        let e = super::output(&one_odometry, 1).unwrap_err().to_string();
        assert!(
            e.contains("--odom-topic /odom") && e.contains("put {id} in it"),
            "{e}"
        );
        let cli = parse(&[
            "--ids",
            "1-2",
            "--driver",
            "ros2-bridge",
            "--topic",
            "/cmd_vel",
        ])
        .unwrap();
        assert!(super::output(&cli, 1)
            .unwrap_err()
            .to_string()
            .contains("{id}"));
    }
}
