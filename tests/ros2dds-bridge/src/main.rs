//! `ros2dds-bridge CONFIG.json5`: the plugin `zenoh-plugin-ros2dds` in a
//! Zenoh runtime, as upstream's `zenoh-bridge-ros2dds` main runs it
//! (timestamping and the admin space on, the plugin declared static), with
//! every setting from one Zenoh configuration file: the mode, the endpoints,
//! scouting, and `plugins/ros2dds` (namespace, domain). DDS reads its own
//! settings from `CYCLONEDDS_URI`. Runs until killed.

use zenoh::config::Config;
use zenoh::internal::plugins::PluginsManager;
use zenoh::internal::runtime::RuntimeBuilder;
use zenoh_config::ModeDependentValue;

#[tokio::main]
async fn main() {
    zenoh::init_log_from_env_or("z=info");
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: ros2dds-bridge CONFIG.json5");
        std::process::exit(2);
    };
    let mut config = match Config::from_file(&path) {
        Ok(config) => config,
        Err(e) => {
            eprintln!("{path}: {e}");
            std::process::exit(2);
        }
    };
    // As upstream's main: timestamps (the plugin's publication caches need
    // them), the admin space, and plugin loading.
    let set = [
        config
            .timestamping
            .set_enabled(Some(ModeDependentValue::Unique(true)))
            .is_ok(),
        config.adminspace.set_enabled(true).is_ok(),
        config.plugins_loading.set_enabled(true).is_ok(),
    ];
    if set.contains(&false) {
        eprintln!("{path}: timestamping, the admin space and plugin loading must be settable");
        std::process::exit(2);
    }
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
