//! `regrasp push PLAN --port PORT [--baud B] [--start]`: uploads a plan to the servo controller
//! over a serial port, verifies that the controller committed exactly this plan, and
//! optionally arms and starts it.
//!
//! The steps, each with its own error (see [`PushError`] and the exit statuses in `--help`):
//! 1. read and check the plan file (either form: binary plan or JSON trajectory);
//! 2. open the port;
//! 3. handshake: protocol version and message schema must match this build, the plan must fit
//!    the controller's store and joint count;
//! 4. upload in chunks, stop-and-wait with retries (the protocol's `Uploader`), a progress
//!    bar on a terminal;
//! 5. commit: the controller checks the whole plan's CRC-32 and decodes every keyframe before
//!    it accepts the plan; then the host compares the controller's summary and status with
//!    the plan it sent;
//! 6. with `--start`: arm (the controller reads the servos' present pose and holds it) and
//!    start (it approaches the first keyframe at the velocity limits, then plays);
//! 7. with `--watch` (implies `--start`): the execution monitor's reports
//!    ([`CtrlMsg::Monitor`], sent by the controller when the verdict changes) and the status
//!    stream, one line each, until the run ends, Ctrl-C, or `--watch-for` runs out; the exit
//!    status says whether the grasp diverged ([`watch`], [`WatchSummary::exit_status`]).

use crate::error::CliError;
use crate::plan_file::Plan;
use crate::transport::serial::{OpenError, SerialTransport};
use crate::transport::session::{LinkStats, Session, SessionConfig, SessionError};
use crate::transport::Transport;
use regrasp_core::monitor::DivergenceKind;
use regrasp_core::taxonomy::Finger;
use regrasp_protocol::messages::{
    CtrlMsg, HostMsg, MonitorReport, PlanSummary, PlayerState, PolicyAction, ReportVerdict, Status,
};
use regrasp_protocol::monitor_section::{decode_plan, fault};
use regrasp_protocol::upload::{wire_cost, UploadError};
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The long help of `regrasp push` (also set on its subcommand in `main.rs`).
pub const LONG_ABOUT: &str = "\
Uploads a plan to the servo controller over a serial port, checks that the controller \
committed exactly that plan, and with --start arms and starts it.

The controller must run the regrasp-mcu firmware built from the same sources as this \
regrasp (the handshake compares protocol version and message schema and refuses a \
mismatch). Its host link is USART1 (PA9 TX, PA10 RX on the real board, 8N1, 115200 baud \
by default); under QEMU it is the first -serial (e.g. -serial pty, then give the \
/dev/pts/N that QEMU prints).

The upload is all-or-nothing: the plan goes in numbered chunks, each acknowledged and \
resent on a timeout; the controller commits it only when its length and CRC-32 match and \
every keyframe decodes, and a failed upload leaves no plan at all. A plan already on the \
controller is replaced (refused while one is playing: stop it first).

With --start the controller reads the servos' present positions, turns torque on holding \
them, approaches the plan's first keyframe at the velocity limits and plays the plan to \
its end without the host: push exits once it runs, and unplugging the host does not stop \
it (the controller's link-loss policy is to finish, never to jump).

With --watch (which implies --start) push stays on the link after the start and prints \
the execution monitor's reports as they come, one line each: plan time and tick, the \
expected grasp state, the measured one (a finger not measured yet shows as `i??`), the \
verdict (on track; an expected transition early, on time or late, within its window; a \
divergence with its reason; a stale servo) and what the plan's divergence policy did \
(nothing, hold, retreat). The controller sends a report when the verdict changes, not at \
every step. Status changes (state, fault bits) are printed too; the status is asked for \
every 200 ms. The watch ends when the run does (finished, stopped by the monitor's hold \
or retreat policy, faulted, e-stopped), after --watch-for SECONDS, or on Ctrl-C; none of \
these stops the hand. With --json the lines go to stderr and one JSON document with every \
report goes to stdout at the end.";

const AFTER_LONG_HELP: &str = "\
Exit status:
  0  plan committed (and started, with --start)
  1  the link or the controller failed: port busy or not permitted; no answer (controller
     off, wrong port or baud rate, other firmware); protocol version or schema mismatch;
     the controller refused a command (e.g. busy playing, servos not answering at arm)
  2  bad input: the plan file is unreadable or invalid, the port does not exist, or the
     plan does not fit the controller (too long for its store, too many joints)
  3  verification failed: the controller committed something other than the plan sent
With --watch, when the watch ended normally (run over, --watch-for, Ctrl-C):
  0  no divergence and no stale servo reported (or the plan has no monitor sections)
  4  the monitor reported a grasp divergence (in a report or in the status fault bits)
  5  no divergence, but a monitored servo stopped answering (stale sensor)";

/// Arguments of `regrasp push`.
#[derive(clap::Args, Debug)]
#[command(long_about = LONG_ABOUT, after_long_help = AFTER_LONG_HELP)]
pub struct Args {
    /// Plan file: a binary plan file (e.g. from `regrasp simulate --example-plan OUT`)
    /// or a JSON trajectory.
    pub plan: PathBuf,
    /// Serial port of the controller's host link, e.g. /dev/ttyUSB0, /dev/ttyACM0, or the
    /// /dev/pts/N of QEMU's `-serial pty`.
    #[arg(long, value_name = "PORT")]
    pub port: String,
    /// Baud rate of the host link (the firmware's is 115200).
    #[arg(long, default_value_t = 115_200, value_name = "B")]
    pub baud: u32,
    /// After the upload, arm (torque on at the servos' present pose) and start playback.
    #[arg(long)]
    pub start: bool,
    /// Wait this long for each answer before sending the request again.
    #[arg(long, default_value_t = 500, value_name = "T")]
    pub timeout_ms: u64,
    /// Attempts per request before giving up on a silent controller.
    #[arg(long, default_value_t = 8, value_name = "N", value_parser = clap::value_parser!(u8).range(1..))]
    pub attempts: u8,
    /// After the start (implies --start), print the execution monitor's reports and the
    /// status until the run ends, Ctrl-C, or --watch-for (exit status 4 on a divergence).
    #[arg(long)]
    pub watch: bool,
    /// Stop watching after this many seconds (implies --watch).
    #[arg(long, value_name = "SECONDS", value_parser = parse_seconds)]
    pub watch_for: Option<f64>,
    /// Print one JSON document to stdout (with --watch: every report), human lines to stderr.
    #[arg(long)]
    pub json: bool,
}

fn parse_seconds(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("{text:?} is not a positive number of seconds")),
    }
}

/// Exit status of a watch that saw a grasp divergence.
pub const EXIT_DIVERGED: u8 = 4;
/// Exit status of a watch that saw a stale servo but no divergence.
pub const EXIT_SENSOR_STALE: u8 = 5;
/// How often `--watch` asks for the status.
pub const STATUS_POLL: Duration = Duration::from_millis(200);
/// After the run ended, how long reports still in flight are waited for.
const DRAIN: Duration = Duration::from_millis(300);

/// What to do after the upload.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PushOptions {
    /// Arm and start the plan.
    pub start: bool,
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

impl PushError {
    /// The `regrasp` error (and exit status) for this failure.
    pub fn into_cli(self) -> CliError {
        match self {
            PushError::Verification(msg) => CliError::Verification(msg),
            PushError::Session(SessionError::Upload(
                e @ (UploadError::DoesNotFit { .. }
                | UploadError::TooManyJoints { .. }
                | UploadError::InvalidPlan(_)
                | UploadError::PlanTooLong),
            )) => CliError::input(e),
            PushError::Session(SessionError::Upload(UploadError::Handshake(h))) => {
                CliError::failed(SessionError::Handshake(h))
            }
            PushError::Session(SessionError::Upload(UploadError::NoResponse {
                phase,
                attempts,
            })) => CliError::failed(format!(
                "no answer from the controller during {phase:?} after {attempts} attempts: \
                 is it powered, running the regrasp-mcu firmware, and on this port at this baud rate?"
            )),
            PushError::Session(e) => CliError::failed(e),
        }
    }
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
    let summary = session.upload(plan.bytes(), progress)?;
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
            WatchEnd::RunOver(PlayerState::Finished) => "finished",
            WatchEnd::RunOver(PlayerState::Stopped) => "stopped",
            WatchEnd::RunOver(PlayerState::Faulted) => "faulted",
            WatchEnd::RunOver(PlayerState::EStopped) => "estopped",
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
            || self.status.faults.0 & fault::DIVERGED != 0
    }

    /// A stale servo was reported.
    pub fn stale(&self) -> bool {
        self.reports
            .iter()
            .any(|r| matches!(r.verdict, ReportVerdict::SensorStale { .. }))
            || self.status.faults.0 & fault::SENSOR_STALE != 0
    }

    /// The process exit status (see the help): 0, [`EXIT_DIVERGED`] or [`EXIT_SENSOR_STALE`].
    pub fn exit_status(&self) -> u8 {
        if self.diverged() {
            EXIT_DIVERGED
        } else if self.stale() {
            EXIT_SENSOR_STALE
        } else {
            0
        }
    }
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

/// A finger's name, or `-`.
fn finger_name(r: &MonitorReport) -> &'static str {
    r.finger.map_or("-", |f| Finger::from(f).name())
}

/// One report as one line (see the help).
pub fn report_line(r: &MonitorReport, tick_hz: u16) -> String {
    let t = f64::from(r.plan_tick) / f64::from(tick_hz.max(1));
    let verdict = match r.verdict {
        ReportVerdict::OnTrack => "on track".to_string(),
        ReportVerdict::OnTime => format!("{} transition on time", finger_name(r)),
        ReportVerdict::Early { ticks } => {
            format!("{} transition early by {}", finger_name(r), n_ticks(ticks))
        }
        ReportVerdict::Late { ticks } => {
            format!("{} transition late by {}", finger_name(r), n_ticks(ticks))
        }
        ReportVerdict::Diverged { reason, since } => format!(
            "{} DIVERGED: {} (since plan tick {since})",
            finger_name(r),
            DivergenceKind::from(reason).name()
        ),
        ReportVerdict::SensorStale { servo, age } => format!(
            "{} servo {servo} STALE (no reading for {age} ticks; finger not evaluated)",
            finger_name(r)
        ),
    };
    format!(
        "t={t:6.2} s  tick {:5}  expected {}  measured {}  {verdict}; action {}",
        r.plan_tick,
        r.expected,
        r.measured,
        action_text(r.action)
    )
}

fn n_ticks(n: u32) -> String {
    if n == 1 {
        "1 tick".into()
    } else {
        format!("{n} ticks")
    }
}

fn action_text(a: PolicyAction) -> String {
    match a {
        PolicyAction::None => "none".into(),
        PolicyAction::Held { plan_tick } => format!("held at plan tick {plan_tick}"),
        PolicyAction::Retreating { to_plan_tick } => {
            format!("retreating to plan tick {to_plan_tick}")
        }
    }
}

/// A status as one line.
pub fn status_line(st: &Status) -> String {
    let monitor = match fault::report(st.faults.0) {
        fault::Report::Quiet => String::new(),
        fault::Report::Diverged {
            finger,
            expected,
            measured,
            stale_too,
        } => format!(
            "; monitor: {} diverged (expected {}, measured {}){}",
            finger.name(),
            regrasp_core::taxonomy::finger_token(finger, expected),
            regrasp_core::taxonomy::finger_token(finger, measured),
            if stale_too { ", a servo stale too" } else { "" }
        ),
        fault::Report::Stale { plan_joint } => {
            format!("; monitor: servo of plan joint {plan_joint} stale")
        }
    };
    format!(
        "status: {} at plan tick {}, faults {:#06x}{monitor}",
        state_name(st.state),
        st.plan_tick,
        st.faults.0
    )
}

fn state_name(s: PlayerState) -> &'static str {
    match s {
        PlayerState::NoPlan => "no plan",
        PlayerState::Receiving => "receiving",
        PlayerState::Idle => "idle",
        PlayerState::Armed => "armed",
        PlayerState::Approaching => "approaching",
        PlayerState::Playing => "playing",
        PlayerState::Paused => "paused",
        PlayerState::Stopped => "stopped",
        PlayerState::Finished => "finished",
        PlayerState::Faulted => "faulted",
        PlayerState::EStopped => "e-stopped",
    }
}

/// One report as JSON.
pub fn report_json(r: &MonitorReport, tick_hz: u16) -> serde_json::Value {
    let mut v = serde_json::json!({
        "seq": r.seq,
        "controller_tick": r.now,
        "time_ms": r.time_ms,
        "plan_tick": r.plan_tick,
        "plan_time_s": f64::from(r.plan_tick) / f64::from(tick_hz.max(1)),
        "expected": r.expected.to_string(),
        "measured": r.measured.to_string(),
        "verdict": r.verdict.name(),
        "finger": r.finger.map(|f| Finger::from(f).name()),
    });
    match r.verdict {
        ReportVerdict::Early { ticks } | ReportVerdict::Late { ticks } => {
            v["ticks"] = ticks.into();
        }
        ReportVerdict::Diverged { reason, since } => {
            v["reason"] = DivergenceKind::from(reason).name().into();
            v["since_plan_tick"] = since.into();
        }
        ReportVerdict::SensorStale { servo, age } => {
            v["servo"] = servo.into();
            v["age_ticks"] = age.into();
        }
        ReportVerdict::OnTrack | ReportVerdict::OnTime => {}
    }
    v["action"] = match r.action {
        PolicyAction::None => serde_json::json!({"kind": "none"}),
        PolicyAction::Held { plan_tick } => {
            serde_json::json!({"kind": "held", "plan_tick": plan_tick})
        }
        PolicyAction::Retreating { to_plan_tick } => {
            serde_json::json!({"kind": "retreating", "to_plan_tick": to_plan_tick})
        }
    };
    v
}

fn status_json(st: &Status) -> serde_json::Value {
    serde_json::json!({
        "state": state_name(st.state),
        "plan_tick": st.plan_tick,
        "faults": st.faults.0,
    })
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

/// A progress bar on stderr when it is a terminal, nothing otherwise.
fn progress_bar(total: u64) -> Option<indicatif::ProgressBar> {
    if !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = indicatif::ProgressBar::new(total);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "uploading [{bar:40}] {bytes}/{total_bytes} {bytes_per_sec} eta {eta}",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    Some(bar)
}

/// Runs `regrasp push`.
pub fn run(args: &Args) -> Result<(), CliError> {
    let watching = args.watch || args.watch_for.is_some();
    let plan = Plan::read(&args.plan)?;
    let transport = SerialTransport::open(&args.port, args.baud).map_err(|e| match e {
        OpenError::NotFound { .. } => CliError::input(e),
        OpenError::Unavailable { .. } => CliError::failed(e),
    })?;
    let mut session = Session::new(
        transport,
        SessionConfig {
            timeout: Duration::from_millis(args.timeout_ms.max(1)),
            attempts: args.attempts,
        },
    );
    // Human lines: stdout, or stderr when stdout carries the JSON document.
    let json = args.json;
    let say = |line: &str| {
        if json {
            eprintln!("{line}");
        } else {
            println!("{line}");
        }
    };
    let header = *plan.view().header();
    eprintln!(
        "regrasp: pushing plan {:#010x} ({} bytes, {} joints, {} keyframes at {} Hz) to {} at {} baud",
        header.plan_id,
        plan.bytes().len(),
        header.joint_count,
        header.keyframe_count,
        header.tick_hz,
        args.port,
        args.baud
    );
    let bar = progress_bar(u64::from(header.plan_len));
    let mut progress = |sent: u32, _total: u32| {
        if let Some(bar) = &bar {
            bar.set_position(u64::from(sent));
        }
    };
    let result = push(
        &mut session,
        &plan,
        PushOptions {
            start: args.start || watching,
        },
        &mut progress,
    );
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let report = result.map_err(PushError::into_cli)?;
    let s = &report.summary;
    let l = &report.link;
    let line_s = wire_cost(plan.bytes())
        .map(|c| c.micros(args.baud, 0) as f64 / 1e6)
        .unwrap_or(0.0);
    say(&format!(
        "committed plan {:#010x}: {} bytes, {} joints, {} keyframes at {} Hz, {:.2} s; CRC-32 checked by the controller",
        s.plan_id,
        s.plan_len,
        s.joints,
        s.keyframes,
        s.tick_hz,
        f64::from(s.last_tick) / f64::from(s.tick_hz.max(1))
    ));
    say(&format!(
        "upload: {:.2} s ({} requests, {} retries; {} bytes up, {} down; {:.2} s of line time at {} baud without retries)",
        report.upload_time.as_secs_f64(),
        l.frames_sent,
        l.retries,
        l.bytes_sent,
        l.bytes_received,
        line_s,
        args.baud
    ));
    if report.started {
        say(&format!(
            "started: controller {:?} at plan tick {}",
            report.status.state, report.status.plan_tick
        ));
    }
    let mut doc = serde_json::json!({
        "plan_id": format!("{:#010x}", s.plan_id),
        "committed": {
            "plan_len": s.plan_len,
            "joints": s.joints,
            "keyframes": s.keyframes,
            "tick_hz": s.tick_hz,
            "last_tick": s.last_tick,
        },
        "upload": {
            "seconds": report.upload_time.as_secs_f64(),
            "requests": l.frames_sent,
            "retries": l.retries,
            "bytes_up": l.bytes_sent,
            "bytes_down": l.bytes_received,
        },
        "started": report.started,
    });
    let mut exit = 0;
    if watching {
        let monitored = match decode_plan::<f64>(&plan.view(), &[]) {
            Ok(Some(m)) => Some(m.config.policy.name()),
            _ => None,
        };
        match monitored {
            Some(policy) => say(&format!(
                "watch: plan {:#010x} is monitored (policy on divergence: {policy}); Ctrl-C ends the watch, not the run",
                s.plan_id
            )),
            None => say(&format!(
                "watch: plan {:#010x} has no monitor sections: no monitor reports will come; Ctrl-C ends the watch, not the run",
                s.plan_id
            )),
        }
        let options = WatchOptions {
            limit: args.watch_for.map(Duration::from_secs_f64),
            ..WatchOptions::default()
        };
        let stop = Arc::clone(&options.stop);
        // A second handler cannot be installed in one process; the watch then runs without.
        let _ = ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed));
        let tick_hz = s.tick_hz;
        let mut on_event = |e: &WatchEvent| match e {
            WatchEvent::Report(r) => say(&format!("  {}", report_line(r, tick_hz))),
            WatchEvent::Status(st) => say(&status_line(st)),
        };
        let w =
            watch(&mut session, s.plan_id, &options, &mut on_event).map_err(PushError::into_cli)?;
        exit = w.exit_status();
        let divergences = w.reports.iter().filter(|r| r.is_divergence()).count();
        say(&format!(
            "watch ended ({}) after {:.1} s: {} monitor report{} ({} lost), {} divergence{}{}; exit status {}",
            w.end.name(),
            w.watched.as_secs_f64(),
            w.reports.len(),
            if w.reports.len() == 1 { "" } else { "s" },
            w.reports_lost,
            divergences,
            if divergences == 1 { "" } else { "s" },
            if w.stale() { ", a servo went stale" } else { "" },
            exit
        ));
        doc["watch"] = serde_json::json!({
            "monitored": monitored.is_some(),
            "policy": monitored,
            "end": w.end.name(),
            "seconds": w.watched.as_secs_f64(),
            "final_status": status_json(&w.status),
            "reports": w.reports.iter().map(|r| report_json(r, tick_hz)).collect::<Vec<_>>(),
            "reports_lost": w.reports_lost,
            "diverged": w.diverged(),
            "sensor_stale": w.stale(),
        });
    }
    doc["exit_status"] = exit.into();
    if json {
        println!("{doc:#}");
    }
    if exit != 0 {
        // Not an error of the command: the run was watched to its end and the grasp
        // diverged (or a sensor failed). Nothing else to print; flush what was printed.
        let _ = std::io::stdout().flush();
        let _ = std::io::stderr().flush();
        std::process::exit(i32::from(exit));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan_file::example_plan;
    use crate::transport::fault::{FaultRates, FaultyTransport};
    use regrasp_protocol::controller::Controller;
    use regrasp_protocol::frame::{encode_frame, FeedResult, FrameAccumulator};
    use regrasp_protocol::messages::{CtrlMsg, Hello, HelloReply, Request};
    use std::collections::VecDeque;

    /// The protocol's controller logic behind an in-memory byte stream: what the firmware
    /// does with its USART1, minus the hardware (and arming at the plan's first pose, as the
    /// firmware does without servos).
    struct InMemoryController<const N: usize> {
        ctrl: Controller<N>,
        frames: FrameAccumulator,
        out: VecDeque<u8>,
        tick: u32,
        /// Answers hello with this version instead of ours.
        version: Option<u16>,
    }

    impl<const N: usize> InMemoryController<N> {
        fn new() -> Self {
            Self {
                ctrl: Controller::new(),
                frames: FrameAccumulator::new(),
                out: VecDeque::new(),
                tick: 0,
                version: None,
            }
        }
    }

    impl<const N: usize> Transport for InMemoryController<N> {
        fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
            let mut rest = bytes;
            while !rest.is_empty() {
                match self.frames.feed::<Request>(rest) {
                    FeedResult::Consumed => break,
                    FeedResult::Rejected { remaining, .. } => rest = remaining,
                    FeedResult::Success { msg, remaining } => {
                        rest = remaining;
                        let pose = self.ctrl.first_pose().unwrap_or([0; 20]);
                        let joints = self
                            .ctrl
                            .store()
                            .header()
                            .map_or(0, |h| usize::from(h.joint_count));
                        let mut reply = self.ctrl.handle(&msg, self.tick, &pose[..joints]).reply;
                        if let (Some(version), CtrlMsg::Hello(h)) = (self.version, &mut reply) {
                            *h = HelloReply {
                                hello: Hello {
                                    version,
                                    ..Hello::OURS
                                },
                                ..*h
                            };
                        }
                        let mut frame = [0u8; 256];
                        let n = encode_frame(&reply, &mut frame).unwrap();
                        self.out.extend(&frame[..n]);
                        self.tick += 1;
                        let _ = self.ctrl.step(self.tick);
                    }
                }
            }
            Ok(())
        }

        fn receive(&mut self, buf: &mut [u8], _timeout: Duration) -> std::io::Result<usize> {
            let n = buf.len().min(self.out.len());
            for (slot, b) in buf.iter_mut().zip(self.out.drain(..n)) {
                *slot = b;
            }
            Ok(n)
        }
    }

    fn quick() -> SessionConfig {
        SessionConfig {
            timeout: Duration::from_millis(5),
            attempts: 8,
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
            PushOptions { start: true },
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

    #[test]
    fn a_plan_larger_than_the_store_is_refused_before_any_chunk_with_exit_status_2() {
        let plan = example_plan();
        let mut session = Session::new(InMemoryController::<4096>::new(), quick());
        let err = push(&mut session, &plan, PushOptions::default(), &mut |_, _| {}).unwrap_err();
        let cli = err.into_cli();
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
        let cli = push(&mut session, &plan, PushOptions::default(), &mut |_, _| {})
            .unwrap_err()
            .into_cli();
        assert_eq!(cli.exit_code(), 1);
        assert!(
            cli.to_string().contains("protocol version mismatch"),
            "{cli}"
        );
    }

    const PROTOCOL_VERSION_OTHER: u16 = regrasp_protocol::PROTOCOL_VERSION + 1;

    /// A controller that never answers.
    struct Silent;

    impl Transport for Silent {
        fn send(&mut self, _bytes: &[u8]) -> std::io::Result<()> {
            Ok(())
        }
        fn receive(&mut self, _buf: &mut [u8], timeout: Duration) -> std::io::Result<usize> {
            std::thread::sleep(timeout);
            Ok(0)
        }
    }

    #[test]
    fn a_silent_controller_is_reported_after_every_attempt_with_exit_status_1() {
        let mut session = Session::new(
            Silent,
            SessionConfig {
                timeout: Duration::from_millis(1),
                attempts: 3,
            },
        );
        let cli = push(
            &mut session,
            &example_plan(),
            PushOptions::default(),
            &mut |_, _| {},
        )
        .unwrap_err()
        .into_cli();
        assert_eq!(cli.exit_code(), 1);
        assert!(cli.to_string().contains("no answer"), "{cli}");
        assert_eq!(session.stats().frames_sent, 3);
    }

    #[test]
    fn a_port_that_does_not_exist_is_bad_input_with_exit_status_2() {
        let err = match SerialTransport::open("/dev/regrasp-no-such-port", 115_200) {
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
        assert_eq!(too_big.into_cli().exit_code(), 2);
        let mismatch = PushError::Session(SessionError::Upload(UploadError::Handshake(
            regrasp_protocol::messages::HandshakeError::VersionMismatch { ours: 1, theirs: 2 },
        )));
        let cli = mismatch.into_cli();
        assert_eq!(cli.exit_code(), 1);
        assert!(cli.to_string().contains("version mismatch"), "{cli}");
        let silent = PushError::Session(SessionError::Upload(UploadError::NoResponse {
            phase: regrasp_protocol::upload::Phase::Handshake,
            attempts: 8,
        }));
        let cli = silent.into_cli();
        assert_eq!(cli.exit_code(), 1);
        assert!(cli.to_string().contains("no answer"), "{cli}");
        let wrong = PushError::Verification("x".into());
        assert_eq!(wrong.into_cli().exit_code(), 3);
    }

    fn status_of(state: PlayerState, faults: u16, plan_id: u32) -> Status {
        Status {
            state,
            plan_id: Some(plan_id),
            keyframe: 0,
            plan_tick: 0,
            faults: regrasp_protocol::messages::Faults(faults),
            link: Default::default(),
            next_chunk: None,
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
                status_of(PlayerState::Stopped, fault::DIVERGED, 0x77),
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
        assert_eq!(w.exit_status(), EXIT_DIVERGED);
        // Status events only on changes: playing once, then stopped.
        let states: Vec<PlayerState> = events
            .iter()
            .filter_map(|e| match e {
                WatchEvent::Status(s) => Some(s.state),
                _ => None,
            })
            .collect();
        assert_eq!(states, [PlayerState::Playing, PlayerState::Stopped]);
        assert_eq!(
            report_line(&w.reports[3], 100),
            "t=  2.24 s  tick   224  expected t+p i+p m-p  measured t+p i+p m-p  index DIVERGED: \
             transition_missed (since plan tick 218); action held at plan tick 224"
        );
    }

    #[test]
    fn a_watch_that_runs_out_of_time_counts_lost_reports_and_exits_0_when_on_track() {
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
        assert_eq!(w.exit_status(), 0);
    }

    #[test]
    fn a_stale_servo_alone_exits_5_and_a_divergence_seen_only_in_the_status_exits_4() {
        let stale = mreport(1, 40, ReportVerdict::SensorStale { servo: 6, age: 16 });
        let finished = status_of(PlayerState::Finished, fault::SENSOR_STALE, 0x77);
        let mut session = Session::new(
            Scripted::new(vec![(
                vec![mreport(0, 2, ReportVerdict::OnTrack), stale],
                finished,
            )]),
            quick(),
        );
        let w = watch(&mut session, 0x77, &fast_watch(), &mut |_| {}).unwrap();
        assert_eq!(w.end, WatchEnd::RunOver(PlayerState::Finished));
        assert_eq!(w.exit_status(), EXIT_SENSOR_STALE);
        // The divergence's report was lost, its fault bits were not.
        let stopped = status_of(
            PlayerState::Stopped,
            fault::DIVERGED | fault::SENSOR_STALE,
            0x77,
        );
        let mut session = Session::new(Scripted::new(vec![(vec![], stopped)]), quick());
        let w = watch(&mut session, 0x77, &fast_watch(), &mut |_| {}).unwrap();
        assert!(w.reports.is_empty());
        assert_eq!(w.exit_status(), EXIT_DIVERGED);
    }

    #[test]
    fn the_stop_flag_ends_a_watch_as_interrupted() {
        let playing = status_of(PlayerState::Playing, 0, 0x77);
        let mut session = Session::new(Scripted::new(vec![(vec![], playing)]), quick());
        let options = fast_watch();
        options.stop.store(true, Ordering::Relaxed);
        let w = watch(&mut session, 0x77, &options, &mut |_| {}).unwrap();
        assert_eq!(w.end, WatchEnd::Interrupted);
        assert_eq!(w.exit_status(), 0);
    }
}
