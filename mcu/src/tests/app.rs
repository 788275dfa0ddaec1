//! [`crate::app::App`] on mock ports: the boot and arm policies, e-stop while arming, every
//! tick played, and the link's corrupted and cut-off frames.

use std::vec;
use std::vec::Vec;

use regrasp_protocol::messages::{Ack, CtrlMsg, Faults, HostMsg, PlayerState, Refusal, Status};

use super::mock::BusEvent;
use super::{plan_bytes, Rig};

/// A 2-joint plan (servos 1 and 2): joint 0 from 100 to 600 over half a second, joint 1 held
/// at -50.
fn ramp_plan() -> Vec<u8> {
    plan_bytes(&[1, 2], &[(0, vec![100, -50]), (50, vec![600, -50])], &[])
}

fn status(rig: &mut Rig) -> Status {
    match rig.request(HostMsg::GetStatus) {
        CtrlMsg::Ack {
            ack: Ack::Status(s),
            ..
        } => s,
        other => panic!("{other:?}"),
    }
}

#[test]
fn boot_sends_torque_off_first_and_repeats_it_every_second_while_off() {
    let mut rig = Rig::new(&[(1, 0), (2, 0)], false);
    rig.poll();
    assert_eq!(rig.bus.events.first(), Some(&BusEvent::TorqueOffAll));
    rig.run_ms(2_500);
    assert!(
        rig.bus.events.iter().all(|e| *e == BusEvent::TorqueOffAll),
        "{:?}",
        rig.bus.events
    );
    assert_eq!(rig.bus.events.len(), 3, "at 0, 1 and 2 s");
}

#[test]
fn a_plan_arms_at_the_servos_present_pose_and_plays_every_tick_to_its_last_keyframe() {
    let mut rig = Rig::new(&[(1, 100), (2, -50)], false);
    rig.upload(&ramp_plan());
    assert!(matches!(rig.request(HostMsg::Arm), CtrlMsg::Ack { .. }));
    assert_eq!(
        rig.bus.reads(),
        [1, 2],
        "the present pose, read servo by servo"
    );
    assert!(matches!(rig.request(HostMsg::Start), CtrlMsg::Ack { .. }));
    rig.run_ms(800);
    assert_eq!(status(&mut rig).state, PlayerState::Finished);
    let goals = rig.bus.goal_packets();
    // One goal packet a tick (10 ms at 100 Hz) while torque is on, playing and then holding
    // the last keyframe: about 80 in the 800 ms since the start.
    assert!(
        (78..=82).contains(&goals.len()),
        "{} goal packets",
        goals.len()
    );
    assert_eq!(
        goals.last(),
        Some(&vec![600, -50]),
        "ends at the last keyframe"
    );
    // The ramp's 50 ticks, each played: the last keyframe is reached on the 50th packet or so.
    let reached = goals.iter().position(|g| g[0] == 600).expect("reached");
    assert!((49..=52).contains(&reached), "reached at packet {reached}");
    // The ramp only rises, at most 3000 / 100 = 30 units a tick.
    for w in goals.windows(2) {
        assert!(w[1][0] >= w[0][0] && w[1][0] - w[0][0] <= 30, "{w:?}");
    }
    // Torque on after the first goal packet, for the plan's servos.
    let first_goal = rig
        .bus
        .events
        .iter()
        .position(|e| matches!(e, BusEvent::Goals(_)));
    let torque_on = rig
        .bus
        .events
        .iter()
        .position(|e| *e == BusEvent::TorqueOn(vec![1, 2]));
    assert!(first_goal < torque_on && torque_on.is_some());
    assert_eq!(rig.app.runs_ended(), 1);
}

#[test]
fn a_retried_arm_whose_answer_was_lost_is_answered_from_memory_without_a_second_pose_read() {
    let mut rig = Rig::new(&[(1, 100), (2, -50)], false);
    rig.upload(&ramp_plan());
    rig.host.send_with_id(40, HostMsg::Arm);
    let first = rig.answer_to(40);
    assert!(matches!(first, CtrlMsg::Ack { id: 40, .. }), "{first:?}");
    let reads = rig.bus.reads().len();
    assert_eq!(reads, 2, "the arm read both servos once");
    // The answer is lost; the host sends the same request again. Armed, the bus now carries
    // goal packets every tick; the retry must not wait for a second read among them.
    rig.host.send_with_id(40, HostMsg::Arm);
    rig.run_ms(2);
    let again = rig.host.take_messages();
    assert_eq!(
        again,
        vec![first],
        "the retry is answered at once, as the first time"
    );
    assert_eq!(
        rig.bus.reads().len(),
        reads,
        "the retry read the pose again"
    );
}

#[test]
fn an_estop_during_the_arms_pose_read_cancels_the_arm_and_no_goal_follows() {
    let mut rig = Rig::new(&[(1, 100), (2, -50)], false);
    rig.upload(&ramp_plan());
    // The servos answer late: the arm's pose read is still waiting when the e-stop comes.
    for s in rig.bus.servos.values_mut() {
        s.silent = true;
    }
    let arm = rig.host.send(HostMsg::Arm);
    rig.run_ms(2);
    assert_eq!(rig.bus.reads(), [1], "the pose read has begun");
    let estop = rig.host.send(HostMsg::EStop);
    rig.run_ms(2);
    let answers = rig.host.take_messages();
    let refused_arm = answers.iter().any(|m| {
        matches!(m, CtrlMsg::Refused { id, reason: Refusal::WrongState { state: PlayerState::EStopped } } if *id == arm)
    });
    let acked_estop = answers
        .iter()
        .any(|m| matches!(m, CtrlMsg::Ack { id, .. } if *id == estop));
    assert!(refused_arm && acked_estop, "{answers:?}");
    // A retry of the same arm gets the same refusal: it cannot turn torque back on.
    rig.host.send_with_id(arm, HostMsg::Arm);
    let retry = rig.answer_to(arm);
    assert!(matches!(retry, CtrlMsg::Refused { .. }), "{retry:?}");
    for s in rig.bus.servos.values_mut() {
        s.silent = false;
    }
    assert!(matches!(
        rig.request(HostMsg::Start),
        CtrlMsg::Refused { .. }
    ));
    rig.run_ms(500);
    assert!(rig.bus.goal_packets().is_empty(), "a goal after the e-stop");
    assert!(!rig.bus.servos.values().any(|s| s.torque));
    let after_estop = rig
        .bus
        .events
        .iter()
        .skip_while(|e| **e != BusEvent::TorqueOffAll)
        .count();
    assert!(after_estop > 0);
    assert!(status(&mut rig).faults.contains(Faults::ESTOP));
}

#[test]
fn a_servo_that_does_not_answer_the_arm_read_refuses_the_arm_on_the_real_board() {
    let mut rig = Rig::new(&[(1, 100), (2, -50)], false);
    rig.upload(&ramp_plan());
    rig.bus.servos.get_mut(&2).expect("servo 2").silent = true;
    let answer = rig.request(HostMsg::Arm);
    assert!(matches!(answer, CtrlMsg::Refused { .. }), "{answer:?}");
    assert!(status(&mut rig).faults.contains(Faults::SERVO_BUS));
    // The QEMU board's policy instead: no servo on the bus, arm at the first keyframe.
    let mut qemu = Rig::new(&[], true);
    qemu.upload(&ramp_plan());
    assert!(matches!(qemu.request(HostMsg::Arm), CtrlMsg::Ack { .. }));
}

#[test]
fn a_corrupted_frame_is_counted_never_acted_upon_and_answered_by_a_nak() {
    let mut rig = Rig::new(&[(1, 100), (2, -50)], false);
    rig.upload(&ramp_plan());
    let mut frame = Vec::new();
    {
        let mut host = super::mock::MockHost::default();
        host.send_with_id(77, HostMsg::Arm);
        let mut buf = [0u8; 64];
        let n = crate::ports::HostPort::read(&mut host, &mut buf);
        frame.extend_from_slice(&buf[..n]);
    }
    frame[2] ^= 0x10;
    rig.host.send_bytes(&frame);
    rig.run_ms(20);
    // Only a nak comes back, with the counts: one frame rejected, the upload's accepted.
    let accepted = 3 + ramp_plan()
        .len()
        .div_ceil(regrasp_protocol::messages::CHUNK_LEN) as u32;
    assert_eq!(
        rig.host.take_messages(),
        vec![CtrlMsg::Nak {
            rejected: 1,
            accepted
        }],
        "a damaged request was answered, or not nakked"
    );
    let s = status(&mut rig);
    assert_eq!(s.state, PlayerState::Idle, "a damaged arm armed");
    assert_eq!(s.link.rejected(), 1);
}

#[test]
fn a_frame_cut_off_by_the_link_is_discarded_and_flags_link_lost_while_playing() {
    let mut rig = Rig::new(&[(1, 100), (2, -50)], false);
    rig.upload(&ramp_plan());
    assert!(matches!(rig.request(HostMsg::Arm), CtrlMsg::Ack { .. }));
    assert!(matches!(rig.request(HostMsg::Start), CtrlMsg::Ack { .. }));
    // Half a frame, then silence.
    rig.host.send_bytes(&[0x05, 0x11, 0x22]);
    rig.run_ms(300);
    // The next request is read on its own (the fragment was dropped), and the plan played on.
    let s = status(&mut rig);
    assert!(s.faults.contains(Faults::LINK_LOST), "{s:?}");
    rig.run_ms(600);
    let s = status(&mut rig);
    assert_eq!(s.state, PlayerState::Finished);
    assert_eq!(rig.bus.goal_packets().last(), Some(&vec![600, -50]));
}
