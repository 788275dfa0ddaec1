//! Pushing a plan to the controller over a [`Session`]: upload, verify the commit against the
//! plan sent, and optionally arm and start it.
//!
//! The steps, each with its own error ([`PushError`]):
//! 1. handshake: protocol version and message schema must match this build, the plan must fit
//!    the controller's store and joint count;
//! 2. upload in chunks, stop-and-wait with retries (the protocol's `Uploader`), progress
//!    reported to the caller;
//! 3. commit: the controller checks the whole plan's CRC-32 and decodes every keyframe before
//!    it accepts the plan; then [`push`] compares the controller's summary and status with the
//!    plan it sent;
//! 4. with [`PushOptions::start`]: arm (the controller reads the servos' present pose and
//!    holds it) and start (it approaches the first keyframe at the velocity limits, then
//!    plays).
//!
//! Watching the run afterwards is [`super::watch`]'s.

use std::time::{Duration, Instant};

use regrasp_protocol::messages::{HostMsg, PlanSummary, PlayerState, Status};

use super::session::{LinkStats, Session, SessionError};
use super::Transport;
use crate::plan::Plan;

/// What to do after the upload.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PushOptions {
    /// Arm and start the plan.
    pub start: bool,
    /// The chunk length to start the upload with (`None`: the most a frame holds), e.g.
    /// what a link test found usable.
    pub chunk_len: Option<u16>,
}

/// What a push did.
#[derive(Clone, Debug)]
pub struct PushReport {
    /// The controller's summary of the committed plan.
    pub summary: PlanSummary,
    /// The controller's status after the last step.
    pub status: Status,
    /// Whether the plan was started.
    pub started: bool,
    /// Wall time of the upload (handshake to commit).
    pub upload_time: Duration,
    /// What went over the link.
    pub link: LinkStats,
}

/// Why a push failed.
#[derive(Debug, thiserror::Error)]
pub enum PushError {
    /// The link or the controller failed.
    #[error("{0}")]
    Session(#[from] SessionError),
    /// The controller committed something other than the plan sent.
    #[error("verification failed: {0}")]
    Verification(String),
}

/// Uploads `plan` over `session`, verifies the commit, and starts it if asked.
/// `progress(sent, total)` is called as chunks are acknowledged.
pub fn push<T: Transport>(
    session: &mut Session<T>,
    plan: &Plan,
    options: PushOptions,
    progress: &mut dyn FnMut(u32, u32),
) -> Result<PushReport, PushError> {
    let began = Instant::now();
    let summary = session.upload(plan.bytes(), options.chunk_len, progress)?;
    let upload_time = began.elapsed();
    verify(plan, &summary)?;
    let status = session.status()?;
    if status.plan_id != Some(summary.plan_id) || status.state != PlayerState::Idle {
        return Err(PushError::Verification(format!(
            "after the commit the controller reports plan {:?} in state {:?}, expected plan {:#010x} idle",
            status.plan_id, status.state, summary.plan_id
        )));
    }
    let mut report = PushReport {
        summary,
        status,
        started: false,
        upload_time,
        link: session.stats(),
    };
    if options.start {
        session.command(HostMsg::Arm)?;
        session.command(HostMsg::Start)?;
        report.status = session.status()?;
        report.started = true;
    }
    report.link = session.stats();
    Ok(report)
}

/// Compares the controller's summary with the plan sent.
fn verify(plan: &Plan, summary: &PlanSummary) -> Result<(), PushError> {
    let view = plan.view();
    let header = view.header();
    let last_tick = view.keyframes().last().map_or(0, |k| k.tick);
    let expected = PlanSummary {
        plan_id: header.plan_id,
        plan_len: header.plan_len,
        joints: header.joint_count,
        keyframes: header.keyframe_count,
        tick_hz: header.tick_hz,
        last_tick,
    };
    if *summary != expected {
        return Err(PushError::Verification(format!(
            "the controller committed {summary:?}, the plan sent is {expected:?}"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::example_plan;
    use crate::transport::fault::{FaultRates, FaultyTransport};
    use crate::transport::memory::InMemoryController;
    use crate::transport::session::SessionConfig;

    fn quick() -> SessionConfig {
        SessionConfig {
            timeout: Duration::from_millis(5),
            ..SessionConfig::default()
        }
    }

    #[test]
    fn push_commits_verifies_and_starts_the_example_plan_through_a_lossy_link() {
        let plan = example_plan();
        let controller = InMemoryController::<{ 64 * 1024 }>::new();
        let link = FaultyTransport::new(controller, FaultRates::each(0.0005), 42);
        let mut session = Session::new(link, quick());
        let mut acknowledged = Vec::new();
        let report = push(
            &mut session,
            &plan,
            PushOptions {
                start: true,
                ..PushOptions::default()
            },
            &mut |sent, total| acknowledged.push((sent, total)),
        )
        .unwrap();
        assert_eq!(report.summary.plan_len, 21_201);
        assert_eq!(report.summary.keyframes, 1001);
        assert!(report.started);
        assert!(matches!(
            report.status.state,
            PlayerState::Approaching | PlayerState::Playing
        ));
        // Progress only grows and ends at the whole plan.
        assert!(acknowledged.windows(2).all(|w| w[0].0 <= w[1].0));
        assert_eq!(acknowledged.last(), Some(&(21_201, 21_201)));
        assert!(session.transport().sent_faults().faults() > 0);
        assert!(
            report.link.retries > 0,
            "the injected faults caused no retry"
        );
    }
}
