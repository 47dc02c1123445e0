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
    let mut session = ros2_edge::session::Session::open(&setup, &parameters, None)?;
    // Data as well as discovery: a probe named `plant` publishes `/clock` ten
    // times a second (every role's permissions have it), the others count what
    // they receive, so a run shows whether secured user data gets through.
    let node = &mut session.node;
    let qos = ros2_edge::qos::reliable();
    let deadline = tokio::time::Instant::now() + std::time::Duration::from_secs(15);
    if setup.name == "plant" {
        let clock = setup.publisher::<ProbeClock>(node, "/clock", qos)?;
        let mut sent = 0u32;
        while tokio::time::Instant::now() < deadline {
            tokio::time::sleep(std::time::Duration::from_millis(100)).await;
            sent += 1;
            let _ = clock.publish(ProbeClock {
                sec: sent as i32,
                nanosec: 0,
            });
        }
        eprintln!(
            "PROBE sent {sent} /clock samples, matched readers {}",
            clock.get_subscription_count(node)
        );
    } else {
        let clock = setup.subscription::<ProbeClock>(node, "/clock", qos)?;
        let mut received = 0u32;
        while let Ok(Ok(_)) = tokio::time::timeout_at(deadline, clock.async_take()).await {
            received += 1;
        }
        eprintln!("PROBE received {received} /clock samples");
    }
    Ok(())
}

/// `rosgraph_msgs/Clock` (its one field, `builtin_interfaces/Time`, inlined).
#[derive(serde::Serialize, serde::Deserialize)]
struct ProbeClock {
    sec: i32,
    nanosec: u32,
}

impl ros2_edge::RosMessage for ProbeClock {
    const PACKAGE: &'static str = "rosgraph_msgs";
    const NAME: &'static str = "Clock";
}
