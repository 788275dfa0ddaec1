//! The firmware's logic on the host: [`crate::app`], [`crate::servo`] and [`crate::monitor`]
//! driven through mock ports ([`mock`]) and simulated servos, with made-up time. QEMU then
//! proves the same code on the target (`tests/tests/e2e_push.rs`, `monitor_qemu.rs`), not
//! instead of these.
//!
//! Run with `cargo test --manifest-path mcu/Cargo.toml --lib --features host-test --target
//! <host triple>` (scripts/test-all.sh does).

mod app;
mod mock;
mod monitor;
mod servo;

use std::boxed::Box;
use std::vec::Vec;

use regrasp_core::playback::{Interpolation, JointLimits, Keyframe, MAX_JOINTS};
use regrasp_protocol::frame::crc32;
use regrasp_protocol::messages::{Ack, Chunk, CtrlMsg, Hello, HostMsg, UploadHeader, CHUNK_LEN};
use regrasp_protocol::plan::{encode_plan, encoded_plan_len, JointSpec, PlanSpec};

use crate::app::{App, PlanController};
use crate::monitor::MonitorSide;
use crate::ports::NoMeter;
use crate::time::Instant;
use mock::{MockBus, MockHost};

/// A plan of `ids` (limits ±1500, 300 deg/s) through `keyframes` `(tick, positions)` with
/// `sections`, at 100 Hz, linear.
fn plan_bytes(ids: &[u8], keyframes: &[(u32, Vec<i16>)], sections: &[(u8, &[u8])]) -> Vec<u8> {
    let joints: Vec<JointSpec> = ids
        .iter()
        .map(|&servo_id| JointSpec {
            servo_id,
            limits: JointLimits {
                min: -1500,
                max: 1500,
                max_speed: 3000,
            },
        })
        .collect();
    let spec = PlanSpec {
        plan_id: 0x7E57,
        tick_hz: 100,
        interpolation: Interpolation::Linear,
        joints: &joints,
    };
    let kfs: Vec<Keyframe> = keyframes
        .iter()
        .map(|(tick, p)| {
            let mut positions = [0i16; MAX_JOINTS];
            positions[..p.len()].copy_from_slice(p);
            Keyframe {
                tick: *tick,
                positions,
            }
        })
        .collect();
    let mut out = std::vec![0u8; encoded_plan_len(&spec, &kfs, sections)];
    encode_plan(&spec, &kfs, sections, &mut out).expect("the test plan encodes");
    out
}

/// The application on mock ports, at a millisecond clock the test advances.
struct Rig {
    app: App,
    host: MockHost,
    bus: MockBus,
    now: u64,
}

impl Rig {
    /// The application with servos `(id, position)` on its bus; `assume_pose`: arm at the
    /// plan's first pose when no servo answers (the QEMU board's policy).
    fn new(servos: &[(u8, i16)], assume_pose: bool) -> Self {
        // 64 KiB of plan store and the monitor's 18 KB: statics on the target, leaked boxes
        // here (one per test).
        let ctrl: &'static mut PlanController = Box::leak(Box::new(PlanController::new()));
        let monitor: &'static mut MonitorSide = Box::leak(Box::new(MonitorSide::new()));
        Self {
            app: App::new(ctrl, monitor, Instant::from_millis(0), assume_pose),
            host: MockHost::default(),
            bus: MockBus::with_servos(servos),
            now: 0,
        }
    }

    /// Polls once at the current time.
    fn poll(&mut self) {
        self.app.poll(
            Instant::from_millis(self.now),
            &mut self.host,
            &mut self.bus,
            &NoMeter,
        );
    }

    /// Polls every millisecond for `ms` milliseconds.
    fn run_ms(&mut self, ms: u64) {
        for _ in 0..ms {
            self.now += 1;
            self.poll();
        }
    }

    /// Sends `msg` and runs until its answer comes (at most 100 ms); returns the answer and
    /// keeps every other message in `self.others`.
    fn request(&mut self, msg: HostMsg) -> CtrlMsg {
        let id = self.host.send(msg);
        self.answer_to(id)
    }

    /// Runs until the answer to request `id` comes (at most 100 ms).
    fn answer_to(&mut self, id: u16) -> CtrlMsg {
        for _ in 0..100 {
            self.run_ms(1);
            let messages = self.host.take_messages();
            let mut found = None;
            for m in messages {
                match &m {
                    CtrlMsg::Ack { id: got, .. } | CtrlMsg::Refused { id: got, .. }
                        if *got == id =>
                    {
                        found = Some(m)
                    }
                    CtrlMsg::Hello(_) => found = Some(m),
                    _ => {}
                }
            }
            if let Some(m) = found {
                return m;
            }
        }
        panic!("no answer to request {id}");
    }

    /// Handshake, upload and commit of `plan`.
    fn upload(&mut self, plan: &[u8]) {
        assert!(matches!(
            self.request(HostMsg::Hello(Hello::OURS)),
            CtrlMsg::Hello(h) if h.accepted
        ));
        let header = UploadHeader {
            plan_id: 0x7E57,
            plan_len: plan.len() as u32,
            plan_crc: crc32(plan),
        };
        assert!(matches!(
            self.request(HostMsg::BeginUpload(header)),
            CtrlMsg::Ack { .. }
        ));
        for (index, piece) in plan.chunks(CHUNK_LEN).enumerate() {
            let chunk = Chunk {
                offset: (index * CHUNK_LEN) as u32,
                data: heapless_vec(piece),
            };
            assert!(matches!(
                self.request(HostMsg::Chunk(chunk)),
                CtrlMsg::Ack { .. }
            ));
        }
        let committed = self.request(HostMsg::Commit { plan_id: 0x7E57 });
        assert!(
            matches!(
                committed,
                CtrlMsg::Ack {
                    ack: Ack::Committed(_),
                    ..
                }
            ),
            "{committed:?}"
        );
    }
}

fn heapless_vec(bytes: &[u8]) -> regrasp_protocol::heapless::Vec<u8, CHUNK_LEN> {
    regrasp_protocol::heapless::Vec::from_slice(bytes).expect("a chunk fits")
}
