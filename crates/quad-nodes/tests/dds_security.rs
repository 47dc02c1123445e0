//! DDS Security (SROS2) for the nodes (issue 15), over DDS: every test's name
//! contains `security`, so `cargo test --release -p quad-nodes security` runs
//! them. DDS Security is a default feature; built with `--no-default-features`,
//! a node asked for security under Enforce must refuse to start, and does.
//! The two Cyclone DDS interoperability tests are ignored by default (they
//! install Cyclone DDS as root): `-- --include-ignored` runs them, as
//! scripts/test-all.sh does.
//!
//! The keystores come from `scripts/sros2-keystore.sh` (the system's openssl),
//! one per test, in a temporary directory.
//!
//! The secured flights run under both governances of the keystore tool: the
//! full one (data encrypted, submessages encrypted, RTPS messages signed) and
//! `--protection discovery` (authentication, access control, encrypted
//! discovery; data in the clear). Protected data needed three fixes in rustdds
//! 0.15.1's security code (patches/rustdds-0.15.1/README.md).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

mod common;

use common::*;

/// A fresh keystore with the five standard enclaves, under a directory of its
/// own (removed when the test passes).
struct Keystore(PathBuf);

impl Keystore {
    fn create(test: &str) -> Self {
        Self::create_with(test, "full")
    }

    /// As [`Self::create`] with the tool's `--protection` (`full`, `discovery`).
    fn create_with(test: &str, protection: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("quad-security-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let status = Command::new("bash")
            .arg(repo_root().join("scripts/sros2-keystore.sh"))
            .args(["create", &dir.display().to_string(), "--protection", protection])
            .stdout(std::process::Stdio::null())
            .status()
            .expect("bash");
        assert!(
            status.success(),
            "scripts/sros2-keystore.sh create failed (is openssl installed?)"
        );
        Self(dir)
    }

    /// A copy of this keystore (same CA, same enclaves) under a directory of
    /// its own, to change one enclave of it.
    #[cfg(feature = "security")]
    fn copy(&self, test: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("quad-security-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let status = Command::new("cp")
            .arg("-a")
            .arg(&self.0)
            .arg(&dir)
            .status()
            .expect("cp");
        assert!(status.success(), "cp -a {} {}", self.0.display(), dir.display());
        Self(dir)
    }

    fn path(&self) -> &Path {
        &self.0
    }

    /// The environment of a node that uses it under `strategy`.
    fn env(&self, strategy: &'static str) -> Vec<(&'static str, String)> {
        vec![
            ("ROS_SECURITY_ENABLE", "true".to_owned()),
            ("ROS_SECURITY_STRATEGY", strategy.to_owned()),
            ("ROS_SECURITY_KEYSTORE", self.0.display().to_string()),
        ]
    }
}

impl Drop for Keystore {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

fn spawn_secured(
    nodes: &mut Launcher,
    binary: &str,
    enclave: &str,
    env: &[(&'static str, String)],
    args: &[&str],
) -> Outcome {
    let env: Vec<(&str, &str)> = env.iter().map(|(k, v)| (*k, v.as_str())).collect();
    let mut all = vec!["--ros-args", "--enclave", enclave];
    all.extend_from_slice(args);
    nodes.spawn_with_env(binary, &all, &env)?;
    Ok(())
}

#[test]
fn security_enforce_with_a_missing_enclave_file_refuses_to_start_naming_it() -> Outcome {
    let keystore = Keystore::create("missing");
    std::fs::remove_file(keystore.path().join("enclaves/plant/permissions.p7s")).expect("remove");
    let mut nodes = launcher()?;
    spawn_secured(&mut nodes, PLANT, "/plant", &keystore.env("Enforce"), &[])?;
    let Finished { status, stderr, .. } = nodes.wait_for_exit(PLANT, Duration::from_secs(20))?;
    assert!(!status.success(), "{stderr}");
    assert!(
        stderr.contains("permissions.p7s") && stderr.contains("Enforce"),
        "{stderr}"
    );
    // An enclave that does not exist at all.
    spawn_secured(&mut nodes, CONTROLLER, "/nobody", &keystore.env("Enforce"), &[])?;
    let Finished { status, stderr, .. } = nodes.wait_for_exit(CONTROLLER, Duration::from_secs(20))?;
    assert!(!status.success() && stderr.contains("enclave /nobody"), "{stderr}");
    // Enforce without a keystore.
    nodes.spawn_with_env(
        REFERENCE,
        &[],
        &[("ROS_SECURITY_ENABLE", "true"), ("ROS_SECURITY_STRATEGY", "Enforce")],
    )?;
    let Finished { status, stderr, .. } = nodes.wait_for_exit(REFERENCE, Duration::from_secs(20))?;
    assert!(
        !status.success() && stderr.contains("ROS_SECURITY_KEYSTORE is not set"),
        "{stderr}"
    );
    Ok(())
}

#[test]
fn security_permissive_without_an_enclave_flies_unsecured_and_says_so() -> Outcome {
    let mut nodes = launcher()?;
    let permissive = [
        ("ROS_SECURITY_ENABLE", "true"),
        ("ROS_SECURITY_KEYSTORE", "/nonexistent/keystore"),
    ];
    nodes.spawn_with_env(REFERENCE, &[], &permissive)?;
    nodes.spawn_with_env(CONTROLLER, &[], &permissive)?;
    nodes.spawn_with_env(PLANT, &["--ros-args", "-p", "duration_s:=0.5"], &permissive)?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(120))?;
    let report = plant.report()?;
    let Finished { stdout, stderr, .. } = plant;
    assert_flew_all(&report, 500, &format!("{stdout}{stderr}"));
    assert!(
        stderr.contains("warning: DDS Security: enclave / has no identity_ca.cert.pem"),
        "{stderr}"
    );
    Ok(())
}

/// Without the `security` feature, a valid enclave under Enforce is refused:
/// never an open participant in its place.
#[cfg(not(feature = "security"))]
#[test]
fn security_enforce_in_a_build_without_security_refuses_to_start() -> Outcome {
    let keystore = Keystore::create("nofeature");
    let mut nodes = launcher()?;
    spawn_secured(&mut nodes, PLANT, "/plant", &keystore.env("Enforce"), &[])?;
    let Finished { status, stderr, .. } = nodes.wait_for_exit(PLANT, Duration::from_secs(20))?;
    assert!(!status.success(), "{stderr}");
    assert!(stderr.contains("this build has no DDS Security"), "{stderr}");
    Ok(())
}

/// The trio, each node in its own enclave, flies the paper's first 3 s in
/// lock-step with the figures of the unsecured in-process flight: every
/// participant authenticated by the keystore's CA and its topics granted by
/// its signed permissions, discovery encrypted, data in the clear.
#[cfg(feature = "security")]
#[test]
fn security_the_secured_trio_flies_lockstep_with_the_unsecured_figures() -> Outcome {
    secured_trio_flies_the_paper_figures(&Keystore::create_with("trio", "discovery"))?;
    Ok(())
}

/// As above with data encrypted and RTPS messages signed (the full governance).
#[cfg(feature = "security")]
#[test]
fn security_the_trio_flies_with_encrypted_data_and_signed_messages() -> Outcome {
    secured_trio_flies_the_paper_figures(&Keystore::create_with("trio-full", "full"))?;
    Ok(())
}

/// The keystore's reference node and its controller (integral backstepping,
/// the law of [`assert_in_process_figures`]), each in its enclave.
///
/// The controller waits up to 10 s (not the default 0.5 s) for the reference of
/// each step: a secured start-up on a loaded machine can make the first
/// references later than 0.5 s, and the default would then fly the newest
/// earlier reference, which is the right thing for a live vehicle but no
/// longer the in-process flight (the 5e-7 difference CI once saw came from
/// there: the only wall-clock branch of a lock-step answer).
#[cfg(feature = "security")]
fn spawn_secured_reference_and_controller(nodes: &mut Launcher, env: &[(&'static str, String)]) -> Outcome {
    spawn_secured(nodes, REFERENCE, "/reference", env, &[])?;
    spawn_secured(
        nodes,
        CONTROLLER,
        "/controller",
        env,
        &[
            "-p",
            "controller_type:=integral_backstepping",
            "-p",
            "reference_wait_s:=10.0",
        ],
    )?;
    Ok(())
}

#[cfg(feature = "security")]
fn secured_trio_flies_the_paper_figures(keystore: &Keystore) -> Outcome {
    let env = keystore.env("Enforce");
    let mut nodes = launcher()?;
    spawn_secured_reference_and_controller(&mut nodes, &env)?;
    spawn_secured(&mut nodes, PLANT, "/plant", &env, &["-p", "duration_s:=3.0"])?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(180))?;
    let report = plant.report()?;
    let Finished { stdout, stderr, .. } = plant;
    assert_flew_all(&report, 3000, &format!("{stdout}{stderr}"));
    // The controller's side of it, for a figure that differs.
    nodes.signal(CONTROLLER, 0, "INT")?;
    let Finished {
        stdout: controller_stdout,
        stderr: controller_stderr,
        ..
    } = nodes.wait_for_exit(CONTROLLER, Duration::from_secs(20))?;
    let stderr = format!("{stderr}\ncontroller:\n{controller_stdout}{controller_stderr}");
    assert_in_process_figures(3.0, &report, &format!("{stdout}\n{stderr}"));
    Ok(())
}

/// The plant's tracking figures (its flight report) are those of the in-process
/// flight of the paper's first `duration_s` with integral backstepping, to 1e-9;
/// `logs` are shown when not.
#[cfg(feature = "security")]
fn assert_in_process_figures(duration_s: f64, report: &FlightReport, logs: &str) {
    let mut short = quad_sim::load_scenario(&repo_root().join("config/scenarios/paper.yaml")).expect("paper.yaml");
    short.duration_s = duration_s;
    let in_process = in_process_figures(&short, quad_control::ControllerKind::IntegralBackstepping);
    let figures = figures(report);
    // A figure with no value (too short a flight) is null in both.
    let compared = assert_figures_match(
        &figures,
        &in_process,
        &["rmse_m", "max_tilt_rad", "steady_state_error_m"],
        logs,
    );
    assert!(compared >= 2, "too few figures to compare: {figures}");
}

/// A secured lock-step plant (and reference) of `keystore`, with `intruder`
/// started beside them: the plant must take no step in 8 s, then the
/// keystore's own controller flies it (so the wait was not for nothing else).
/// Returns the intruder's exit status and stderr if it stopped by itself.
#[cfg(feature = "security")]
fn an_intruder_is_not_obeyed(
    keystore: &Keystore,
    intruder: impl FnOnce(&mut Launcher) -> Outcome,
) -> Result<Option<(std::process::ExitStatus, String)>, LaunchError> {
    let env = keystore.env("Enforce");
    let mut nodes = launcher()?;
    spawn_secured(&mut nodes, REFERENCE, "/reference", &env, &[])?;
    spawn_secured(&mut nodes, PLANT, "/plant", &env, &["-p", "duration_s:=0.5"])?;
    intruder(&mut nodes)?;
    std::thread::sleep(Duration::from_secs(8));
    assert!(
        nodes.is_running(PLANT, 0)?,
        "the secured lock-step plant stepped on the intruder's commands"
    );
    let intruder_exit = if nodes.is_running(CONTROLLER, 0)? {
        None
    } else {
        let Finished { status, stderr, .. } = nodes.wait_for_exit(CONTROLLER, Duration::from_secs(1))?;
        Some((status, stderr))
    };
    spawn_secured(&mut nodes, CONTROLLER, "/controller", &env, &[])?;
    let plant = nodes.wait_for(PLANT, Duration::from_secs(120))?;
    let report = plant.report()?;
    let Finished { stdout, stderr, .. } = plant;
    assert_flew_all(&report, 500, &format!("{stdout}{stderr}"));
    Ok(intruder_exit)
}

/// An unsecured controller (a plain participant, as any ROS 2 node without
/// SROS2) cannot fly a secured plant: it is not even matched.
#[cfg(feature = "security")]
#[test]
fn security_an_unsecured_controller_is_neither_heard_nor_obeyed() -> Outcome {
    let keystore = Keystore::create("rogue");
    let exit = an_intruder_is_not_obeyed(&keystore, |nodes| nodes.spawn(CONTROLLER, &[]).map(drop))?;
    assert!(exit.is_none(), "the unsecured controller stopped: {exit:?}");
    Ok(())
}

/// A controller whose certificate and permissions come from another keystore
/// (another CA, the same enclave names) fails authentication.
#[cfg(feature = "security")]
#[test]
fn security_a_controller_certified_by_another_ca_is_not_obeyed() -> Outcome {
    let keystore = Keystore::create("ca");
    let other = Keystore::create("other-ca");
    let other_env = other.env("Enforce");
    let exit = an_intruder_is_not_obeyed(&keystore, |nodes| {
        spawn_secured(nodes, CONTROLLER, "/controller", &other_env, &[])
    })?;
    assert!(exit.is_none(), "the other CA's controller stopped: {exit:?}");
    Ok(())
}

/// A controller enclave whose certificate expired (signed by the right CA, with
/// the controller's permissions): refused at start-up, naming the reason, and
/// never obeyed. rustdds 0.15.1 accepted it (patches/rustdds-0.15.1/README.md).
#[cfg(feature = "security")]
#[test]
fn security_a_controller_with_an_expired_certificate_is_refused() -> Outcome {
    let keystore = Keystore::create("expired");
    let expired = keystore.copy("expired-copy");
    std::fs::remove_dir_all(expired.path().join("enclaves/controller")).expect("remove");
    let status = Command::new("bash")
        .arg(repo_root().join("scripts/sros2-keystore.sh"))
        .args([
            "enclave",
            &expired.path().display().to_string(),
            "/controller",
            "controller",
        ])
        .env("SROS2_NOT_BEFORE", "20200101000000Z")
        .env("SROS2_NOT_AFTER", "20210101000000Z")
        .stdout(std::process::Stdio::null())
        .status()
        .expect("bash");
    assert!(status.success(), "sros2-keystore.sh enclave with an expired validity");
    let expired_env = expired.env("Enforce");
    let exit = an_intruder_is_not_obeyed(&keystore, |nodes| {
        spawn_secured(nodes, CONTROLLER, "/controller", &expired_env, &[])
    })?;
    let (status, stderr) = exit.expect("the controller with an expired certificate kept running");
    assert!(!status.success(), "{stderr}");
    assert!(stderr.contains("not valid now"), "{stderr}");
    Ok(())
}

/// A controller with a valid identity of the keystore's CA but the recorder's
/// permissions (which let it read every topic, and publish none of them):
/// refused the `command` writer at start-up, and never obeyed.
#[cfg(feature = "security")]
#[test]
fn security_a_controller_without_the_command_grant_cannot_publish_it() -> Outcome {
    let keystore = Keystore::create("grant");
    let env = keystore.env("Enforce");
    let exit = an_intruder_is_not_obeyed(&keystore, |nodes| {
        // Named `recorder`, so that its parameter services are the recorder's
        // (granted): only the topics it publishes are not.
        spawn_secured(nodes, CONTROLLER, "/recorder", &env, &["-r", "__node:=recorder"])
    })?;
    let (status, stderr) = exit.expect("the controller without the command grant kept running");
    assert!(!status.success(), "{stderr}");
    assert!(
        stderr.contains("not allowed by security") && stderr.contains("rt/command"),
        "{stderr}"
    );
    Ok(())
}

/// Forged HEARTBEATs and GAPs in the controller's name (its command writer's
/// GUID learnt through secure discovery by an enrolled participant, the
/// recorder's enclave: an insider, or a sniffer who guessed rustdds's entity
/// numbering) sent to the secured plant's command reader as plain RTPS, the
/// datagrams that ended the unsecured command stream or killed the plant before
/// the patch (dds_forged.rs): under the full governance the plant refuses every
/// one of them, rustdds says so, and the lock-step flight goes on to the
/// in-process figures. The first check that refuses them is the command
/// reader's submessage protection (`metadata_protection_kind` ENCRYPT: a
/// submessage for it must come in a SEC_PREFIX/SEC_BODY/SEC_POSTFIX sealed
/// with the writer's keys); a topic without it would still have RTPS message
/// protection (`rtps_protection_kind` SIGN) refuse a message not signed with
/// the session's keys.
#[cfg(feature = "security")]
#[test]
fn security_forged_heartbeats_and_gaps_are_refused_under_message_protection() -> Outcome {
    use common::rtps::{discover_endpoints, gap, heartbeat, user_unicast_ports};
    use ros2_edge::ros2_client::dds::rustdds::{DomainParticipantBuilder, DomainParticipantSecurityConfigFiles};
    let keystore = Keystore::create("forged");
    let mut nodes = launcher()?;
    // Before the nodes, so that it hears their discovery from the start.
    let insider = DomainParticipantBuilder::new(nodes.domain_id())
        .builtin_security(DomainParticipantSecurityConfigFiles::with_ros_default_names(
            keystore.path().join("enclaves/recorder"),
            String::new(),
        ))
        .build()
        .expect("a participant in the recorder's enclave");
    let env = keystore.env("Enforce");
    let mut plant_env = env.clone();
    // rustdds's own records: where a refused message is said.
    plant_env.push(("QUAD_DDS_LOG", "error".to_owned()));
    spawn_secured_reference_and_controller(&mut nodes, &env)?;
    let flight_s = 10.0;
    let duration_arg = format!("duration_s:={flight_s}");
    spawn_secured(&mut nodes, PLANT, "/plant", &plant_env, &["-p", &duration_arg])?;
    let (writer, reader) = discover_endpoints(&insider, "rt/command", Duration::from_secs(60));
    assert_ne!(writer.prefix, reader.prefix, "the controller writes, the plant reads");

    // Every 0.1 s while the plant runs, at most 20 rounds: 80 datagrams, each
    // refused with a line of about 200 bytes on the plant's stderr (besides
    // rustdds's start-up records of docs/security.md).
    let socket = std::net::UdpSocket::bind("127.0.0.1:0").expect("UDP socket");
    let two_pow_40: i64 = 1 << 40;
    let mut rounds = 0;
    while rounds < 20 && nodes.is_running(PLANT, 0)? {
        let count = 0x4000_0000 + 3 * rounds;
        for bytes in [
            heartbeat(writer, reader, 1, two_pow_40, count),
            heartbeat(writer, reader, two_pow_40, two_pow_40, count + 1),
            gap(writer, reader, 1, two_pow_40),
            gap(writer, reader, 1, 60_000),
        ] {
            for port in user_unicast_ports(nodes.domain_id(), 8) {
                socket.send_to(&bytes, ("127.0.0.1", port)).expect("send");
            }
        }
        rounds += 1;
        std::thread::sleep(Duration::from_millis(100));
    }
    let plant = nodes.wait_for(PLANT, Duration::from_secs(180))?;
    let report = plant.report()?;
    let Finished { stdout, stderr, .. } = plant;
    assert_flew_all(&report, (flight_s * 1000.0) as usize, &format!("{stdout}{stderr}"));
    // rustdds's record of each refusal names the command reader (the GUID's
    // Debug form, as in the record).
    let refusal = format!("No reader with unprotected submessages found for the GUID {reader:?}");
    let refused = stderr.matches(&refusal).count();
    let sent = 4 * rounds as usize;
    println!("{rounds} rounds of 4 forged datagrams; the plant refused {refused}");
    // Every one (2026-12-21: 80 of 80), but maybe the last round, sent as the
    // plant was closing. Each datagram names the plant (INFO_DST): the other
    // participants drop it unread.
    assert!(
        refused + 4 >= sent && refused <= sent,
        "{refused} refusals naming {reader:?} of {sent} forged datagrams:\n{stderr}"
    );
    assert_in_process_figures(flight_s, &report, &format!("{stdout}\n{stderr}"));
    Ok(())
}

/// One secured participant whose entities are made from two threads at once,
/// as a node does: its main thread creates topics and writers while
/// ros2-client's spinner creates the `/clock` subscription. rustdds 0.15.1
/// locked the security plugins and then the participant to create a reader
/// or a writer, but the participant and then the plugins to create a topic:
/// the two threads deadlocked, and the node hung before it published anything
/// (seen as a secured plant that never flew, and as the Cyclone DDS peer that
/// read no `/clock`). Fixed in the rustdds patch (README, "Entities of a secured
/// participant created from two threads").
#[cfg(feature = "security")]
#[test]
fn security_topics_and_readers_made_from_two_threads_at_once_do_not_deadlock() {
    use ros2_edge::ros2_client::builtin_interfaces::Time;
    use ros2_edge::ros2_client::dds::rustdds::{
        no_key::SimpleDataReader, CDRDeserializerAdapter, DomainParticipantBuilder,
        DomainParticipantSecurityConfigFiles, QosPolicyBuilder, TopicKind,
    };
    const READERS: usize = 200;
    let keystore = Keystore::create("two-threads");
    let enclave = keystore.path().join("enclaves/plant");
    let participant = DomainParticipantBuilder::new(fresh_domain_id())
        .builtin_security(DomainParticipantSecurityConfigFiles::with_ros_default_names(
            &enclave,
            String::new(),
        ))
        .build()
        .expect("a secured participant in the /plant enclave");
    let qos = QosPolicyBuilder::new().build();
    let command_topic = participant
        .create_topic(
            "rt/command".to_owned(),
            "quadrotor_msgs::msg::dds_::RotorCommand_".to_owned(),
            &qos,
            TopicKind::NoKey,
        )
        .expect("the plant may create rt/command");
    let subscriber = participant.create_subscriber(&qos).expect("a subscriber");
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    let readers_done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let topics = {
        let (participant, qos, done_tx, readers_done) =
            (participant.clone(), qos.clone(), done_tx.clone(), readers_done.clone());
        std::thread::spawn(move || {
            let mut made = 0_usize;
            while !readers_done.load(std::sync::atomic::Ordering::Relaxed) {
                participant
                    .create_topic(
                        "rt/odom".to_owned(),
                        "nav_msgs::msg::dds_::Odometry_".to_owned(),
                        &qos,
                        TopicKind::NoKey,
                    )
                    .expect("the plant may create rt/odom");
                made += 1;
            }
            let _ = done_tx.send(("topics", made));
        })
    };
    let readers = {
        let readers_done = readers_done.clone();
        std::thread::spawn(move || {
            for _ in 0..READERS {
                let reader: SimpleDataReader<Time, CDRDeserializerAdapter<Time>> = subscriber
                    .create_simple_datareader_no_key(&command_topic, None)
                    .expect("the plant may read rt/command");
                drop(reader);
            }
            readers_done.store(true, std::sync::atomic::Ordering::Relaxed);
            let _ = done_tx.send(("readers", READERS));
        })
    };
    // Each thread says when it is done; a deadlock says nothing.
    let mut finished = Vec::new();
    for _ in 0..2 {
        match done_rx.recv_timeout(Duration::from_secs(120)) {
            Ok(done) => finished.push(done),
            Err(_) => panic!("deadlock: of the topic and reader threads only {finished:?} finished within 120 s"),
        }
    }
    topics.join().expect("the topic thread");
    readers.join().expect("the reader thread");
    let topics_made = finished
        .iter()
        .find(|(what, _)| *what == "topics")
        .map_or(0, |(_, n)| *n);
    assert!(topics_made > 0, "{finished:?}");
}

/// The Cyclone DDS peer of `tests/interop/cyclone` (built here with the
/// system's Cyclone DDS, which `build.sh` installs as root on Debian 12).
#[cfg(feature = "security")]
fn cyclone_peer() -> PathBuf {
    let out = std::env::temp_dir().join(format!("quad-cyclone-peer-{}", std::process::id()));
    PathBuf::from(cyclone_script("build.sh", &[&out]).trim())
}

/// What `tests/interop/cyclone/<script> <args>` printed on stdout; panics with
/// its stderr when it fails.
#[cfg(feature = "security")]
fn cyclone_script(script: &str, args: &[&Path]) -> String {
    let ran = Command::new("bash")
        .arg(repo_root().join("tests/interop/cyclone").join(script))
        .args(args)
        .output()
        .expect("bash");
    assert!(
        ran.status.success(),
        "tests/interop/cyclone/{script} failed:\n{}",
        String::from_utf8_lossy(&ran.stderr)
    );
    String::from_utf8_lossy(&ran.stdout).into_owned()
}

/// Cyclone DDS's `<Security>` configuration for one enclave of an SROS2
/// keystore (tests/interop/cyclone/security-config.sh). With
/// `QUAD_CYCLONE_TRACE_DIR` set, the peer also traces at its finest verbosity
/// into a file there named after the enclave, the test process and the time,
/// for a failure that a plain run does not explain.
#[cfg(feature = "security")]
fn cyclone_security_config(enclave: &Path) -> String {
    let Some(trace_dir) = std::env::var_os("QUAD_CYCLONE_TRACE_DIR") else {
        return cyclone_script("security-config.sh", &[enclave]);
    };
    let stamp_ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |since| since.as_millis());
    let enclave_name = enclave
        .file_name()
        .map_or("enclave".into(), |name| name.to_string_lossy());
    let trace = Path::new(&trace_dir).join(format!("cyclone-{}-{enclave_name}-{stamp_ms}.log", std::process::id()));
    eprintln!("Cyclone DDS trace: {}", trace.display());
    cyclone_script("security-config.sh", &[Path::new("--trace"), &trace, enclave])
}

/// Runs the Cyclone DDS peer (`mode`: `read-clock` or `drive-reference`) for
/// `seconds` with the security configuration of `enclave`; returns its stdout
/// and all it printed.
#[cfg(feature = "security")]
fn cyclone_run(peer: &Path, enclave: &Path, mode: &str, domain_id: u16, seconds: f64) -> (String, String) {
    let config = enclave.join("cyclonedds-security.xml");
    std::fs::write(&config, cyclone_security_config(enclave)).expect("write the Cyclone DDS configuration");
    let run = Command::new(peer)
        .args([mode, &domain_id.to_string(), &seconds.to_string()])
        .env("CYCLONEDDS_URI", format!("file://{}", config.display()))
        .output()
        .expect("run the Cyclone DDS peer");
    let stdout = String::from_utf8_lossy(&run.stdout).into_owned();
    let output = format!("{stdout}{}", String::from_utf8_lossy(&run.stderr));
    assert!(run.status.success(), "the Cyclone DDS peer failed: {output}");
    (stdout, output)
}

/// The peer's `read-clock`: the /clock samples it decrypted and the newest
/// clock time, with its output.
#[cfg(feature = "security")]
fn cyclone_reads_clock(peer: &Path, enclave: &Path, domain_id: u16, seconds: f64) -> (u64, f64, String) {
    let (stdout, output) = cyclone_run(peer, enclave, "read-clock", domain_id, seconds);
    let samples: u64 = number_after(&stdout, "received ").unwrap_or_else(|| panic!("no sample count in: {output}"));
    let newest_s: f64 =
        number_after(&stdout, "newest t = ").unwrap_or_else(|| panic!("no newest clock time in: {output}"));
    (samples, newest_s, output)
}

/// The number that follows the first `label` in the peer's `text`.
#[cfg(feature = "security")]
fn number_after<T: std::str::FromStr>(text: &str, label: &str) -> Option<T> {
    text.split(label).nth(1)?.split_whitespace().next()?.parse().ok()
}

/// Interoperability with another DDS Security implementation: Cyclone DDS
/// 0.10.2 (Debian 12, with its authentication, access-control and crypto
/// plugins), given the `/operator` enclave of the keystore, authenticates with
/// the secured real-time plant, matches its encrypted `/clock` (full
/// governance: data and submessages encrypted, RTPS messages signed) and
/// decrypts it; with the same enclave from another CA it gets nothing. Before
/// five fixes (patches/rustdds-0.15.1/README.md, and the keystore tool's
/// domain range) no handshake between the two completed.
#[cfg(feature = "security")]
#[test]
#[ignore = "needs Cyclone DDS with its security plugins (tests/interop/cyclone/build.sh installs them as root on Debian 12); scripts/test-all.sh runs it with --include-ignored"]
fn security_a_cyclone_dds_peer_with_an_enclave_of_the_keystore_decrypts_the_clock_and_one_of_another_ca_does_not(
) -> Outcome {
    let peer = cyclone_peer();
    let keystore = Keystore::create("cyclone");
    let other = Keystore::create("cyclone-other-ca");
    let mut nodes = launcher()?;
    let env = keystore.env("Enforce");
    spawn_secured(
        &mut nodes,
        PLANT,
        "/plant",
        &env,
        &["-p", "timing_mode:=realtime", "-p", "duration_s:=120"],
    )?;
    let (inside, inside_newest_s, inside_out) = cyclone_reads_clock(
        &peer,
        &keystore.path().join("enclaves/operator"),
        nodes.domain_id(),
        6.0,
    );
    let (outside, _, outside_out) =
        cyclone_reads_clock(&peer, &other.path().join("enclaves/operator"), nodes.domain_id(), 6.0);
    nodes.signal(PLANT, 0, "INT")?;
    let Finished {
        stdout: plant_out,
        stderr: plant_log,
        ..
    } = nodes.wait_for(PLANT, Duration::from_secs(30))?;
    let logs = format!("inside: {inside_out}outside: {outside_out}plant:\n{plant_out}{plant_log}");
    println!("same CA: {}\nother CA: {}", inside_out.trim(), outside_out.trim());
    // /clock at 100 Hz: 6 s of reading, less the secured start-up.
    assert!(
        inside >= 100,
        "the enrolled Cyclone DDS peer decrypted {inside} /clock samples:\n{logs}"
    );
    assert!(inside_newest_s > 1.0, "{logs}");
    assert_eq!(outside, 0, "the peer of another CA read /clock:\n{logs}");
    Ok(())
}

/// The other direction: Cyclone DDS, in the `/plant` enclave, stands in for
/// the plant towards the secured reference node (`clock_peer
/// drive-reference`): it publishes /clock every 10 ms of simulated time for 6 s
/// and reads the references the node publishes ahead of it, both encrypted
/// under the full governance. Before the sixteenth change to the rustdds
/// patch (README, "directed HEARTBEATs of the key-exchange writer"), 2 of 8
/// hand runs got references: the node's crypto tokens reached the peer before
/// its side of the handshake was over, were dropped, and were never asked for
/// again.
#[cfg(feature = "security")]
#[test]
#[ignore = "needs Cyclone DDS with its security plugins (tests/interop/cyclone/build.sh installs them as root on Debian 12); scripts/test-all.sh runs it with --include-ignored"]
fn security_a_cyclone_dds_peer_in_the_plant_enclave_drives_the_secured_reference_node() -> Outcome {
    let peer = cyclone_peer();
    let keystore = Keystore::create("cyclone-drive");
    let mut nodes = launcher()?;
    let env = keystore.env("Enforce");
    spawn_secured(&mut nodes, REFERENCE, "/reference", &env, &[])?;
    // The peer joins a node that is up and announcing itself, as a plant joins
    // a running system (and as in the hand runs: started together, the two
    // meet in another order, which did not show the fault).
    std::thread::sleep(Duration::from_millis(700));
    let (stdout, output) = cyclone_run(
        &peer,
        &keystore.path().join("enclaves/plant"),
        "drive-reference",
        nodes.domain_id(),
        6.0,
    );
    nodes.signal(REFERENCE, 0, "INT")?;
    let Finished {
        stdout: reference_out,
        stderr: reference_log,
        ..
    } = nodes.wait_for(REFERENCE, Duration::from_secs(30))?;
    let logs = format!("peer: {output}reference node:\n{reference_out}{reference_log}");
    println!("{}", output.trim());
    let ticks: u64 = number_after(&stdout, "sent ").unwrap_or_else(|| panic!("no tick count in: {logs}"));
    let references: u64 = number_after(&stdout, "received ").unwrap_or_else(|| panic!("no reference count in: {logs}"));
    let newest_stamp_s: f64 =
        number_after(&stdout, "newest stamp ").unwrap_or_else(|| panic!("no newest stamp in: {logs}"));
    assert!(ticks >= 500, "the peer sent {ticks} /clock ticks:\n{logs}");
    // One reference per 1 ms step ahead of the ticks: 6,000 steps in 6 s, less
    // the secured start-up (4,351 to 5,887 in the hand runs that got them).
    assert!(
        references >= 2000,
        "the Cyclone DDS peer got {references} references from the secured reference node:\n{logs}"
    );
    // The last tick is at 6 s; the node publishes up to its lookahead beyond it.
    assert!(
        newest_stamp_s >= 5.9,
        "newest reference stamp {newest_stamp_s} s:\n{logs}"
    );
    Ok(())
}
