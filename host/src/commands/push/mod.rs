//! `regrasp push [PLAN] --port PORT [--baud B] [--link-test] [--start] [--watch]`: uploads a
//! plan to the servo controller over a serial port, verifies that the controller committed
//! exactly this plan, and optionally measures the link first, arms, starts and watches it. The steps are [`crate::transport::push`] and
//! [`crate::transport::watch`]; this command opens the port, renders what they report (text
//! or JSON) and maps their errors to exit statuses.
//!
//! Exit statuses: a failed step maps to 1, 2 or 3 ([`push_error`]); a watch that ends
//! normally maps what it saw to 0, 4 (divergence) or 5 (stale servo), through main's exit
//! mapping like every other status ([`CliError::Diverged`], [`CliError::SensorStale`]).

use crate::error::CliError;
use crate::plan::Plan;
use crate::transport::link_test::{link_test, PROBE_LENS};
use crate::transport::push::{push, PushError, PushOptions};
use crate::transport::serial::{OpenError, SerialTransport};
use crate::transport::session::{Session, SessionConfig, SessionError};
use crate::transport::watch::{watch, WatchEvent, WatchOptions, WatchOutcome};
use regrasp_protocol::upload::{wire_cost, UploadError};
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

mod render;
use render::status_json;
pub use render::{report_json, report_line, status_line};

/// The long help of `regrasp push` (also set on its subcommand in `main.rs`).
pub const LONG_ABOUT: &str = "\
Uploads a plan to the servo controller over a serial port, checks that the controller \
committed exactly that plan, and with --start arms and starts it.

The controller must run the regrasp-mcu firmware built from the same sources as this \
regrasp (the handshake compares protocol version and message schema and refuses a \
mismatch). Its host link is USART1 (PA9 TX, PA10 RX on the real board, 8N1, 115200 baud \
by default); under QEMU it is the first -serial (e.g. -serial pty, then give the \
/dev/pts/N that QEMU prints).

The upload is all-or-nothing: the plan goes in chunks, each acknowledged with the bytes \
the controller holds (the next chunk starts there) and resent when lost; the controller \
commits it only when its length and CRC-32 match and every keyframe decodes, and a failed \
upload leaves no plan at all. A plan already on the \
controller is replaced (refused while one is playing: stop it first).

On a noisy cable: a damaged frame is resent at once (the controller says when one of ours \
arrived damaged), the wait before a resend follows the measured round trip, and chunks \
shrink (down to 8 bytes) while frames get damaged and grow back (up to 200) when they do \
not. Push gives up when the controller sends nothing at all for --attempts x --timeout-ms \
(\"no answer\": power, port, baud rate, firmware) or when the upload takes longer than \
--budget on a link that keeps damaging frames (\"the link is damaging frames\", with the \
counts each way: the cable). Pushing the same plan again resumes an upload that was cut \
off. --link-test measures the link before the upload: probes of 8 to 200 bytes, each sent \
once, how many came back intact, the fitted fraction of bytes damaged, and the chunk \
length the upload then starts with; without PLAN only the test runs.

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
Limits, checked before the port is opened: the plan file as for `regrasp simulate` (at most
20 joints and 65535 keyframes, 1 to 1000 Hz, an hour long); PORT a serial device (not a
regular file, a directory or /dev/null). The controller's plan store (64 KiB on the shipped
firmware, reported in its hello) is checked after the hello, before any plan byte is sent.

Exit status:
  0  plan committed (and started, with --start)
  1  the link or the controller failed: port busy or not permitted; no answer (controller
     off, wrong port or baud rate, other firmware); the link damaging frames until
     --budget ran out (cable); protocol version or schema mismatch;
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
    /// or a JSON trajectory. Not needed with --link-test alone.
    #[arg(required_unless_present = "link_test")]
    pub plan: Option<PathBuf>,
    /// Serial port of the controller's host link, e.g. /dev/ttyUSB0, /dev/ttyACM0, or the
    /// /dev/pts/N of QEMU's `-serial pty`.
    #[arg(long, value_name = "PORT")]
    pub port: String,
    /// Baud rate of the host link (the firmware's is 115200; 300 to 12000000).
    #[arg(long, default_value_t = regrasp_protocol::rates::HOST_BAUD, value_name = "B",
          value_parser = clap::value_parser!(u32).range(300..=12_000_000))]
    pub baud: u32,
    /// After the upload, arm (torque on at the servos' present pose) and start playback.
    #[arg(long, requires = "plan")]
    pub start: bool,
    /// Wait at most this long (milliseconds, 1 to 60000) for an answer before sending the
    /// request again; once answers have been timed the wait follows the round trip below it.
    #[arg(long, default_value_t = 500, value_name = "T",
          value_parser = clap::value_parser!(u64).range(1..=60_000))]
    pub timeout_ms: u64,
    /// Give up on a controller that sends nothing at all for this many timeouts (4 s with
    /// the defaults).
    #[arg(long, default_value_t = 8, value_name = "N", value_parser = clap::value_parser!(u8).range(1..))]
    pub attempts: u8,
    /// The longest the upload (or one command) may take on a link that keeps damaging
    /// frames, seconds.
    #[arg(long, default_value_t = 120.0, value_name = "SECONDS", value_parser = parse_seconds)]
    pub budget: f64,
    /// Measure the link first (probes of 8 to 200 bytes, the fraction of bytes damaged, the
    /// chunk length to start the upload with); without PLAN only the test runs.
    #[arg(long)]
    pub link_test: bool,
    /// After the start (implies --start), print the execution monitor's reports and the
    /// status until the run ends, Ctrl-C, or --watch-for (exit status 4 on a divergence).
    #[arg(long, requires = "plan")]
    pub watch: bool,
    /// Stop watching after this many seconds (implies --watch).
    #[arg(long, value_name = "SECONDS", value_parser = parse_seconds, requires = "plan")]
    pub watch_for: Option<f64>,
    /// Print one JSON document to stdout (with --watch: every report), human lines to stderr.
    #[arg(long)]
    pub json: bool,
}

/// Probes of each length in `--link-test`.
const LINK_TEST_PROBES: u32 = 20;

/// Longest `--watch-for` and `--budget`: a day.
const MAX_WATCH_SECONDS: f64 = 86_400.0;

fn parse_seconds(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= MAX_WATCH_SECONDS => Ok(v),
        _ => Err(format!(
            "{text:?} is not a number of seconds from 0 to {MAX_WATCH_SECONDS}"
        )),
    }
}

/// Refuses, before anything is opened, a port that cannot be a serial port: a regular file,
/// a directory; and turns the system's word for a device that is not a terminal ("Not a
/// typewriter", ENOTTY: e.g. `/dev/null`) into one that says so.
pub(crate) fn check_port(port: &str) -> Result<(), CliError> {
    use std::os::unix::fs::FileTypeExt;
    let Ok(meta) = std::fs::metadata(port) else {
        // Missing: the transport says so and lists the ports it sees.
        return Ok(());
    };
    let kind = meta.file_type();
    if !kind.is_char_device() {
        let what = if kind.is_dir() {
            "a directory"
        } else if kind.is_file() {
            "a regular file"
        } else {
            "not a device"
        };
        return Err(CliError::input(format!(
            "--port {port}: {what}, not a serial port (give the controller's port, e.g. /dev/ttyUSB0, /dev/ttyACM0 or QEMU's /dev/pts/N)"
        )));
    }
    Ok(())
}

/// The `regrasp` error of a serial port that would not open, in words (no ENOTTY jargon).
pub(crate) fn open_error(port: &str, e: OpenError) -> CliError {
    match e {
        OpenError::NotFound { .. } => CliError::input(e),
        OpenError::Unavailable { ref reason, .. }
            if reason.contains("typewriter") || reason.contains("Inappropriate ioctl") =>
        {
            CliError::input(format!(
                "--port {port}: this device is not a serial port (not a terminal device): give the controller's port, e.g. /dev/ttyUSB0"
            ))
        }
        OpenError::Unavailable { .. } => CliError::failed(e),
    }
}

/// The `regrasp` error (and exit status) of a failed push step.
pub fn push_error(e: PushError) -> CliError {
    {
        match e {
            PushError::Verification(msg) => CliError::Verification(msg),
            PushError::Session(SessionError::Upload(
                e @ (UploadError::DoesNotFit { .. }
                | UploadError::TooManyJoints { .. }
                | UploadError::InvalidPlan(_)),
            )) => CliError::input(e),
            PushError::Session(SessionError::Upload(UploadError::Handshake(h))) => {
                CliError::failed(SessionError::Handshake(h))
            }
            PushError::Session(e) => CliError::failed(e),
        }
    }
}

/// The exit status of a watch that ended normally and saw `outcome`.
fn watch_status(outcome: WatchOutcome) -> u8 {
    match outcome {
        WatchOutcome::Quiet => 0,
        WatchOutcome::Diverged => CliError::Diverged(String::new()).exit_code(),
        WatchOutcome::SensorStale => CliError::SensorStale(String::new()).exit_code(),
    }
}

/// Runs `regrasp push`.
pub fn run(args: &Args) -> Result<(), CliError> {
    if args.json {
        crate::output::hide_progress();
    }
    let watching = args.watch || args.watch_for.is_some();
    let plan = args.plan.as_deref().map(Plan::read).transpose()?;
    check_port(&args.port)?;
    let transport =
        SerialTransport::open(&args.port, args.baud).map_err(|e| open_error(&args.port, e))?;
    let mut session = Session::new(
        transport,
        SessionConfig {
            timeout: Duration::from_millis(args.timeout_ms.max(1)),
            attempts: args.attempts,
            budget: Duration::from_secs_f64(args.budget),
        },
    );
    // Human lines: stdout, or stderr when stdout carries the JSON document.
    let json = args.json;
    let say = |line: &str| {
        if json {
            crate::output::note(line);
        } else {
            // A watch goes on when its reader has gone; a failed line is not worth stopping
            // the watch for either (the controller plays on regardless).
            let _ = crate::output::println(line);
        }
    };
    let mut link_test_doc = None;
    let mut chunk_len = None;
    if args.link_test {
        crate::output::note(&format!(
            "regrasp: testing the link to {} at {} baud: {} probes of each of {} lengths",
            args.port,
            args.baud,
            LINK_TEST_PROBES,
            PROBE_LENS.len()
        ));
        let test = link_test(&mut session, LINK_TEST_PROBES)
            .map_err(|e| push_error(PushError::Session(e)))?;
        for line in render::link_test_lines(&test) {
            say(&line);
        }
        link_test_doc = Some(render::link_test_json(&test));
        chunk_len = Some(test.usable_chunk_len);
    }
    let Some(plan) = plan else {
        if json {
            let doc = serde_json::json!({ "link_test": link_test_doc });
            crate::output::println(&format!("{doc:#}"))?;
        }
        return Ok(());
    };
    let header = *plan.view().header();
    crate::output::note(&format!(
        "regrasp: pushing plan {:#010x} ({} bytes, {} joints, {} keyframes at {} Hz) to {} at {} baud",
        header.plan_id,
        plan.bytes().len(),
        header.joint_count,
        header.keyframe_count,
        header.tick_hz,
        args.port,
        args.baud
    ));
    let mut bar = crate::progress::Progress::new(
        u64::from(header.plan_len),
        "uploading [{bar:40}] {bytes}/{total_bytes} {bytes_per_sec} eta {eta}",
    );
    let mut progress = |sent: u32, _total: u32| bar.set(u64::from(sent));
    let result = push(
        &mut session,
        &plan,
        PushOptions {
            start: args.start || watching,
            chunk_len,
        },
        &mut progress,
    );
    bar.finish();
    let report = result.map_err(push_error)?;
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
    if l.damage_seen() {
        say(&format!(
            "link: {} resends ({} after a nak, {} after a timeout); {}",
            l.retries,
            l.naks,
            l.timeouts,
            l.damage_summary()
        ));
    }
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
            "naks": l.naks,
            "timeouts": l.timeouts,
            "bytes_up": l.bytes_sent,
            "bytes_down": l.bytes_received,
            "frames_from_controller": {
                "accepted": l.frames.frames_ok,
                "rejected": l.frames.rejected(),
            },
            "frames_to_controller_rejected": l.controller_counts.map(|(rejected, _)| rejected),
        },
        "started": report.started,
    });
    if let Some(test) = link_test_doc {
        doc["link_test"] = test;
    }
    let mut outcome = WatchOutcome::Quiet;
    if watching {
        let monitored = match plan.view().monitor::<f64>(&[]) {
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
        let w = watch(&mut session, s.plan_id, &options, &mut on_event).map_err(push_error)?;
        outcome = w.outcome();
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
            watch_status(outcome)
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
    doc["exit_status"] = watch_status(outcome).into();
    if json {
        crate::output::println(&format!("{doc:#}"))?;
    }
    // The watch itself succeeded; what it saw is the exit status.
    match outcome {
        WatchOutcome::Quiet => Ok(()),
        WatchOutcome::Diverged => Err(CliError::Diverged(format!(
            "the execution monitor reported a grasp divergence of plan {:#010x}",
            s.plan_id
        ))),
        WatchOutcome::SensorStale => Err(CliError::SensorStale(format!(
            "a monitored servo of plan {:#010x} stopped answering",
            s.plan_id
        ))),
    }
}

#[cfg(test)]
mod tests;
