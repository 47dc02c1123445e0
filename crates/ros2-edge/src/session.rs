//! A DDS participant with one node: its spinner, its parameter services over a
//! [`ParameterSet`], and the node-list re-announcer. Closed and opened again
//! whole when a node has to start over on the network (the controller does,
//! when odometry stays away).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::anyhow;
use ros2_client::dds::rustdds::{DomainParticipant, RTPSEntity as _};
use ros2_client::node_options::ParameterDescriber;
use ros2_client::{Context, ContextOptions, Node, NodeName, NodeOptions, ParameterValue};
use tokio::sync::mpsc::{error::TrySendError, Sender};

use crate::params::ParameterSet;
use crate::security::Security;
use crate::NodeSetup;

/// A parameter change accepted by the parameter services: the name and the
/// value converted to the declared type.
pub type ParameterChange = (String, ParameterValue);

/// A node's parameters as its parameter services see them: one store, shared by
/// every session the node opens, so a live change survives a re-connection.
pub type SharedParameters = Arc<Mutex<ParameterSet>>;

/// The largest sample, in bytes, that the nodes' readers keep (our patch of
/// rustdds 0.15.1, `set_max_received_sample_bytes`): a larger one is
/// acknowledged and dropped unread. Every message the nodes read is under 2 kB
/// (an odometry is about 700 bytes, a parameter request of a whole `gains`
/// group about 1 kB); without a bound a reader keeps up to its history depth of
/// any size (the controller's `reference` reader 2,000 of them: 2 GB of 1 MB
/// messages), and the controller's RSS grew by 35 MB with 35 such messages.
pub const MAX_RECEIVED_SAMPLE_BYTES: usize = 64 * 1024;

/// How many accepted parameter changes may wait for the node loop to apply
/// them. A `set_parameters` request beyond that is answered with a refusal
/// ("... try again") and changes nothing: every request is answered, and none
/// is applied unanswered or left to pile up in memory.
pub const PENDING_PARAMETER_CHANGES: usize = 64;

/// The sending end of a node's parameter changes: bounded at
/// [`PENDING_PARAMETER_CHANGES`] (make it with [`parameter_changes`]).
pub type ParameterChanges = Sender<ParameterChange>;

/// The channel the parameter services send accepted changes on, and the node
/// loop receives them from.
pub fn parameter_changes() -> (ParameterChanges, tokio::sync::mpsc::Receiver<ParameterChange>) {
    tokio::sync::mpsc::channel(PENDING_PARAMETER_CHANGES)
}

/// One participant, one node, and its spinner on a thread of its own.
///
/// The spinner answers the parameter services (and keeps ros2-client's graph
/// and clock bookkeeping). On the node loop's runtime, a burst of requests ran
/// between the loop's own wake-ups: 1,000 pipelined `set_parameters` took the
/// controller's odometry-to-command p99 to 93 ms and the plant's failsafe flew
/// 1,645 steps (issue 14). On its own thread, with normal scheduling even when
/// the node asked for SCHED_FIFO, it only shares the CPU.
pub struct Session {
    /// The node: make publishers and subscriptions on it.
    pub node: Node,
    spinner_done: Option<tokio::sync::oneshot::Receiver<()>>,
    announcer: Option<tokio::task::AbortHandle>,
    // Last, so the participant goes after everything made from it.
    _context: Context,
}

/// Writers of the ROS topic `topic` (absolute, `/clock`) that other
/// participants have announced. ros2-client 0.12's `Node::publisher_count`
/// counts what rustdds discovered, which can include this participant's own
/// writers (its announcements come back over multicast).
pub fn other_writers(participant: &DomainParticipant, topic: &str) -> usize {
    let dds_name = format!("rt{topic}");
    let own = participant.guid().prefix;
    participant
        .discovered_writers()
        .iter()
        .filter(|w| w.publication_topic_data.topic_name == dds_name && w.writer_proxy.remote_writer_guid.prefix != own)
        .count()
}

/// A parameter validator or set action, as ros2-client 0.12 takes them.
type ParameterFunc = dyn Fn(&str, &ParameterValue) -> Result<(), String> + Send + Sync;

/// The participant's options with the node's DDS Security: the enclave's
/// files (rustdds's built-in plugins: PKI-DH authentication, signed
/// permissions, AES-GCM), or none.
fn secured(options: ContextOptions, security: &Security) -> anyhow::Result<ContextOptions> {
    match security {
        Security::Off => Ok(options),
        Security::PermissiveUnsecured { why } => {
            // Said on every (re-)creation of the participant: never silently open.
            eprintln!("warning: DDS Security: {why}");
            Ok(options)
        }
        Security::Enclave { name, dir, strategy } => enclave_options(options, name, dir, *strategy),
    }
}

/// The options for the enclave `name`'s files in `dir`. Built without the
/// `security` feature, there are none to use: `Enforce` refuses to start, and
/// `Permissive` runs unsecured, saying so.
fn enclave_options(
    options: ContextOptions,
    name: &str,
    dir: &std::path::Path,
    strategy: crate::security::Strategy,
) -> anyhow::Result<ContextOptions> {
    #[cfg(feature = "security")]
    {
        // Said on every (re-)creation of the participant, as the warnings are: what
        // a secured node runs with is on record in its log.
        eprintln!(
            "DDS Security: enclave {name} ({}), {strategy:?}: authenticated, access-controlled and protected as its governance says",
            dir.display()
        );
        // SROS2 keys are not encrypted: no password.
        Ok(options.enable_security(dir, String::new()))
    }
    #[cfg(not(feature = "security"))]
    {
        let why = format!(
            "enclave {name} ({}) is set up, but this build has no DDS Security (built with \
             --no-default-features): build the nodes with their default features (needs libssl-dev and pkg-config)",
            dir.display()
        );
        match strategy {
            crate::security::Strategy::Enforce => Err(anyhow!("ROS_SECURITY_STRATEGY=Enforce: {why}")),
            crate::security::Strategy::Permissive => {
                eprintln!("warning: DDS Security: {why}; Permissive: running unsecured");
                Ok(options)
            }
        }
    }
}

impl Session {
    /// Creates the participant on the setup's domain and the node with rosout,
    /// the parameter services over `parameters`, and the spinner. Every change
    /// the services accept is applied to `parameters` and sent to `changes`.
    pub fn open(
        setup: &NodeSetup,
        parameters: &SharedParameters,
        changes: Option<ParameterChanges>,
    ) -> anyhow::Result<Self> {
        crate::dds_log::init_from_env()?;
        crate::dds_lease::init_from_env()?;
        ros2_client::dds::rustdds::set_max_received_sample_bytes(MAX_RECEIVED_SAMPLE_BYTES);
        let options = secured(ContextOptions::new().domain_id(setup.domain_id), &setup.security)?;
        let context = Context::with_options(options)
            .map_err(|e| anyhow!("cannot create a DDS participant on domain {}: {e:?}", setup.domain_id))?;
        // ros2-client 0.12 runs the validator and the set action on each declared
        // parameter while it creates the node: those are the start-up values,
        // already checked, so they pass until the node is up.
        let started = Arc::new(AtomicBool::new(false));
        let validator: Box<ParameterFunc> = {
            let (started, parameters) = (started.clone(), parameters.clone());
            Box::new(move |name, value| {
                if !started.load(Ordering::SeqCst) {
                    return Ok(());
                }
                let set = parameters.lock().map_err(|_| "parameter store poisoned".to_owned())?;
                set.check(name, value.clone(), false)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            })
        };
        let set_action: Box<ParameterFunc> = {
            let (started, parameters) = (started.clone(), parameters.clone());
            Box::new(move |name, value| {
                if !started.load(Ordering::SeqCst) {
                    return Ok(());
                }
                // Room for the change first: a refused request changes nothing.
                let permit = match &changes {
                    Some(tx) => match tx.try_reserve() {
                        Ok(permit) => Some(permit),
                        Err(TrySendError::Full(())) => {
                            return Err(format!(
                                "busy: {PENDING_PARAMETER_CHANGES} parameter changes are waiting to be applied; \
                                 nothing was changed, try again"
                            ))
                        }
                        // The node loop has ended (shutting down): nothing to tell.
                        Err(TrySendError::Closed(())) => None,
                    },
                    None => None,
                };
                let mut set = parameters.lock().map_err(|_| "parameter store poisoned".to_owned())?;
                let applied = set.set(name, value.clone()).map_err(|e| e.to_string())?;
                if let Some(permit) = permit {
                    permit.send((name.to_owned(), applied));
                }
                Ok(())
            })
        };
        // The descriptors of `describe_parameters` come from the declarations
        // (ros2-client 0.12.1 answers a placeholder description otherwise; the
        // describer hook is our patch of it, patches/ros2-client-0.12.1).
        let describer: Box<ParameterDescriber> = {
            let parameters = parameters.clone();
            Box::new(move |name, value| {
                if name == USE_SIM_TIME {
                    return Some(use_sim_time_descriptor(value));
                }
                parameters.lock().ok()?.descriptor(name)
            })
        };
        let mut options = NodeOptions::new()
            .enable_rosout(true)
            .start_parameter_services(true)
            .parameter_validator(validator)
            .parameter_set_action(set_action)
            .parameter_describer(describer);
        {
            let set = parameters.lock().map_err(|_| anyhow!("parameter store poisoned"))?;
            for (name, value) in set.values() {
                options = options.declare_parameter(name, value.clone());
            }
        }
        let node_name =
            NodeName::new(&setup.namespace, &setup.name).map_err(|e| anyhow!("invalid node name: {e:?}"))?;
        let mut node = context
            .new_node(node_name, options)
            .map_err(|e| anyhow!("cannot create node {}: {e:?}", setup.fully_qualified_name()))?;
        started.store(true, Ordering::SeqCst);
        let spinner = node.spinner().map_err(|e| anyhow!("spinner: {e:?}"))?;
        let (done_tx, spinner_done) = tokio::sync::oneshot::channel();
        let spinner_runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| anyhow!("cannot create the spinner's runtime: {e}"))?;
        std::thread::Builder::new()
            .name("ros2-services".to_owned())
            .spawn(move || {
                crate::realtime::normal_scheduling_for_this_thread();
                let _ = spinner_runtime.block_on(spinner.spin());
                let _ = done_tx.send(());
            })
            .map_err(|e| anyhow!("cannot start the spinner's thread: {e}"))?;
        let announcer = announce_nodes_periodically(&context, NODE_ANNOUNCE_DELAY, NODE_ANNOUNCE_PERIOD);
        Ok(Self {
            node,
            spinner_done: Some(spinner_done),
            announcer,
            _context: context,
        })
    }

    /// The session's DDS participant (a handle: it lives as long as the session).
    pub fn participant(&self) -> DomainParticipant {
        self._context.domain_participant()
    }

    /// Stops the spinner and the announcer; dropping the session then removes
    /// the participant.
    pub async fn close(mut self) {
        if let Some(a) = &self.announcer {
            a.abort();
        }
        self.node.stop_spinner();
        if let Some(done) = self.spinner_done.take() {
            let _ = tokio::time::timeout(Duration::from_secs(2), done).await;
        }
    }
}

/// The parameter ros2-client declares on every node, beside ours.
const USE_SIM_TIME: &str = "use_sim_time";

/// `use_sim_time` is ros2-client's, not declared by the nodes: say what it does here.
fn use_sim_time_descriptor(value: &ParameterValue) -> ros2_client::parameters::ParameterDescriptor {
    ros2_client::parameters::ParameterDescriptor {
        name: USE_SIM_TIME.to_owned(),
        param_type: value.to_parameter_type(),
        description: "ros2-client's clock switch (node time from /clock); this node keeps simulated time \
                      from the message stamps and does not read it"
            .to_owned(),
        additional_constraints: String::new(),
        read_only: false,
        dynamic_typing: false,
        range: ros2_client::parameters::NumericRange::NotSpecified,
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
/// Works around rustdds 0.15.1 with ros2-client 0.12.1: ROS 2 tools learn which
/// node owns which endpoint from `ros_discovery_info`, which ros2-client publishes
/// only when a node or an endpoint is created, and a Fast DDS participant that
/// starts beside this one may lose the endpoints announced in the first moments,
/// the `ros_discovery_info` writer among them (docs/nodes.md, "Known issues"), so
/// the rclpy graph never shows the node (tests/harness/test_graph.py). A writer
/// made once start-up is over, re-sending the node list, reaches every matched
/// reader within `period`. (The rustdds patch now also announces the endpoints
/// again after start-up, `Discovery::schedule_endpoint_reannounce`; this stays,
/// because a node list lost at start-up is otherwise only re-sent when an
/// endpoint is created.)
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
