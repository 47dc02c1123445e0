//! A participant with the node's DDS Security settings that prints rustdds's
//! security log (authentication at debug level, everything at warn), for 15 s:
//! to see why two secured participants do not match. Run two, in two enclaves:
//!
//! ```text
//! cargo build --release -p ros2-edge --features security --example security_probe
//! export ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce ROS_SECURITY_KEYSTORE=/tmp/ks
//! target/release/examples/security_probe --ros-args --enclave /plant -r __node:=plant &
//! target/release/examples/security_probe --ros-args --enclave /controller -r __node:=controller
//! ```

use std::sync::{Arc, Mutex};

struct Stderr;

impl log::Log for Stderr {
    fn enabled(&self, m: &log::Metadata) -> bool {
        (m.level() <= log::Level::Debug && m.target().starts_with("rustdds::security::authentication"))
            || m.level() <= log::Level::Warn
    }
    fn log(&self, r: &log::Record) {
        if self.enabled(r.metadata()) {
            eprintln!("{} {}: {}", r.level(), r.target(), r.args());
        }
    }
    fn flush(&self) {}
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    log::set_logger(&Stderr).map_err(|e| anyhow::anyhow!("{e}"))?;
    log::set_max_level(log::LevelFilter::Debug);
    let setup = ros2_edge::NodeSetup::from_command_line("security_probe", String::new)?;
    let parameters = Arc::new(Mutex::new(ros2_edge::ParameterSet::new()));
    let _session = ros2_edge::session::Session::open(&setup, &parameters, None)?;
    tokio::time::sleep(std::time::Duration::from_secs(15)).await;
    Ok(())
}
