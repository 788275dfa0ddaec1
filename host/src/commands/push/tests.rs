//! The push command's tests: its error mapping, exit statuses and renderers, against the
//! in-memory controller.

use super::*;
use crate::plan::example_plan;
use crate::transport::memory::{InMemoryController, Silent};
use regrasp_protocol::messages::{MonitorReport, PolicyAction, ReportVerdict};

fn quick() -> SessionConfig {
    SessionConfig {
        timeout: Duration::from_millis(5),
        attempts: 8,
        ..SessionConfig::default()
    }
}

#[test]
fn a_plan_larger_than_the_store_is_refused_before_any_chunk_with_exit_status_2() {
    let plan = example_plan();
    let mut session = Session::new(InMemoryController::<4096>::new(), quick());
    let err = push(&mut session, &plan, PushOptions::default(), &mut |_, _| {}).unwrap_err();
    let cli = push_error(err);
    assert_eq!(cli.exit_code(), 2, "{cli}");
    assert!(cli.to_string().contains("does not fit"), "{cli}");
    // Nothing but the hello went over the link.
    assert_eq!(session.stats().frames_sent, 1);
}

#[test]
fn a_controller_of_another_protocol_version_is_refused_with_exit_status_1() {
    let plan = example_plan();
    let mut controller = InMemoryController::<{ 64 * 1024 }>::new();
    controller.version = Some(PROTOCOL_VERSION_OTHER);
    let mut session = Session::new(controller, quick());
    let cli =
        push_error(push(&mut session, &plan, PushOptions::default(), &mut |_, _| {}).unwrap_err());
    assert_eq!(cli.exit_code(), 1);
    assert!(
        cli.to_string().contains("protocol version mismatch"),
        "{cli}"
    );
}

#[test]
fn a_divergence_report_renders_as_one_line_with_its_reason_and_action() {
    use regrasp_protocol::messages::{DivergenceReason, ReportFinger, ReportedState};
    let s: regrasp_core::taxonomy::GraspState = "t+p i+p m-p".parse().unwrap();
    let r = MonitorReport {
        seq: 3,
        now: 724,
        time_ms: 7240,
        plan_id: 0x77,
        plan_tick: 224,
        expected: ReportedState::of(s),
        measured: ReportedState::of(s),
        verdict: ReportVerdict::Diverged {
            reason: DivergenceReason::TransitionMissed,
            since: 218,
        },
        finger: Some(ReportFinger::Index),
        action: PolicyAction::Held { plan_tick: 224 },
    };
    assert_eq!(
        report_line(&r, 100),
        "t=  2.24 s  tick   224  expected t+p i+p m-p  measured t+p i+p m-p  index DIVERGED: \
         transition_missed (since plan tick 218); action held at plan tick 224"
    );
}

#[test]
fn a_watch_maps_what_it_saw_to_exit_statuses_0_4_and_5() {
    assert_eq!(watch_status(WatchOutcome::Quiet), 0);
    assert_eq!(watch_status(WatchOutcome::Diverged), 4);
    assert_eq!(watch_status(WatchOutcome::SensorStale), 5);
}

const PROTOCOL_VERSION_OTHER: u16 = regrasp_protocol::PROTOCOL_VERSION + 1;

#[test]
fn a_silent_controller_is_reported_after_every_attempt_with_exit_status_1() {
    let mut session = Session::new(
        Silent,
        SessionConfig {
            timeout: Duration::from_millis(1),
            attempts: 3,
            ..SessionConfig::default()
        },
    );
    let began = std::time::Instant::now();
    let cli = push_error(
        push(
            &mut session,
            &example_plan(),
            PushOptions::default(),
            &mut |_, _| {},
        )
        .unwrap_err(),
    );
    assert_eq!(cli.exit_code(), 1);
    assert!(cli.to_string().contains("no answer"), "{cli}");
    // Given up once silent for attempts x timeout: after at most one send per timeout (how
    // many fit depends on how long the sleeps took, so only the bound is certain).
    assert!(began.elapsed() >= session.config().silence_limit());
    assert!(
        (1..=3).contains(&session.stats().frames_sent),
        "{:?}",
        session.stats()
    );
}

#[test]
fn a_port_that_does_not_exist_is_bad_input_with_exit_status_2() {
    let err = match SerialTransport::open(
        "/dev/regrasp-no-such-port",
        regrasp_protocol::rates::HOST_BAUD,
    ) {
        Err(e @ OpenError::NotFound { .. }) => CliError::input(e),
        Err(other) => panic!("expected NotFound, got {other}"),
        Ok(_) => panic!("opened a port that does not exist"),
    };
    assert_eq!(err.exit_code(), 2);
    assert!(err
        .to_string()
        .contains("/dev/regrasp-no-such-port does not exist"));
}

#[test]
fn a_plan_too_large_for_the_controller_is_bad_input_and_a_mismatch_a_failure() {
    let too_big = PushError::Session(SessionError::Upload(UploadError::DoesNotFit {
        len: 100_000,
        capacity: 65_536,
    }));
    assert_eq!(push_error(too_big).exit_code(), 2);
    let mismatch = PushError::Session(SessionError::Upload(UploadError::Handshake(
        regrasp_protocol::messages::HandshakeError::VersionMismatch { ours: 1, theirs: 2 },
    )));
    let cli = push_error(mismatch);
    assert_eq!(cli.exit_code(), 1);
    assert!(cli.to_string().contains("version mismatch"), "{cli}");
    let silent = PushError::Session(SessionError::NoResponse {
        what: "hello".into(),
        attempts: 8,
        silent_ms: 4000,
    });
    let cli = push_error(silent);
    assert_eq!(cli.exit_code(), 1);
    assert!(cli.to_string().contains("no answer"), "{cli}");
    assert!(cli.to_string().contains("is it powered"), "{cli}");
    let wrong = PushError::Verification("x".into());
    assert_eq!(push_error(wrong).exit_code(), 3);
}
