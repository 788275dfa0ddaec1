//! End to end: the firmware image (`board-qemu`, release) runs in QEMU with its host link
//! (USART1) on a pty and its servo bus (USART2) captured to a file; the host uploads and
//! starts a plan through the pty with the serialport crate; the captured bus is decoded and
//! compared with the host's own simulation of the same plan (the core's playback), tick for
//! tick.
//!
//! The rig and the tick-for-tick comparison with the simulation (and why emulated time is not
//! compared) are [`regrasp_tests::e2e`].
//!
//! Tests:
//! - `pushed_plan_plays_on_the_emulated_controller_exactly_as_the_host_simulates_it` runs the
//!   real `regrasp push --start` binary, under `-icount shift=0` so the firmware's
//!   instructions per tick are counted; it prints the figures (upload time, instructions per
//!   tick, image sizes).
//! - `an_upload_cut_off_by_a_damaged_link_leaves_no_plan_and_the_next_push_resumes_it`
//!   commits a plan, then injects heavy faults in-process from the middle of a second upload
//!   on (each byte, both directions: dropped, duplicated, one bit flipped): the upload must
//!   fail naming the damaged link and leave no plan (nothing can be armed or played); the
//!   same plan pushed again over a clean link resumes at the bytes the controller holds.
//!   (Uploads through moderate damage, with the real `regrasp push` binary and the plan
//!   played and compared, are `link_noise`.)
//! - `estop_during_playback_sends_no_goal_after_the_tick_it_arrived_in` measures the e-stop
//!   latency in ticks on the real firmware.
//!
//! Fails with a pointer to `scripts/install-deps.sh` when QEMU or the target is missing,
//! unless `REGRASP_SKIP_QEMU=1` is set.

use std::process::Command;
use std::thread;
use std::time::{Duration, Instant};

use regrasp_host::plan::Plan;
use regrasp_host::transport::fault::{FaultRates, FaultyTransport};
use regrasp_host::transport::push::{push, PushError, PushOptions};
use regrasp_host::transport::serial::SerialTransport;
use regrasp_host::transport::session::{Session, SessionConfig, SessionError};
use regrasp_protocol::messages::{Faults, HostMsg, PlayerState, Refusal};
use regrasp_tests::binary::regrasp_binary;
use regrasp_tests::e2e::{
    align_with_simulation, assert_run_matches_simulation, assert_skips_are_supersessions,
    number_after, superseded_in_run, ExampleRun,
};
use regrasp_tests::emulator::Emulator;
use regrasp_tests::qemu;
use regrasp_tests::servo_bus::{decode, hex, walk_per_manual, BusCommand};

/// Heavy faults: 30 % of bytes damaged: even the shortest chunk's frame (8 plan bytes, some
/// 20 bytes on the wire) and its answer survive with probability ~2e-5.
const HEAVY_FAULT_RATE: f64 = 0.1;

/// How long the heavily damaged upload may go on before the host gives up on the link.
const HEAVY_BUDGET: Duration = Duration::from_secs(4);

/// The e-stop test stops the plan once its player has passed this tick (1 s into the plan,
/// 0.5 s into its motion).
const ESTOP_AFTER_TICK: u32 = 100;

/// Every byte on the bus belongs to a packet a servo reading the manual accepts (see
/// [`walk_per_manual`]); returns the first long packet of goals, for the figures.
fn assert_bus_follows_the_manual(bytes: &[u8]) -> Vec<u8> {
    let packets = walk_per_manual(bytes, false).unwrap_or_else(|e| {
        panic!("a servo following the manual would reject the firmware's bus traffic: {e}")
    });
    let long = packets.iter().filter(|p| p.long).count();
    assert!(long > 0, "no long packet on the bus");
    let first_goals = packets
        .iter()
        .map(|p| &bytes[p.start..p.start + p.len])
        .find(|b| b[2] == 0 && b[4] == 0x1E)
        .expect("a long packet of goals");
    eprintln!(
        "e2e: {} packets on the bus ({long} long), every one accepted by the manual's layout",
        packets.len()
    );
    first_goals.to_vec()
}

/// Every goal sent lies within its joint's limits in the plan, and so within the servo's
/// +-150 degrees.
fn assert_goals_within_range(goals: &[Option<Vec<i16>>], plan: &Plan) {
    let view = plan.view();
    let header = view.header();
    for (k, g) in goals.iter().flatten().enumerate() {
        for (joint, (&goal, spec)) in g.iter().zip(header.joints()).enumerate() {
            let l = spec.limits;
            assert!(
                (-1500..=1500).contains(&goal) && goal >= l.min && goal <= l.max,
                "goal packet {k}: joint {joint} (servo {}) sent to {goal}, outside [{}, {}] or +-1500",
                spec.servo_id,
                l.min,
                l.max
            );
        }
    }
}

/// Checks the torque order: torque off is the first packet; every goal stream starts with
/// a goal packet before its torque on, so no servo turns on toward a stale goal.
fn assert_torque_order(commands: &[BusCommand]) {
    assert!(
        commands
            .first()
            .is_some_and(BusCommand::is_broadcast_torque_off),
        "the first packet on the bus is not torque off: {:?}",
        commands.first()
    );
    let mut goals_since_off = 0;
    for (k, c) in commands.iter().enumerate() {
        match c {
            BusCommand::Torque { mode: 0, .. } | BusCommand::TorqueLong { mode: 0, .. } => {
                goals_since_off = 0;
            }
            BusCommand::TorqueLong { mode: 1, .. } => {
                assert!(
                    goals_since_off > 0,
                    "packet {k}: torque on before any goal was sent"
                );
            }
            BusCommand::Goals { time_10ms, .. } => {
                assert_eq!(*time_10ms, 1, "packet {k}: goal time is one 10 ms tick");
                goals_since_off += 1;
            }
            _ => {}
        }
    }
}

#[test]
fn pushed_plan_plays_on_the_emulated_controller_exactly_as_the_host_simulates_it() {
    let regrasp = regrasp_binary();
    let Some(ExampleRun {
        scratch,
        images,
        plan,
        sim,
        ids,
        rig: emu,
    }) = ExampleRun::start("push", true)
    else {
        return;
    };
    let plan_path = scratch.path("example.plan");
    plan.write(&plan_path).unwrap();
    let out = Command::new(&regrasp)
        .arg("push")
        .arg(&plan_path)
        .args(["--port", &emu.pty, "--start"])
        .output()
        .expect("regrasp runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "regrasp push failed ({:?}):\n{stdout}\n{}\nfirmware:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr),
        emu.log()
    );
    assert!(
        stdout.contains("committed plan 0x5eed0001: 21201 bytes"),
        "{stdout}"
    );
    assert!(stdout.contains("started:"), "{stdout}");

    let finished = emu.wait_for("run ended finished", qemu::EVENT_WAIT_LIMIT);
    let log = emu.log();
    assert!(finished, "the plan did not finish:\n{log}");
    assert!(
        !log.contains("overrun"),
        "the firmware skipped ticks:\n{log}"
    );

    let captured = emu.settled_bus_bytes(&ids, &sim);
    let bus = decode(&captured);
    assert_eq!(
        bus.rejected, 0,
        "the firmware sent packets that do not decode"
    );
    let first_goals = assert_bus_follows_the_manual(&captured);
    assert_torque_order(&bus.commands);
    let goals = bus.goal_vectors(&ids);
    assert_goals_within_range(&goals, &plan);
    let superseded = superseded_in_run(&log, "finished");
    let matched = assert_run_matches_simulation(&goals, &sim, superseded);
    let reads = bus
        .commands
        .iter()
        .filter(|c| {
            matches!(
                c,
                BusCommand::Read {
                    address: 0x2A,
                    len: 2,
                    ..
                }
            )
        })
        .count();
    assert!(
        reads >= 1,
        "arming did not ask the servos for their present position"
    );

    // Figures for the closing note.
    let upload_s = number_after(&stdout, "upload: ").unwrap_or(f64::NAN);
    let line_s = number_after(&stdout, " down; ").unwrap_or(f64::NAN);
    let mean = number_after(&log, "tick work: mean ").unwrap_or(f64::NAN);
    let max = number_after(&log, " max ").unwrap_or(f64::NAN);
    let step_mean = number_after(&log, "(step alone: mean ").unwrap_or(f64::NAN);
    let step_max = log
        .split("(step alone: mean ")
        .nth(1)
        .and_then(|rest| number_after(rest, " max "))
        .unwrap_or(f64::NAN);
    let stack = number_after(&log, "stack: peak ").unwrap_or(f64::NAN);
    eprintln!("e2e: {matched} simulated ticks matched goal packet for goal packet ({} goal packets on the bus; {superseded} superseded)", goals.len());
    eprintln!(
        "e2e: first long packet of goals ({} bytes): {}",
        first_goals.len(),
        hex(&first_goals)
    );
    eprintln!("e2e: upload {upload_s:.2} s through QEMU's pty (no baud limit); {line_s:.2} s of line time at 115200 baud");
    eprintln!("e2e: tick work under -icount shift=0: mean {mean} max {max} instructions per tick (controller step alone: mean {step_mean} max {step_max}); peak stack {stack} bytes");
    for (name, board) in [("regrasp-mcu (board-qemu)", images.elf("regrasp-mcu"))] {
        if let Some(size) = qemu::image_size(&board) {
            eprintln!(
                "e2e: {name}: flash {} B (text {} + data {}), static RAM {} B (bss {}, of which the plan store is 65,536 B)",
                size.flash(),
                size.text,
                size.data,
                size.static_ram(),
                size.bss
            );
        }
    }
}

/// A session through a fault injector whose faults start after `clean.0` bytes sent and
/// `clean.1` bytes received.
fn open_session(
    emu: &Emulator,
    rates: FaultRates,
    seed: u64,
    attempts: u8,
    clean: (u64, u64),
    budget: Duration,
) -> Session<FaultyTransport<SerialTransport>> {
    let port = SerialTransport::open(&emu.pty, 115_200).expect("the pty opens");
    Session::new(
        FaultyTransport::new(port, rates, seed).with_clean_prefix(clean.0, clean.1),
        SessionConfig {
            // The emulated controller answers within milliseconds; a late answer only costs
            // a retry, which the protocol makes harmless.
            timeout: Duration::from_millis(150),
            attempts,
            budget,
        },
    )
}

#[test]
fn an_upload_cut_off_by_a_damaged_link_leaves_no_plan_and_the_next_push_resumes_it() {
    let Some(ExampleRun {
        scratch: _scratch,
        plan,
        ids,
        rig: emu,
        ..
    }) = ExampleRun::start("faults", false)
    else {
        return;
    };

    // 1. A plan committed over a clean link (the plan the cut upload must drop).
    let mut session = open_session(
        &emu,
        FaultRates::NONE,
        0x5EED,
        16,
        (0, 0),
        SessionConfig::default().budget,
    );
    push(&mut session, &plan, PushOptions::default(), &mut |_, _| {})
        .unwrap_or_else(|e| panic!("the clean upload failed: {e}\n{}", emu.log()));
    assert_eq!(session.status().unwrap().plan_id, Some(0x5EED_0001));

    // 2. Heavy faults from the middle of the upload on (the handshake, the begin and about
    //    the first 9,000 bytes up and 400 down pass clean): the upload dies half-way, the
    //    host names the damaged link; it must leave no plan.
    // (QEMU's pty backend notices a reopened pty only on its next 1 s poll, hence enough
    // attempts for the handshake to outlast that.)
    drop(session); // releases the port's exclusive lock
    let mut session = open_session(
        &emu,
        FaultRates::each(HEAVY_FAULT_RATE),
        0xBAD,
        10,
        (9_000, 400),
        HEAVY_BUDGET,
    );
    let result = push(&mut session, &plan, PushOptions::default(), &mut |_, _| {});
    let err = match result {
        Err(e) => e,
        Ok(_) => panic!("an upload through {HEAVY_FAULT_RATE} faults per byte succeeded"),
    };
    eprintln!("e2e faults: heavy ({HEAVY_FAULT_RATE} per byte each): {err}");
    assert!(
        matches!(
            &err,
            PushError::Session(SessionError::LinkDamaged { what, .. })
                if what.contains("the chunk at plan byte")
        ),
        "the heavy faults were to cut the upload among its chunks, the link named: {err:?}"
    );
    session.transport_mut().set_rates(FaultRates::NONE);
    session.hello().unwrap();
    let status = session.status().unwrap();
    // The previous plan was dropped by the begin; the half-received one is not a plan: the
    // store is receiving, there is nothing to arm or start.
    assert_eq!(
        status.plan_id, None,
        "a plan is committed after a failed upload"
    );
    assert_eq!(status.state, PlayerState::Receiving);
    let held = status.received.expect("the cut upload's bytes so far");
    assert!(
        held > 0 && (held as usize) < plan.bytes().len(),
        "{status:?}"
    );
    for command in [HostMsg::Arm, HostMsg::Start] {
        match session.command(command.clone()) {
            Err(SessionError::Refused {
                reason: Refusal::NoPlan,
                ..
            }) => {}
            other => panic!("{command:?} without a plan: {other:?}"),
        }
    }
    eprintln!(
        "e2e faults: after the cut upload the controller is {:?} with {held} bytes",
        status.state
    );
    thread::sleep(Duration::from_millis(300));
    assert!(
        emu.bus().goal_vectors(&ids).is_empty(),
        "goals were sent without a plan"
    );

    // 3. The same plan pushed again over a clean link resumes where the cut left it: only
    //    the rest goes over the link, and the plan committed is the exact one (its CRC-32).
    let report = push(&mut session, &plan, PushOptions::default(), &mut |_, _| {})
        .unwrap_or_else(|e| panic!("the resumed upload failed: {e}\n{}", emu.log()));
    assert_eq!(report.summary.plan_id, 0x5EED_0001);
    assert!(
        emu.log().contains(&format!(
            "begin-upload: resumed with {held} bytes already held"
        )),
        "{}",
        emu.log()
    );
}

#[test]
fn estop_during_playback_sends_no_goal_after_the_tick_it_arrived_in() {
    let Some(ExampleRun {
        scratch: _scratch,
        plan,
        sim,
        ids,
        rig: emu,
        ..
    }) = ExampleRun::start("estop", false)
    else {
        return;
    };
    let mut session = open_session(
        &emu,
        FaultRates::NONE,
        1,
        8,
        (0, 0),
        SessionConfig::default().budget,
    );
    push(
        &mut session,
        &plan,
        PushOptions {
            start: true,
            ..PushOptions::default()
        },
        &mut |_, _| {},
    )
    .unwrap_or_else(|e| panic!("{e}\n{}", emu.log()));
    // Into the motion (the plan starts moving at 0.5 s, plan tick 50), then e-stop. The
    // player's own tick is the event waited for, so a slow host only makes the wait longer.
    let end = Instant::now() + qemu::EVENT_WAIT_LIMIT;
    loop {
        let tick = session.status().map(|s| s.plan_tick).unwrap_or(0);
        if tick >= ESTOP_AFTER_TICK {
            break;
        }
        assert!(
            Instant::now() < end,
            "the plan never reached tick {ESTOP_AFTER_TICK} (at {tick}):\n{}",
            emu.log()
        );
        thread::sleep(Duration::from_millis(20));
    }
    match session.command(HostMsg::EStop) {
        Ok(_) => {}
        Err(e) => panic!("e-stop: {e}"),
    }
    let status = session.status().unwrap();
    assert_eq!(status.state, PlayerState::EStopped);
    assert!(status.faults.contains(Faults::ESTOP));
    let stopped_at = status.plan_tick as usize;
    assert!(
        stopped_at >= ESTOP_AFTER_TICK as usize && stopped_at < 1000,
        "e-stopped at plan tick {stopped_at}"
    );
    // Wait until the bus shows the firmware carrying on without goals: the torque off right
    // after the last goal packet, and the next periodic torque off a second later (a goal
    // sent late would come before it).
    let end = Instant::now() + qemu::EVENT_WAIT_LIMIT;
    while emu.bus().torque_offs_after_last_goals() < 2 {
        assert!(
            Instant::now() < end,
            "no torque off after the e-stop on the bus:\n{}",
            emu.log()
        );
        thread::sleep(Duration::from_millis(50));
    }

    let bus = emu.bus();
    let commands = &bus.commands;
    let last_goal = commands
        .iter()
        .rposition(|c| matches!(c, BusCommand::Goals { .. }))
        .expect("goal packets");
    let off = commands[last_goal..]
        .iter()
        .position(BusCommand::is_broadcast_torque_off)
        .expect("torque off after the last goal packet");
    assert_eq!(off, 1, "torque off is the packet right after the last goal");
    // Align the goal packets with the simulation: the last goal sent must be the goal of the
    // plan tick the e-stop froze. Each packet after it would be a tick of latency.
    assert!(
        emu.wait_for("run ended estopped", qemu::EVENT_WAIT_LIMIT),
        "{}",
        emu.log()
    );
    let alignment = align_with_simulation(&bus.goal_vectors(&ids), &sim);
    assert_skips_are_supersessions(&alignment, superseded_in_run(&emu.log(), "estopped"));
    let last_tick_sent = *alignment.ticks.last().expect("goal packets while playing");
    let latency_ticks = last_tick_sent as i64 - stopped_at as i64;
    eprintln!(
        "e2e estop: frozen at plan tick {stopped_at}; last goal sent for plan tick {last_tick_sent} (latency {latency_ticks} ticks); torque off next on the bus"
    );
    // No goal of a tick after the one the e-stop froze (latency 0: that tick's packet was
    // on the line already). Or -1: the frozen tick's packet was still waiting for the line
    // (20 servos' goals hold a 115200-baud line 9.4 ms of each 10 ms tick, and the QEMU
    // board keeps that time) and torque off replaced it, as it replaces every pending goal.
    assert!(
        latency_ticks == 0 || latency_ticks == -1,
        "latency {latency_ticks} ticks"
    );
}
