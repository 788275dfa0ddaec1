//! Instruction counts of the core's hot paths on the emulated Cortex-M4F.
//!
//! Run under `qemu-system-arm ... -icount shift=0` (scripts/qemu-bench.sh does it, and prints
//! a table); see [`regrasp_mcu::icount`] for how ticks become instructions. Prints
//!
//! ```text
//! calibration <instructions> <ticks> <overhead_ticks>
//! bench <name> <instructions>
//! ```
//!
//! `_per_pair` / `_per_sample` figures are totals divided by the repetitions, so they include
//! the loop around the call (a few instructions). These are instructions, not cycles: on a real
//! Cortex-M4F, loads, FPU divides/square roots (14 cycles) and taken branches cost more than one
//! cycle each, so cycles are higher by a workload-dependent factor (typically 1.2-1.6).
#![no_std]
#![no_main]

use core::fmt::Write;
use core::hint::black_box;

use cortex_m_rt::entry;
use regrasp_core::feature::contact_feature;
use regrasp_core::fit::{fit_gaussian, FitConfig, Gaussian2d};
use regrasp_core::gli::segment_gli;
use regrasp_core::playback::Interpolation;
use regrasp_core::segment::{Hysteresis, Thresholds};
use regrasp_core::writhe::{total_writhe, writhe_matrix_into, MatrixView};
use regrasp_core::Vec3;
use regrasp_mcu::board::{self, console_write, Outcome, CONSOLE_LINE_BYTES};
use regrasp_mcu::icount::Calibration;
use regrasp_mcu::line::Line;
use regrasp_mcu::report;

/// Repetitions of the single-pair measurement.
const PAIRS: usize = 256;

fn v(x: f32, y: f32, z: f32) -> Vec3<f32> {
    Vec3::new(x, y, z)
}

/// A finger of 10 segments dipping over a pen of 20 (the layout of the `writhe_matrix_10x20`
/// test vector), `height` above it at the closest point.
fn finger_over_pen(height: f32) -> ([Vec3<f32>; 11], [Vec3<f32>; 21]) {
    let mut finger = [Vec3::zero(); 11];
    for (k, p) in finger.iter_mut().enumerate() {
        let k = k as f32;
        let dip = if k > 5.0 { k - 5.0 } else { 5.0 - k };
        *p = v(-1.25 + 0.25 * k, 0.25 + 0.03125 * k, height + 0.0625 * dip);
    }
    let mut pen = [Vec3::zero(); 21];
    for (k, p) in pen.iter_mut().enumerate() {
        *p = v(0.0, -1.25 + 0.125 * k as f32, 0.0);
    }
    (finger, pen)
}

/// A Gaussian sampled at the cell centres of a 10x20 matrix.
fn gaussian_matrix(g: &Gaussian2d<f32>) -> [f32; 200] {
    let mut m = [0.0f32; 200];
    for (k, cell) in m.iter_mut().enumerate() {
        *cell = g.eval((k / 20) as f32 + 0.5, (k % 20) as f32 + 0.5);
    }
    m
}

fn line(args: core::fmt::Arguments<'_>) {
    let mut l = Line::<CONSOLE_LINE_BYTES>::new();
    let _ = l.write_fmt(args);
    console_write(l.as_bytes());
    console_write(b"\n");
}

/// The kinematics section of the default hand (`hands/rs303-20dof`), as
/// `regrasp_host::monitor::kinematics_section` writes it; its servos are plan joints 0..12
/// in order (thumb, index, middle: servo ids 1..=12).
const RS303_KINEMATICS: &[u8] = &[
    1, 0, 5, 1, 166, 155, 68, 60, 244, 253, 212, 60, 66, 96, 229, 60, 233, 220, 114, 63, 153, 232,
    161, 190, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 154, 153, 25, 63, 205, 204, 76, 191, 1, 0, 0, 0,
    3, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 128, 63, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
    0, 0, 0, 0, 128, 63, 0, 0, 0, 0, 2, 12, 0, 1, 3, 0, 0, 0, 0, 0, 0, 0, 0, 127, 106, 60, 61, 0,
    0, 128, 63, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 128, 63, 0, 0, 0, 0, 3, 231,
    255, 0, 3, 0, 0, 0, 0, 0, 0, 0, 0, 41, 92, 15, 61, 0, 0, 128, 63, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
    0, 0, 0, 0, 0, 0, 0, 0, 128, 63, 0, 0, 0, 0, 4, 8, 0, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 143, 194,
    245, 60, 0, 0, 128, 63, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 5, 1, 0, 0, 0, 0, 143, 194, 245,
    60, 205, 204, 204, 61, 0, 0, 128, 63, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 128, 63, 0, 0,
    0, 0, 0, 0, 0, 0, 5, 15, 0, 1, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 128, 63, 0, 0, 0,
    0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 128, 63, 0, 0, 0, 0, 6, 246, 255, 0, 3, 0, 0, 0,
    0, 0, 0, 0, 0, 205, 204, 76, 61, 0, 0, 128, 63, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
    0, 0, 128, 63, 0, 0, 0, 0, 7, 0, 0, 0, 3, 0, 0, 0, 0, 0, 0, 0, 0, 182, 243, 253, 60, 0, 0, 128,
    63, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 128, 63, 0, 0, 0, 0, 8, 30, 0, 1, 2,
    0, 0, 0, 0, 0, 0, 0, 0, 205, 204, 204, 60, 0, 0, 128, 63, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
    5, 1, 0, 0, 0, 0, 111, 18, 3, 60, 244, 253, 212, 61, 0, 0, 128, 63, 0, 0, 0, 0, 0, 0, 0, 0, 0,
    0, 0, 0, 0, 0, 128, 63, 0, 0, 0, 0, 0, 0, 0, 0, 9, 251, 255, 1, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0,
    0, 0, 0, 0, 0, 128, 63, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 128, 63, 0, 0, 0,
    0, 10, 20, 0, 0, 3, 0, 0, 0, 0, 0, 0, 0, 0, 27, 47, 93, 61, 0, 0, 128, 63, 0, 0, 0, 0, 0, 0, 0,
    0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 128, 63, 0, 0, 0, 0, 11, 0, 0, 0, 3, 0, 0, 0, 0, 0, 0, 0, 0,
    150, 67, 11, 61, 0, 0, 128, 63, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 128, 63,
    0, 0, 0, 0, 12, 241, 255, 1, 2, 0, 0, 0, 0, 0, 0, 0, 0, 244, 253, 212, 60, 0, 0, 128, 63, 0, 0,
    0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
];

/// The default hand's servo positions in its `t+ i+ m-` posture (servos 1..=12), every finger
/// on the pen, and with the index lifted 20 degrees off it.
const POSTURE_UNITS: [i16; 12] = [
    148, -270, -100, 323, 181, 526, 159, -178, -166, 293, 460, -141,
];
const LIFTED_UNITS: [i16; 12] = [
    148, -270, -100, 323, 181, 326, 159, -178, -166, 293, 460, -141,
];

/// One monitor step of three fingers (forward kinematics, strand, writhe matrix, contact feature
/// with a capped fit, hysteresis and sign) at matrix size `n1 x n2` with `iterations`.
fn monitor_case(
    clock: &board::Clock,
    cal: &Calibration,
    name: &str,
    (n1, n2, iterations): (u8, u8, u16),
    units: &[i16; 12],
) {
    use regrasp_core::monitor::{
        Expectation, ExpectedState, MonitorConfig, PenPose, PenSchedule, Reading,
    };
    use regrasp_protocol::monitor_section::decode_kinematics;
    let Ok(kin) = decode_kinematics::<f32>(RS303_KINEMATICS, None, &[]) else {
        board::exit(Outcome::Failure)
    };
    let Ok(pen) = PenSchedule::constant(PenPose {
        tail: v(0.0475, -0.0003, 0.1806),
        tip: v(0.0825, 0.0603, 0.0594),
    }) else {
        board::exit(Outcome::Failure)
    };
    let Ok(th) = Thresholds::new(0.55f32, 0.75) else {
        board::exit(Outcome::Failure)
    };
    let mut config = MonitorConfig::with_thresholds(th);
    config.measure.finger_segments = n1;
    config.measure.pen_segments = n2;
    config.measure.fit_iterations = iterations;
    config.stale_ticks = u32::MAX / 4;
    let Ok(state) = "t+p i+p m-p".parse() else {
        board::exit(Outcome::Failure)
    };
    let Ok(expectation) = Expectation::new(&[ExpectedState {
        tick: 0,
        state,
        early: 0,
        late: 0,
    }]) else {
        board::exit(Outcome::Failure)
    };
    let Ok(mut monitor) =
        regrasp_core::monitor::Monitor::new(config, kin.fingers, pen, expectation)
    else {
        board::exit(Outcome::Failure)
    };
    let mut readings = [None; 20];
    for (r, &u) in readings.iter_mut().zip(units) {
        *r = Some(Reading { units: u, at: 0 });
    }
    // The first step resamples the pen (once per pen pose): not part of a step's cost.
    let first = monitor.step(0, 0, &readings);
    line(format_args!(
        "info: {name}: measured {:?}",
        first.measured_state().map(|s| s.bits())
    ));
    let mut t = 1u32;
    let (n, _) = cal.count(clock, || {
        let mut acc = 0u32;
        for _ in 0..4 {
            acc += u32::from(monitor.step(t, t, black_box(&readings)).verdict.severity());
            t += 1;
        }
        acc
    });
    report::bench(name, n / 4);
}

/// Playback ticks of the bench plan.
const PLAYBACK_TICKS: u32 = 400;
/// Ticks between the bench plan's keyframes: the host's plan compiler puts one every ~2 ticks
/// on the example plan (501 keyframes in 1,000 ticks), so a new segment starts every other tick.
const PLAYBACK_KEYFRAME_EVERY: u32 = 2;
/// Keyframes of the bench plan.
const PLAYBACK_KEYFRAMES: usize = (PLAYBACK_TICKS / PLAYBACK_KEYFRAME_EVERY) as usize + 1;

/// Joint `joint`'s bench position at `tick`: a triangle wave of 900 units, a different period
/// per joint (so tangents are zero at some keyframes and not at others), every fifth joint
/// holding still for half of each period (flat segments: zero tangents).
fn playback_position(joint: usize, tick: u32) -> i16 {
    let period = 100 + 7 * joint as u32;
    let phase = tick % period;
    let half = period / 2;
    let ramp = if phase < half { phase } else { period - phase };
    let value = (1800 * ramp / half) as i32 - 900;
    let value = if joint % 5 == 4 && phase >= half {
        0
    } else {
        value
    };
    i16::try_from(value).unwrap_or(0)
}

/// One playback run of a 20-joint plan through the controller's own player and plan decoder
/// (`Player::step` over a `PlanSource`, what `Controller::step` does each tick): mean and max
/// instructions per tick.
fn playback_case(
    clock: &board::Clock,
    cal: &Calibration,
    name: &str,
    interpolation: Interpolation,
) {
    use regrasp_core::playback::{JointLimits, Keyframe, Player, MAX_JOINTS};
    use regrasp_protocol::plan::{encode_plan, JointSpec, KeyframeCursor, PlanSpec, PlanView};
    let limits = JointLimits {
        min: -1500,
        max: 1500,
        max_speed: 6000,
    };
    let joints: [JointSpec; MAX_JOINTS] = core::array::from_fn(|j| JointSpec {
        servo_id: j as u8 + 1,
        limits,
    });
    let keyframes: [Keyframe; PLAYBACK_KEYFRAMES] = core::array::from_fn(|k| {
        let tick = k as u32 * PLAYBACK_KEYFRAME_EVERY;
        Keyframe {
            tick,
            positions: core::array::from_fn(|j| playback_position(j, tick)),
        }
    });
    let spec = PlanSpec {
        plan_id: 1,
        tick_hz: 100,
        interpolation,
        joints: &joints,
    };
    let mut bytes = [0u8; 6 * 1024];
    let Ok(len) = encode_plan(&spec, &keyframes, &[], &mut bytes) else {
        board::exit(Outcome::Failure)
    };
    let Ok(view) = PlanView::parse(bytes.get(..len).unwrap_or(&[])) else {
        board::exit(Outcome::Failure)
    };
    let Ok(mut player) = Player::new(view.header().plan_info()) else {
        board::exit(Outcome::Failure)
    };
    let mut cursor = KeyframeCursor::new();
    let mut source = view.source(&mut cursor);
    let start = keyframes[0].positions;
    if player.arm(&start[..MAX_JOINTS]).is_err() || player.start(&mut source, 0).is_err() {
        board::exit(Outcome::Failure)
    }
    let (mut total, mut max) = (0u64, 0u64);
    let mut moved = 0i32;
    for now in 1..=PLAYBACK_TICKS {
        let (n, step) = cal.count(clock, || player.step(&mut source, black_box(now)));
        moved = moved.wrapping_add(i32::from(step.goals().first().copied().unwrap_or(0)));
        total += n;
        max = max.max(n);
    }
    black_box(moved);
    line(format_args!(
        "info: {name}: {len} plan bytes, {PLAYBACK_KEYFRAMES} keyframes, ended {}",
        player.state().name()
    ));
    for (suffix, instructions) in [("mean", total / u64::from(PLAYBACK_TICKS)), ("max", max)] {
        let mut label = Line::<64>::new();
        let _ = write!(label, "{name}_{suffix}");
        report::bench(
            core::str::from_utf8(label.as_bytes()).unwrap_or(name),
            instructions,
        );
    }
}

fn monitor_benches(clock: &board::Clock, cal: &Calibration) {
    monitor_case(
        clock,
        cal,
        "monitor_step_3_fingers",
        (8, 6, 1),
        &POSTURE_UNITS,
    );
    monitor_case(
        clock,
        cal,
        "monitor_step_3_fingers_index_apart",
        (8, 6, 1),
        &LIFTED_UNITS,
    );
    monitor_case(
        clock,
        cal,
        "monitor_step_3_fingers_10x6_k2",
        (10, 6, 2),
        &POSTURE_UNITS,
    );
    monitor_case(
        clock,
        cal,
        "monitor_step_3_fingers_10x20_k2",
        (10, 20, 2),
        &POSTURE_UNITS,
    );
    // One finger's forward kinematics and strand (4 joints, 8 segments).
    use regrasp_protocol::monitor_section::decode_kinematics;
    let Ok(kin) = decode_kinematics::<f32>(RS303_KINEMATICS, None, &[]) else {
        board::exit(Outcome::Failure)
    };
    let model = kin.fingers[1];
    let angles: [f32; 4] = core::array::from_fn(|k| {
        let units = POSTURE_UNITS.get(4 + k).copied().unwrap_or(0);
        model.joints().get(k).map_or(0.0, |j| j.servo.angle(units))
    });
    let mut strand = [Vec3::zero(); 9];
    let (n, _) = cal.count(clock, || {
        model
            .chain()
            .strand_into(black_box(&angles), &mut strand)
            .is_ok()
    });
    report::bench("monitor_fk_strand_4_joints_8_segments", n);
}

#[entry]
fn main() -> ! {
    let Ok(board) = board::init() else {
        board::exit(Outcome::Failure)
    };
    board::stack::paint();
    let clock = &board.clock;
    let cal = Calibration::measure(clock);
    line(format_args!(
        "calibration {} {} {}",
        cal.instructions, cal.ticks, cal.overhead_ticks
    ));

    // --- one segment pair, many distinct pairs (no constant folding, no cache effects) ---
    let mut pairs = [[Vec3::<f32>::zero(); 4]; PAIRS];
    let mut state: u32 = 1;
    for pair in pairs.iter_mut() {
        for p in pair.iter_mut() {
            let mut coord = || {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (state >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0
            };
            *p = v(coord(), coord(), coord());
        }
    }
    let pairs = black_box(pairs);
    let (n, sum) = cal.count(clock, || {
        let mut sum = 0.0f32;
        for [a0, a1, b0, b1] in pairs.iter().copied() {
            sum += segment_gli(a0, a1, b0, b1);
        }
        sum
    });
    black_box(sum);
    report::bench("segment_gli_per_pair", n / PAIRS as u64);

    // --- writhe matrix 10 x 20 (the controller's size) ---
    let (finger, pen) = black_box(finger_over_pen(0.125));
    let mut cells = [0.0f32; 200];
    let (n, total) = cal.count(clock, || writhe_matrix_into(&finger, &pen, &mut cells));
    black_box((total.ok(), &cells));
    report::bench("writhe_matrix_10x20", n);
    report::bench("writhe_matrix_10x20_per_pair", n / 200);

    // --- total writhe of two 100-segment chains, no matrix (the kernel's steady state) ---
    let mut a = [Vec3::<f32>::zero(); 101];
    let mut b = [Vec3::<f32>::zero(); 101];
    for k in 0..101 {
        let t = k as f32 / 100.0;
        a[k] = v(t * 4.0 - 2.0, 0.25 * t, 0.5 - t * t);
        b[k] = v(0.125 * t, t * 4.0 - 2.0, 0.25 + 0.5 * t);
    }
    let (a, b) = black_box((a, b));
    let (n, total) = cal.count(clock, || total_writhe(&a, &b));
    black_box(total.ok());
    report::bench("total_writhe_100x100_per_pair", n / 10_000);

    // --- Gaussian fits of 10 x 20 matrices (default configuration: up to 50 iterations) ---
    let cfg = FitConfig::<f32>::default();
    let cases = [
        (
            "fit_gaussian_10x20_peak",
            Gaussian2d {
                amplitude: 0.25,
                mu_x: 4.75,
                mu_y: 11.5,
                sigma_x: 1.5,
                sigma_y: 2.25,
                theta: 0.0,
            },
        ),
        (
            "fit_gaussian_10x20_rotated",
            Gaussian2d {
                amplitude: -0.375,
                mu_x: 3.25,
                mu_y: 6.5,
                sigma_x: 3.0,
                sigma_y: 1.25,
                theta: 0.5,
            },
        ),
        (
            "fit_gaussian_10x20_span",
            Gaussian2d {
                amplitude: 0.0625,
                mu_x: 5.0,
                mu_y: 10.0,
                sigma_x: 9.0,
                sigma_y: 1.5,
                theta: 1.0,
            },
        ),
    ];
    for (name, g) in cases {
        let m = black_box(gaussian_matrix(&g));
        let Ok(view) = MatrixView::new(&m, 10, 20) else {
            board::exit(Outcome::Failure)
        };
        let (n, fit) = cal.count(clock, || fit_gaussian(view, &cfg));
        match &fit {
            Ok(f) => line(format_args!(
                "info: {name}: converged in {} iterations",
                f.iterations
            )),
            Err(e) => line(format_args!("info: {name}: {e}")),
        }
        black_box(fit.ok());
        report::bench(name, n);
    }
    {
        let m = black_box(gaussian_matrix(&cases[0].1));
        let Ok(view) = MatrixView::new(&m, 10, 20) else {
            board::exit(Outcome::Failure)
        };
        let (n, fit) = cal.count(clock, || {
            fit_gaussian(view, &FitConfig::<f32>::with_max_iterations(0))
        });
        black_box(fit.err());
        report::bench("fit_gaussian_10x20_moments_only", n);
    }

    // --- contact feature of a real writhe matrix, and the streaming segmentation ---
    let view = match MatrixView::new(&cells, 10, 20) {
        Ok(view) => view,
        Err(_) => board::exit(Outcome::Failure),
    };
    let (n, feature) = cal.count(clock, || contact_feature(view, &cfg));
    black_box(feature.value);
    report::bench("contact_feature_10x20", n);

    let Ok(th) = Thresholds::new(0.25f32, 1.0) else {
        board::exit(Outcome::Failure)
    };
    let features = black_box([0.125f32, 0.5, 2.0, 0.75, 0.125, 0.3, 1.5, 0.2]);
    let mut h = Hysteresis::new(th);
    let (n, _) = cal.count(clock, || {
        for _ in 0..32 {
            for &f in features.iter() {
                black_box(h.push(f));
            }
        }
    });
    report::bench("hysteresis_push_per_sample", n / 256);

    // --- before the monitor's choices (8 x 6, one fit iteration): three fingers, each a
    // 10x20 writhe matrix, its contact feature (fit to convergence) and one segmentation
    // sample ---
    let fingers = black_box([
        finger_over_pen(0.125).0,
        finger_over_pen(0.5).0,
        finger_over_pen(2.0).0,
    ]);
    let mut hs = [Hysteresis::new(th); 3];
    let (n, _) = cal.count(clock, || {
        for (f, h) in fingers.iter().zip(hs.iter_mut()) {
            let mut m = [0.0f32; 200];
            if writhe_matrix_into(f, &pen, &mut m).is_ok() {
                if let Ok(view) = MatrixView::new(&m, 10, 20) {
                    black_box(h.push(contact_feature(view, &cfg).value));
                }
            }
        }
    });
    report::bench("monitor_step_3_fingers_10x20_converged", n);

    // --- the execution monitor's step on the default hand (rs303-20dof) ---
    monitor_benches(clock, &cal);

    // --- the playback tick, 20 joints, a keyframe every other tick ---
    playback_case(
        clock,
        &cal,
        "playback_tick_20_joints_pchip",
        Interpolation::MonotoneCubic,
    );
    playback_case(
        clock,
        &cal,
        "playback_tick_20_joints_linear",
        Interpolation::Linear,
    );

    // --- the tick's goal packet: 20 positions and one goal time (RS30x long packet, 108 B) ---
    {
        use regrasp_protocol::rs30x::{long_goals, ServoId};
        let Some(first) = ServoId::new(1) else {
            board::exit(Outcome::Failure)
        };
        let mut goals = [(first, 0i16); 20];
        for (k, g) in goals.iter_mut().enumerate() {
            *g = (
                ServoId::new(k as u8 + 1).unwrap_or(first),
                37 * k as i16 - 300,
            );
        }
        let goals = black_box(goals);
        let mut out = [0u8; 128];
        let (n, len) = cal.count(clock, || long_goals(&goals, 1, &mut out));
        black_box((len.ok(), &out));
        report::bench("goal_packet_20_servos", n);
    }

    // --- the float functions underneath (libm, in software: see mcu/README.md) ---
    let args = black_box([0.375f32, 1.25, 2.5, 0.0625, 3.0, 0.875, 1.5, 0.125]);
    type Case = (&'static str, fn(f32) -> f32);
    let libm_cases: [Case; 5] = [
        ("libm_sqrtf", libm::sqrtf),
        ("libm_expf", libm::expf),
        ("libm_sinf", libm::sinf),
        ("libm_logf", libm::logf),
        ("libm_atan2f", |x| libm::atan2f(x, 0.75)),
    ];
    for (name, f) in libm_cases {
        let (n, s) = cal.count(clock, || {
            let mut s = 0.0f32;
            for _ in 0..32 {
                for &x in args.iter() {
                    s += f(black_box(x));
                }
            }
            s
        });
        black_box(s);
        report::bench(name, n / 256);
    }

    line(format_args!("stack {}", board::stack::peak_use()));
    board::exit(Outcome::Success)
}
