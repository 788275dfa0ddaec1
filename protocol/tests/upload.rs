//! Uploads end to end in memory: uploader, frames, a lossy link, the controller and its plan
//! store; and playback through the controller.

use proptest::prelude::*;
use regrasp_core::playback::{
    Interpolation, JointLimits, Keyframe, Player, SliceSource, MAX_JOINTS,
};
use regrasp_protocol::controller::Controller;
use regrasp_protocol::frame::{encode_frame, FeedResult, FrameAccumulator, MAX_FRAME_LEN};
use regrasp_protocol::messages::*;
use regrasp_protocol::plan::*;
use regrasp_protocol::store::{ChunkOutcome, PlanStore, StoreState};
use regrasp_protocol::upload::{
    wire_cost, ChunkLen, Phase, Progress, UploadError, Uploader, GROW_AFTER, MIN_CHUNK_LEN,
};

/// A plan of `joints` joints and `n` keyframes 3 ticks apart, a few hundred units of motion.
fn plan(joints: usize, n: u32, id: u32) -> Vec<u8> {
    let specs: Vec<JointSpec> = (0..joints)
        .map(|j| JointSpec {
            servo_id: j as u8 + 1,
            limits: JointLimits {
                min: -2000,
                max: 2000,
                max_speed: 20000,
            },
        })
        .collect();
    let kfs: Vec<Keyframe> = (0..n)
        .map(|k| {
            let mut p = [0i16; MAX_JOINTS];
            for (j, slot) in p.iter_mut().take(joints).enumerate() {
                *slot = ((k as i32 * 37 + j as i32 * 101) % 1200 - 600) as i16;
            }
            Keyframe {
                tick: 3 * k,
                positions: p,
            }
        })
        .collect();
    let spec = PlanSpec {
        plan_id: id,
        tick_hz: 100,
        interpolation: Interpolation::MonotoneCubic,
        joints: &specs,
    };
    let mut out = vec![0u8; encoded_plan_len(&spec, &kfs, &[])];
    encode_plan(&spec, &kfs, &[], &mut out).unwrap();
    out
}

fn frame<T: serde::Serialize>(msg: &T) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(msg, &mut buf).unwrap();
    buf[..n].to_vec()
}

fn decode_all<T: serde::de::DeserializeOwned>(acc: &mut FrameAccumulator, bytes: &[u8]) -> Vec<T> {
    let mut out = Vec::new();
    let mut w = bytes;
    loop {
        match acc.feed::<T>(w) {
            FeedResult::Consumed => return out,
            FeedResult::Success { msg, remaining } => {
                out.push(msg);
                w = remaining;
            }
            FeedResult::Rejected { remaining, .. } => w = remaining,
        }
    }
}

/// Pseudo-random link damage, deterministic per seed.
struct Link {
    state: u64,
    /// Per-byte probability (per mille) of each fault.
    drop: u32,
    duplicate: u32,
    flip: u32,
}

impl Link {
    fn next(&mut self) -> u32 {
        self.state ^= self.state << 13;
        self.state ^= self.state >> 7;
        self.state ^= self.state << 17;
        (self.state % 1000) as u32
    }

    fn carry(&mut self, bytes: &[u8]) -> Vec<u8> {
        let mut out = Vec::with_capacity(bytes.len());
        for &b in bytes {
            if self.next() < self.drop {
                continue;
            }
            let b = if self.next() < self.flip {
                b ^ (1 << (self.next() % 8))
            } else {
                b
            };
            out.push(b);
            if self.next() < self.duplicate {
                out.push(b);
            }
        }
        out
    }
}

/// Why [`upload_through`] ended without a commit.
#[derive(Debug, PartialEq)]
enum Failed {
    /// The uploader's error.
    Upload(UploadError),
    /// `attempts` timeouts in a row at `phase` (the host's give-up rule, here by count).
    Silent { phase: Phase },
}

/// Runs an upload of `plan` through `link` into `controller`; a request whose answer does not
/// arrive counts as a timeout, and `attempts` of those in a row end it. Returns the verdict
/// and the chunk lengths sent.
fn upload_through<const N: usize>(
    plan: &[u8],
    controller: &mut Controller<N>,
    link: &mut Link,
    attempts: u8,
) -> Result<PlanSummary, Failed> {
    upload_logged(plan, controller, link, attempts, &mut Vec::new())
}

fn upload_logged<const N: usize>(
    plan: &[u8],
    controller: &mut Controller<N>,
    link: &mut Link,
    attempts: u8,
    chunk_lens: &mut Vec<usize>,
) -> Result<PlanSummary, Failed> {
    let mut up = Uploader::new(plan, 100).unwrap();
    let mut silent = 0;
    let mut to_ctrl = FrameAccumulator::new();
    let mut to_host = FrameAccumulator::new();
    for _ in 0..100_000 {
        let Some(req) = up.request() else { break };
        if let HostMsg::Chunk(c) = &req.msg {
            chunk_lens.push(c.data.len());
        }
        // A leading zero flushes whatever half frame a lost byte left behind.
        let mut wire = vec![0u8];
        wire.extend(frame(req));
        let mut answers = Vec::new();
        for req in decode_all::<Request>(&mut to_ctrl, &link.carry(&wire)) {
            let r = controller.handle(&req, 0, &[]);
            answers.extend(frame(&r.reply));
        }
        let mut progressed = false;
        let mut back = vec![0u8];
        back.extend(link.carry(&answers));
        for msg in decode_all::<CtrlMsg>(&mut to_host, &back) {
            match up.on_reply(&msg).map_err(Failed::Upload)? {
                Progress::Done(summary) => return Ok(summary),
                Progress::Advanced { .. } => progressed = true,
                Progress::Ignored => {}
            }
        }
        if progressed {
            silent = 0;
        } else {
            silent += 1;
            if silent >= attempts {
                return Err(Failed::Silent { phase: up.phase() });
            }
            up.on_timeout();
        }
    }
    panic!("upload did not end")
}

#[test]
fn a_clean_upload_commits_the_exact_plan() {
    let bytes = plan(20, 300, 42);
    let mut c: Controller<16384> = Controller::new();
    let mut link = Link {
        state: 1,
        drop: 0,
        duplicate: 0,
        flip: 0,
    };
    let summary = upload_through(&bytes, &mut c, &mut link, 3).unwrap();
    assert_eq!(summary.plan_id, 42);
    assert_eq!(summary.keyframes, 300);
    assert_eq!(summary.last_tick, 3 * 299);
    assert_eq!(c.store().plan().unwrap().bytes(), &bytes[..]);
    assert_eq!(c.state(), PlayerState::Idle);
}

#[test]
fn a_plan_larger_than_the_store_is_refused_at_the_handshake_before_any_chunk() {
    let bytes = plan(20, 300, 1);
    let mut c: Controller<1024> = Controller::new();
    let mut link = Link {
        state: 1,
        drop: 0,
        duplicate: 0,
        flip: 0,
    };
    let err = upload_through(&bytes, &mut c, &mut link, 3).unwrap_err();
    assert_eq!(
        err,
        Failed::Upload(UploadError::DoesNotFit {
            len: bytes.len() as u32,
            capacity: 1024
        })
    );
    assert_eq!(c.store().state(), StoreState::Empty);
}

#[test]
fn a_silent_controller_leaves_the_uploader_at_the_handshake_resending_the_same_hello() {
    let bytes = plan(2, 5, 1);
    let mut c: Controller<1024> = Controller::new();
    let mut link = Link {
        state: 1,
        drop: 1000,
        duplicate: 0,
        flip: 0,
    };
    assert_eq!(
        upload_through(&bytes, &mut c, &mut link, 4).unwrap_err(),
        Failed::Silent {
            phase: Phase::Handshake
        }
    );
    let mut up = Uploader::new(&bytes, 9).unwrap();
    let first = up.request().cloned();
    up.on_timeout();
    up.on_damaged();
    assert_eq!(up.request().cloned(), first, "a hello is resent as it was");
    assert_eq!(up.resends().timeouts, 1);
    assert_eq!(up.resends().damaged, 1);
}

#[test]
fn the_store_takes_chunks_in_order_acks_repeats_and_refuses_gaps() {
    let bytes = plan(4, 200, 7);
    let mut store: PlanStore<8192> = PlanStore::new();
    let up = UploadHeader {
        plan_id: 7,
        plan_len: bytes.len() as u32,
        plan_crc: regrasp_protocol::frame::crc32(&bytes),
    };
    store.begin(&up).unwrap();
    let chunk = |i: usize| Chunk {
        offset: (i * CHUNK_LEN) as u32,
        data: heapless::Vec::from_slice(
            &bytes[i * CHUNK_LEN..((i + 1) * CHUNK_LEN).min(bytes.len())],
        )
        .unwrap(),
    };
    assert_eq!(store.chunk(&chunk(0)), Ok(ChunkOutcome::Stored));
    assert_eq!(store.chunk(&chunk(0)), Ok(ChunkOutcome::Duplicate));
    assert_eq!(
        store.chunk(&chunk(2)),
        Err(PlanRejected::OutOfOrderChunk {
            expected: CHUNK_LEN as u32,
            found: 2 * CHUNK_LEN as u32
        })
    );
    assert_eq!(store.plan(), None, "nothing is playable before commit");
    assert_eq!(
        store.commit(7),
        Err(PlanRejected::LengthMismatch {
            declared: bytes.len() as u32,
            found: CHUNK_LEN as u32
        })
    );
    assert_eq!(
        store.state(),
        StoreState::Empty,
        "a failed commit empties the store"
    );
    // Again, all of it, with one byte changed: the CRC refuses it.
    store.begin(&up).unwrap();
    for i in 0..bytes.len().div_ceil(CHUNK_LEN) {
        let mut c = chunk(i);
        if i == 1 {
            c.data[5] ^= 0x10;
        }
        store.chunk(&c).unwrap();
    }
    assert!(matches!(
        store.commit(7),
        Err(PlanRejected::CrcMismatch { .. })
    ));
    assert_eq!(store.plan(), None);
    // And clean.
    store.begin(&up).unwrap();
    for i in 0..bytes.len().div_ceil(CHUNK_LEN) {
        store.chunk(&chunk(i)).unwrap();
    }
    assert_eq!(
        store.commit(8),
        Err(PlanRejected::PlanIdMismatch {
            expected: 7,
            found: 8
        })
    );
    store.begin(&up).unwrap();
    for i in 0..bytes.len().div_ceil(CHUNK_LEN) {
        store.chunk(&chunk(i)).unwrap();
    }
    assert_eq!(store.commit(7).unwrap().plan_len, bytes.len() as u32);
    assert_eq!(store.plan().unwrap().bytes(), &bytes[..]);
}

fn connect<const N: usize>(c: &mut Controller<N>) {
    let r = c.handle(
        &Request {
            id: 0,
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

fn commit<const N: usize>(c: &mut Controller<N>, bytes: &[u8]) {
    let mut link = Link {
        state: 3,
        drop: 0,
        duplicate: 0,
        flip: 0,
    };
    upload_through(bytes, c, &mut link, 2).unwrap();
}

#[test]
fn a_retried_request_is_answered_again_without_being_executed_twice() {
    let bytes = plan(2, 10, 5);
    let mut c: Controller<4096> = Controller::new();
    commit(&mut c, &bytes);
    let first = c.first_pose().unwrap();
    let arm = Request {
        id: 500,
        msg: HostMsg::Arm,
    };
    assert!(matches!(
        c.handle(&arm, 0, &first[..2]).reply,
        CtrlMsg::Ack { id: 500, .. }
    ));
    let start = Request {
        id: 501,
        msg: HostMsg::Start,
    };
    let a = c.handle(&start, 0, &[]).reply;
    let b = c.handle(&start, 0, &[]).reply;
    assert_eq!(
        a,
        CtrlMsg::Ack {
            id: 501,
            ack: Ack::Done
        }
    );
    assert_eq!(a, b, "the retry gets the same answer");
    // A new start (new id) is executed, and refused: the first one took effect.
    let again = c
        .handle(
            &Request {
                id: 502,
                msg: HostMsg::Start,
            },
            0,
            &[],
        )
        .reply;
    assert_eq!(
        again,
        CtrlMsg::Refused {
            id: 502,
            reason: Refusal::WrongState {
                state: PlayerState::Approaching
            }
        }
    );
}

#[test]
fn an_upload_is_refused_while_the_plan_is_playing() {
    let bytes = plan(2, 10, 5);
    let mut c: Controller<4096> = Controller::new();
    commit(&mut c, &bytes);
    let first = c.first_pose().unwrap();
    c.handle(
        &Request {
            id: 1,
            msg: HostMsg::Arm,
        },
        0,
        &first[..2],
    );
    c.handle(
        &Request {
            id: 2,
            msg: HostMsg::Start,
        },
        0,
        &[],
    );
    let r = c.handle(
        &Request {
            id: 3,
            msg: HostMsg::BeginUpload(UploadHeader {
                plan_id: 9,
                plan_len: 100,
                plan_crc: 0,
            }),
        },
        0,
        &[],
    );
    assert!(matches!(
        r.reply,
        CtrlMsg::Refused {
            reason: Refusal::Busy { .. },
            ..
        }
    ));
    assert!(c.store().plan().is_some(), "the playing plan is kept");
}

#[test]
fn estop_takes_effect_at_once_even_without_a_session() {
    let bytes = plan(2, 10, 5);
    let mut c: Controller<4096> = Controller::new();
    commit(&mut c, &bytes);
    let first = c.first_pose().unwrap();
    c.handle(
        &Request {
            id: 1,
            msg: HostMsg::Arm,
        },
        0,
        &first[..2],
    );
    c.handle(
        &Request {
            id: 2,
            msg: HostMsg::Start,
        },
        0,
        &[],
    );
    c.step(1);
    // A new session that has not said hello yet.
    c.handle(
        &Request {
            id: 9,
            msg: HostMsg::Hello(Hello {
                version: 0,
                schema: 0,
            }),
        },
        1,
        &[],
    );
    let r = c.handle(
        &Request {
            id: 3,
            msg: HostMsg::EStop,
        },
        1,
        &[],
    );
    assert!(r.torque_off_now);
    assert_eq!(c.state(), PlayerState::EStopped);
    let step = c.step(2).unwrap();
    assert_eq!(step.torque, regrasp_core::playback::Torque::Off);
    assert!(c.status(Default::default()).faults.contains(Faults::ESTOP));
}

#[test]
fn the_controller_plays_exactly_what_the_core_player_plays_from_the_decoded_keyframes() {
    // The host's simulation (a player over the decoded keyframes in a slice) and the
    // controller (a player over the plan store through the cursor) agree tick for tick.
    let bytes = plan(20, 120, 11);
    let mut c: Controller<16384> = Controller::new();
    commit(&mut c, &bytes);
    let view = PlanView::parse(&bytes).unwrap();
    let kfs: Vec<Keyframe> = view.keyframes().collect();
    let first = kfs[0].positions;
    let mut host = Player::new(view.header().plan_info()).unwrap();
    let mut source = SliceSource::new(&kfs);
    host.arm(&first[..20]).unwrap();
    host.start(&mut source, 0).unwrap();
    c.handle(
        &Request {
            id: 1,
            msg: HostMsg::Arm,
        },
        0,
        &first[..20],
    );
    c.handle(
        &Request {
            id: 2,
            msg: HostMsg::Start,
        },
        0,
        &[],
    );
    for now in 0..400 {
        let a = host.step(&mut source, now);
        let b = c.step(now).unwrap();
        assert_eq!(a, b, "tick {now}");
    }
    assert_eq!(c.state(), PlayerState::Finished);
}

#[test]
fn the_wire_cost_counts_every_frame_of_a_clean_upload() {
    let bytes = plan(20, 300, 42);
    let cost = wire_cost(&bytes).unwrap();
    let chunks = bytes.len().div_ceil(CHUNK_LEN) as u32;
    assert_eq!(cost.exchanges, chunks + 3);
    // Each full chunk frame carries 200 data bytes plus at most 17 bytes of framing: the
    // separator before it, id (up to 3 varint bytes), variant, offset (up to 5), length (2),
    // CRC (4), COBS overhead (1 for 254 bytes) and the terminator.
    assert!(cost.host_bytes as usize >= bytes.len());
    assert!((cost.host_bytes as usize) < bytes.len() + 17 * (chunks as usize + 3));
    // 115200 baud is 11520 bytes a second.
    let us = cost.micros(115_200, 0);
    let expected = (cost.host_bytes + cost.controller_bytes) as u64 * 1_000_000 / 11_520;
    assert!(us.abs_diff(expected) <= 1);
}

#[test]
fn at_a_tenth_of_a_percent_of_dropped_duplicated_and_flipped_bytes_the_upload_still_succeeds() {
    // Stated fault rate: each byte in either direction is dropped, duplicated or has a bit
    // flipped with probability 0.1 % each (a 212-byte chunk frame and its answer then get
    // through about half the time). Retries get the plan through, intact, on every seed tried.
    let bytes = plan(20, 400, 78);
    for seed in 1..=20u64 {
        let mut c: Controller<16384> = Controller::new();
        let mut link = Link {
            state: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15),
            drop: 1,
            duplicate: 1,
            flip: 1,
        };
        let summary = upload_through(&bytes, &mut c, &mut link, 30).unwrap();
        assert_eq!(summary.plan_len as usize, bytes.len());
        assert_eq!(c.store().plan().unwrap().bytes(), &bytes[..], "seed {seed}");
    }
}

#[test]
fn chunks_shrink_while_frames_are_lost_and_grow_back_to_the_most_a_frame_holds() {
    let mut len = ChunkLen::default();
    assert_eq!(len.get(), CHUNK_LEN as u16);
    for want in [100, 50, 25, 12, MIN_CHUNK_LEN, MIN_CHUNK_LEN] {
        len.on_loss();
        assert_eq!(len.get(), want);
    }
    // Doubling after GROW_AFTER clean chunks in a row; a loss in between starts the count
    // again.
    for _ in 0..GROW_AFTER - 1 {
        len.on_clean();
    }
    len.on_loss();
    assert_eq!(len.get(), MIN_CHUNK_LEN);
    let mut grown = vec![];
    for _ in 0..6 * u32::from(GROW_AFTER) {
        len.on_clean();
        grown.push(len.get());
    }
    assert_eq!(grown.last(), Some(&(CHUNK_LEN as u16)));
    assert!(grown.windows(2).all(|w| w[1] >= w[0]));
    assert_eq!(ChunkLen::starting_at(3).get(), MIN_CHUNK_LEN);
    assert_eq!(ChunkLen::starting_at(999).get(), CHUNK_LEN as u16);
}

#[test]
fn on_a_damaging_link_the_upload_cuts_its_chunks_and_still_commits_the_exact_plan() {
    // 1 % of bytes dropped, 1 % bit-flipped, 1 % duplicated, each way: a 212-byte frame
    // gets through about once in 600 tries, a 20-byte one about half the time.
    let bytes = plan(20, 300, 79);
    for seed in 1..=5u64 {
        let mut c: Controller<16384> = Controller::new();
        let mut link = Link {
            state: seed.wrapping_mul(0x2545_F491_4F6C_DD1D),
            drop: 10,
            duplicate: 10,
            flip: 10,
        };
        let mut lens = Vec::new();
        upload_logged(&bytes, &mut c, &mut link, 60, &mut lens).unwrap();
        assert_eq!(c.store().plan().unwrap().bytes(), &bytes[..], "seed {seed}");
        let mut sorted = lens.clone();
        sorted.sort_unstable();
        let median = sorted[sorted.len() / 2];
        assert!(
            (usize::from(MIN_CHUNK_LEN)..=64).contains(&median),
            "seed {seed}: median chunk {median} bytes"
        );
    }
    // A clean link keeps full chunks throughout.
    let mut c: Controller<16384> = Controller::new();
    let mut clean = Link {
        state: 1,
        drop: 0,
        duplicate: 0,
        flip: 0,
    };
    let mut lens = Vec::new();
    upload_logged(&bytes, &mut c, &mut clean, 3, &mut lens).unwrap();
    assert!(lens[..lens.len() - 1].iter().all(|&l| l == CHUNK_LEN));
}

#[test]
fn a_begin_with_the_header_of_the_upload_in_progress_resumes_it_where_it_was_cut() {
    let bytes = plan(20, 300, 80);
    let header = UploadHeader {
        plan_id: 80,
        plan_len: bytes.len() as u32,
        plan_crc: regrasp_protocol::frame::crc32(&bytes),
    };
    let mut c: Controller<16384> = Controller::new();
    connect(&mut c);
    let ask = |c: &mut Controller<16384>, id: u16, msg: HostMsg| {
        c.handle(&Request { id, msg }, 0, &[]).reply
    };
    assert_eq!(
        ask(&mut c, 1, HostMsg::BeginUpload(header)),
        CtrlMsg::Ack {
            id: 1,
            ack: Ack::UploadOpen { received: 0 }
        }
    );
    // 1000 bytes in chunks of 100, then the link is cut.
    for k in 0..10u16 {
        let at = usize::from(k) * 100;
        let chunk = Chunk {
            offset: at as u32,
            data: heapless::Vec::from_slice(&bytes[at..at + 100]).unwrap(),
        };
        assert_eq!(
            ask(&mut c, 10 + k, HostMsg::Chunk(chunk)),
            CtrlMsg::Ack {
                id: 10 + k,
                ack: Ack::ChunkStored {
                    received: (at + 100) as u32,
                    duplicate: false
                }
            }
        );
    }
    // A new uploader (a new `regrasp push` of the same plan) resumes at byte 1000.
    let mut up = Uploader::new(&bytes, 50).unwrap();
    let mut first_offset = None;
    loop {
        let Some(req) = up.request().cloned() else {
            break;
        };
        if let (None, HostMsg::Chunk(ch)) = (first_offset, &req.msg) {
            first_offset = Some(ch.offset);
        }
        let reply = c.handle(&req, 0, &[]).reply;
        if let Progress::Done(_) = up.on_reply(&reply).unwrap() {
            break;
        }
    }
    assert_eq!(first_offset, Some(1000));
    assert_eq!(c.store().plan().unwrap().bytes(), &bytes[..]);
    // Another plan's header starts afresh.
    let other = UploadHeader {
        plan_crc: header.plan_crc ^ 1,
        ..header
    };
    assert_eq!(
        ask(&mut c, 99, HostMsg::BeginUpload(other)),
        CtrlMsg::Ack {
            id: 99,
            ack: Ack::UploadOpen { received: 0 }
        }
    );
}

#[test]
fn a_chunk_overlapping_what_the_store_holds_adds_only_its_new_bytes() {
    // A retry cut shorter or longer than the first attempt: the store keeps the plan's bytes
    // in order whatever the lengths.
    let bytes = plan(4, 200, 81);
    let mut store: PlanStore<8192> = PlanStore::new();
    let up = UploadHeader {
        plan_id: 81,
        plan_len: bytes.len() as u32,
        plan_crc: regrasp_protocol::frame::crc32(&bytes),
    };
    store.begin(&up).unwrap();
    let chunk = |from: usize, to: usize| Chunk {
        offset: from as u32,
        data: heapless::Vec::from_slice(&bytes[from..to]).unwrap(),
    };
    assert_eq!(store.chunk(&chunk(0, 150)), Ok(ChunkOutcome::Stored));
    assert_eq!(store.chunk(&chunk(0, 50)), Ok(ChunkOutcome::Duplicate));
    assert_eq!(store.chunk(&chunk(100, 300)), Ok(ChunkOutcome::Stored));
    assert_eq!(
        store.chunk(&chunk(300, 300)),
        Ok(ChunkOutcome::Duplicate),
        "empty"
    );
    let mut at = 300;
    while at < bytes.len() {
        let to = (at + 37).min(bytes.len());
        store.chunk(&chunk(at, to)).unwrap();
        at = to;
    }
    assert_eq!(store.commit(81).unwrap().plan_len, bytes.len() as u32);
    assert_eq!(store.plan().unwrap().bytes(), &bytes[..]);
    // Past the declared length: the upload is broken.
    store.begin(&UploadHeader { plan_id: 2, ..up }).unwrap();
    let past = Chunk {
        offset: 0,
        data: heapless::Vec::from_slice(&[0u8; 200]).unwrap(),
    };
    let short = UploadHeader {
        plan_id: 3,
        plan_len: 100,
        ..up
    };
    store.begin(&short).unwrap();
    assert_eq!(
        store.chunk(&past),
        Err(PlanRejected::ChunkOverflow { declared: 100 })
    );
    assert_eq!(store.state(), StoreState::Empty);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn over_a_damaged_link_a_plan_arrives_intact_or_is_refused_never_half_applied(
        seed in 1u64..u64::MAX,
        drop in 0u32..15,
        duplicate in 0u32..15,
        flip in 0u32..15,
    ) {
        // Fault rates up to 1.5 % of bytes each (dropped, duplicated, bit-flipped).
        let bytes = plan(20, 150, 77);
        let mut c: Controller<8192> = Controller::new();
        let mut link = Link { state: seed, drop, duplicate, flip };
        let result = upload_through(&bytes, &mut c, &mut link, 30);
        match (&result, c.store().plan()) {
            (Ok(summary), Some(view)) => {
                prop_assert_eq!(view.bytes(), &bytes[..]);
                prop_assert_eq!(summary.plan_len as usize, bytes.len());
            }
            (Err(_), None) => {}
            // The commit's answer was lost for good: the controller has the exact plan,
            // the host reports failure. Still never a different plan.
            (Err(Failed::Silent { phase: Phase::Commit }), Some(view)) => {
                prop_assert_eq!(view.bytes(), &bytes[..]);
            }
            (r, v) => prop_assert!(false, "inconsistent: {:?}, plan stored: {}", r, v.is_some()),
        }
    }

    #[test]
    fn arbitrary_requests_never_make_the_controller_hold_an_unchecked_plan(
        reqs in prop::collection::vec((any::<u16>(), 0u8..12, any::<u32>(), prop::collection::vec(any::<u8>(), 0..=CHUNK_LEN)), 1..60),
    ) {
        let mut c: Controller<2048> = Controller::new();
        connect(&mut c);
        for (id, kind, x, data) in reqs {
            let msg = match kind {
                0 => HostMsg::BeginUpload(UploadHeader { plan_id: x, plan_len: x % 4096, plan_crc: x }),
                1..=4 => HostMsg::Chunk(Chunk { offset: (x % 4) * 100, data: heapless::Vec::from_slice(&data).unwrap() }),
                5 => HostMsg::Commit { plan_id: x },
                6 => HostMsg::Arm,
                7 => HostMsg::Start,
                8 => HostMsg::Pause,
                9 => HostMsg::Resume,
                10 => HostMsg::Stop,
                _ => HostMsg::EStop,
            };
            let _ = c.handle(&Request { id, msg }, x, &[]);
            let _ = c.step(x);
            if let Some(view) = c.store().plan() {
                prop_assert!(PlanView::parse(view.bytes()).is_ok());
            }
        }
    }
}
