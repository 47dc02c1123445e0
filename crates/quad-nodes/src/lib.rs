//! # quad-nodes
//!
//! The ROS 2 face of the flight core: `plant`, `controller` and `reference`
//! binaries on ros2-client + rustdds. They only subscribe, convert at the
//! boundary (`quad-msgs`), call the core (`quad-model`, `quad-control`,
//! `quad-sim`) and publish: no physics or control law lives here.
//!
//! What ros2-client leaves to its users is done here: `--ros-args` parsing
//! ([`ros_args`]), parameter files and dotted parameter names ([`params`]),
//! `ROS_DOMAIN_ID`, and shutdown on Ctrl-C or SIGTERM.

pub mod common;
pub mod dds_health;
pub mod output;
pub mod params;
pub mod ros_args;
pub mod writer;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{anyhow, bail, Context as _};
use ros2_client::dds::rustdds::Topic;
use ros2_client::{
    qos::{Durability, History, WhenFull},
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, ParameterValue, QosProfile,
};

/// A parameter validator or set action, as ros2-client takes them.
pub type ParameterFunc = dyn Fn(&str, &ParameterValue) -> Result<(), String> + Send + Sync;

use params::{coerce, from_cli, load_params_file};
use ros_args::RosArgs;

/// Reliable, keep-last 10, volatile: what rclpy's default publisher and
/// subscriber use, so rclpy tools match the nodes with no QoS arguments.
/// (ros2-client's own subscription default is best-effort with depth 1.)
pub fn data_qos() -> QosProfile {
    deep_qos(10)
}

/// As [`data_qos`] with a deeper history, for streams published in bursts (the
/// reference node sends many steps ahead at once; with depth 10 a burst longer
/// than 10 would overwrite samples before a reliable reader has them).
pub fn deep_qos(depth: usize) -> QosProfile {
    QosProfile::subscription_default()
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(100)))
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// History depth of the `reference` topic: above any lookahead burst.
pub const REFERENCE_DEPTH: usize = 2000;

/// `ROS_DOMAIN_ID` from the environment (ros2-client does not read it): 0 when
/// unset, an error when it is not a number in 0..=232.
pub fn domain_id_from_env() -> anyhow::Result<u16> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(s) if s.trim().is_empty() => Ok(0),
        Ok(s) => {
            let id: u16 = s
                .trim()
                .parse()
                .with_context(|| format!("ROS_DOMAIN_ID={s:?} is not a number"))?;
            if id > 232 {
                bail!("ROS_DOMAIN_ID={id} is outside 0..=232");
            }
            Ok(id)
        }
    }
}

/// Who this node is and what it was told at start-up.
#[derive(Debug, Clone)]
pub struct NodeSetup {
    /// Node name (default, or `-r __node:=`).
    pub name: String,
    /// Namespace (`/` by default, or `-r __ns:=`).
    pub namespace: String,
    /// DDS domain.
    pub domain_id: u16,
    /// Parameter values from `--params-file` files and `-p`, `-p` winning.
    pub overrides: BTreeMap<String, ParameterValue>,
    /// `-r from:=to` rules for this node, both names resolved to absolute ones
    /// (`/uav1/odom`), in order: the first whose `from` is a topic's name renames it.
    pub topic_remaps: Vec<(String, String)>,
}

impl NodeSetup {
    /// Parses the command line; prints `usage` and exits on `--help`.
    pub fn from_command_line(default_name: &str, usage: &str) -> anyhow::Result<Self> {
        let args = RosArgs::parse(std::env::args().skip(1)).context("bad command line")?;
        if args.help {
            println!("{usage}");
            std::process::exit(0);
        }
        Self::from_args(default_name, args)
    }

    /// Resolves names and collects overrides from parsed arguments.
    pub fn from_args(default_name: &str, args: RosArgs) -> anyhow::Result<Self> {
        let name = args.node_name.clone().unwrap_or_else(|| default_name.to_owned());
        let namespace = args.namespace.clone().unwrap_or_else(|| "/".to_owned());
        NodeName::new(&namespace, &name).map_err(|e| anyhow!("invalid node name {namespace}/{name}: {e:?}"))?;
        let mut overrides = BTreeMap::new();
        for file in &args.params_files {
            overrides.extend(load_params_file(file, &namespace, &name)?);
        }
        for (param, text) in &args.overrides {
            let value = from_cli(text).map_err(|e| anyhow!("-p {param}:={text}: {e}"))?;
            overrides.insert(param.clone(), value);
        }
        let mut topic_remaps = Vec::new();
        for rule in &args.remaps {
            // rcl matches a rule's node prefix against the name the node was
            // created with, before `__node` renames it.
            if rule.node.as_deref().is_some_and(|n| n != default_name) {
                continue;
            }
            let resolve = |n: &str| {
                expand_topic_name(&namespace, n)
                    .map(|n| n.to_string())
                    .with_context(|| format!("-r {}:={}", rule.from, rule.to))
            };
            topic_remaps.push((resolve(&rule.from)?, resolve(&rule.to)?));
        }
        Ok(Self {
            name,
            namespace,
            domain_id: domain_id_from_env()?,
            overrides,
            topic_remaps,
        })
    }

    /// The name a topic this node calls `name` (relative to its namespace, or
    /// absolute like `/clock`) has on the wire: resolved, then remapped.
    pub fn topic_name(&self, name: &str) -> anyhow::Result<Name> {
        let resolved = expand_topic_name(&self.namespace, name)?;
        let full = resolved.to_string();
        match self.topic_remaps.iter().find(|(from, _)| *from == full) {
            Some((_, to)) => Name::parse(to).map_err(|e| anyhow!("bad topic name {to}: {e:?}")),
            None => Ok(resolved),
        }
    }

    /// The topic of message type `M` that this node calls `name` (see
    /// [`NodeSetup::topic_name`]).
    pub fn topic<M: quad_msgs::RosMessageType>(&self, node: &Node, name: &str) -> anyhow::Result<Topic> {
        self.topic_of_type(node, name, M::PACKAGE, M::NAME)
    }

    /// As [`NodeSetup::topic`], for a type named by package and name.
    pub fn topic_of_type(&self, node: &Node, name: &str, package: &str, type_name: &str) -> anyhow::Result<Topic> {
        let topic_name = self.topic_name(name)?;
        node.create_topic(&topic_name, MessageTypeName::new(package, type_name), &data_qos())
            .map_err(|e| anyhow!("cannot create topic {topic_name}: {e:?}"))
    }

    /// A string parameter from the overrides, or `default`.
    pub fn string_override(&self, name: &str, default: &str) -> anyhow::Result<String> {
        match self.overrides.get(name) {
            None => Ok(default.to_owned()),
            Some(ParameterValue::String(s)) => Ok(s.clone()),
            Some(other) => bail!("parameter `{name}` must be a string, got {}", params::type_name(other)),
        }
    }

    /// The declared parameters with the overrides applied (type-checked).
    /// Overrides that this node does not declare are returned separately, so the
    /// caller can warn (a `/**` file may hold another node's parameters).
    pub fn resolve(
        &self,
        declared: BTreeMap<String, ParameterValue>,
    ) -> anyhow::Result<(BTreeMap<String, ParameterValue>, Vec<String>)> {
        let mut values = declared;
        let mut unknown = Vec::new();
        for (name, value) in &self.overrides {
            match values.get(name) {
                Some(current) => {
                    let v = coerce(name, current, value.clone())?;
                    values.insert(name.clone(), v);
                }
                None => unknown.push(name.clone()),
            }
        }
        Ok((values, unknown))
    }

    /// Creates the DDS context and the node, with rosout, the parameter services
    /// and the given parameters, validator and set action.
    pub fn create_node(
        &self,
        parameters: &BTreeMap<String, ParameterValue>,
        validator: Option<Box<ParameterFunc>>,
        set_action: Option<Box<ParameterFunc>>,
    ) -> anyhow::Result<(Context, Node)> {
        // The announcer lives as long as the process (it holds a clone of the
        // context): right for a node that keeps its participant for good.
        let (context, node, _announcer) = self.create_node_session(parameters, validator, set_action)?;
        Ok((context, node))
    }

    /// As [`NodeSetup::create_node`], and the handle of the node-list announcer
    /// task (see [`announce_nodes_periodically`]), which holds a clone of the
    /// context: abort it, drop the node and the context, and the DDS participant
    /// is gone (the controller re-creates its participant this way).
    pub fn create_node_session(
        &self,
        parameters: &BTreeMap<String, ParameterValue>,
        validator: Option<Box<ParameterFunc>>,
        set_action: Option<Box<ParameterFunc>>,
    ) -> anyhow::Result<(Context, Node, Option<tokio::task::AbortHandle>)> {
        let context = Context::with_options(ContextOptions::new().domain_id(self.domain_id))
            .map_err(|e| anyhow!("cannot create a DDS participant on domain {}: {e:?}", self.domain_id))?;
        let mut options = NodeOptions::new().enable_rosout(true).start_parameter_services(true);
        for (name, value) in parameters {
            options = options.declare_parameter(name, value.clone());
        }
        if let Some(v) = validator {
            options = options.parameter_validator(v);
        }
        if let Some(a) = set_action {
            options = options.parameter_set_action(a);
        }
        let node_name = NodeName::new(&self.namespace, &self.name).map_err(|e| anyhow!("invalid node name: {e:?}"))?;
        let node = context
            .new_node(node_name, options)
            .map_err(|e| anyhow!("cannot create node {}/{}: {e:?}", self.namespace, self.name))?;
        let announcer = announce_nodes_periodically(&context, NODE_ANNOUNCE_DELAY, NODE_ANNOUNCE_PERIOD);
        Ok((context, node, announcer))
    }
}

/// How often [`announce_nodes_periodically`] re-sends the node list.
pub const NODE_ANNOUNCE_PERIOD: Duration = Duration::from_secs(1);
/// How long after start-up [`announce_nodes_periodically`] creates its writer.
pub const NODE_ANNOUNCE_DELAY: Duration = Duration::from_secs(2);

/// Re-sends this participant's node list on `ros_discovery_info` every `period`,
/// from a writer created `delay` after start-up (a task on the current tokio
/// runtime, whose abort handle is returned; nothing when there is no runtime).
///
/// ROS 2 tools learn which node owns which endpoint from `ros_discovery_info`
/// (rmw_dds_common's ParticipantEntitiesInfo), which ros2-client publishes only when
/// a node or an endpoint is created. When an rclpy (Fast DDS) participant starts at
/// the same moment as the node (within about a second, as a launch file or a test
/// does), rustdds 0.15 was seen, in about one start in three, never to announce its
/// first endpoints to it: ros2-client's `ros_discovery_info` writer, `/rosout` and
/// `/parameter_events`. The rclpy graph then shows the node's other endpoints as
/// `_CREATED_BY_BARE_DDS_APP_` and never the node (tests/harness/test_graph.py). An
/// rclpy participant started a second or more before or after the node saw
/// everything. So this writer is created once start-up is over, and it re-sends the
/// node list (pushed like any new sample) so every matched reader has it within
/// `period`.
pub fn announce_nodes_periodically(
    context: &Context,
    delay: Duration,
    period: Duration,
) -> Option<tokio::task::AbortHandle> {
    use ros2_client::builtin_topics::ros_discovery;
    use ros2_client::dds::rustdds::TopicKind;
    use ros2_client::entities_info::ParticipantEntitiesInfo;

    let runtime = tokio::runtime::Handle::try_current().ok()?;
    let context = context.clone();
    let task = runtime.spawn(async move {
        tokio::time::sleep(delay).await;
        let participant = context.domain_participant();
        let writer = participant
            .create_topic(
                ros_discovery::TOPIC_NAME.to_owned(),
                ros_discovery::TYPE_NAME.to_owned(),
                &ros_discovery::QOS_PUB,
                TopicKind::NoKey,
            )
            .and_then(|topic| {
                participant
                    .create_publisher(&ros_discovery::QOS_PUB)?
                    .create_datawriter_no_key_cdr::<ParticipantEntitiesInfo>(&topic, None)
            });
        let writer = match writer {
            Ok(w) => w,
            Err(e) => {
                eprintln!("[Warn] cannot create the ros_discovery_info re-announcer: {e:?}");
                return;
            }
        };
        let mut tick = tokio::time::interval(period);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tick.tick().await;
            // Best effort: a failed announcement is retried at the next tick.
            let _ = writer.write(context.participant_entities_info(), None);
        }
    });
    Some(task.abort_handle())
}

/// A topic name as a node means it, made absolute: `/clock` stays, `odom` and
/// `silent/odom` go under `namespace` (`/` or `/uav1`). No `~` or substitutions.
///
/// Resolved here because ros2-client 0.12 resolves a relative name by gluing
/// `namespace + "/" + name`, which in the root namespace gives `//odom` (DDS topic
/// `rt//odom`): a name that is invalid in ROS 2, so no rclpy node can subscribe to it.
pub fn expand_topic_name(namespace: &str, name: &str) -> anyhow::Result<Name> {
    let namespace = if namespace.is_empty() { "/" } else { namespace };
    if !namespace.starts_with('/') {
        bail!("namespace `{namespace}` must be absolute");
    }
    let full = if name.starts_with('/') {
        name.to_owned()
    } else if namespace == "/" {
        format!("/{name}")
    } else {
        format!("{namespace}/{name}")
    };
    Name::parse(&full).map_err(|e| anyhow!("bad topic name `{name}` in namespace {namespace}: {e:?}"))
}

/// A topic relative to the node's namespace (so `-r __ns:=/uav1` moves it),
/// without remap rules (nodes use [`NodeSetup::topic`]).
pub fn relative_topic(node: &Node, name: &str, package: &str, type_name: &str) -> anyhow::Result<Topic> {
    let topic_name = expand_topic_name(node.namespace(), name)?;
    node.create_topic(&topic_name, MessageTypeName::new(package, type_name), &data_qos())
        .map_err(|e| anyhow!("cannot create topic {name}: {e:?}"))
}

/// Resolves a path parameter relative to the current directory.
pub fn path_param(value: &str) -> PathBuf {
    PathBuf::from(value)
}

/// Completes on Ctrl-C or SIGTERM (what `docker stop` and test harnesses send).
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_topics_resolve_to_valid_ros_2_names() {
        for (namespace, dds_name) in [
            ("/", "rt/odom"),
            ("", "rt/odom"),
            ("/uav1", "rt/uav1/odom"),
            ("/a/b", "rt/a/b/odom"),
        ] {
            let name = expand_topic_name(namespace, "odom").expect("valid");
            let node = NodeName::new(if namespace.is_empty() { "/" } else { namespace }, "controller").expect("valid");
            assert_eq!(name.to_dds_name("rt", &node, ""), dds_name, "namespace {namespace:?}");
        }
        assert!(expand_topic_name("uav1", "odom").is_err());
        assert!(expand_topic_name("/", "bad name").is_err());
        assert!(expand_topic_name("/", "a//b").is_err());
        assert_eq!(
            expand_topic_name("/uav1", "silent/odom").expect("valid").to_string(),
            "/uav1/silent/odom"
        );
    }

    fn setup(args: &str) -> NodeSetup {
        let args = RosArgs::parse(args.split_whitespace().map(str::to_owned)).expect("valid");
        NodeSetup::from_args("controller", args).expect("valid")
    }

    #[test]
    fn remap_rules_rename_topics_after_the_namespace() {
        let s = setup("--ros-args -r __ns:=/uav1 -r odom:=state -r command:=/fcu/command -r /clock:=/sim/clock");
        for (name, wire) in [
            ("odom", "/uav1/state"),
            ("command", "/fcu/command"),
            ("/clock", "/sim/clock"),
            ("status", "/uav1/status"),
            ("/uav1/odom", "/uav1/state"),
            ("silent/odom", "/uav1/silent/odom"),
        ] {
            assert_eq!(s.topic_name(name).expect("valid").to_string(), wire, "{name}");
        }
        // The first matching rule wins; a rule for another node is not ours.
        let s = setup("--ros-args -r odom:=a -r odom:=b -r plant:status:=c -r controller:reference:=d");
        assert_eq!(s.topic_name("odom").expect("valid").to_string(), "/a");
        assert_eq!(s.topic_name("status").expect("valid").to_string(), "/status");
        assert_eq!(s.topic_name("reference").expect("valid").to_string(), "/d");
    }

    #[test]
    fn a_remap_to_an_invalid_name_is_refused_at_start_up() {
        let args = RosArgs::parse("--ros-args -r odom:=9lives".split_whitespace().map(str::to_owned)).expect("parses");
        let err = NodeSetup::from_args("controller", args).expect_err("invalid name");
        assert!(format!("{err:#}").contains("-r odom:=9lives"), "{err:#}");
    }
}
