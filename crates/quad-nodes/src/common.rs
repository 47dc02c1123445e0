//! What the three nodes share: the scenario they fly, typed topics, logging to
//! `/rosout` and stderr, and clean shutdown.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context as _;
use ros2_client::log::LogLevel;
use ros2_client::{rosout, Node, ParameterValue};

use quad_msgs::RosMessageType;
use quad_sim::{load_scenario, Scenario};

use crate::{params, relative_topic, NodeSetup};

/// Default scenario, relative to the working directory (the repository root, or
/// `/app` in the container images).
pub const DEFAULT_SCENARIO: &str = "config/scenarios/paper.yaml";

/// The scenario named by the `scenario_file` parameter (start-up only).
pub fn scenario_from_setup(setup: &NodeSetup) -> anyhow::Result<(String, Scenario)> {
    let path = setup.string_override("scenario_file", DEFAULT_SCENARIO)?;
    let scenario =
        load_scenario(std::path::Path::new(&path)).with_context(|| format!("cannot load scenario_file {path:?}"))?;
    Ok((path, scenario))
}

/// Logs to `/rosout` and to stderr (ros2-client's own copy goes to `tracing`,
/// which these binaries do not install).
pub fn log(node: &Node, level: LogLevel, message: &str) {
    eprintln!("[{:?}] [{}] {message}", level, node.fully_qualified_name());
    rosout!(*node, level, "{}", message);
}

/// A relative topic of message type `M`.
pub fn topic_for<M: RosMessageType>(node: &Node, name: &str) -> anyhow::Result<ros2_client::dds::rustdds::Topic> {
    relative_topic(node, name, M::PACKAGE, M::NAME)
}

/// Declared parameters, after the overrides, with a warning for each override
/// that this node does not declare.
pub fn resolve_parameters(
    setup: &NodeSetup,
    declared: BTreeMap<String, ParameterValue>,
) -> anyhow::Result<BTreeMap<String, ParameterValue>> {
    let (values, unknown) = setup.resolve(declared)?;
    for name in unknown {
        eprintln!(
            "[Warn] [{}] ignoring parameter `{name}`: this node does not declare it",
            setup.name
        );
    }
    Ok(values)
}

/// A validator that accepts the start-up values and refuses every later change
/// with `reason` (for parameters that only make sense at start-up).
pub fn startup_only(started: Arc<AtomicBool>, reason: &'static str) -> Box<crate::ParameterFunc> {
    Box::new(move |name, _value| {
        if started.load(Ordering::SeqCst) {
            Err(format!("`{name}` cannot change at run time: {reason}"))
        } else {
            Ok(())
        }
    })
}

/// Reads a typed value out of a resolved parameter map.
pub fn get_f64(values: &BTreeMap<String, ParameterValue>, name: &str) -> anyhow::Result<f64> {
    match values.get(name) {
        Some(ParameterValue::Double(v)) if v.is_finite() => Ok(*v),
        Some(ParameterValue::Double(v)) => anyhow::bail!("parameter `{name}` = {v} is not finite"),
        other => anyhow::bail!("parameter `{name}` must be a double, got {other:?}"),
    }
}

/// Reads a string parameter.
pub fn get_string(values: &BTreeMap<String, ParameterValue>, name: &str) -> anyhow::Result<String> {
    match values.get(name) {
        Some(ParameterValue::String(v)) => Ok(v.clone()),
        other => anyhow::bail!("parameter `{name}` must be a string, got {other:?}"),
    }
}

/// Reads a bool parameter.
pub fn get_bool(values: &BTreeMap<String, ParameterValue>, name: &str) -> anyhow::Result<bool> {
    match values.get(name) {
        Some(ParameterValue::Boolean(v)) => Ok(*v),
        other => anyhow::bail!("parameter `{name}` must be a bool, got {other:?}"),
    }
}

/// The struct under `prefix`, rebuilt from the parameters.
pub fn get_struct<T: serde::de::DeserializeOwned>(
    values: &BTreeMap<String, ParameterValue>,
    prefix: &str,
) -> anyhow::Result<T> {
    Ok(params::unflatten(prefix, values)?)
}
