//! `ros2dds-bridge`: the plugin `zenoh-plugin-ros2dds` in a Zenoh runtime,
//! as upstream's `zenoh-bridge-ros2dds` main runs it (timestamping and the
//! admin space on, the plugin declared static), for the ROS 2 test and the
//! `ros2-fake` demo. A Zenoh client of one router, scouting off:
//!
//! `ros2dds-bridge --connect ENDPOINT --namespace /NS --domain D
//! [--dds-config FILE.xml] [--exit-with-parent]`
//!
//! `--dds-config` is CycloneDDS's configuration (`CYCLONEDDS_URI`), which
//! the plugin appends to its own; `--exit-with-parent` ends the bridge when
//! its standard input closes. Otherwise it runs until killed.

use std::io::Read;

use zenoh::config::Config;
use zenoh::internal::plugins::PluginsManager;
use zenoh::internal::runtime::RuntimeBuilder;
use zenoh_config::ModeDependentValue;

/// The command line.
struct Args {
    connect: String,
    namespace: String,
    domain: u32,
    dds_config: Option<String>,
    exit_with_parent: bool,
}

const USAGE: &str = "usage: ros2dds-bridge --connect ENDPOINT --namespace /NS --domain D \
                     [--dds-config FILE.xml] [--exit-with-parent]";

fn parse() -> Result<Args, String> {
    let mut args = std::env::args().skip(1);
    let (mut connect, mut namespace, mut domain, mut dds_config) = (None, None, None, None);
    let mut exit_with_parent = false;
    while let Some(flag) = args.next() {
        let mut value = || args.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--connect" => connect = Some(value()?),
            "--namespace" => namespace = Some(value()?),
            "--domain" => {
                let v = value()?;
                domain = Some(v.parse().map_err(|_| format!("--domain {v}: a number"))?);
            }
            "--dds-config" => dds_config = Some(value()?),
            "--exit-with-parent" => exit_with_parent = true,
            other => return Err(format!("{other}: unknown flag")),
        }
    }
    Ok(Args {
        connect: connect.ok_or("--connect is required")?,
        namespace: namespace.unwrap_or_else(|| "/".into()),
        domain: domain.unwrap_or(0),
        dds_config,
        exit_with_parent,
    })
}

fn config(a: &Args) -> Result<Config, String> {
    let mut c = Config::default();
    let plugin = format!(
        r#"{{ "namespace": {}, "domain": {}, "ros_automatic_discovery_range": "LOCALHOST" }}"#,
        json_string(&a.namespace),
        a.domain
    );
    for (key, value) in [
        ("mode", "\"client\"".to_string()),
        (
            "connect/endpoints",
            format!("[{}]", json_string(&a.connect)),
        ),
        ("scouting/multicast/enabled", "false".into()),
        ("scouting/gossip/enabled", "false".into()),
        ("plugins/ros2dds", plugin),
    ] {
        c.insert_json5(key, &value)
            .map_err(|e| format!("{key} = {value}: {e}"))?;
    }
    // As upstream's main: timestamps (the plugin's publication caches need
    // them), the admin space, and plugin loading.
    let set = [
        c.timestamping
            .set_enabled(Some(ModeDependentValue::Unique(true)))
            .is_ok(),
        c.adminspace.set_enabled(true).is_ok(),
        c.plugins_loading.set_enabled(true).is_ok(),
    ];
    if set.contains(&false) {
        return Err("timestamping, the admin space and plugin loading must be settable".into());
    }
    Ok(c)
}

fn json_string(s: &str) -> String {
    format!("{:?}", s)
}

fn main() {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{e}\n{USAGE}");
            std::process::exit(2);
        }
    };
    let config = match config(&args) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    // Before any thread starts: the plugin reads it when it creates its
    // DDS participant.
    if let Some(file) = &args.dds_config {
        std::env::set_var("CYCLONEDDS_URI", format!("file://{file}"));
    }
    if std::env::var_os("ROS_DISTRO").is_none() {
        std::env::set_var("ROS_DISTRO", "jazzy");
    }
    if args.exit_with_parent {
        std::thread::spawn(|| {
            let _ = std::io::stdin().read_to_end(&mut Vec::new());
            std::process::exit(0);
        });
    }
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            eprintln!("the async runtime: {e}");
            std::process::exit(1);
        }
    };
    runtime.block_on(run(config));
}

async fn run(config: Config) {
    zenoh::init_log_from_env_or("z=info");
    let mut plugins = PluginsManager::static_plugins_only();
    plugins.declare_static_plugin::<zenoh_plugin_ros2dds::ROS2Plugin, &str>("ros2dds", true);
    let mut runtime = match RuntimeBuilder::new(config)
        .plugins_manager(plugins)
        .build()
        .await
    {
        Ok(runtime) => runtime,
        Err(e) => {
            eprintln!("the Zenoh runtime: {e}");
            std::process::exit(1);
        }
    };
    if let Err(e) = runtime.start().await {
        eprintln!("starting the Zenoh runtime: {e}");
        std::process::exit(1);
    }
    eprintln!("ros2dds-bridge: running");
    futures::future::pending::<()>().await;
}
