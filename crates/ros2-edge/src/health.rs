//! Whether this process's rustdds participant threads are still running.
//!
//! Works around rustdds 0.15.1, which ends its event-loop and discovery threads,
//! silently, when their `poll` returns an error; an interrupted poll (EINTR) is
//! one, and on Linux a process that is stopped and continued (SIGSTOP/SIGCONT,
//! Ctrl-Z then `fg`) or that a debugger or strace attaches to gets exactly that.
//! Without its event loop a participant sends and receives nothing, for good,
//! and nothing in the API tells (measurements in docs/nodes.md). So the nodes look
//! at their own threads (Linux: `/proc/self/task/*/comm`) and act: the controller
//! re-creates its participant, the plant and the reference node stop with an
//! error (a supervisor restarts them) instead of hanging.

use std::time::Duration;

/// How often the nodes look.
pub const CHECK_PERIOD: Duration = Duration::from_secs(1);

/// The thread names rustdds gives (`RustDDS Participant N event loop`, `RustDDS
/// discovery thread`), as the kernel keeps them: the first 15 bytes.
const EVENT_LOOP_THREAD: &str = "RustDDS Partici";
const DISCOVERY_THREAD: &str = "RustDDS discove";

/// What is wrong with the participant's threads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DdsThreadsStopped {
    /// No event loop: nothing is sent or received any more.
    #[error(
        "the DDS participant's event-loop thread has stopped: nothing is sent or received any more \
         (rustdds 0.15 ends it when its poll is interrupted: the process was stopped and continued, \
         or a debugger attached)"
    )]
    EventLoop,
    /// No discovery: data with peers matched before still flows, no new peer is found.
    #[error(
        "the DDS participant's discovery thread has stopped: no new peer will be discovered \
         (rustdds 0.15 ends it when its poll is interrupted: the process was stopped and continued, \
         or a debugger attached)"
    )]
    Discovery,
}

/// Counts the participant threads among `thread_names`: `Ok` when there is at
/// least one event loop and one discovery thread.
pub fn check_thread_names<'a>(thread_names: impl IntoIterator<Item = &'a str>) -> Result<(), DdsThreadsStopped> {
    let (mut event_loops, mut discoveries) = (0, 0);
    for name in thread_names {
        let name = name.trim_end();
        if name.starts_with(EVENT_LOOP_THREAD) {
            event_loops += 1;
        } else if name.starts_with(DISCOVERY_THREAD) {
            discoveries += 1;
        }
    }
    match (event_loops, discoveries) {
        (0, _) => Err(DdsThreadsStopped::EventLoop),
        (_, 0) => Err(DdsThreadsStopped::Discovery),
        _ => Ok(()),
    }
}

/// This process's participant threads, from `/proc/self/task`; `Ok` where that
/// cannot be read (not Linux): no news is taken for good news.
pub fn check() -> Result<(), DdsThreadsStopped> {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return Ok(());
    };
    let names: Vec<String> = tasks
        .flatten()
        .filter_map(|task| std::fs::read_to_string(task.path().join("comm")).ok())
        .collect();
    if names.is_empty() {
        return Ok(());
    }
    check_thread_names(names.iter().map(String::as_str))
}

/// The plant's and the reference node's watch: [`check`] every [`CHECK_PERIOD`],
/// a lost discovery thread logged once (the peers matched so far still get the
/// data), a lost event loop returned (nothing goes out any more: the node stops).
pub struct Watch {
    period: tokio::time::Interval,
    discovery_loss_logged: bool,
}

impl Watch {
    /// Starts the period (its first tick is at once).
    pub fn new() -> Self {
        let mut period = tokio::time::interval(CHECK_PERIOD);
        period.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        Self {
            period,
            discovery_loss_logged: false,
        }
    }

    /// Completes when the next check is due.
    pub async fn due(&mut self) {
        self.period.tick().await;
    }

    /// Checks the threads: `Err` only when the event loop is gone; a lost
    /// discovery thread is logged once on `node`, with `carrying_on` (what the
    /// node goes on doing) after the reason.
    pub fn check(&mut self, node: &ros2_client::Node, carrying_on: &str) -> Result<(), DdsThreadsStopped> {
        match check() {
            Err(e @ DdsThreadsStopped::Discovery) => {
                if !self.discovery_loss_logged {
                    self.discovery_loss_logged = true;
                    crate::log!(node, ros2_client::log::LogLevel::Error, &format!("{e}; {carrying_on}"));
                }
                Ok(())
            }
            other => other,
        }
    }
}

impl Default for Watch {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_participant_needs_both_threads() {
        let healthy = ["plant\n", "RustDDS Partici\n", "RustDDS discove\n"];
        assert_eq!(check_thread_names(healthy), Ok(()));
        assert_eq!(
            check_thread_names(["plant\n", "RustDDS Partici\n"]),
            Err(DdsThreadsStopped::Discovery)
        );
        assert_eq!(
            check_thread_names(["plant\n", "RustDDS discove\n"]),
            Err(DdsThreadsStopped::EventLoop)
        );
        assert_eq!(check_thread_names(["plant\n"]), Err(DdsThreadsStopped::EventLoop));
    }

    #[test]
    fn this_process_reads_as_healthy_while_its_participant_runs() {
        // A domain no other test on this host flies on.
        let domain = crate::domains::DomainClaim::claim().expect("a free domain");
        let context =
            ros2_client::Context::with_options(ros2_client::ContextOptions::new().domain_id(domain.domain_id()))
                .expect("DDS participant");
        // rustdds starts its threads before the constructor returns.
        assert_eq!(check(), Ok(()));
        drop(context);
    }
}
