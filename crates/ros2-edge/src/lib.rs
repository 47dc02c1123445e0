//! # ros2-edge
//!
//! Everything between the nodes' application code and ros2-client + rustdds,
//! in one place, so the nodes only subscribe, convert, call their core and
//! publish:
//!
//! - [`args`]: the ROS 2 command line (`--ros-args -p -r --params-file`), which
//!   ros2-client 0.12 does not parse;
//! - [`params`]: a typed [`params::ParameterSet`], declared once (name, type,
//!   range, description, start-up only or live), parameter files through the
//!   project's one reader (`ros2-common`), dotted names for nested structs;
//! - [`NodeSetup`]: node name, namespace, domain, topic names with remapping,
//!   one way to make a topic, publisher or subscription;
//! - [`qos`]: the QoS profiles that match rclpy's defaults;
//! - [`session`]: a participant with its node, spinner and live parameter
//!   services, that can be closed and opened again;
//! - [`security`]: DDS Security (SROS2) from `ROS_SECURITY_*` and `--enclave`;
//! - [`writer`]: a reliable writer that survives a dead reader;
//! - [`health`]: whether rustdds's own threads still run;
//! - [`domains`]: a `ROS_DOMAIN_ID` claimed on this host with a lock file (tests).
//!
//! Each workaround names the upstream version and the limit it works around, so
//! it can go when upstream fixes it.

pub mod args;
pub mod dds_lease;
pub mod dds_log;
pub mod domains;
pub mod health;
pub mod params;
pub mod qos;
pub mod realtime;
pub mod security;
pub mod session;
pub mod writer;

use std::collections::BTreeMap;

use anyhow::{anyhow, bail, Context as _};
use ros2_client::dds::rustdds::Topic;
use ros2_client::log::LogLevel;
use ros2_client::rosout::RosoutRaw as _;
use ros2_client::{MessageTypeName, Name, Node, NodeName, ParameterValue, Publisher, QosProfile, Subscription};
use serde::de::DeserializeOwned;
use serde::Serialize;

pub use args::RosArgs;
pub use params::{Constraint, Mutability, ParameterSet, Refusal};
pub use ros2_client;
pub use ros2_common::RosMessageType as RosMessage;
pub use ros2_common::{log_site, node_logger_name, LogSite};

/// `ROS_DOMAIN_ID` from the environment (ros2-client 0.12 does not read it): 0
/// when unset, an error when it is not a number in 0..=232.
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

/// Logs to `/rosout` and to stderr, with the site of the call (file, function,
/// line): `log!(node, LogLevel::Warn, &text)`. See [`log_at`].
#[macro_export]
macro_rules! log {
    ($node:expr, $level:expr, $message:expr $(,)?) => {
        $crate::log_at($node, $level, $message, &$crate::log_site!())
    };
}

/// Logs to `/rosout` and to stderr, said to come from the caller's file and
/// line (the function is not known here: [`log!`](crate::log!) knows it).
#[track_caller]
pub fn log(node: &Node, level: LogLevel, message: &str) {
    let caller = std::panic::Location::caller();
    let site = LogSite {
        file: caller.file(),
        function: "",
        line: caller.line(),
    };
    log_at(node, level, message, &site);
}

/// Logs `message` to `/rosout` and to stderr (ros2-client's own copy goes to
/// `tracing`, which these binaries do not install) as an rclcpp node would:
/// the logger name rcl gives the node (`uav9.reference` for `/uav9/reference`,
/// so two vehicles' records stay apart; ros2-client 0.12's `rosout!` gives the
/// bare node name) and the `site` of the call (its `rosout!` gives the file and
/// line of the wrapper that calls it, and `<unknown_func>`).
pub fn log_at(node: &Node, level: LogLevel, message: &str, site: &LogSite) {
    eprintln!("[{level:?}] [{}] {message}", node.fully_qualified_name());
    let logger = node_logger_name(node.namespace(), node.base_name());
    node.rosout_raw(
        ros2_client::builtin_interfaces::Time::now(),
        level,
        &logger,
        message,
        site.file,
        site.function,
        site.line,
    );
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
    /// DDS Security, from `ROS_SECURITY_*` and `--enclave` ([`security`]).
    pub security: security::Security,
}

/// What a node's command line asks for ([`NodeSetup::from_command_line`]).
#[derive(Debug)]
pub enum CommandLine {
    /// Run the node with this setup.
    Run(NodeSetup),
    /// `--help` was given: the binary prints this text on stdout and exits with
    /// status 0 (a library does not end the process).
    HelpRequested(String),
}

impl NodeSetup {
    /// Parses the process's command line: the node's setup, or on `--help` the
    /// text `usage` gives, for the binary to print before it exits.
    pub fn from_command_line(default_name: &str, usage: impl FnOnce() -> String) -> anyhow::Result<CommandLine> {
        Self::from_arguments(default_name, std::env::args().skip(1), usage)
    }

    /// As [`NodeSetup::from_command_line`], from the arguments `args` (the
    /// program's name left out).
    pub fn from_arguments<I: IntoIterator<Item = String>>(
        default_name: &str,
        args: I,
        usage: impl FnOnce() -> String,
    ) -> anyhow::Result<CommandLine> {
        let args = RosArgs::parse(args).context("bad command line")?;
        if args.help {
            return Ok(CommandLine::HelpRequested(usage()));
        }
        Self::from_args(default_name, args).map(CommandLine::Run)
    }

    /// Resolves names and collects overrides from parsed arguments.
    pub fn from_args(default_name: &str, args: RosArgs) -> anyhow::Result<Self> {
        let name = args.node_name.clone().unwrap_or_else(|| default_name.to_owned());
        let namespace = args.namespace.clone().unwrap_or_else(|| "/".to_owned());
        NodeName::new(&namespace, &name).map_err(|e| anyhow!("invalid node name {namespace}/{name}: {e:?}"))?;
        let mut overrides = BTreeMap::new();
        for file in &args.params_files {
            overrides.extend(params::load_params_file(file, &namespace, &name)?);
        }
        for (param, text) in &args.overrides {
            let value = params::from_cli(text).map_err(|e| anyhow!("-p {param}:={text}: {e}"))?;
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
        let security = security::resolve(&security::SecurityEnv::from_process(), args.enclave.as_deref())
            .context("DDS Security")?;
        Ok(Self {
            name,
            namespace,
            domain_id: domain_id_from_env()?,
            overrides,
            topic_remaps,
            security,
        })
    }

    /// The fully qualified node name (`/uav1/controller`).
    pub fn fully_qualified_name(&self) -> String {
        ros2_common::fully_qualified_name(&self.namespace, &self.name)
    }

    /// A string override given at start-up, or `default` (for the parameters
    /// that decide the other parameters' defaults, such as `scenario_file`).
    pub fn string_override(&self, name: &str, default: &str) -> anyhow::Result<String> {
        match self.overrides.get(name) {
            None => Ok(default.to_owned()),
            Some(ParameterValue::String(s)) => Ok(s.clone()),
            Some(other) => bail!("parameter `{name}` must be a string, got {}", params::type_name(other)),
        }
    }

    /// Applies the start-up overrides to `parameters`, warning on stderr about
    /// each override the node does not declare.
    pub fn apply_overrides(&self, parameters: &mut ParameterSet) -> anyhow::Result<()> {
        for name in parameters.apply_overrides(&self.overrides)? {
            eprintln!(
                "[Warn] [{}] ignoring parameter `{name}`: this node does not declare it",
                self.fully_qualified_name()
            );
        }
        Ok(())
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

    /// The topic of message type `M` that this node calls `name`.
    pub fn topic<M: RosMessage>(&self, node: &Node, name: &str, qos: &QosProfile) -> anyhow::Result<Topic> {
        let topic_name = self.topic_name(name)?;
        node.create_topic(&topic_name, MessageTypeName::new(M::PACKAGE, M::NAME), qos)
            .map_err(|e| anyhow!("cannot create topic {topic_name}: {e:?}"))
    }

    /// A publisher of `M` on the topic this node calls `name`.
    pub fn publisher<M: RosMessage + Serialize>(
        &self,
        node: &mut Node,
        name: &str,
        qos: QosProfile,
    ) -> anyhow::Result<Publisher<M>> {
        let topic = self.topic::<M>(node, name, &qos)?;
        node.create_publisher::<M>(&topic, Some(qos))
            .map_err(|e| anyhow!("cannot publish {name}: {e:?}"))
    }

    /// A subscription to `M` on the topic this node calls `name`.
    pub fn subscription<M: RosMessage + DeserializeOwned + 'static>(
        &self,
        node: &mut Node,
        name: &str,
        qos: QosProfile,
    ) -> anyhow::Result<Subscription<M>> {
        let topic = self.topic::<M>(node, name, &qos)?;
        node.create_subscription::<M>(&topic, Some(qos))
            .map_err(|e| anyhow!("cannot subscribe to {name}: {e:?}"))
    }
}

/// A topic name as a node means it, made absolute: `/clock` stays, `odom` and
/// `silent/odom` go under `namespace` (`/` or `/uav1`). No `~` or substitutions.
///
/// Works around ros2-client 0.12, which resolves a relative name by gluing
/// `namespace + "/" + name`: in the root namespace that gives `//odom` (DDS topic
/// `rt//odom`), a name that is invalid in ROS 2, so no rclpy node can subscribe to it.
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

/// Ctrl-C (SIGINT) and SIGTERM (what `docker stop` and test harnesses send),
/// listened for from the moment it is made. A node makes it first thing, so a
/// signal that comes while it starts up (the DDS participant, discovery, the
/// scenario) ends it once it is up. Without that such a Ctrl-C could be lost
/// altogether: a node started in the background by a script inherits SIGINT
/// ignored (a shell without job control does that) until a handler exists, and
/// a recorder stopped that way never stopped.
pub struct ShutdownSignal {
    #[cfg(unix)]
    interrupt: tokio::signal::unix::Signal,
    #[cfg(unix)]
    terminate: tokio::signal::unix::Signal,
}

impl ShutdownSignal {
    /// Starts listening; within a tokio runtime.
    pub fn listen() -> anyhow::Result<Self> {
        #[cfg(unix)]
        {
            use tokio::signal::unix::{signal, SignalKind};
            Ok(Self {
                interrupt: signal(SignalKind::interrupt()).context("cannot listen for SIGINT")?,
                terminate: signal(SignalKind::terminate()).context("cannot listen for SIGTERM")?,
            })
        }
        #[cfg(not(unix))]
        {
            Ok(Self {})
        }
    }

    /// Completes on the first signal since [`listen`](Self::listen) or the
    /// last call that completed. Cancel-safe: a `select!` loop can call it in
    /// every turn without losing a signal.
    pub async fn recv(&mut self) {
        #[cfg(unix)]
        {
            tokio::select! {
                _ = self.interrupt.recv() => {}
                _ = self.terminate.recv() => {}
            }
        }
        #[cfg(not(unix))]
        {
            let _ = tokio::signal::ctrl_c().await;
        }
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

    #[test]
    fn help_is_handed_back_to_the_binary_and_anything_else_is_a_setup() {
        let arguments = |text: &str| text.split_whitespace().map(str::to_owned).collect::<Vec<_>>();
        for help in ["--help", "-h", "--help --ros-args -p x:=1"] {
            match NodeSetup::from_arguments("plant", arguments(help), || "usage: plant".to_owned()) {
                Ok(CommandLine::HelpRequested(text)) => assert_eq!(text, "usage: plant"),
                other => panic!("{help}: expected the help, got {other:?}"),
            }
        }
        let usage_unused = || -> String { panic!("usage asked for without --help") };
        match NodeSetup::from_arguments("plant", arguments("--ros-args -r __ns:=/uav1"), usage_unused) {
            Ok(CommandLine::Run(setup)) => assert_eq!(setup.fully_qualified_name(), "/uav1/plant"),
            other => panic!("expected a setup, got {other:?}"),
        }
        assert!(NodeSetup::from_arguments("plant", arguments("--bogus"), String::new).is_err());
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
