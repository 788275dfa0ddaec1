//! How `regrasp push` renders what it learns: the monitor's reports and the status under
//! `--watch`, the link test's table under `--link-test`; lines for a person, JSON objects for
//! a program.

use crate::transport::link_test::LinkTest;
use regrasp_core::monitor::DivergenceKind;
use regrasp_core::taxonomy::Finger;
use regrasp_protocol::messages::{
    MonitorFault, MonitorReport, PolicyAction, ReportVerdict, Status,
};

/// The link test as lines: one per probed length, then the fit and the choice.
pub fn link_test_lines(t: &LinkTest) -> Vec<String> {
    let mut lines = vec![
        "link test: chunk bytes  frame bytes  intact  nak  damaged answer  silent  median round trip"
            .to_string(),
    ];
    for s in &t.sizes {
        lines.push(format!(
            "link test: {:11}  {:11}  {:3}/{:<3} {:4}  {:14}  {:6}  {}",
            s.chunk_len,
            s.frame_len,
            s.answered,
            s.probes,
            s.naks,
            s.damaged_answers,
            s.silent,
            s.median_round_trip.map_or("-".to_string(), |d| format!(
                "{:.1} ms",
                d.as_secs_f64() * 1e3
            ))
        ));
    }
    lines.push(format!(
        "link test: {:.2} % of bytes damaged (fitted); the upload starts with {}-byte chunks ({:.1} s)",
        t.byte_error_rate * 100.0,
        t.usable_chunk_len,
        t.elapsed.as_secs_f64()
    ));
    if t.byte_error_rate > 0.005 {
        lines.push(
            "link test: the link is damaging frames: check the cable, its ground and its distance from the servo power (or lower the baud rate)"
                .to_string(),
        );
    }
    lines
}

/// The link test as JSON.
pub fn link_test_json(t: &LinkTest) -> serde_json::Value {
    serde_json::json!({
        "byte_error_rate": t.byte_error_rate,
        "usable_chunk_len": t.usable_chunk_len,
        "seconds": t.elapsed.as_secs_f64(),
        "sizes": t.sizes.iter().map(|s| serde_json::json!({
            "chunk_len": s.chunk_len,
            "frame_len": s.frame_len,
            "probes": s.probes,
            "intact": s.answered,
            "naks": s.naks,
            "damaged_answers": s.damaged_answers,
            "silent": s.silent,
            "median_round_trip_ms": s.median_round_trip.map(|d| d.as_secs_f64() * 1e3),
        })).collect::<Vec<_>>(),
    })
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
    let monitor = match st.faults.monitor() {
        MonitorFault::Quiet => String::new(),
        MonitorFault::Diverged {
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
        MonitorFault::Stale { plan_joint } => {
            format!("; monitor: servo of plan joint {plan_joint} stale")
        }
    };
    format!(
        "status: {} at plan tick {}, faults {:#06x}{monitor}",
        st.state.name(),
        st.plan_tick,
        st.faults.0
    )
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

pub fn status_json(st: &Status) -> serde_json::Value {
    serde_json::json!({
        "state": st.state.name(),
        "plan_tick": st.plan_tick,
        "faults": st.faults.0,
    })
}
