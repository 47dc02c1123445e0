//! The raw ros2-client ping-pong of `dds_bench compare`: Odometry out,
//! RotorCommand back, between this process and `dds_bench echo`.

use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _};
use futures::StreamExt;
use ros2_edge::ros2_client::{Context, ContextOptions, Node, NodeName, NodeOptions};
use ros2_edge::{qos, NodeSetup};

use quad_msgs::{Odometry, RotorCommand, Time};

use crate::nodes::NodeSet;

/// A plain ros2-client node `name` on `domain` (no rosout, no parameter
/// services, nothing the benchmark does not measure), its spinner running;
/// the context must outlive the node.
fn open_node(domain: u16, name: &str) -> anyhow::Result<(Context, Node, tokio::task::JoinHandle<impl Send>)> {
    let context = Context::with_options(ContextOptions::new().domain_id(domain)).map_err(|e| anyhow!("{e:?}"))?;
    let mut node = context
        .new_node(
            NodeName::new("/", name).map_err(|e| anyhow!("{e:?}"))?,
            NodeOptions::new(),
        )
        .map_err(|e| anyhow!("{e:?}"))?;
    let spin = tokio::spawn(node.spinner().map_err(|e| anyhow!("{e:?}"))?.spin());
    Ok((context, node, spin))
}

/// Stops the spinner of [`open_node`], waiting for it at most 1 s.
async fn close_node<T>(node: Node, spin: tokio::task::JoinHandle<T>) {
    node.stop_spinner();
    let _ = tokio::time::timeout(Duration::from_secs(1), spin).await;
}

/// The echo side of the ping-pong: answers each Odometry with a RotorCommand of
/// the same stamp.
pub async fn echo() -> anyhow::Result<()> {
    let domain = ros2_edge::domain_id_from_env()?;
    let (_context, mut node, spin) = open_node(domain, "bench_echo")?;
    let names = bench_names(domain)?;
    let ping = names.subscription::<Odometry>(&mut node, "bench_ping", qos::reliable())?;
    let pong = names.publisher::<RotorCommand>(&mut node, "bench_pong", qos::reliable())?;
    {
        let stream = ping.async_stream();
        tokio::pin!(stream);
        while let Some(Ok((odom, _))) = stream.next().await {
            if odom.child_frame_id == "stop" {
                break;
            }
            let mut answer = RotorCommand::default();
            answer.header.stamp = odom.header.stamp;
            answer.header.frame_id = quad_msgs::BASE_LINK_FRAME.into();
            pong.publish(answer).map_err(|e| anyhow!("{e:?}"))?;
        }
    }
    drop((ping, pong));
    close_node(node, spin).await;
    Ok(())
}

/// Raw ros2-client ping-pong: round trips per second and latency percentiles.
pub async fn pingpong(round_trips: usize, domain: u16) -> anyhow::Result<(f64, f64, f64)> {
    let nodes = NodeSet::plain()?;
    let mut launcher = nodes.launcher(domain)?;
    launcher.spawn("dds_bench", &["echo"])?;
    let (_context, mut node, spin) = open_node(domain, "bench_ping")?;
    let names = bench_names(domain)?;
    let ping = names.publisher::<Odometry>(&mut node, "bench_ping", qos::reliable())?;
    let pong = names.subscription::<RotorCommand>(&mut node, "bench_pong", qos::reliable())?;
    tokio::time::timeout(Duration::from_secs(20), ping.wait_for_subscription(&node))
        .await
        .context("echo never subscribed")?;
    tokio::time::timeout(Duration::from_secs(20), pong.wait_for_publisher(&node))
        .await
        .context("echo never published")?;
    // 1 us to 100 s at 3 significant figures.
    let mut latencies_us = hdrhistogram::Histogram::<u64>::new_with_bounds(1, 100_000_000, 3)?;
    let warmup = 500;
    let mut started = Instant::now();
    {
        let stream = pong.async_stream();
        tokio::pin!(stream);
        for k in 0..round_trips + warmup {
            if k == warmup {
                started = Instant::now();
            }
            let stamp = Time::from_seconds(k as f64 * 1e-3).map_err(|e| anyhow!("{e}"))?;
            // Same strings as the plant's, so the same size on the wire.
            let mut odom = Odometry::default();
            odom.header.stamp = stamp;
            odom.header.frame_id = quad_msgs::ODOM_FRAME.into();
            odom.child_frame_id = quad_msgs::BASE_LINK_FRAME.into();
            let sent = Instant::now();
            ping.publish(odom).map_err(|e| anyhow!("{e:?}"))?;
            loop {
                let got = tokio::time::timeout(Duration::from_secs(5), stream.next())
                    .await
                    .context("echo stopped answering")?;
                match got {
                    Some(Ok((answer, _))) if answer.header.stamp == stamp => break,
                    Some(_) => {}
                    None => bail!("pong stream ended"),
                }
            }
            if k >= warmup {
                latencies_us.saturating_record(u64::try_from(sent.elapsed().as_micros()).unwrap_or(u64::MAX).max(1));
            }
        }
    }
    let elapsed = started.elapsed().as_secs_f64();
    let stop = Odometry {
        child_frame_id: "stop".into(),
        ..Odometry::default()
    };
    let _ = ping.publish(stop);
    let rate = round_trips as f64 / elapsed;
    let p50 = latencies_us.value_at_quantile(0.5) as f64;
    let p99 = latencies_us.value_at_quantile(0.99) as f64;
    drop((ping, pong));
    close_node(node, spin).await;
    Ok((rate, p50, p99))
}

/// Names for the benchmark's own topics, in the root namespace, with no remaps.
fn bench_names(domain_id: u16) -> anyhow::Result<NodeSetup> {
    let mut setup = NodeSetup::from_args("dds_bench", ros2_edge::RosArgs::default())?;
    setup.domain_id = domain_id;
    Ok(setup)
}
