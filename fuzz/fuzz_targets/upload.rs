//! The host's upload state machine against any controller: answers are built from the input
//! (right and wrong ids, every ack kind, refusals, statuses, timeouts, and messages decoded
//! from raw bytes, timeouts and signs of damage), so the fuzzer reaches every phase.
//! Invariants: no panic; the uploader asks for at most one request at a time, sends only
//! chunks of the plan's own bytes at their own offsets, between 1 byte and its current chunk
//! length, never past the plan, ends in `Done` only after a commit naming its plan, and never
//! reports more acknowledged than the plan holds.
#![no_main]

use arbitrary::{Arbitrary, Unstructured};
use libfuzzer_sys::fuzz_target;
use regrasp_fuzz::sample_plan;
use regrasp_protocol::messages::{Ack, HelloReply, PlanSummary, Refusal, Status};
use regrasp_protocol::upload::{Phase, Progress, Uploader};
use regrasp_protocol::{CtrlMsg, Hello, HostMsg};

fn answer(
    u: &mut Unstructured<'_>,
    id: u16,
    uploader: &Uploader<'_>,
    request_len: Option<u32>,
) -> arbitrary::Result<Option<CtrlMsg>> {
    let id = if bool::arbitrary(u)? { id } else { u16::arbitrary(u)? };
    let header = *uploader.upload_header();
    Ok(Some(match u.int_in_range(0..=8)? {
        0 => return Ok(None),
        1 => CtrlMsg::Hello(HelloReply {
            hello: if bool::arbitrary(u)? {
                Hello::OURS
            } else {
                Hello { version: u16::arbitrary(u)?, schema: u32::arbitrary(u)? }
            },
            accepted: bool::arbitrary(u)?,
            plan_capacity: if bool::arbitrary(u)? { 65_536 } else { u32::arbitrary(u)? },
            max_joints: if bool::arbitrary(u)? { 20 } else { u8::arbitrary(u)? },
        }),
        2 => CtrlMsg::Ack {
            id,
            ack: if bool::arbitrary(u)? {
                Ack::UploadOpen { received: if bool::arbitrary(u)? { 0 } else { u32::arbitrary(u)? % (header.plan_len + 2) } }
            } else {
                Ack::Done
            },
        },
        3 => CtrlMsg::Ack {
            id,
            ack: Ack::ChunkStored {
                received: match (uploader.phase(), request_len) {
                    (Phase::Chunk(at), Some(len)) if bool::arbitrary(u)? => at + len,
                    _ => u32::arbitrary(u)? % (header.plan_len + 2),
                },
                duplicate: bool::arbitrary(u)?,
            },
        },
        4 => CtrlMsg::Ack {
            id,
            ack: Ack::Committed(PlanSummary {
                plan_id: if bool::arbitrary(u)? { header.plan_id } else { u32::arbitrary(u)? },
                plan_len: if bool::arbitrary(u)? { header.plan_len } else { u32::arbitrary(u)? },
                joints: u8::arbitrary(u)?,
                keyframes: u16::arbitrary(u)?,
                tick_hz: u16::arbitrary(u)?,
                last_tick: u32::arbitrary(u)?,
            }),
        },
        5 => CtrlMsg::Refused { id, reason: Refusal::NoHandshake },
        6 => {
            let bytes = <&[u8]>::arbitrary(u)?;
            match postcard::from_bytes::<CtrlMsg>(bytes) {
                Ok(m) => m,
                Err(_) => return Ok(None),
            }
        }
        7 => {
            let bytes = <&[u8]>::arbitrary(u)?;
            match postcard::from_bytes::<Status>(bytes) {
                Ok(s) => CtrlMsg::Status(s),
                Err(_) => return Ok(None),
            }
        }
        _ => {
            let bytes = <&[u8]>::arbitrary(u)?;
            match postcard::from_bytes::<Ack>(bytes) {
                Ok(ack) => CtrlMsg::Ack { id, ack },
                Err(_) => return Ok(None),
            }
        }
    }))
}

fn run(u: &mut Unstructured<'_>) -> arbitrary::Result<()> {
    let plan = sample_plan(u)?;
    let Ok(uploader) = Uploader::new(&plan, u16::arbitrary(u)?) else {
        return Ok(());
    };
    let mut uploader = uploader.with_chunk_len(u16::arbitrary(u)?);
    for _ in 0..400 {
        let Some(request) = uploader.request().cloned() else {
            assert_eq!(uploader.phase(), Phase::Done);
            return Ok(());
        };
        let mut request_len = None;
        if let HostMsg::Chunk(chunk) = &request.msg {
            let start = chunk.offset as usize;
            assert_eq!(plan.get(start..start + chunk.data.len()), Some(&chunk.data[..]));
            assert!(!chunk.data.is_empty());
            assert!(chunk.data.len() <= usize::from(uploader.chunk_len()) || uploader.resent());
            assert_eq!(uploader.phase(), Phase::Chunk(chunk.offset));
            request_len = Some(chunk.data.len() as u32);
        }
        assert!(uploader.acknowledged() <= uploader.upload_header().plan_len);
        match answer(u, request.id, &uploader, request_len)? {
            None if bool::arbitrary(u)? => uploader.on_timeout(),
            None => uploader.on_damaged(),
            Some(msg) => match uploader.on_reply(&msg) {
                Ok(Progress::Done(summary)) => {
                    assert_eq!(summary.plan_id, uploader.upload_header().plan_id);
                    assert_eq!(uploader.phase(), Phase::Done);
                }
                Ok(Progress::Advanced { sent, total }) => assert!(sent <= total),
                Ok(Progress::Ignored) => {}
                Err(_) => return Ok(()),
            },
        }
    }
    Ok(())
}

fuzz_target!(|data: &[u8]| {
    let mut u = Unstructured::new(data);
    let _ = run(&mut u);
});
