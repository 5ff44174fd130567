//! Real-time scheduling of the live loop's threads, when the system allows it.
//!
//! On a loaded machine the time a sample waits is mostly the time its threads wait for a
//! CPU (three wake-ups: source, loop, sink). A low `SCHED_FIFO` priority removes that wait
//! (measured: p99 964 → 285 µs on a 2-core machine at load 13). It needs root,
//! `CAP_SYS_NICE`, or an `RLIMIT_RTPRIO` (e.g. `@audio - rtprio 20` in
//! /etc/security/limits.conf); without them the loop runs at normal priority and says so.
//! Linux threads inherit the policy of the thread that creates them, so promoting the
//! loop's thread before it starts the source and the sinks promotes them all. The threads
//! block between samples, so they cannot starve the machine.

/// The `SCHED_FIFO` priority asked for: low, above every normal thread.
pub const PRIORITY: u8 = 10;

/// Tries to give the current thread real-time priority; the reason when it cannot.
pub fn promote_current_thread() -> Result<(), String> {
    #[cfg(target_os = "linux")]
    {
        use thread_priority::unix::{set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy, ThreadSchedulePolicy};
        let priority = thread_priority::ThreadPriority::Crossplatform(PRIORITY.try_into().map_err(|e| format!("{e:?}"))?);
        set_thread_priority_and_policy(thread_native_id(), priority, ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo))
            .map_err(|e| format!("{e:?}"))
    }
    #[cfg(not(target_os = "linux"))]
    {
        Err("real-time priority is only asked for on Linux".into())
    }
}
