//! Watching a started plan's run: the execution monitor's reports (sent by the controller when
//! its verdict changes, [`CtrlMsg::Monitor`]) and the status, polled, until the run ends, a
//! time limit, or a stop flag (Ctrl-C). None of these stops the hand.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use regrasp_protocol::messages::{
    CtrlMsg, Faults, MonitorReport, PlayerState, ReportVerdict, Status,
};

use super::push::PushError;
use super::session::Session;
use super::Transport;

/// How often `--watch` asks for the status.
pub const STATUS_POLL: Duration = Duration::from_millis(200);

/// After the run ended, how long reports still in flight are waited for.
const DRAIN: Duration = Duration::from_millis(300);

/// How a watch ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WatchEnd {
    /// The run is over: the controller reported this state (finished, stopped, faulted,
    /// e-stopped, or no longer holding the plan).
    RunOver(PlayerState),
    /// `--watch-for` ran out.
    TimeLimit,
    /// Ctrl-C.
    Interrupted,
}

impl WatchEnd {
    /// For messages and JSON.
    pub fn name(self) -> &'static str {
        match self {
            WatchEnd::RunOver(
                s @ (PlayerState::Finished
                | PlayerState::Stopped
                | PlayerState::Faulted
                | PlayerState::EStopped),
            ) => s.name(),
            WatchEnd::RunOver(_) => "plan_gone",
            WatchEnd::TimeLimit => "time_limit",
            WatchEnd::Interrupted => "interrupted",
        }
    }
}

/// Something the watch saw, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WatchEvent {
    /// A monitor report of the watched plan.
    Report(MonitorReport),
    /// The status changed (state or fault bits; the first status counts as a change).
    Status(Status),
}

/// What a watch saw.
#[derive(Clone, Debug)]
pub struct WatchSummary {
    /// The monitor's reports of the watched plan, in arrival order.
    pub reports: Vec<MonitorReport>,
    /// Reports missing from the sequence numbers (lost on the link).
    pub reports_lost: u32,
    /// The last status.
    pub status: Status,
    /// How it ended.
    pub end: WatchEnd,
    /// Wall time watched.
    pub watched: Duration,
}

impl WatchSummary {
    /// A divergence was reported, in a report or in the status fault bits (which survive a
    /// lost report).
    pub fn diverged(&self) -> bool {
        self.reports.iter().any(MonitorReport::is_divergence)
            || self.status.faults.intersects(Faults::DIVERGED)
    }

    /// A stale servo was reported.
    pub fn stale(&self) -> bool {
        self.reports
            .iter()
            .any(|r| matches!(r.verdict, ReportVerdict::SensorStale { .. }))
            || self.status.faults.intersects(Faults::SENSOR_STALE)
    }

    /// What the watch saw, the divergence first (a run can have both).
    pub fn outcome(&self) -> WatchOutcome {
        if self.diverged() {
            WatchOutcome::Diverged
        } else if self.stale() {
            WatchOutcome::SensorStale
        } else {
            WatchOutcome::Quiet
        }
    }
}

/// What a watch saw of the run, in order of severity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WatchOutcome {
    /// No divergence and no stale servo (or a plan without monitor sections).
    Quiet,
    /// A monitored servo stopped answering, no divergence.
    SensorStale,
    /// The monitor reported a grasp divergence.
    Diverged,
}

/// When to stop watching.
#[derive(Clone, Debug)]
pub struct WatchOptions {
    /// Stop after this long.
    pub limit: Option<Duration>,
    /// Ask for the status this often.
    pub poll: Duration,
    /// Set (e.g. by a Ctrl-C handler) to stop.
    pub stop: Arc<AtomicBool>,
}

impl Default for WatchOptions {
    fn default() -> Self {
        Self {
            limit: None,
            poll: STATUS_POLL,
            stop: Arc::new(AtomicBool::new(false)),
        }
    }
}

/// Whether a run in this state is over.
fn run_over(state: PlayerState) -> bool {
    !matches!(
        state,
        PlayerState::Armed | PlayerState::Approaching | PlayerState::Playing | PlayerState::Paused
    )
}

/// Watches the run of plan `plan_id` (already started) over `session`: collects the
/// monitor's reports (sent by the controller on its own) and asks for the status every
/// `options.poll`, calling `on_event` for each report and each status change, until the run
/// is over (then reports still in flight are collected for a moment), the time limit, or
/// `options.stop`.
pub fn watch<T: Transport>(
    session: &mut Session<T>,
    plan_id: u32,
    options: &WatchOptions,
    on_event: &mut dyn FnMut(&WatchEvent),
) -> Result<WatchSummary, PushError> {
    let began = Instant::now();
    let mut reports: Vec<MonitorReport> = Vec::new();
    let mut last_status: Option<Status> = None;
    let mut next_poll = began;
    let mut over_since: Option<Instant> = None;
    let take = |msg: CtrlMsg,
                reports: &mut Vec<MonitorReport>,
                last_status: &mut Option<Status>,
                on_event: &mut dyn FnMut(&WatchEvent)| {
        match msg {
            CtrlMsg::Monitor(r) if r.plan_id == plan_id => {
                on_event(&WatchEvent::Report(r));
                reports.push(r);
            }
            CtrlMsg::Status(st) => status_seen(st, last_status, on_event),
            _ => {}
        }
    };
    let end = loop {
        let now = Instant::now();
        if let Some(since) = over_since {
            if now.duration_since(since) >= DRAIN {
                let state = last_status.map_or(PlayerState::NoPlan, |s| s.state);
                break WatchEnd::RunOver(state);
            }
        } else {
            if options.stop.load(Ordering::Relaxed) {
                break WatchEnd::Interrupted;
            }
            if options
                .limit
                .is_some_and(|l| now.duration_since(began) >= l)
            {
                break WatchEnd::TimeLimit;
            }
            if now >= next_poll {
                let st = session.status()?;
                status_seen(st, &mut last_status, on_event);
                if run_over(st.state) || st.plan_id != Some(plan_id) {
                    over_since = Some(Instant::now());
                }
                next_poll = now + options.poll;
            }
        }
        let wait = next_poll
            .saturating_duration_since(Instant::now())
            .clamp(Duration::from_millis(1), Duration::from_millis(50));
        if let Some(msg) = session.next_unsolicited(wait)? {
            take(msg, &mut reports, &mut last_status, on_event);
        }
    };
    // What arrived with the last answers.
    while let Some(msg) = session.next_unsolicited(Duration::ZERO)? {
        take(msg, &mut reports, &mut last_status, on_event);
    }
    let status = match last_status {
        Some(s) => s,
        None => session.status()?,
    };
    Ok(WatchSummary {
        reports_lost: lost_reports(&reports),
        reports,
        status,
        end,
        watched: began.elapsed(),
    })
}

fn status_seen(st: Status, last: &mut Option<Status>, on_event: &mut dyn FnMut(&WatchEvent)) {
    let changed = last.is_none_or(|l| l.state != st.state || l.faults != st.faults);
    *last = Some(st);
    if changed {
        on_event(&WatchEvent::Status(st));
    }
}

/// Reports missing between the first and the last sequence number seen (wrapping u16).
fn lost_reports(reports: &[MonitorReport]) -> u32 {
    reports
        .windows(2)
        .map(|w| u32::from(w[1].seq.wrapping_sub(w[0].seq)).saturating_sub(1))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::session::SessionConfig;
    use regrasp_protocol::frame::{encode_frame, FeedResult, FrameAccumulator};
    use regrasp_protocol::messages::{HostMsg, PolicyAction, Request};
    use std::collections::VecDeque;

    fn quick() -> SessionConfig {
        SessionConfig {
            timeout: Duration::from_millis(5),
            attempts: 8,
            ..SessionConfig::default()
        }
    }

    fn status_of(state: PlayerState, faults: u16, plan_id: u32) -> Status {
        Status {
            state,
            plan_id: Some(plan_id),
            keyframe: 0,
            plan_tick: 0,
            faults: regrasp_protocol::messages::Faults(faults),
            link: Default::default(),
            received: None,
        }
    }

    fn mreport(seq: u16, plan_tick: u32, verdict: ReportVerdict) -> MonitorReport {
        use regrasp_protocol::messages::{ReportFinger, ReportedState};
        let s: regrasp_core::taxonomy::GraspState = "t+p i+p m-p".parse().unwrap();
        MonitorReport {
            seq,
            now: plan_tick + 500,
            time_ms: 10 * (plan_tick + 500),
            plan_id: 0x77,
            plan_tick,
            expected: ReportedState::of(s),
            measured: ReportedState::of(s),
            verdict,
            finger: (verdict != ReportVerdict::OnTrack).then_some(ReportFinger::Index),
            action: PolicyAction::None,
        }
    }

    /// A controller that answers every status request with the next step of a script: the
    /// step's monitor reports first (unsolicited, as the firmware sends them between
    /// answers), then the status.
    struct Scripted {
        frames: FrameAccumulator,
        out: VecDeque<u8>,
        polls: usize,
        script: Vec<(Vec<MonitorReport>, Status)>,
    }

    impl Scripted {
        fn new(script: Vec<(Vec<MonitorReport>, Status)>) -> Self {
            Self {
                frames: FrameAccumulator::new(),
                out: VecDeque::new(),
                polls: 0,
                script,
            }
        }
        fn emit(&mut self, msg: &CtrlMsg) {
            let mut frame = [0u8; 256];
            let n = encode_frame(msg, &mut frame).unwrap();
            self.out.extend(&frame[..n]);
        }
    }

    impl Transport for Scripted {
        fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
            let mut rest = bytes;
            while !rest.is_empty() {
                match self.frames.feed::<Request>(rest) {
                    FeedResult::Consumed => break,
                    FeedResult::Rejected { remaining, .. } => rest = remaining,
                    FeedResult::Success { msg, remaining } => {
                        rest = remaining;
                        assert_eq!(
                            msg.msg,
                            HostMsg::GetStatus,
                            "the watch only asks for the status"
                        );
                        let step = self.polls.min(self.script.len() - 1);
                        self.polls += 1;
                        let (reports, status) = self.script[step].clone();
                        let fresh = self.polls <= self.script.len();
                        if fresh {
                            for r in reports {
                                self.emit(&CtrlMsg::Monitor(r));
                            }
                        }
                        self.emit(&CtrlMsg::Ack {
                            id: msg.id,
                            ack: regrasp_protocol::messages::Ack::Status(status),
                        });
                    }
                }
            }
            Ok(())
        }

        fn receive(&mut self, buf: &mut [u8], timeout: Duration) -> std::io::Result<usize> {
            if self.out.is_empty() {
                std::thread::sleep(timeout.min(Duration::from_millis(2)));
            }
            let n = buf.len().min(self.out.len());
            for (slot, b) in buf.iter_mut().zip(self.out.drain(..n)) {
                *slot = b;
            }
            Ok(n)
        }
    }

    fn fast_watch() -> WatchOptions {
        WatchOptions {
            poll: Duration::from_millis(5),
            ..WatchOptions::default()
        }
    }

    #[test]
    fn watch_keeps_the_reports_sent_between_answers_in_order_and_ends_with_the_run() {
        use regrasp_protocol::messages::DivergenceReason;
        let playing = status_of(PlayerState::Playing, 0, 0x77);
        let mut diverged = mreport(
            3,
            224,
            ReportVerdict::Diverged {
                reason: DivergenceReason::TransitionMissed,
                since: 218,
            },
        );
        diverged.action = PolicyAction::Held { plan_tick: 224 };
        let mut other_plan = mreport(9, 5, ReportVerdict::OnTrack);
        other_plan.plan_id = 0x78;
        let script = vec![
            (vec![mreport(0, 2, ReportVerdict::OnTrack)], playing),
            (
                vec![
                    mreport(1, 80, ReportVerdict::Late { ticks: 12 }),
                    other_plan,
                    mreport(2, 82, ReportVerdict::OnTrack),
                ],
                playing,
            ),
            (
                vec![diverged],
                status_of(PlayerState::Stopped, Faults::DIVERGED, 0x77),
            ),
        ];
        let mut session = Session::new(Scripted::new(script), quick());
        let mut events = Vec::new();
        let w = watch(&mut session, 0x77, &fast_watch(), &mut |e| events.push(*e)).unwrap();
        let seqs: Vec<u16> = w.reports.iter().map(|r| r.seq).collect();
        assert_eq!(
            seqs,
            [0, 1, 2, 3],
            "another plan's report is not this run's"
        );
        assert_eq!(w.reports_lost, 0);
        assert_eq!(w.end, WatchEnd::RunOver(PlayerState::Stopped));
        assert!(w.diverged());
        assert_eq!(w.outcome(), WatchOutcome::Diverged);
        // Status events only on changes: playing once, then stopped.
        let states: Vec<PlayerState> = events
            .iter()
            .filter_map(|e| match e {
                WatchEvent::Status(s) => Some(s.state),
                _ => None,
            })
            .collect();
        assert_eq!(states, [PlayerState::Playing, PlayerState::Stopped]);
    }

    #[test]
    fn a_watch_that_runs_out_of_time_counts_lost_reports_and_is_quiet_when_on_track() {
        let playing = status_of(PlayerState::Playing, 0, 0x77);
        let script = vec![
            (vec![mreport(0, 2, ReportVerdict::OnTrack)], playing),
            (vec![mreport(2, 90, ReportVerdict::OnTrack)], playing),
        ];
        let mut session = Session::new(Scripted::new(script), quick());
        let options = WatchOptions {
            limit: Some(Duration::from_millis(60)),
            ..fast_watch()
        };
        let w = watch(&mut session, 0x77, &options, &mut |_| {}).unwrap();
        assert_eq!(w.end, WatchEnd::TimeLimit);
        assert_eq!(w.reports.len(), 2);
        assert_eq!(w.reports_lost, 1, "report 1 never came");
        assert_eq!(w.outcome(), WatchOutcome::Quiet);
    }

    #[test]
    fn a_stale_servo_alone_is_stale_and_a_divergence_seen_only_in_the_status_diverged() {
        let stale = mreport(1, 40, ReportVerdict::SensorStale { servo: 6, age: 16 });
        let finished = status_of(PlayerState::Finished, Faults::SENSOR_STALE, 0x77);
        let mut session = Session::new(
            Scripted::new(vec![(
                vec![mreport(0, 2, ReportVerdict::OnTrack), stale],
                finished,
            )]),
            quick(),
        );
        let w = watch(&mut session, 0x77, &fast_watch(), &mut |_| {}).unwrap();
        assert_eq!(w.end, WatchEnd::RunOver(PlayerState::Finished));
        assert_eq!(w.outcome(), WatchOutcome::SensorStale);
        // The divergence's report was lost, its fault bits were not.
        let stopped = status_of(
            PlayerState::Stopped,
            Faults::DIVERGED | Faults::SENSOR_STALE,
            0x77,
        );
        let mut session = Session::new(Scripted::new(vec![(vec![], stopped)]), quick());
        let w = watch(&mut session, 0x77, &fast_watch(), &mut |_| {}).unwrap();
        assert!(w.reports.is_empty());
        assert_eq!(w.outcome(), WatchOutcome::Diverged);
    }

    #[test]
    fn the_stop_flag_ends_a_watch_as_interrupted() {
        let playing = status_of(PlayerState::Playing, 0, 0x77);
        let mut session = Session::new(Scripted::new(vec![(vec![], playing)]), quick());
        let options = fast_watch();
        options.stop.store(true, Ordering::Relaxed);
        let w = watch(&mut session, 0x77, &options, &mut |_| {}).unwrap();
        assert_eq!(w.end, WatchEnd::Interrupted);
        assert_eq!(w.outcome(), WatchOutcome::Quiet);
    }
}
