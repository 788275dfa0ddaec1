//! The controller's session logic (the firmware's, run on the host): a sequence of requests
//! built from the input, mostly the right ones of an upload of a real plan (hello, begin,
//! chunks, commit) with corruptions, repeats, gaps and commands in between (arm, start, pause,
//! stop, e-stop, raw decoded messages), and ticks. Invariants: no panic; a commit is
//! acknowledged only for bytes that parse as a plan and match the announced CRC; the player
//! never commands a position outside the committed plan's joint limits.
#![no_main]

use arbitrary::{Arbitrary, Unstructured};
use libfuzzer_sys::fuzz_target;
use regrasp_fuzz::sample_plan;
use regrasp_protocol::controller::Controller;
use regrasp_protocol::frame::crc32;
use regrasp_protocol::messages::{Ack, Chunk, UploadHeader, CHUNK_LEN};
use regrasp_protocol::plan::PlanView;
use regrasp_protocol::{CtrlMsg, Hello, HostMsg, Request};

const CAPACITY: usize = 16 * 1024;

fn run(u: &mut Unstructured<'_>) -> arbitrary::Result<()> {
    let plan = sample_plan(u)?;
    let mut controller = Box::new(Controller::<CAPACITY>::new());
    let header = UploadHeader {
        plan_id: PlanView::parse(&plan).map(|v| v.header().plan_id).unwrap_or(7),
        plan_len: plan.len() as u32,
        plan_crc: crc32(&plan),
    };
    let mut now = 0u32;
    let mut id = 0u16;
    let mut next_offset = 0u32;
    for _ in 0..300 {
        if u.is_empty() {
            break;
        }
        id = if u.ratio(1, 8)? { id } else { id.wrapping_add(1) };
        let msg = match u.int_in_range(0..=15)? {
            0 => HostMsg::Hello(Hello::OURS),
            1 => HostMsg::BeginUpload(if u.ratio(7, 8)? {
                header
            } else {
                UploadHeader {
                    plan_id: u32::arbitrary(u)?,
                    plan_len: u32::arbitrary(u)? % (2 * CAPACITY as u32),
                    plan_crc: u32::arbitrary(u)?,
                }
            }),
            2..=8 => {
                let offset = if u.ratio(7, 8)? {
                    next_offset
                } else if u.ratio(1, 2)? {
                    next_offset.saturating_sub(u.int_in_range(0..=CHUNK_LEN as u32)?)
                } else {
                    u32::arbitrary(u)?
                };
                let start = offset as usize;
                let len = u.int_in_range(0..=CHUNK_LEN)?;
                let mut bytes = plan
                    .get(start.min(plan.len())..start.saturating_add(len).min(plan.len()))
                    .unwrap_or(&[])
                    .to_vec();
                if u.ratio(1, 16)? && !bytes.is_empty() {
                    let at = u.choose_index(bytes.len())?;
                    bytes[at] ^= u8::arbitrary(u)?.max(1);
                }
                HostMsg::Chunk(Chunk {
                    offset,
                    data: heapless::Vec::from_slice(&bytes).unwrap_or_default(),
                })
            }
            9 => HostMsg::Commit {
                plan_id: if u.ratio(7, 8)? { header.plan_id } else { u32::arbitrary(u)? },
            },
            10 => HostMsg::Arm,
            11 => HostMsg::Start,
            12 => [HostMsg::Pause, HostMsg::Resume, HostMsg::Stop, HostMsg::EStop, HostMsg::GetStatus]
                [u.choose_index(5)?]
                .clone(),
            13 => {
                let bytes = <&[u8]>::arbitrary(u)?;
                match postcard::from_bytes::<HostMsg>(bytes) {
                    Ok(m) => m,
                    Err(_) => continue,
                }
            }
            _ => {
                now = now.wrapping_add(u.int_in_range(1..=50)?);
                let _ = controller.step(now);
                continue;
            }
        };
        // The servos stand at the plan's first pose (or anywhere: the arm checks it).
        let joints = controller.player().map_or(0, |p| usize::from(p.info().joint_count));
        let mut present = controller.first_pose().unwrap_or_default();
        if u.ratio(1, 8)? {
            present[0] = i16::arbitrary(u)?;
        }
        let response =
            controller.handle(&Request { id, msg: msg.clone() }, now, &present[..joints]);
        // The next chunk starts where the controller says its bytes end.
        match &response.reply {
            CtrlMsg::Ack { ack: Ack::ChunkStored { received, .. } | Ack::UploadOpen { received }, .. } => {
                assert!(*received as usize <= CAPACITY);
                next_offset = *received;
            }
            _ => {}
        }
        if let (HostMsg::Commit { .. }, CtrlMsg::Ack { ack: Ack::Committed(summary), .. }) =
            (&msg, &response.reply)
        {
            let stored = controller.store().plan().expect("a committed plan is stored");
            assert_eq!(crc32(stored.bytes()), header.plan_crc);
            assert!(PlanView::parse(stored.bytes()).is_ok());
            assert_eq!(summary.plan_len as usize, stored.bytes().len());
        }
        if let (Some(player), Some(view)) = (controller.player(), controller.store().plan()) {
            for (goal, spec) in player.commanded().iter().zip(view.header().joints()) {
                assert!(
                    spec.limits.min <= *goal && *goal <= spec.limits.max || !player.state().torque_on(),
                    "goal {goal} outside {:?}",
                    spec.limits
                );
            }
        }
    }
    Ok(())
}

fuzz_target!(|data: &[u8]| {
    let mut u = Unstructured::new(data);
    let _ = run(&mut u);
});
