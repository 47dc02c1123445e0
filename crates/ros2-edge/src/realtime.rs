//! Real time for the nodes: a deadline-driven period clock on a thread of its
//! own, and opt-in real-time scheduling.
//!
//! Why not tokio's timer: its wheel has a 1 ms resolution and it fires late by up
//! to a tick, so at 1 kHz about a tenth of the periods started more than 1 ms
//! late, and its `MissedTickBehavior::Burst` then flew the missed periods back to
//! back (a silent burst of steps). Here a thread sleeps with `clock_nanosleep`
//! to an *absolute* `CLOCK_MONOTONIC` deadline (no drift: each deadline is the
//! previous one plus the period), wakes [`SPIN_BEFORE_NS`] early and spins to the
//! deadline, then wakes the node's loop. A deadline the loop could not take in
//! time is a missed period, counted, never a burst: the loop gets one wake-up
//! telling it how many periods passed, and its policy (the plant's
//! `overrun_policy`) says what simulated time does about them.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use nix::sys::time::TimeSpec;
use nix::time::{clock_gettime, clock_nanosleep, ClockId, ClockNanosleepFlags};
use tokio::sync::Notify;

/// How long before each deadline the thread stops sleeping and spins: the
/// scheduler's wake-up is late by tens of microseconds on a quiet machine, and
/// the spin takes that out (about 5 % of a core at 1 kHz).
pub const SPIN_BEFORE_NS: u64 = 50_000;

/// The monotonic clock now, ns.
pub fn monotonic_now_ns() -> u64 {
    match clock_gettime(ClockId::CLOCK_MONOTONIC) {
        Ok(t) => timespec_ns(&t),
        // CLOCK_MONOTONIC cannot fail on Linux; should it, time stands still
        // (every deadline then reads late, which is loud, not silent).
        Err(_) => 0,
    }
}

fn timespec_ns(t: &TimeSpec) -> u64 {
    let ns = i128::from(t.tv_sec()) * 1_000_000_000 + i128::from(t.tv_nsec());
    u64::try_from(ns.max(0)).unwrap_or(u64::MAX)
}

fn ns_timespec(ns: u64) -> TimeSpec {
    TimeSpec::from_duration(Duration::from_nanos(ns))
}

/// Shared between the period thread and the loop.
struct Shared {
    /// Deadlines passed and not taken yet.
    due: AtomicU64,
    /// The latest deadline passed, monotonic ns.
    latest_deadline_ns: AtomicU64,
    stop: AtomicBool,
    notify: Notify,
}

/// Periods taken by the loop at once.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Periods {
    /// Deadlines that passed since the last take (1 when the loop kept up).
    pub count: u64,
    /// How late the loop took the latest of them.
    pub late_by: Duration,
}

/// A period clock on its own thread; the loop awaits [`PeriodClock::next`].
pub struct PeriodClock {
    shared: Arc<Shared>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl PeriodClock {
    /// Starts the clock: the first deadline is one period from now.
    pub fn start(period: Duration) -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            due: AtomicU64::new(0),
            latest_deadline_ns: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            notify: Notify::new(),
        });
        let period_ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX).max(1);
        let theirs = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("period-clock".into())
            .spawn(move || run_clock(&theirs, period_ns))?;
        Ok(Self {
            shared,
            thread: Some(thread),
        })
    }

    /// Waits for the next deadline (returns at once when some have passed) and
    /// takes every deadline passed so far.
    pub async fn next(&self) -> Periods {
        loop {
            let count = self.shared.due.swap(0, Ordering::AcqRel);
            if count > 0 {
                let deadline_ns = self.shared.latest_deadline_ns.load(Ordering::Acquire);
                let late_ns = monotonic_now_ns().saturating_sub(deadline_ns);
                return Periods {
                    count,
                    late_by: Duration::from_nanos(late_ns),
                };
            }
            self.shared.notify.notified().await;
        }
    }
}

impl Drop for PeriodClock {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn run_clock(shared: &Shared, period_ns: u64) {
    let mut deadline_ns = monotonic_now_ns() + period_ns;
    while !shared.stop.load(Ordering::Acquire) {
        let wake_ns = deadline_ns.saturating_sub(SPIN_BEFORE_NS.min(period_ns / 2));
        // EINTR (a signal) only shortens the sleep; the spin below then waits.
        let _ = clock_nanosleep(
            ClockId::CLOCK_MONOTONIC,
            ClockNanosleepFlags::TIMER_ABSTIME,
            &ns_timespec(wake_ns),
        );
        let mut now_ns = monotonic_now_ns();
        while now_ns < deadline_ns {
            std::hint::spin_loop();
            now_ns = monotonic_now_ns();
        }
        // Every deadline passed while this thread was kept from running (a
        // preempted clock thread) counts once: no burst, nothing lost.
        let passed = 1 + (now_ns - deadline_ns) / period_ns;
        deadline_ns += passed * period_ns;
        shared
            .latest_deadline_ns
            .store(deadline_ns - period_ns, Ordering::Release);
        shared.due.fetch_add(passed, Ordering::AcqRel);
        shared.notify.notify_one();
    }
}

/// What [`apply_realtime_scheduling`] could do.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RealtimeOutcome {
    /// Lines for the log: what was set, and what was refused (with the reason
    /// and what would grant it).
    pub notes: Vec<String>,
    /// Whether `SCHED_FIFO` was granted.
    pub fifo: bool,
}

/// Normal scheduling (`SCHED_OTHER`, nice 0) for the calling thread, for a
/// thread that must not compete with the loop when the node runs under
/// `SCHED_FIFO` (threads inherit their creator's policy). Best effort: a thread
/// under normal scheduling already is left as it is.
pub fn normal_scheduling_for_this_thread() {
    use thread_priority::unix::{
        set_thread_priority_and_policy, thread_native_id, thread_schedule_policy, NormalThreadSchedulePolicy,
        ThreadSchedulePolicy,
    };
    if matches!(thread_schedule_policy(), Ok(ThreadSchedulePolicy::Realtime(_))) {
        let _ = set_thread_priority_and_policy(
            thread_native_id(),
            thread_priority::ThreadPriority::Crossplatform(0u8.try_into().unwrap_or_default()),
            ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Other),
        );
    }
}

/// Opt-in real-time scheduling for the calling thread, before the node starts
/// its DDS participant (whose threads inherit the policy): `SCHED_FIFO` at
/// `priority` (1..=99; 0 = leave the scheduling alone), `mlockall` (no page
/// faults in the loop), and, when `cpu` is given, affinity to that CPU. Refusals
/// (no `CAP_SYS_NICE` / rtprio limit, no `CAP_IPC_LOCK` / memlock limit) leave
/// normal scheduling and are said in one line each: never an error.
pub fn apply_realtime_scheduling(priority: u8, cpu: Option<usize>) -> RealtimeOutcome {
    use thread_priority::unix::{
        set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy, ThreadSchedulePolicy,
    };
    let mut out = RealtimeOutcome::default();
    if priority > 0 {
        let policy = ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo);
        let set = thread_priority::ThreadPriority::try_from(priority.min(99))
            .map_err(|e| e.to_string())
            .and_then(|p| set_thread_priority_and_policy(thread_native_id(), p, policy).map_err(|e| format!("{e:?}")));
        match set {
            Ok(()) => {
                out.fifo = true;
                out.notes
                    .push(format!("real-time scheduling: SCHED_FIFO priority {priority}"));
            }
            Err(e) => out.notes.push(format!(
                "real-time scheduling refused ({e}): normal scheduling; SCHED_FIFO needs CAP_SYS_NICE or an \
                 rtprio limit >= {priority} (ulimit -r; in compose: cap_add SYS_NICE, ulimits rtprio)"
            )),
        }
        match nix::sys::mman::mlockall(
            nix::sys::mman::MlockAllFlags::MCL_CURRENT | nix::sys::mman::MlockAllFlags::MCL_FUTURE,
        ) {
            Ok(()) => out.notes.push("memory locked (mlockall)".to_owned()),
            Err(e) => out.notes.push(format!(
                "mlockall refused ({e}): pages may fault in the loop; it needs CAP_IPC_LOCK or a memlock limit \
                 (ulimit -l)"
            )),
        }
    }
    if let Some(cpu) = cpu {
        let mut set = nix::sched::CpuSet::new();
        let pinned = set
            .set(cpu)
            .and_then(|()| nix::sched::sched_setaffinity(nix::unistd::Pid::from_raw(0), &set));
        match pinned {
            Ok(()) => out.notes.push(format!("pinned to CPU {cpu}")),
            Err(e) => out.notes.push(format!("CPU affinity {cpu} refused ({e}): any CPU")),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test(flavor = "current_thread")]
    async fn a_loop_that_keeps_up_takes_one_period_at_a_time_and_a_slow_one_is_told_how_many_passed() {
        let clock = PeriodClock::start(Duration::from_millis(2)).expect("thread");
        assert!(clock.next().await.count >= 1);
        // Kept from the loop for five periods at least: one take that counts
        // them all (no burst of takes).
        std::thread::sleep(Duration::from_millis(10));
        let late = clock.next().await;
        assert!(late.count >= 4, "{late:?}");
    }

    #[test]
    fn priority_zero_and_no_cpu_change_nothing() {
        assert_eq!(apply_realtime_scheduling(0, None), RealtimeOutcome::default());
    }
}
