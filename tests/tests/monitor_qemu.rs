//! The execution monitor on the emulated controller: the firmware image
//! (`board-qemu`, release) in QEMU with its host link (USART1) on a pty and its servo bus
//! (USART2) connected to the simulated RS30x bus of `regrasp_tests::servo_sim` over TCP (the
//! rig: `regrasp_tests::monitor_rig`). The plan is the default hand (`hands/rs303-20dof`) in
//! its `t+ i+ m-` posture lifting the index off the pen and putting it back, with monitor
//! sections built by `regrasp_host::monitor::attach_monitor`; it is uploaded and started
//! with the host's own session code.
//!
//! - `clean_run_is_on_track_and_corrupted_replies_are_rejected_and_counted`: nothing diverges,
//!   nothing goes stale, although every fifth reply of one servo is corrupted (rejected by the
//!   firmware's reply parser and counted; its reads are retried). Prints the monitor's cost
//!   per step in instructions (`-icount shift=0`) and the peak stack.
//! - `stalled_index_while_attaching_is_diverged_and_held`: the index's servos stop on the way
//!   back to the pen; the monitor reports `transition_missed` within the late window plus
//!   three monitor periods (the confirmation) of the nominal attaching tick, the plan's hold
//!   policy stops the player, the status carries the divergence, and the goals stop changing.
//! - `silent_servo_is_reported_stale_never_as_a_grasp_change`: the index's MCP servo stops
//!   answering as the index starts to lift off; it is reported stale, and no divergence is
//!   reported.
//! - `stalled_index_with_the_retreat_policy_goes_back_to_the_last_good_pose`: the same stall
//!   under the retreat policy: the goals go back along the way they came to the last tick at
//!   which the grasp was as planned, exactly the plan's goals of that tick, and hold there.
//!
//! Time (see the rig's docs): `-icount shift=0`, the servos move by the goal times the
//! firmware sends ([`BusClock::GoalPackets`]), faults are injected at points of the goal
//! sequence, and every assertion is in the firmware's ticks. Fails with a pointer to
//! `scripts/install-deps.sh` when QEMU or the target is missing, unless `REGRASP_SKIP_QEMU=1`
//! is set.

use std::thread;
use std::time::{Duration, Instant};

use regrasp_core::monitor::DivergencePolicy;
use regrasp_host::plan::Plan;
use regrasp_host::transport::push::{push, PushOptions};
use regrasp_host::transport::serial::SerialTransport;
use regrasp_host::transport::session::{Session, SessionConfig};
use regrasp_protocol::messages::{Faults, MonitorFault, PlayerState};
use regrasp_tests::monitor_rig::{
    bus_for, emulate_on, monitored_plan, number_after, servo_id, stall_index_on_its_way_back,
    tools, Emulator,
};
use regrasp_tests::qemu;
use regrasp_tests::servo_sim::{BusClock, GoalTrigger, ServoFault, SimBusServer};

fn session(emu: &Emulator) -> Session<SerialTransport> {
    let port = SerialTransport::open(&emu.pty, 115_200).expect("the pty opens");
    Session::new(
        port,
        SessionConfig {
            // Nothing is lost on this link: a longer wait only matters on a loaded host,
            // where the emulator may take a while to answer.
            timeout: Duration::from_millis(500),
            attempts: 8,
            ..SessionConfig::default()
        },
    )
}

/// Runs the plan: upload, arm (the servos' present pose is read from the simulation), start.
fn run(emu: &Emulator, plan: &Plan) -> Session<SerialTransport> {
    let mut s = session(emu);
    push(
        &mut s,
        plan,
        PushOptions {
            start: true,
            ..PushOptions::default()
        },
        &mut |_, _| {},
    )
    .unwrap_or_else(|e| panic!("push: {e}\n{}", emu.log()));
    s
}

/// Waits until the bus has seen `n` more goal packets (`n` goal periods of the firmware's
/// clock), failing after a generous wall-clock limit.
fn wait_goal_packets(bus: &SimBusServer, n: u32, emu: &Emulator) {
    let from = bus.with(|b| b.stats().goal_packets);
    let end = Instant::now() + qemu::EVENT_WAIT_LIMIT;
    while bus.with(|b| b.stats().goal_packets) < from + n {
        assert!(
            Instant::now() < end,
            "no {n} goal packets came:\n{}",
            emu.log()
        );
        thread::sleep(Duration::from_millis(5));
    }
}

fn all_goals(bus: &SimBusServer) -> Vec<f64> {
    bus.with(|b| (1..=20).map(|id| b.servo(id).unwrap().goal).collect())
}

#[test]
fn clean_run_is_on_track_and_corrupted_replies_are_rejected_and_counted() {
    let Some((images, qemu_bin)) = tools() else {
        return;
    };
    let (hand, plan, _) = monitored_plan(DivergencePolicy::Hold);
    let bus = bus_for(&plan, BusClock::GoalPackets);
    let pip = servo_id(&hand, "index_pip");
    bus.with(|b| b.set_fault(pip, ServoFault::CorruptEvery(5)));
    let emu = emulate_on(&images, &qemu_bin, &bus);
    let mut s = run(&emu, &plan);
    assert!(
        emu.wait_for("stack: peak", qemu::EVENT_WAIT_LIMIT),
        "the plan did not finish:\n{}",
        emu.log()
    );
    let log = emu.log();
    assert!(log.contains("run ended finished"), "{log}");
    assert!(!log.contains("DIVERGED"), "{log}");
    assert!(!log.contains("stale"), "{log}");
    assert!(log.contains("steps, 0 divergences"), "{log}");
    // Both transitions were seen (within their windows).
    assert!(log.contains("monitor: index reached i+s"), "{log}");
    assert!(log.contains("monitor: index reached i+p"), "{log}");
    let status = s.status().unwrap();
    assert_eq!(status.faults.0 & Faults::MONITOR, 0, "{status:?}");
    let corrupted = bus.with(|b| b.stats().corrupted);
    let summary = log
        .lines()
        .find(|l| l.contains(" steps, ") && l.contains("monitor: "))
        .unwrap_or_else(|| panic!("no monitor summary:\n{log}"))
        .to_string();
    let rejected = number_after(&summary, "bus: ").unwrap_or(0);
    assert!(corrupted > 0, "no reply was corrupted");
    assert_eq!(
        rejected,
        u64::from(corrupted),
        "every corrupted reply is rejected and counted:\n{log}"
    );
    let steps = number_after(&summary, "monitor: ").unwrap_or(0);
    let reads = number_after(&summary, "reads ").unwrap_or(0);
    let mean = number_after(&log, "monitor work: mean ").unwrap_or(0);
    let max = number_after(&log, "monitor work: mean ")
        .and_then(|_| number_after(log.split("monitor work: mean ").nth(1)?, " max "))
        .unwrap_or(0);
    let stack = number_after(&log, "stack: peak ").unwrap_or(0);
    eprintln!(
        "monitor qemu clean: {steps} monitor steps, {reads} reads ({} per second of the run), \
         {corrupted} corrupted replies rejected; monitor step mean {mean} max {max} instructions \
         (-icount shift=0); peak stack {stack} bytes",
        reads as f64 / 2.8
    );
}

#[test]
fn stalled_index_while_attaching_is_diverged_and_held() {
    let Some((images, qemu_bin)) = tools() else {
        return;
    };
    let (hand, plan, expected) = monitored_plan(DivergencePolicy::Hold);
    let bus = bus_for(&plan, BusClock::GoalPackets);
    stall_index_on_its_way_back(&hand, &bus);
    let emu = emulate_on(&images, &qemu_bin, &bus);
    let mut s = run(&emu, &plan);
    assert!(
        emu.wait_for("monitor: holding", qemu::EVENT_WAIT_LIMIT),
        "no divergence was acted on:\n{}",
        emu.log()
    );
    assert!(bus.with(|b| b.triggered_at()).is_some(), "never stalled");
    let log = emu.log();
    let line = log
        .lines()
        .find(|l| l.contains("DIVERGED"))
        .expect("a divergence line")
        .to_string();
    assert!(line.contains("index transition_missed"), "{line}");
    assert!(
        line.contains("expected t+p i+p m-p, measured t+p i+s m-p"),
        "{line}"
    );
    assert!(line.contains("policy hold"), "{line}");
    let tick = number_after(&line, "DIVERGED at plan tick ").unwrap();
    let nominal = u64::from(expected[2].tick);
    let late = u64::from(expected[2].late);
    // Stated latency: the late window plus `confirm` (3) evaluations at the period (2 ticks);
    // one more period of slack for a read in flight.
    assert!(
        tick > nominal + late && tick <= nominal + late + 4 * 2,
        "diverged at plan tick {tick}; nominal attaching at {nominal}, window {late}"
    );
    let status = s.status().unwrap();
    assert_eq!(status.state, PlayerState::Stopped, "{status:?}");
    match status.faults.monitor() {
        MonitorFault::Diverged {
            finger,
            expected,
            measured,
            ..
        } => {
            assert_eq!(finger, regrasp_core::taxonomy::Finger::Index);
            assert!(expected.is_peak() && !measured.is_peak());
        }
        other => panic!("status faults {:#06x}: {other:?}", status.faults.0),
    }
    // Held: the goals do not change over 15 more goal packets (30 ticks).
    let before = all_goals(&bus);
    wait_goal_packets(&bus, 15, &emu);
    assert_eq!(before, all_goals(&bus), "the hand did not hold");
    eprintln!(
        "monitor qemu stall: nominal attaching at plan tick {nominal}, window +{late}; diverged at {tick} ({} ticks after the nominal tick); player {:?}",
        tick - nominal,
        status.state
    );
}

#[test]
fn silent_servo_is_reported_stale_never_as_a_grasp_change() {
    let Some((images, qemu_bin)) = tools() else {
        return;
    };
    let (hand, plan, _) = monitored_plan(DivergencePolicy::Hold);
    let bus = bus_for(&plan, BusClock::GoalPackets);
    let mcp = servo_id(&hand, "index_mcp_flex");
    // Silent as the index starts to lift off (its MCP goal 1 unit below the start pose).
    let start = bus.with(|b| b.servo(mcp).unwrap().goal);
    bus.with(|b| {
        b.set_trigger(GoalTrigger::goes_down_to(
            mcp,
            start - 1.0,
            vec![(mcp, ServoFault::Silent)],
        ))
    });
    let emu = emulate_on(&images, &qemu_bin, &bus);
    let mut s = run(&emu, &plan);
    assert!(
        emu.wait_for("stack: peak", qemu::EVENT_WAIT_LIMIT),
        "the plan did not finish (a silent servo must not stop it):\n{}",
        emu.log()
    );
    assert!(bus.with(|b| b.triggered_at()).is_some(), "never silenced");
    let log = emu.log();
    assert!(log.contains("run ended finished"), "{log}");
    assert!(!log.contains("DIVERGED"), "{log}");
    let line = log
        .lines()
        .find(|l| l.contains("stale: no reading"))
        .unwrap_or_else(|| panic!("no stale report:\n{log}"))
        .to_string();
    assert!(line.contains(&format!("servo {mcp} (index")), "{line}");
    let status = s.status().unwrap();
    assert_eq!(status.faults.0 & Faults::DIVERGED, 0);
    match status.faults.monitor() {
        MonitorFault::Stale { plan_joint } => {
            let j = plan
                .view()
                .header()
                .joints()
                .iter()
                .position(|j| j.servo_id == mcp)
                .unwrap();
            assert_eq!(usize::from(plan_joint), j);
        }
        other => panic!("status faults {:#06x}: {other:?}", status.faults.0),
    }
    eprintln!("monitor qemu silent servo: {line}");
}

#[test]
fn stalled_index_with_the_retreat_policy_goes_back_to_the_last_good_pose() {
    let Some((images, qemu_bin)) = tools() else {
        return;
    };
    let (hand, plan, _) = monitored_plan(DivergencePolicy::Retreat);
    let bus = bus_for(&plan, BusClock::GoalPackets);
    stall_index_on_its_way_back(&hand, &bus);
    let emu = emulate_on(&images, &qemu_bin, &bus);
    let mut s = run(&emu, &plan);
    assert!(
        emu.wait_for("monitor: retreat done", qemu::EVENT_WAIT_LIMIT),
        "no retreat:\n{}",
        emu.log()
    );
    let log = emu.log();
    let target = number_after(&log, "monitor: retreating to plan tick ").unwrap();
    let done = number_after(&log, "monitor: retreat done at plan tick ").unwrap();
    // Back to the last monitored tick at which the grasp was exactly as planned: just before
    // the nominal attaching tick (until then the index was apart and expected apart).
    assert!(
        done >= target && done <= target + 1,
        "target {target}, done at {done}"
    );
    // Let the goals of the retreat's end reach the bus.
    wait_goal_packets(&bus, 2, &emu);
    // The servos were sent the plan's own goals of that tick (the host's playback).
    let commanded = regrasp_host::plan::play::playback(&plan.view(), 0).unwrap();
    let at = commanded
        .iter()
        .find(|c| u64::from(c.plan_tick) == done)
        .expect("the retreat's tick in the playback");
    let ids: Vec<u8> = plan
        .view()
        .header()
        .joints()
        .iter()
        .map(|j| j.servo_id)
        .collect();
    for (id, &goal) in ids.iter().zip(&at.goals) {
        let sent = bus.with(|b| b.servo(*id).unwrap().goal);
        assert_eq!(sent, f64::from(goal), "servo {id}");
    }
    let status = s.status().unwrap();
    assert_eq!(status.state, PlayerState::Stopped);
    assert_ne!(status.faults.0 & Faults::DIVERGED, 0);
    eprintln!("monitor qemu retreat: back to plan tick {done} (target {target}), holding");
}
