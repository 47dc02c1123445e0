//! The plant's tf2 frames on `/tf` and `/tf_static`, its paths for RViz and
//! Foxglove (`flown_path`, `reference_path`, `markers`), and its `/clock` authority
//! check: publishers of their own, beside the flight's.

use std::collections::VecDeque;

use anyhow::Context as _;
use quad_model::VehicleParams;
use quad_msgs::tf::{odometry_transform, rotor_transforms};
use quad_msgs::visualization::{vehicle_markers, MarkerArray, MarkerInput};
use quad_msgs::{Header, Odometry, Path, Pose, PoseStamped, Quaternion, TFMessage, Time, TrajectoryReference};
use ros2_edge::ros2_client::{Node, Publisher};
use ros2_edge::writer::{ResilientPublisher, WhenRefused};
use ros2_edge::{qos, NodeSetup};

/// `/tf` (`odom -> base_link`, one per odometry) and `/tf_static` (the rotors,
/// once, transient-local), with QoS as tf2_ros's broadcasters use.
pub struct TfOutlet {
    tf: ResilientPublisher<TFMessage>,
    /// Kept for its history: a transient-local writer hands its one sample to
    /// every listener that comes later, for as long as it lives.
    _tf_static: Publisher<TFMessage>,
}

impl TfOutlet {
    /// Opens both topics (`/tf` and `/tf_static`, absolute as tf2 wants them,
    /// remappable) and sends the fixed frames of `vehicle` under `prefix`.
    ///
    /// A full `/tf` window drops the transform and never holds up the flight:
    /// the frames are for the user's tools, the odometry is what flies.
    pub fn open(setup: &NodeSetup, node: &mut Node, vehicle: &VehicleParams, prefix: &str) -> anyhow::Result<Self> {
        let tf_topic = setup.topic::<TFMessage>(node, "/tf", &qos::tf())?;
        let tf = ResilientPublisher::new(
            node,
            "/tf",
            tf_topic,
            qos::tf(),
            WhenRefused::Drop {
                replace_after: std::time::Duration::from_millis(100),
            },
        )?;
        let tf_static: Publisher<TFMessage> = setup.publisher(node, "/tf_static", qos::tf_static())?;
        // Stamped at time 0: static transforms hold for all time, and tf2 looks
        // them up whatever the stamp.
        tf_static
            .publish(rotor_transforms(vehicle, Time::default(), prefix))
            .map_err(|e| anyhow::anyhow!("publish /tf_static: {e}"))
            .context("the rotor frames")?;
        Ok(Self {
            tf,
            _tf_static: tf_static,
        })
    }

    /// Whether every matched reliable reader of `/tf` has acknowledged all that
    /// was sent, within `max_wait`.
    pub fn acknowledged(&self, max_wait: std::time::Duration) -> anyhow::Result<bool> {
        self.tf.wait_for_acknowledgments(max_wait)
    }

    /// Sends the transform of `odom` on `/tf`: `odom` is the odometry as
    /// published, its frames already under the prefix.
    pub fn publish(&mut self, node: &mut Node, odom: &Odometry) -> anyhow::Result<()> {
        let message = TFMessage {
            transforms: vec![odometry_transform(odom, "")],
        };
        self.tf.publish(node, message)
    }

    /// Transforms dropped on a full `/tf` window so far.
    pub fn dropped(&self) -> u64 {
        self.tf.dropped
    }
}

/// A decimated, bounded trail of poses: a pose is kept when its stamp is at
/// least `period_ns` after the last one kept (so re-sent or repeated samples
/// add nothing), at most `max_poses` of them (the oldest go first), so a long
/// flight's `nav_msgs/Path` stays the same size.
#[derive(Debug, Clone)]
pub struct Trail {
    period_ns: i64,
    max_poses: usize,
    frame_id: String,
    poses: VecDeque<PoseStamped>,
}

/// `steps` steps of `dt_s` in nanoseconds, rounded as the stamps are
/// ([`quad_msgs::step_stamp`]).
pub fn steps_ns(steps: usize, dt_s: f64) -> i64 {
    stamp_ns(&quad_msgs::step_stamp(steps, dt_s))
}

fn stamp_ns(t: &Time) -> i64 {
    i64::from(t.sec) * 1_000_000_000 + i64::from(t.nanosec)
}

impl Trail {
    /// A trail in frame `frame_id`; `max_poses` 0 keeps nothing.
    pub fn new(frame_id: String, period_ns: i64, max_poses: usize) -> Self {
        Self {
            period_ns,
            max_poses,
            frame_id,
            poses: VecDeque::with_capacity(max_poses),
        }
    }

    /// Offers the pose at `stamp`; returns whether it was kept.
    pub fn offer(&mut self, stamp: Time, pose: Pose) -> bool {
        let due = self
            .poses
            .back()
            .is_none_or(|last| stamp_ns(&stamp) >= stamp_ns(&last.header.stamp) + self.period_ns);
        if self.max_poses == 0 || !due {
            return false;
        }
        if self.poses.len() == self.max_poses {
            self.poses.pop_front();
        }
        self.poses.push_back(PoseStamped {
            header: Header::new(stamp, &self.frame_id),
            pose,
        });
        true
    }

    /// The trail as a path, stamped with its newest pose.
    pub fn path(&self) -> Path {
        Path {
            header: Header::new(
                self.poses.back().map(|p| p.header.stamp).unwrap_or_default(),
                &self.frame_id,
            ),
            poses: self.poses.iter().cloned().collect(),
        }
    }
}

/// The pose a reference asks for: its position, and its yaw as a rotation
/// about z (roll and pitch follow from the law, not from the reference).
pub fn reference_pose(reference: &TrajectoryReference) -> Pose {
    let half = 0.5 * reference.yaw;
    Pose {
        position: quad_msgs::Point {
            x: reference.position.x,
            y: reference.position.y,
            z: reference.position.z,
        },
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: half.sin(),
            w: half.cos(),
        },
    }
}

/// The flown and the reference trajectory as `nav_msgs/Path` on `flown_path`
/// and `reference_path` (reliable, keep-last 1, volatile: each message is the
/// whole trail), published each time a trail keeps a pose.
pub struct PathOutlet {
    flown: Trail,
    reference: Trail,
    flown_writer: ResilientPublisher<Path>,
    reference_writer: ResilientPublisher<Path>,
}

impl PathOutlet {
    /// Both paths in `frame_id`, a pose kept every `period_ns` of simulated
    /// time, at most `max_poses`.
    pub fn open(
        setup: &NodeSetup,
        node: &mut Node,
        frame_id: &str,
        period_ns: i64,
        max_poses: usize,
    ) -> anyhow::Result<Self> {
        let drop = WhenRefused::Drop {
            replace_after: std::time::Duration::from_millis(100),
        };
        let writer = |node: &mut Node, name: &'static str| -> anyhow::Result<ResilientPublisher<Path>> {
            let topic = setup.topic::<Path>(node, name, &qos::reliable_with_depth(1))?;
            ResilientPublisher::new(node, name, topic, qos::reliable_with_depth(1), drop)
        };
        Ok(Self {
            flown: Trail::new(frame_id.to_owned(), period_ns, max_poses),
            reference: Trail::new(frame_id.to_owned(), period_ns, max_poses),
            flown_writer: writer(node, "flown_path")?,
            reference_writer: writer(node, "reference_path")?,
        })
    }

    /// A flown step's odometry.
    pub fn flown(&mut self, node: &mut Node, odom: &Odometry) -> anyhow::Result<()> {
        if self.flown.offer(odom.header.stamp, odom.pose.pose) {
            self.flown_writer.publish(node, self.flown.path())?;
        }
        Ok(())
    }

    /// A reference received; one the controller would refuse is left out.
    pub fn reference(&mut self, node: &mut Node, reference: &TrajectoryReference) -> anyhow::Result<()> {
        if quad_msgs::reference_from_msg(reference, &quad_msgs::ReferenceLimits::default()).is_err() {
            return Ok(());
        }
        if self.reference.offer(reference.header.stamp, reference_pose(reference)) {
            self.reference_writer.publish(node, self.reference.path())?;
        }
        Ok(())
    }
}

/// The vehicle's markers (`quad_msgs::visualization`) on `markers`
/// (reliable, keep-last 1, volatile: each message is the whole picture), every
/// `every_steps` steps flown.
pub struct MarkerOutlet {
    vehicle: VehicleParams,
    prefix: String,
    every_steps: usize,
    writer: ResilientPublisher<MarkerArray>,
}

impl MarkerOutlet {
    /// Opens `markers` for `vehicle`'s markers under `prefix`.
    pub fn open(
        setup: &NodeSetup,
        node: &mut Node,
        vehicle: &VehicleParams,
        prefix: &str,
        every_steps: usize,
    ) -> anyhow::Result<Self> {
        let drop = WhenRefused::Drop {
            replace_after: std::time::Duration::from_millis(100),
        };
        let topic = setup.topic::<MarkerArray>(node, "markers", &qos::reliable_with_depth(1))?;
        Ok(Self {
            vehicle: vehicle.clone(),
            prefix: prefix.to_owned(),
            every_steps: every_steps.max(1),
            writer: ResilientPublisher::new(node, "markers", topic, qos::reliable_with_depth(1), drop)?,
        })
    }

    /// After step `steps` (the count flown so far) whose odometry is `odom`:
    /// the markers of the step just flown, every `every_steps`.
    pub fn flown(
        &mut self,
        node: &mut Node,
        steps: usize,
        odom: &Odometry,
        flown: Option<([f64; 4], [f64; 3])>,
    ) -> anyhow::Result<()> {
        let Some((rotor_thrusts_n, wind_mps)) = flown else {
            return Ok(());
        };
        if !steps.is_multiple_of(self.every_steps) {
            return Ok(());
        }
        let p = &odom.pose.pose.position;
        let input = MarkerInput {
            stamp: odom.header.stamp,
            position_m: [p.x, p.y, p.z],
            rotor_thrusts_n,
            wind_mps,
        };
        self.writer
            .publish(node, vehicle_markers(&self.vehicle, &self.prefix, &input))
    }
}

/// How long after start-up the plant looks for another `/clock` writer: the
/// discovery between rustdds and Fast DDS took up to 2.3 s here
/// (docs/ros2-client-notes).
pub const CLOCK_CHECK_AFTER_S: f64 = 3.0;

/// What to say when other writers share the plant's `/clock`, if anything:
/// with `publishes` (the `publish_clock` parameter) and `others` writers of
/// `/clock` discovered in other participants.
pub fn clock_authority_notice(publishes: bool, others: usize, clock_topic: &str) -> Option<String> {
    (publishes && others > 0).then(|| {
        format!(
            "{others} other writer(s) on {clock_topic} besides this plant: a use_sim_time node would see time \
             jump between the vehicles' clocks; give every plant but one publish_clock:=false"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trail_keeps_a_pose_per_period_and_at_most_its_length() {
        let mut trail = Trail::new("odom".into(), 10_000_000, 5);
        let mut kept = 0;
        for k in 0..100 {
            let mut pose = Pose::default();
            pose.position.x = f64::from(k);
            let stamp = Time::from_seconds(f64::from(k) * 0.001).expect("valid");
            kept += usize::from(trail.offer(stamp, pose));
            // A repeat of the same stamp adds nothing.
            assert!(!trail.offer(stamp, pose));
        }
        assert_eq!(kept, 10);
        let path = trail.path();
        let xs: Vec<f64> = path.poses.iter().map(|p| p.pose.position.x).collect();
        assert_eq!(xs, [50.0, 60.0, 70.0, 80.0, 90.0]);
        assert_eq!(path.header.stamp, path.poses[4].header.stamp);
        assert!(path.poses.iter().all(|p| p.header.frame_id == "odom"));
        let mut off = Trail::new("odom".into(), 1, 0);
        assert!(!off.offer(Time::default(), Pose::default()));
        assert!(off.path().poses.is_empty());
    }

    #[test]
    fn a_reference_pose_has_its_yaw_about_z() {
        let mut r = TrajectoryReference {
            yaw: std::f64::consts::FRAC_PI_2,
            ..TrajectoryReference::default()
        };
        r.position.z = 2.0;
        let pose = reference_pose(&r);
        assert_eq!(pose.position.z, 2.0);
        let q = pose.orientation;
        assert!((q.z - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-15 && (q.w - q.z).abs() < 1e-15);
    }

    #[test]
    fn only_a_publishing_plant_with_company_complains() {
        assert_eq!(clock_authority_notice(true, 0, "/clock"), None);
        assert_eq!(clock_authority_notice(false, 3, "/clock"), None);
        let text = clock_authority_notice(true, 1, "/clock").expect("a notice");
        assert!(text.contains("publish_clock:=false"), "{text}");
    }
}
