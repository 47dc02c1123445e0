//! A participant with the node's DDS Security settings that prints rustdds's
//! security log (authentication at debug level, everything at warn), for 15 s:
//! to see why two secured participants do not match. Run two, in two enclaves:
//!
//! ```text
//! cargo build --release -p ros2-edge --example security_probe
//! export ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce ROS_SECURITY_KEYSTORE=/tmp/ks
//! target/release/examples/security_probe --ros-args --enclave /plant -r __node:=plant &
//! target/release/examples/security_probe --ros-args --enclave /controller -r __node:=controller
//! ```
//!
//! A probe not named `plant` counts the samples of `/clock`, `odom`,
//! `reference`, `command` and `status` it receives (run it in the `/recorder`
//! enclave beside the secured nodes to see which topic does not get through).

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
        // Beside the nodes, the probe counts what each of their topics carries
        // that its enclave may read (a topic its permissions refuse is said so
        // and skipped): which of them does not get through.
        let mut counts = Vec::new();
        let counted = Arc::new(Mutex::new(std::collections::BTreeMap::<&'static str, u32>::new()));
        macro_rules! count {
            ($name:expr, $type:ty) => {
                match setup.subscription::<$type>(node, $name, qos.clone()) {
                    Ok(sub) => {
                        let counted = Arc::clone(&counted);
                        counts.push(Box::pin(async move {
                            while let Ok(Ok((sample, _))) = tokio::time::timeout_at(deadline, sub.async_take()).await {
                                let mut counted = counted.lock().expect("counts");
                                let n = counted.entry($name).or_default();
                                *n += 1;
                                if *n <= 3 {
                                    eprintln!("PROBE {} #{n}: {}", $name, describe(&sample));
                                }
                            }
                        })
                            as std::pin::Pin<Box<dyn std::future::Future<Output = ()>>>);
                    }
                    Err(e) => eprintln!("PROBE {}: {e:#}", $name),
                }
            };
        }
        count!("/clock", ProbeClock);
        count!("odom", quad_msgs::Odometry);
        count!("reference", quad_msgs::TrajectoryReference);
        count!("command", quad_msgs::RotorCommand);
        count!("status", quad_msgs::ControllerStatus);
        futures::future::join_all(counts).await;
        for (topic, received) in counted.lock().expect("counts").iter() {
            eprintln!("PROBE received {received} {topic} samples");
        }
    }
    Ok(())
}

/// The first samples of a topic, in a line.
fn describe<M: std::fmt::Debug>(sample: &M) -> String {
    let text = format!("{sample:?}");
    text.chars().take(200).collect()
}

/// `rosgraph_msgs/Clock` (its one field, `builtin_interfaces/Time`, inlined).
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct ProbeClock {
    sec: i32,
    nanosec: u32,
}

impl ros2_edge::RosMessage for ProbeClock {
    const PACKAGE: &'static str = "rosgraph_msgs";
    const NAME: &'static str = "Clock";
}
