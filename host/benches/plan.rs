//! The compact plan format and playback on the 20-joint, 10 s, 100 Hz example plan: encode,
//! check-and-decode, one full playback through the plan cursor (the controller's path), and
//! framing a chunk. Prints the size figures once (plan bytes, bytes per keyframe, upload
//! bytes and time at 115200 baud) so that a bench run documents them next to the speeds.

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use regrasp_core::playback::{Keyframe, PlayState, Player};
use regrasp_host::plan::example_plan;
use regrasp_protocol::frame::{encode_frame, MAX_FRAME_LEN};
use regrasp_protocol::messages::{Chunk, HostMsg, Request, CHUNK_LEN};
use regrasp_protocol::plan::{
    encode_plan, KeyframeCursor, PlanSpec, PlanView, HEADER_LEN, JOINT_RECORD_LEN,
};
use regrasp_protocol::upload::wire_cost;

fn bench_plan(c: &mut Criterion) {
    let plan = example_plan();
    let bytes = plan.bytes().to_vec();
    let view = PlanView::parse(&bytes).unwrap();
    let header = *view.header();
    let joints: Vec<_> = header.joints().to_vec();
    let keyframes: Vec<Keyframe> = view.keyframes().collect();
    let spec = PlanSpec {
        plan_id: header.plan_id,
        tick_hz: header.tick_hz,
        interpolation: header.interpolation,
        joints: &joints,
    };

    let cost = wire_cost(&bytes).unwrap();
    let kf_bytes = bytes.len() - HEADER_LEN - JOINT_RECORD_LEN * joints.len();
    eprintln!(
        "example plan: {} joints, {} keyframes, {} bytes ({:.2} per keyframe); upload {} exchanges, \
         {} B up + {} B down = {:.3} s at 115200 baud (line time)",
        joints.len(),
        keyframes.len(),
        bytes.len(),
        kf_bytes as f64 / keyframes.len() as f64,
        cost.exchanges,
        cost.host_bytes,
        cost.controller_bytes,
        cost.micros(115_200, 0) as f64 / 1e6
    );

    let mut group = c.benchmark_group("plan");
    group.throughput(Throughput::Elements(keyframes.len() as u64));
    let mut out = vec![0u8; bytes.len()];
    group.bench_function("encode_20j_1001kf", |b| {
        b.iter(|| encode_plan(black_box(&spec), black_box(&keyframes), &[], &mut out).unwrap())
    });
    group.bench_function("parse_and_decode_20j_1001kf", |b| {
        b.iter(|| {
            let view = PlanView::parse(black_box(&bytes)).unwrap();
            view.keyframes()
                .fold(0i64, |a, kf| a + i64::from(kf.positions[7]))
        })
    });
    group.bench_function("playback_20j_1001_ticks", |b| {
        b.iter(|| {
            let mut player = Player::new(header.plan_info()).unwrap();
            let mut cursor = KeyframeCursor::new();
            let mut source = view.source(&mut cursor);
            player.arm(&keyframes[0].positions[..joints.len()]).unwrap();
            player.start(&mut source, 0).unwrap();
            let mut now = 0;
            while player.step(&mut source, now).state != PlayState::Finished {
                now += 1;
            }
            now
        })
    });
    group.finish();

    let chunk = Request {
        id: 7,
        msg: HostMsg::Chunk(Chunk {
            offset: 600,
            data: regrasp_protocol::heapless::Vec::from_slice(&bytes[..CHUNK_LEN]).unwrap(),
        }),
    };
    let mut frame = [0u8; MAX_FRAME_LEN];
    c.bench_function("frame/encode_chunk_200B", |b| {
        b.iter(|| encode_frame(black_box(&chunk), &mut frame).unwrap())
    });
}

criterion_group!(benches, bench_plan);
criterion_main!(benches);
