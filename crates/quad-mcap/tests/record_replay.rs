//! In-process recordings and their replay: what a recording holds, that a
//! flight replays to a difference of exactly 0, and that the replay sees a
//! difference when there is one.

use std::collections::BTreeMap;
use std::path::PathBuf;

use quad_control::ControllerKind;
use quad_mcap::in_process::record_flight;
use quad_mcap::replay::{replay, ReplayError, ReplayOptions};
use quad_mcap::{ReadError, Recorder, Recording};
use quad_msgs::Odometry;
use quad_sim::Scenario;

fn short_paper(duration_s: f64) -> Scenario {
    Scenario {
        duration_s,
        ..Scenario::paper()
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("quad-mcap-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join(format!("{name}.mcap"))
}

#[test]
fn an_in_process_recording_holds_the_nodes_topics_with_one_message_per_step() {
    let path = scratch("topics");
    let scenario = short_paper(0.3);
    let (outcome, summary) = record_flight(&scenario, ControllerKind::Backstepping, &path).expect("recorded");
    assert_eq!(outcome.metrics.steps, 300);
    assert_eq!(summary.path, path);
    let recording = Recording::open(&path).expect("readable");
    let topics = recording.topics().expect("topics");
    let count = |t: &str| topics.get(t).map(|i| i.messages);
    let type_of = |t: &str| topics.get(t).map(|i| i.type_name.as_str());
    assert_eq!(count("/odom"), Some(300));
    assert_eq!(count("/tf"), Some(300));
    assert_eq!(count("/command"), Some(300));
    assert_eq!(count("/reference"), Some(300));
    assert_eq!(count("/status"), Some(15), "one every 20 ms of 0.3 s");
    assert_eq!(count("/scenario"), Some(1));
    assert_eq!(count("/tf_static"), Some(1));
    assert_eq!(type_of("/odom"), Some("nav_msgs/msg/Odometry"));
    assert_eq!(type_of("/command"), Some("quadrotor_msgs/msg/RotorCommand"));
    assert_eq!(type_of("/tf"), Some("tf2_msgs/msg/TFMessage"));
    // The summary's counts are the file's.
    let from_file: BTreeMap<String, u64> = topics.iter().map(|(t, i)| (t.clone(), i.messages)).collect();
    assert_eq!(summary.messages, from_file);
    // Every message decodes as its type; the odometry is the flight's.
    let mut first: Option<Odometry> = None;
    recording
        .each_message(|m| {
            if m.topic == "/odom" && first.is_none() {
                first = Some(m.decode()?);
            }
            Ok(())
        })
        .expect("decodes");
    let first = first.expect("an odometry");
    assert_eq!(first.header.frame_id, "odom");
    assert_eq!(first.header.stamp.sec, 0);
    let start = quad_sim::initial_state(&scenario);
    assert_eq!(first.pose.pose.position.x, start.position_m.x);
    let _ = std::fs::remove_dir_all(path.parent().expect("dir"));
}

#[test]
fn an_in_process_recording_replays_to_exactly_zero_difference() {
    let path = scratch("replay");
    for kind in ControllerKind::ALL {
        record_flight(&short_paper(0.5), kind, &path).expect("recorded");
        let report = replay(&path, &ReplayOptions::default()).expect("replayed");
        assert_eq!(report.controller, kind, "the law is read from the recorded status");
        assert_eq!(report.scenario_from, "recording");
        assert_eq!(report.recorded_odometries, 500);
        assert_eq!(report.compared_odometries, 500);
        assert_eq!((report.unmatched_odometries, report.missing_odometries), (0, 0));
        assert_eq!(report.compared_commands, 500);
        assert_eq!(report.largest_state_difference(), 0.0, "{kind}: {report:?}");
        assert_eq!(report.rotor_thrust_n.value, 0.0, "{kind}: {report:?}");
    }
    let _ = std::fs::remove_dir_all(path.parent().expect("dir"));
}

#[test]
fn a_replay_sees_another_law_and_a_changed_odometry() {
    let path = scratch("differs");
    record_flight(&short_paper(0.5), ControllerKind::Pid, &path).expect("recorded");
    let other = ReplayOptions {
        controller: Some(ControllerKind::Backstepping),
        ..ReplayOptions::default()
    };
    let report = replay(&path, &other).expect("replayed");
    assert!(report.largest_state_difference() > 1e-6, "{report:?}");
    assert!(report.rotor_thrust_n.value > 1e-3, "{report:?}");

    // The same recording with one odometry moved by 1 um along x at step 250.
    let recording = Recording::open(&path).expect("readable");
    let changed = scratch("changed");
    let mut copy = Recorder::create(&changed, "test").expect("created");
    for (name, values) in recording.metadata().expect("metadata") {
        copy.metadata(&name, values).expect("written");
    }
    recording
        .each_message(|m| {
            let channel = copy
                .channel_of(m.topic, m.type_name, &BTreeMap::new())
                .expect("channel");
            if m.topic == "/odom" {
                let mut odometry: Odometry = m.decode()?;
                if odometry.header.stamp.nanosec == 250_000_000 {
                    odometry.pose.pose.position.x += 1e-6;
                }
                copy.write(channel, m.log_time_ns, m.publish_time_ns, &odometry)
                    .expect("written");
            } else {
                copy.write_cdr(channel, m.log_time_ns, m.publish_time_ns, m.data)
                    .expect("written");
            }
            Ok(())
        })
        .expect("copied");
    copy.finish().expect("finished");
    let report = replay(&changed, &ReplayOptions::default()).expect("replayed");
    assert!((report.position_m.value - 1e-6).abs() < 1e-12, "{report:?}");
    assert!((report.position_m.t_s - 0.25).abs() < 1e-12, "{report:?}");
    assert_eq!(report.velocity_mps.value, 0.0);
    let _ = std::fs::remove_dir_all(path.parent().expect("dir"));
    let _ = std::fs::remove_dir_all(changed.parent().expect("dir"));
}

#[test]
fn files_a_replay_cannot_use_are_refused_with_the_reason() {
    let path = scratch("refused");
    std::fs::write(&path, b"not an mcap file at all").expect("written");
    assert!(matches!(
        replay(&path, &ReplayOptions::default()),
        Err(ReplayError::Read(ReadError::Mcap { .. }))
    ));
    assert!(matches!(
        replay(&path.with_extension("missing"), &ReplayOptions::default()),
        Err(ReplayError::Read(ReadError::Io { .. }))
    ));
    // A recording of odometry alone: no scenario, no status.
    let mut bare = Recorder::create(&path, "test").expect("created");
    let odom = bare.channel::<Odometry>("/odom").expect("channel");
    bare.write(odom, 0, 0, &Odometry::default()).expect("written");
    bare.finish().expect("finished");
    let error = replay(&path, &ReplayOptions::default()).expect_err("no scenario");
    assert!(matches!(error, ReplayError::NoScenario(_)), "{error}");
    assert!(error.to_string().contains("--scenario"), "{error}");
    let given = ReplayOptions {
        scenario: Some(short_paper(0.1)),
        ..ReplayOptions::default()
    };
    let error = replay(&path, &given).expect_err("no status");
    assert!(matches!(error, ReplayError::NoController(_)), "{error}");
    // Recorder: a file is under its name only once finished.
    let unfinished = scratch("unfinished");
    let recorder = Recorder::create(&unfinished, "test").expect("created");
    assert!(!unfinished.exists());
    recorder.abandon();
    assert!(!unfinished.exists());
    let dir = unfinished.parent().expect("dir");
    assert_eq!(
        std::fs::read_dir(dir).expect("dir").count(),
        0,
        "the partial file is removed"
    );
    assert!(Recorder::create(&dir.join("no/such/dir/x.mcap"), "test").is_err());
    let _ = std::fs::remove_dir_all(path.parent().expect("dir"));
    let _ = std::fs::remove_dir_all(dir);
}
