//! Framing: round trips, streaming, corruption, bounds; and the handshake.

use proptest::prelude::*;
use regrasp_protocol::frame::{
    crc32, encode_frame, FeedResult, FrameAccumulator, WireError, MAX_FRAME_LEN, MAX_MESSAGE_LEN,
};
use regrasp_protocol::messages::*;
use regrasp_protocol::plan::PlanRejected;

fn chunk(offset: u32, len: usize, fill: u8) -> HostMsg {
    HostMsg::Chunk(Chunk {
        offset,
        data: heapless::Vec::from_slice(&vec![fill; len]).unwrap(),
    })
}

fn status(fill: u32) -> Status {
    Status {
        state: PlayerState::Playing,
        plan_id: Some(fill),
        keyframe: u16::MAX,
        plan_tick: fill,
        faults: Faults(u16::MAX),
        link: regrasp_protocol::frame::LinkCounters {
            frames_ok: fill,
            overfull: fill,
            cobs: fill,
            too_short: fill,
            bad_crc: fill,
            decode: fill,
        },
        received: Some(u32::MAX),
    }
}

/// A fixed hello (not [`Hello::OURS`], whose schema hash would tie the pinned encodings to
/// [`SCHEMA`]).
const SOME_HELLO: Hello = Hello {
    version: 1,
    schema: 0xDEAD_BEEF,
};

/// One of every host message, with extreme field values.
fn every_request() -> Vec<Request> {
    let msgs = vec![
        HostMsg::Hello(SOME_HELLO),
        HostMsg::GetStatus,
        HostMsg::BeginUpload(UploadHeader {
            plan_id: u32::MAX,
            plan_len: u32::MAX,
            plan_crc: u32::MAX,
        }),
        chunk(u32::MAX, CHUNK_LEN, 0xFF),
        chunk(0, 0, 0),
        chunk(7, CHUNK_LEN, 0x00),
        HostMsg::Commit { plan_id: u32::MAX },
        HostMsg::Arm,
        HostMsg::Start,
        HostMsg::Pause,
        HostMsg::Resume,
        HostMsg::Stop,
        HostMsg::EStop,
        HostMsg::ServoRead { id: 127 },
        HostMsg::ServoTorque { id: 0xFF, mode: 2 },
        HostMsg::ServoMove {
            id: 1,
            position: -1500,
            time_10ms: u16::MAX,
        },
        HostMsg::ServoWriteId { id: 1, new_id: 127 },
        HostMsg::ServoWriteRom { id: 127 },
        HostMsg::ServoReboot { id: 127 },
    ];
    msgs.into_iter()
        .enumerate()
        .map(|(i, msg)| Request {
            id: if i % 2 == 0 { u16::MAX } else { i as u16 },
            msg,
        })
        .collect()
}

/// One of every controller message, with extreme field values.
fn every_reply() -> Vec<CtrlMsg> {
    let refusals = [
        Refusal::NoHandshake,
        Refusal::Plan(PlanRejected::CrcMismatch {
            declared: u32::MAX,
            computed: 0,
        }),
        Refusal::Plan(PlanRejected::OutOfOrderChunk {
            expected: 1,
            found: u32::MAX,
        }),
        Refusal::NoPlan,
        Refusal::Busy {
            state: PlayerState::Paused,
        },
        Refusal::WrongState {
            state: PlayerState::EStopped,
        },
        Refusal::PoseUnavailable,
        Refusal::PoseOutsideLimits {
            joint: 19,
            position: i16::MIN,
        },
        Refusal::Fault(Faults(Faults::KEYFRAME_MISSING)),
        Refusal::ServoSilent { id: 127 },
        Refusal::BadServoArgument,
        Refusal::NoServoBus,
    ];
    let mut out = vec![
        CtrlMsg::Hello(HelloReply {
            hello: SOME_HELLO,
            accepted: true,
            plan_capacity: u32::MAX,
            max_joints: 20,
        }),
        CtrlMsg::Ack {
            id: u16::MAX,
            ack: Ack::Done,
        },
        CtrlMsg::Ack {
            id: 3,
            ack: Ack::ChunkStored {
                received: u32::MAX,
                duplicate: true,
            },
        },
        CtrlMsg::Ack {
            id: 5,
            ack: Ack::UploadOpen { received: u32::MAX },
        },
        CtrlMsg::Nak {
            rejected: u32::MAX,
            accepted: 0,
        },
        CtrlMsg::Ack {
            id: 4,
            ack: Ack::Committed(PlanSummary {
                plan_id: u32::MAX,
                plan_len: u32::MAX,
                joints: 20,
                keyframes: u16::MAX,
                tick_hz: u16::MAX,
                last_tick: u32::MAX,
            }),
        },
        CtrlMsg::Ack {
            id: 5,
            ack: Ack::Status(status(u32::MAX)),
        },
        CtrlMsg::Ack {
            id: 6,
            ack: Ack::Servo(ServoReport {
                id: 127,
                model: 0x3030,
                firmware: u8::MAX,
                status: 0xAA,
                torque: 2,
                position: i16::MIN,
                speed: i16::MAX,
                current: u16::MAX,
                temperature: i16::MIN,
                voltage: u16::MAX,
            }),
        },
        CtrlMsg::Status(status(u32::MAX)),
        CtrlMsg::Monitor(MonitorReport {
            seq: u16::MAX,
            now: u32::MAX,
            time_ms: u32::MAX,
            plan_id: u32::MAX,
            plan_tick: u32::MAX,
            expected: ReportedState { bits: 63, known: 7 },
            measured: ReportedState {
                bits: 0x15,
                known: 5,
            },
            verdict: ReportVerdict::Diverged {
                reason: DivergenceReason::TransitionMissed,
                since: u32::MAX,
            },
            finger: Some(ReportFinger::Middle),
            action: PolicyAction::Retreating {
                to_plan_tick: u32::MAX,
            },
        }),
    ];
    out.extend(refusals.into_iter().map(|reason| CtrlMsg::Refused {
        id: u16::MAX,
        reason,
    }));
    out
}

fn frame_of<T: serde::Serialize>(msg: &T) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(msg, &mut buf).unwrap();
    buf[..n].to_vec()
}

/// Feeds `bytes` in one go and collects every result.
fn feed_all<T: serde::de::DeserializeOwned>(
    acc: &mut FrameAccumulator,
    bytes: &[u8],
) -> (Vec<T>, Vec<WireError>) {
    let (mut ok, mut bad) = (Vec::new(), Vec::new());
    let mut window = bytes;
    loop {
        match acc.feed::<T>(window) {
            FeedResult::Consumed => break,
            FeedResult::Success { msg, remaining } => {
                ok.push(msg);
                window = remaining;
            }
            FeedResult::Rejected { error, remaining } => {
                bad.push(error);
                window = remaining;
            }
        }
    }
    (ok, bad)
}

#[test]
fn crc32_is_the_iso_hdlc_crc_with_its_published_check_value() {
    assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
}

#[test]
fn every_message_round_trips_through_a_frame_within_the_size_bound() {
    let mut acc = FrameAccumulator::new();
    for req in every_request() {
        let frame = frame_of(&req);
        assert!(
            frame.len() <= MAX_FRAME_LEN,
            "{req:?}: {} bytes",
            frame.len()
        );
        assert_eq!(
            frame.iter().filter(|&&b| b == 0).count(),
            1,
            "one zero, at the end"
        );
        assert_eq!(*frame.last().unwrap(), 0);
        let (ok, bad) = feed_all::<Request>(&mut acc, &frame);
        assert_eq!((ok, bad), (vec![req.clone()], vec![]));
    }
    for reply in every_reply() {
        let frame = frame_of(&reply);
        assert!(frame.len() <= MAX_FRAME_LEN);
        let (ok, bad) = feed_all::<CtrlMsg>(&mut acc, &frame);
        assert_eq!((ok, bad), (vec![reply.clone()], vec![]));
    }
}

#[test]
fn a_message_longer_than_the_bound_is_refused_by_the_encoder() {
    let big = [7u8; MAX_MESSAGE_LEN + 1];
    let mut buf = [0u8; 2 * MAX_FRAME_LEN];
    assert!(encode_frame(&big.as_slice(), &mut buf).is_err());
}

#[test]
fn an_overlong_frame_is_rejected_once_and_the_next_frame_still_arrives() {
    let good = frame_of(&Request {
        id: 9,
        msg: HostMsg::Start,
    });
    let mut stream = vec![0x55u8; 3 * MAX_FRAME_LEN];
    stream.push(0);
    stream.extend_from_slice(&good);
    let mut acc = FrameAccumulator::new();
    let (ok, bad) = feed_all::<Request>(&mut acc, &stream);
    assert_eq!(bad, vec![WireError::OverFull]);
    assert_eq!(ok.len(), 1);
    assert_eq!(acc.counters().overfull, 1);
    assert_eq!(acc.counters().frames_ok, 1);
}

#[test]
fn every_single_bit_flip_of_every_frame_is_rejected() {
    // Exhaustive: every bit of every message's frame. A flip that makes a zero splits the
    // frame in two; neither piece may be accepted either.
    let mut frames: Vec<Vec<u8>> = every_request().iter().map(frame_of).collect();
    frames.extend(every_reply().iter().map(frame_of));
    for frame in &frames {
        for bit in 0..(frame.len() - 1) * 8 {
            let mut bad = frame.clone();
            bad[bit / 8] ^= 1 << (bit % 8);
            let mut acc = FrameAccumulator::new();
            let (a, _) = feed_all::<Request>(&mut acc, &bad);
            let mut acc = FrameAccumulator::new();
            let (b, _) = feed_all::<CtrlMsg>(&mut acc, &bad);
            assert!(
                a.is_empty() && b.is_empty(),
                "bit {bit} of {frame:02x?} accepted"
            );
        }
    }
}

#[test]
fn a_frame_of_the_other_direction_is_rejected_as_undecodable_not_misread() {
    // The CRC is fine, but a controller message is not a request (and vice versa) except
    // where the bytes happen to mean one; here: a status is not a request.
    let frame = frame_of(&CtrlMsg::Status(status(7)));
    let mut acc = FrameAccumulator::new();
    let (ok, bad) = feed_all::<Request>(&mut acc, &frame);
    assert!(ok.is_empty());
    assert_eq!(bad, vec![WireError::Decode]);
}

#[test]
fn controller_refuses_everything_but_hello_before_a_matching_handshake() {
    use regrasp_protocol::controller::Controller;
    let mut c: Controller<1024> = Controller::new();
    let r = c.handle(
        &Request {
            id: 1,
            msg: HostMsg::GetStatus,
        },
        0,
        &[],
    );
    assert_eq!(
        r.reply,
        CtrlMsg::Refused {
            id: 1,
            reason: Refusal::NoHandshake
        }
    );
    // A hello from another schema is answered (with ours) but not accepted.
    let foreign = Hello {
        version: PROTOCOL_VERSION,
        schema: SCHEMA_HASH ^ 1,
    };
    let r = c.handle(
        &Request {
            id: 2,
            msg: HostMsg::Hello(foreign),
        },
        0,
        &[],
    );
    let CtrlMsg::Hello(reply) = r.reply else {
        panic!("{r:?}")
    };
    assert!(!reply.accepted);
    assert_eq!(reply.hello, Hello::OURS);
    assert_eq!(
        foreign.check(),
        Err(HandshakeError::SchemaMismatch {
            ours: SCHEMA_HASH,
            theirs: SCHEMA_HASH ^ 1
        })
    );
    let r = c.handle(
        &Request {
            id: 3,
            msg: HostMsg::Arm,
        },
        0,
        &[],
    );
    assert!(matches!(
        r.reply,
        CtrlMsg::Refused {
            reason: Refusal::NoHandshake,
            ..
        }
    ));
    // Ours is accepted.
    let r = c.handle(
        &Request {
            id: 4,
            msg: HostMsg::Hello(Hello::OURS),
        },
        0,
        &[],
    );
    assert!(matches!(
        r.reply,
        CtrlMsg::Hello(HelloReply { accepted: true, .. })
    ));
}

#[test]
fn a_hello_from_a_future_build_still_decodes_and_is_refused_by_version() {
    // Request { id: 5, msg: variant 0 Hello { version: 9, schema: 0x12345678 } } as a future
    // build writes it (the frozen prefix), by hand: varint id, variant 0, varint version,
    // varint schema.
    let mut raw = vec![5u8, 0, 9];
    let mut schema = 0x1234_5678u32;
    while schema >= 0x80 {
        raw.push((schema as u8) | 0x80);
        schema >>= 7;
    }
    raw.push(schema as u8);
    let req: Request = postcard::from_bytes(&raw).unwrap();
    let HostMsg::Hello(hello) = req.msg else {
        panic!("{req:?}")
    };
    assert_eq!(
        hello.check(),
        Err(HandshakeError::VersionMismatch {
            ours: PROTOCOL_VERSION,
            theirs: 9
        })
    );
}

/// The postcard bytes of a canonical instance of every message, and the schema hash they were
/// pinned with. If a message's layout changes, update [`SCHEMA`] (and, if old peers break,
/// [`PROTOCOL_VERSION`]) *and then* these two numbers.
const PINNED_SCHEMA_HASH: u32 = 0x4961_E3D8;
const PINNED_ENCODINGS_CRC: u32 = 0x4281_48BD;

#[test]
fn canonical_encodings_are_pinned() {
    let mut all = Vec::new();
    for req in every_request() {
        all.extend(postcard::to_slice(&req, &mut [0u8; 512]).unwrap().iter());
    }
    for reply in every_reply() {
        all.extend(postcard::to_slice(&reply, &mut [0u8; 512]).unwrap().iter());
    }
    let fingerprint = crc32(&all);
    assert_eq!(
        (SCHEMA_HASH, fingerprint),
        (PINNED_SCHEMA_HASH, PINNED_ENCODINGS_CRC),
        "message encodings or SCHEMA changed: a layout change must change SCHEMA (so that \
         mismatched builds refuse each other), then update both pinned values"
    );
}

fn arb_request() -> impl Strategy<Value = Request> {
    let msg = prop_oneof![
        (any::<u16>(), any::<u32>())
            .prop_map(|(version, schema)| HostMsg::Hello(Hello { version, schema })),
        Just(HostMsg::GetStatus),
        (any::<u32>(), any::<u32>(), any::<u32>()).prop_map(|(a, b, c)| HostMsg::BeginUpload(
            UploadHeader {
                plan_id: a,
                plan_len: b,
                plan_crc: c
            }
        )),
        (
            any::<u32>(),
            prop::collection::vec(any::<u8>(), 0..=CHUNK_LEN)
        )
            .prop_map(|(offset, data)| HostMsg::Chunk(Chunk {
                offset,
                data: heapless::Vec::from_slice(&data).unwrap()
            })),
        any::<u32>().prop_map(|plan_id| HostMsg::Commit { plan_id }),
        Just(HostMsg::Arm),
        Just(HostMsg::Start),
        Just(HostMsg::Pause),
        Just(HostMsg::Resume),
        Just(HostMsg::Stop),
        Just(HostMsg::EStop),
    ];
    (any::<u16>(), msg).prop_map(|(id, msg)| Request { id, msg })
}

proptest! {
    #[test]
    fn random_requests_round_trip_even_when_split_into_random_pieces(
        reqs in prop::collection::vec(arb_request(), 1..6),
        cuts in prop::collection::vec(any::<prop::sample::Index>(), 0..8),
    ) {
        let stream: Vec<u8> = reqs.iter().flat_map(frame_of).collect();
        let mut points: Vec<usize> = cuts.iter().map(|c| c.index(stream.len())).collect();
        points.sort_unstable();
        points.dedup();
        let mut acc = FrameAccumulator::new();
        let mut got = Vec::new();
        let mut start = 0;
        for end in points.into_iter().chain([stream.len()]) {
            let (ok, bad) = feed_all::<Request>(&mut acc, &stream[start..end]);
            prop_assert!(bad.is_empty());
            got.extend(ok);
            start = end;
        }
        prop_assert_eq!(got, reqs);
    }

    #[test]
    fn arbitrary_bytes_never_panic_and_never_yield_a_message(
        bytes in prop::collection::vec(any::<u8>(), 0..2048),
    ) {
        let mut acc = FrameAccumulator::new();
        let (reqs, _) = feed_all::<Request>(&mut acc, &bytes);
        prop_assert!(reqs.is_empty());
        let mut acc = FrameAccumulator::new();
        let (replies, bad) = feed_all::<CtrlMsg>(&mut acc, &bytes);
        prop_assert!(replies.is_empty());
        prop_assert_eq!(acc.counters().rejected() as usize, bad.len());
    }

    #[test]
    fn a_damaged_frame_costs_only_itself(
        before in arb_request(),
        victim in arb_request(),
        after in arb_request(),
        at in any::<prop::sample::Index>(),
        bits in 1u8..=255,
    ) {
        // Corrupting a byte of the middle frame loses at most that frame: its neighbours
        // arrive, and nothing else does.
        let mut damaged = frame_of(&victim);
        let i = at.index(damaged.len() - 1);
        damaged[i] ^= bits;
        let stream: Vec<u8> = [frame_of(&before), damaged, frame_of(&after)].concat();
        let mut acc = FrameAccumulator::new();
        let (ok, _) = feed_all::<Request>(&mut acc, &stream);
        prop_assert_eq!(ok, vec![before, after]);
    }
}

#[test]
fn bring_up_requests_are_refused_without_a_session_and_while_a_plan_runs_and_retries_answer_from_memory(
) {
    use regrasp_protocol::controller::{Admission, Controller};
    let mut ctrl: Controller<4096> = Controller::new();
    let read = Request {
        id: 7,
        msg: HostMsg::ServoRead { id: 1 },
    };
    match ctrl.admit_servo_request(&read) {
        Admission::Answer(r) => assert_eq!(
            r.reply,
            CtrlMsg::Refused {
                id: 7,
                reason: Refusal::NoHandshake
            }
        ),
        other => panic!("{other:?}"),
    }
    ctrl.handle(
        &Request {
            id: 1,
            msg: HostMsg::Hello(Hello::OURS),
        },
        0,
        &[],
    );
    assert_eq!(ctrl.admit_servo_request(&read), Admission::CarryOut);
    let answer = ctrl.servo_request_done(7, Err(Refusal::ServoSilent { id: 1 }));
    match ctrl.admit_servo_request(&read) {
        Admission::Answer(r) => assert_eq!(r.reply, answer, "a retry is answered from memory"),
        other => panic!("{other:?}"),
    }
    // Without the firmware's bus, the in-memory controller refuses them.
    let r = ctrl.handle(
        &Request {
            id: 8,
            msg: HostMsg::ServoTorque { id: 255, mode: 0 },
        },
        0,
        &[],
    );
    assert_eq!(
        r.reply,
        CtrlMsg::Refused {
            id: 8,
            reason: Refusal::NoServoBus
        }
    );
    assert!(read.msg.is_servo_request() && !HostMsg::Arm.is_servo_request());
}

#[test]
fn the_monitors_fault_bits_carry_the_first_divergence_or_stale_joint() {
    use regrasp_core::monitor::{Divergence, DivergenceKind};
    use regrasp_core::taxonomy::{Finger, GraspState};
    let d = Divergence {
        finger: Finger::Index,
        kind: DivergenceKind::TransitionMissed,
        expected: "t+p i+p m-p".parse().unwrap(),
        measured_finger: "t+p i+s m-p"
            .parse::<GraspState>()
            .unwrap()
            .finger(Finger::Index),
        measured: None,
        since: 10,
        tick: 12,
    };
    let bits = Faults::diverged(&d);
    assert_eq!(bits & !Faults::MONITOR, 0);
    assert_eq!(
        Faults(bits | Faults::SENSOR_STALE | 0x00FF).monitor(),
        MonitorFault::Diverged {
            finger: Finger::Index,
            expected: d.expected.finger(Finger::Index),
            measured: d.measured_finger,
            stale_too: true
        }
    );
    assert_eq!(
        Faults(Faults::stale(17)).monitor(),
        MonitorFault::Stale { plan_joint: 17 }
    );
    assert_eq!(Faults(0x00FF).monitor(), MonitorFault::Quiet);
}
