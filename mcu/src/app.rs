//! Application logic, independent of the board.
//!
//! Everything here takes the time, the host link, the servo bus and a work meter as
//! parameters; nothing names a peripheral. The session and playback logic itself is the
//! protocol crate's [`Controller`] (tested on the host); this module wires it to the ports:
//!
//! ```text
//! USART1 bytes ──▶ FrameAccumulator ──▶ Controller::handle(request, tick, present pose)
//!                     (rejects and counts       └──▶ reply ──▶ encode_frame ──▶ USART1
//!                      every bad frame)               torque_off_now ──▶ ServoSide::torque_off
//! every plan tick:  Controller::step(tick) ──▶ ServoSide::on_step ──▶ RS30x packets ──▶ USART2
//! ```
//!
//! # Plan storage
//!
//! [`PLAN_CAPACITY`] = 64 KiB of the 128 KiB SRAM hold the plan (a static, not the stack).
//! The 20-joint, 10 s, 100 Hz example plan (one keyframe per tick) is 21,201 bytes, so the
//! store holds about 31 s of such a plan (21 bytes per keyframe), or much longer plans with
//! sparser keyframes (the player interpolates). The rest of SRAM is left for the stack and
//! the link and bus buffers (~2 KiB); the execution monitor's 18.5 KB are a static of their
//! own, in the CCM on the real board (see [`crate::monitor`]).
//!
//! # Ticks
//!
//! The SysTick clock counts milliseconds; plan ticks are derived at the committed plan's rate
//! (100 Hz before any plan). Every tick is stepped exactly once, in order, even when the loop
//! falls behind (catch-up, up to [`MAX_CATCH_UP_TICKS`]; beyond that one step covers the
//! whole gap, which the player handles by scaling its velocity limits, and the skip is logged
//! as an overrun). So the goals are the same sequence as the host's simulation, tick for tick,
//! whatever the timing; on the real board a goal packet not yet sent when the next tick's is
//! ready is replaced (latest wins, see [`crate::servo`]).
//!
//! # Safety policies
//!
//! - **Boot**: torque off is the first packet on the bus, and torque stays off until a plan
//!   is committed and armed.
//! - **Arm** reads the servos' present positions first (one at a time, bounded waits) and arms
//!   there, so torque goes on where the hand is. If a servo does not answer, the real board
//!   refuses to arm (`PoseUnavailable`, fault `SERVO_BUS`); QEMU, with no servos on its bus,
//!   arms at the pose the servos were last commanded to if torque is on, else at the plan's
//!   first keyframe (`board::ASSUME_POSE_WITHOUT_SERVOS`). The arm is answered when the read
//!   is done; a retry of it meanwhile is ignored (it is being carried out).
//! - **E-stop** acts on the frame's arrival: the player is e-stopped, pending goals are
//!   dropped and torque off goes out as soon as the line is free (no goal is sent after it). An
//!   e-stop during an arm's pose read cancels the arm (refused as `WrongState(EStopped)`,
//!   also when retried), so the arm cannot turn torque back on behind the e-stop.
//! - **Link loss** never changes the motion: the host is not needed during playback
//!   (`regrasp push --start` exits once the plan runs). A playing plan finishes and holds its
//!   last keyframe, a paused plan holds, an approach completes; nothing jumps. A frame cut off
//!   by the link (bytes, then [`LINK_FRAME_TIMEOUT_MS`] of silence without its end) is
//!   discarded, and during playback flags `LINK_LOST` in the status. An upload cut off leaves
//!   no plan (the store is all-or-nothing), so nothing half-uploaded can play.
//! - **Bring-up** requests (`HostMsg::Servo*`: read a servo, torque, move, id change, ROM
//!   write, reboot) are refused while a plan is armed or runs (`Busy`) and carried out one at
//!   a time on the bus; the answer comes when the bus operation is done (a read: its reply, or
//!   `ServoSilent` after the bounded retries). A retry meanwhile is ignored; an e-stop cancels
//!   an operation not yet sent. Their arguments are checked here before anything is sent.
//! - **Corrupted frames** are rejected by the accumulator (COBS, CRC-32, decoding, length),
//!   counted by reason in the status' `link` counters, logged, and never acted upon; each is
//!   answered by a [`CtrlMsg::Nak`] with the counts, so the host resends at once.

use core::mem::MaybeUninit;
use core::sync::atomic::{AtomicBool, Ordering};

use regrasp_core::playback::{PlayState, Step, MAX_JOINTS};
use regrasp_protocol::controller::{Admission, Controller};
use regrasp_protocol::frame::{encode_frame, FeedResult, FrameAccumulator, MAX_FRAME_LEN};
use regrasp_protocol::messages::{
    Ack, CtrlMsg, Faults, HostMsg, PlayerState, Refusal, Request, ServoReport,
};
use regrasp_protocol::rs30x::{ServoId, TorqueMode, BROADCAST_ID};

use crate::monitor::MonitorSide;
use crate::ports::{BusPort, HostPort, WorkMeter};
use crate::servo::{BringUp, BringUpOutcome, JointIds, PoseOutcome, ServoSide};
use crate::time::Instant;
use crate::{info, warn};

/// Bytes of plan storage (see the module documentation for the budget).
pub const PLAN_CAPACITY: usize = 64 * 1024;

/// The controller with this firmware's plan store.
pub type PlanController = Controller<PLAN_CAPACITY>;

/// Playback rate before a plan says otherwise.
pub const DEFAULT_TICK_HZ: u16 = 100;

/// A frame whose bytes stop arriving for this long is discarded (the link was cut).
pub const LINK_FRAME_TIMEOUT_MS: u64 = 250;

/// Ticks the loop steps one by one to catch up after a stall; a longer gap is one step.
pub const MAX_CATCH_UP_TICKS: u32 = 1000;

/// Host-link bytes taken per pass of the main loop (the rest wait in the queue), so that
/// ticks stay on time while a plan streams in.
const HOST_BYTES_PER_POLL: usize = 256;

/// The heartbeat period: long enough not to flood the log, short enough that a smoke test
/// under QEMU sees a few beats in about a second.
pub const HEARTBEAT_PERIOD_MS: u64 = 250;

/// The controller's memory, in cortex-m-rt's `.uninit` section (not zeroed, not copied from
/// flash): a `static` initialised with `Controller::new()` would put all 64 KiB in `.data`,
/// i.e. in flash too, since a few of its bytes (enum niches) are not zero.
#[cfg_attr(target_os = "none", link_section = ".uninit.CONTROLLER")]
static mut CONTROLLER: MaybeUninit<PlanController> = MaybeUninit::uninit();
static CONTROLLER_TAKEN: AtomicBool = AtomicBool::new(false);

/// The firmware's controller, a static (64 KiB of plan store do not belong on the stack),
/// initialised in place. `Some` once: later calls get `None`.
pub fn take_controller() -> Option<&'static mut PlanController> {
    if CONTROLLER_TAKEN.swap(true, Ordering::AcqRel) {
        return None;
    }
    // SAFETY: the flag above hands out this reference at most once, and nothing else names
    // the static, so it is never aliased; it is initialised before the reference is made.
    unsafe {
        let slot = &mut *core::ptr::addr_of_mut!(CONTROLLER);
        Some(init_controller(slot))
    }
}

#[inline(never)]
fn init_controller(slot: &'static mut MaybeUninit<PlanController>) -> &'static mut PlanController {
    slot.write(Controller::new())
}

/// Says when the next heartbeat is due.
#[derive(Debug)]
pub struct Heartbeat {
    period_ms: u64,
    next_due: Instant,
    beats: u32,
}

impl Heartbeat {
    /// A heartbeat every `period_ms` milliseconds (at least 1), the first one due `period_ms`
    /// after `start`.
    pub fn new(start: Instant, period_ms: u64) -> Self {
        let period_ms = period_ms.max(1);
        Self {
            period_ms,
            next_due: start.add_millis(period_ms),
            beats: 0,
        }
    }

    /// Called with the current time; returns the beat number (1, 2, ...) when one is due.
    /// Beats missed while the caller was busy are not replayed: the next one is scheduled a
    /// full period after `now`.
    pub fn poll(&mut self, now: Instant) -> Option<u32> {
        if now < self.next_due {
            return None;
        }
        self.beats = self.beats.wrapping_add(1);
        self.next_due = now.add_millis(self.period_ms);
        Some(self.beats)
    }
}

/// Plan ticks from the millisecond clock, at a rate that changes with the committed plan.
#[derive(Clone, Copy, Debug)]
struct TickClock {
    hz: u16,
    base_ms: u64,
    base_tick: u32,
    /// The last tick stepped.
    stepped: u32,
}

impl TickClock {
    fn new(now: Instant) -> Self {
        Self {
            hz: DEFAULT_TICK_HZ,
            base_ms: now.as_millis(),
            base_tick: 0,
            stepped: 0,
        }
    }

    /// The tick due at `now`.
    fn due(&self, now: Instant) -> u32 {
        let ms = now.as_millis().saturating_sub(self.base_ms);
        let ticks = ms.saturating_mul(u64::from(self.hz)) / 1000;
        self.base_tick.wrapping_add(ticks as u32)
    }

    /// Continues from the last tick stepped at a new rate.
    fn set_rate(&mut self, hz: u16, now: Instant) {
        if hz == 0 || hz == self.hz {
            return;
        }
        self.hz = hz;
        self.base_ms = now.as_millis();
        self.base_tick = self.stepped;
    }
}

/// Work per playback tick over one run, for the closing log line.
#[derive(Clone, Copy, Debug, Default)]
struct RunStats {
    ticks: u32,
    total: u64,
    max: u64,
    step_total: u64,
    step_max: u64,
    goal_packets_at_start: u32,
    superseded_at_start: u32,
}

/// The goal time sent with each tick's positions: one tick, in 10 ms units, at least 1.
pub fn goal_time_10ms(tick_hz: u16) -> u16 {
    let hz = tick_hz.max(1);
    100u16.div_ceil(hz).max(1)
}

fn message_name(msg: &HostMsg) -> &'static str {
    match msg {
        HostMsg::Hello(_) => "hello",
        HostMsg::GetStatus => "status",
        HostMsg::BeginUpload(_) => "begin-upload",
        HostMsg::Chunk(_) => "chunk",
        HostMsg::Commit { .. } => "commit",
        HostMsg::Arm => "arm",
        HostMsg::Start => "start",
        HostMsg::Pause => "pause",
        HostMsg::Resume => "resume",
        HostMsg::Stop => "stop",
        HostMsg::EStop => "estop",
        HostMsg::ServoRead { .. } => "servo-read",
        HostMsg::ServoTorque { .. } => "servo-torque",
        HostMsg::ServoMove { .. } => "servo-move",
        HostMsg::ServoWriteId { .. } => "servo-write-id",
        HostMsg::ServoWriteRom { .. } => "servo-write-rom",
        HostMsg::ServoReboot { .. } => "servo-reboot",
    }
}

/// The bus operation of a bring-up request, or why its arguments are refused.
fn bring_up_of(msg: &HostMsg) -> Result<BringUp, Refusal> {
    let servo = |id: u8| ServoId::new(id).ok_or(Refusal::BadServoArgument);
    let any = |id: u8| {
        if id == BROADCAST_ID || ServoId::new(id).is_some() {
            Ok(id)
        } else {
            Err(Refusal::BadServoArgument)
        }
    };
    match *msg {
        HostMsg::ServoRead { id } => Ok(BringUp::Read(servo(id)?)),
        HostMsg::ServoTorque { id, mode } => {
            let mode = match mode {
                0 => TorqueMode::Off,
                1 => TorqueMode::On,
                2 => TorqueMode::Brake,
                _ => return Err(Refusal::BadServoArgument),
            };
            Ok(BringUp::Torque { id: any(id)?, mode })
        }
        HostMsg::ServoMove {
            id,
            position,
            time_10ms,
        } => {
            if !(-1500..=1500).contains(&position) {
                return Err(Refusal::BadServoArgument);
            }
            Ok(BringUp::Move {
                id: servo(id)?,
                position,
                time_10ms,
            })
        }
        HostMsg::ServoWriteId { id, new_id } => Ok(BringUp::WriteId {
            id: servo(id)?,
            new_id: servo(new_id)?,
        }),
        HostMsg::ServoWriteRom { id } => Ok(BringUp::WriteRom(servo(id)?)),
        HostMsg::ServoReboot { id } => Ok(BringUp::Reboot(servo(id)?)),
        _ => Err(Refusal::NoServoBus),
    }
}

/// The application (see the module documentation).
pub struct App {
    ctrl: &'static mut PlanController,
    frames: FrameAccumulator,
    servo: ServoSide,
    ticks: TickClock,
    assume_pose: bool,
    /// A frame is partly received: since when the link has been silent.
    partial_since: Option<Instant>,
    /// The id of an arm waiting for its pose read.
    pending_arm: Option<u16>,
    /// The id of an arm cancelled by an e-stop (its retries get the same refusal).
    cancelled_arm: Option<u16>,
    /// The id of a bring-up request being carried out on the bus, and its operation.
    pending_servo: Option<(u16, BringUp)>,
    last_state: PlayerState,
    run: RunStats,
    runs_ended: u32,
    rx_lost_logged: u32,
    overruns: u32,
    /// The execution monitor (`crate::monitor`): a static (`monitor::take_monitor`).
    monitor: &'static mut MonitorSide,
}

impl App {
    /// The application around `ctrl` and `monitor`, starting at `now`.
    /// `assume_pose_without_servos`: `board::ASSUME_POSE_WITHOUT_SERVOS` (see the arm policy).
    pub fn new(
        ctrl: &'static mut PlanController,
        monitor: &'static mut MonitorSide,
        now: Instant,
        assume_pose_without_servos: bool,
    ) -> Self {
        let last_state = ctrl.state();
        Self {
            ctrl,
            frames: FrameAccumulator::new(),
            servo: ServoSide::new(),
            ticks: TickClock::new(now),
            assume_pose: assume_pose_without_servos,
            partial_since: None,
            pending_arm: None,
            cancelled_arm: None,
            pending_servo: None,
            last_state,
            run: RunStats::default(),
            runs_ended: 0,
            rx_lost_logged: 0,
            overruns: 0,
            monitor,
        }
    }

    /// One pass of the main loop: due ticks, host frames, servo bus.
    pub fn poll(
        &mut self,
        now: Instant,
        host: &mut impl HostPort,
        bus: &mut impl BusPort,
        meter: &impl WorkMeter,
    ) {
        self.servo.poll_rx(now, bus);
        if self.pending_arm.is_none() {
            let playing = matches!(
                self.ctrl.state(),
                PlayerState::Approaching | PlayerState::Playing | PlayerState::Paused
            );
            let header = self.ctrl.store().header();
            self.monitor
                .poll_reads(&mut self.servo, header, self.ticks.stepped, playing);
        }
        self.run_due_ticks(now, bus, meter);
        while let Some(report) = self.monitor.take_report() {
            self.send_reply(CtrlMsg::Monitor(report), host);
        }
        if self.monitor.take_status_due() {
            let status = self.ctrl.status(self.frames.counters());
            self.send_reply(CtrlMsg::Status(status), host);
        }
        self.take_host_bytes(now, host, bus);
        self.finish_pending_arm(host);
        self.finish_servo_request(host);
        self.watch_link(now, host);
        self.servo.poll_tx(now, bus);
    }

    fn run_due_ticks(&mut self, now: Instant, bus: &mut impl BusPort, meter: &impl WorkMeter) {
        let due = self.ticks.due(now);
        let behind = due.wrapping_sub(self.ticks.stepped);
        if behind > u32::MAX / 2 {
            return;
        }
        if behind > MAX_CATCH_UP_TICKS {
            self.overruns = self.overruns.wrapping_add(1);
            warn!(
                "overrun: {} ticks behind, stepping them at once (overrun {})",
                behind, self.overruns
            );
            self.ticks.stepped = due.wrapping_sub(1);
        }
        while self.ticks.stepped != due {
            self.ticks.stepped = self.ticks.stepped.wrapping_add(1);
            let tick = self.ticks.stepped;
            self.tick(tick, now, bus, meter);
        }
    }

    /// One playback tick: the controller's step, its packets, and the bus.
    fn tick(&mut self, tick: u32, now: Instant, bus: &mut impl BusPort, meter: &impl WorkMeter) {
        let mark = meter.mark();
        let mut step = self.ctrl.step(tick);
        let step_work = meter.since(mark);
        if let Some(s) = step.as_mut() {
            let time_ms = u32::try_from(now.as_millis()).unwrap_or(u32::MAX);
            self.monitor.on_tick(tick, time_ms, s, self.ctrl, meter);
        }
        if let (Some(step), Some(header)) = (step.as_ref(), self.ctrl.store().header()) {
            let ids = JointIds::of(header);
            if self.monitor.sends_goals(tick, step) {
                let goal_time = self
                    .monitor
                    .goal_time_10ms(header.tick_hz, goal_time_10ms(header.tick_hz));
                self.servo.on_step(step, &ids, goal_time);
            }
        }
        self.servo.poll_tx(now, bus);
        let work = meter.since(mark);
        if let Some(step) = step {
            self.after_step(&step, tick, work, step_work, meter.counts());
        }
    }

    fn after_step(&mut self, step: &Step, tick: u32, work: u64, step_work: u64, counts: bool) {
        let state = PlayerState::from(step.state);
        if matches!(step.state, PlayState::Approaching | PlayState::Playing) {
            let r = &mut self.run;
            r.ticks = r.ticks.wrapping_add(1);
            r.total = r.total.wrapping_add(work);
            r.max = r.max.max(work);
            r.step_total = r.step_total.wrapping_add(step_work);
            r.step_max = r.step_max.max(step_work);
        }
        if state != self.last_state {
            self.on_state_change(self.last_state, state, step, tick, counts);
            self.last_state = state;
        }
    }

    fn on_state_change(
        &mut self,
        from: PlayerState,
        to: PlayerState,
        step: &Step,
        tick: u32,
        counts: bool,
    ) {
        info!(
            "player {} -> {} at tick {} (plan tick {}, keyframe {})",
            from.name(),
            to.name(),
            tick,
            step.plan_tick,
            step.keyframe
        );
        let was_running = matches!(
            from,
            PlayerState::Approaching | PlayerState::Playing | PlayerState::Paused
        );
        let running = matches!(
            to,
            PlayerState::Approaching | PlayerState::Playing | PlayerState::Paused
        );
        if !was_running && running {
            let c = self.servo.counters();
            self.run = RunStats {
                goal_packets_at_start: c.goal_packets,
                superseded_at_start: c.goals_superseded,
                ..RunStats::default()
            };
        }
        if was_running && !running {
            self.runs_ended = self.runs_ended.wrapping_add(1);
            let r = self.run;
            let c = self.servo.counters();
            info!(
                "run ended {} at plan tick {}: {} ticks, {} goal packets sent, {} superseded",
                to.name(),
                step.plan_tick,
                r.ticks,
                c.goal_packets.wrapping_sub(r.goal_packets_at_start),
                c.goals_superseded.wrapping_sub(r.superseded_at_start)
            );
            if counts && r.ticks > 0 {
                let n = u64::from(r.ticks);
                info!(
                    "tick work: mean {} max {} instructions (step alone: mean {} max {})",
                    r.total / n,
                    r.max,
                    r.step_total / n,
                    r.step_max
                );
            }
            self.monitor.on_run_end(counts, &self.servo.counters());
        }
        if to == PlayerState::Faulted {
            warn!("playback faulted: faults {}", self.status_faults());
        }
    }

    fn status_faults(&self) -> u16 {
        self.ctrl.status(self.frames.counters()).faults.0
    }

    fn take_host_bytes(&mut self, now: Instant, host: &mut impl HostPort, bus: &mut impl BusPort) {
        let mut buf = [0u8; 64];
        let mut taken = 0;
        while taken < HOST_BYTES_PER_POLL {
            let n = host.read(&mut buf);
            if n == 0 {
                break;
            }
            taken += n;
            let bytes = buf.get(..n).unwrap_or(&[]);
            self.partial_since = match bytes.last() {
                Some(0) | None => None,
                Some(_) => Some(now),
            };
            let mut rest = bytes;
            while !rest.is_empty() {
                match self.frames.feed::<Request>(rest) {
                    FeedResult::Consumed => break,
                    FeedResult::Rejected { error, remaining } => {
                        let c = self.frames.counters();
                        warn!(
                            "link: frame rejected ({}); {} rejected, {} accepted so far",
                            error,
                            c.rejected(),
                            c.frames_ok
                        );
                        // The host resends at once instead of waiting out its timeout.
                        self.send_reply(CtrlMsg::nak(&c), host);
                        rest = remaining;
                    }
                    FeedResult::Success { msg, remaining } => {
                        self.on_request(&msg, now, host, bus);
                        rest = remaining;
                    }
                }
            }
        }
    }

    fn on_request(
        &mut self,
        req: &Request,
        now: Instant,
        host: &mut impl HostPort,
        bus: &mut impl BusPort,
    ) {
        if req.msg.is_servo_request() {
            self.on_servo_request(req, host);
            return;
        }
        if let HostMsg::Arm = req.msg {
            if self.cancelled_arm == Some(req.id) {
                let reply = CtrlMsg::Refused {
                    id: req.id,
                    reason: Refusal::WrongState {
                        state: PlayerState::EStopped,
                    },
                };
                self.send_reply(reply, host);
                return;
            }
            if self.pending_arm == Some(req.id) {
                return; // a retry while its pose read runs: answered when done
            }
            // A retry of the arm already carried out (its answer was lost on the link) is
            // answered from memory at once: reading the pose again, on a bus now busy holding
            // it with goal packets, could keep the host waiting for seconds.
            let retry = self.ctrl.answers_from_memory(req.id);
            if let (false, Some(_), Some(header)) =
                (retry, self.ctrl.player(), self.ctrl.store().header())
            {
                info!(
                    "arm: reading the present pose of {} servos",
                    header.joint_count
                );
                self.pending_arm = Some(req.id);
                self.servo.start_pose_read(JointIds::of(header));
                return;
            }
        }
        self.cancelled_arm = None;
        let before = self.ctrl.state();
        let response = self.ctrl.handle(req, self.ticks.stepped, &[]);
        if response.torque_off_now {
            self.servo.torque_off();
            self.servo.poll_tx(now, bus);
            info!("estop: torque off at tick {}", self.ticks.stepped);
            if let Some(id) = self.pending_arm.take() {
                self.servo.cancel_pose_read();
                self.cancelled_arm = Some(id);
                let reply = CtrlMsg::Refused {
                    id,
                    reason: Refusal::WrongState {
                        state: PlayerState::EStopped,
                    },
                };
                self.send_reply(reply, host);
            }
        }
        self.log_reply(&req.msg, &response.reply, before);
        if let CtrlMsg::Ack {
            ack: Ack::Committed(summary),
            ..
        } = &response.reply
        {
            self.ticks.set_rate(summary.tick_hz, now);
            self.monitor.on_commit(self.ctrl.store().plan());
        }
        self.send_reply(response.reply, host);
    }

    fn log_reply(&self, msg: &HostMsg, reply: &CtrlMsg, before: PlayerState) {
        match reply {
            CtrlMsg::Hello(h) => info!(
                "hello: {} (host protocol {} schema {:x})",
                if h.accepted { "accepted" } else { "refused" },
                match msg {
                    HostMsg::Hello(theirs) => theirs.version,
                    _ => 0,
                },
                match msg {
                    HostMsg::Hello(theirs) => theirs.schema,
                    _ => 0,
                }
            ),
            CtrlMsg::Refused { reason, .. } => {
                warn!("{} refused: {}", message_name(msg), reason)
            }
            CtrlMsg::Ack { ack, .. } => match ack {
                Ack::Committed(s) => info!(
                    "plan {:x} committed: {} bytes, {} joints, {} keyframes at {} Hz, last tick {}",
                    s.plan_id, s.plan_len, s.joints, s.keyframes, s.tick_hz, s.last_tick
                ),
                Ack::ChunkStored { .. } | Ack::Status(_) | Ack::Servo(_) => {}
                Ack::UploadOpen { received: 0 } => info!("begin-upload: open"),
                Ack::UploadOpen { received } => {
                    info!("begin-upload: resumed with {} bytes already held", received)
                }
                Ack::Done => {
                    let after = self.ctrl.state();
                    info!(
                        "{}: done ({} -> {})",
                        message_name(msg),
                        before.name(),
                        after.name()
                    );
                }
            },
            CtrlMsg::Status(_) | CtrlMsg::Monitor(_) | CtrlMsg::Nak { .. } => {}
        }
    }

    /// Frames and queues a reply, preceded by a separator (a `00`: the host then drops a
    /// frame of ours cut off by the link instead of gluing it to this one); a status carries
    /// this link's counters.
    fn send_reply(&mut self, mut reply: CtrlMsg, host: &mut impl HostPort) {
        if let CtrlMsg::Ack {
            ack: Ack::Status(status),
            ..
        } = &mut reply
        {
            status.link = self.frames.counters();
        }
        let mut frame = [0u8; MAX_FRAME_LEN + 1];
        match encode_frame(&reply, frame.get_mut(1..).unwrap_or(&mut [])) {
            Ok(n) => {
                if !host.write_frame(frame.get(..n + 1).unwrap_or(&[])) {
                    warn!("link: reply dropped, transmit queue full");
                }
            }
            Err(e) => warn!("link: reply not framed: {}", e),
        }
    }

    /// Starts a bring-up request on the bus, or answers it at once (see the bring-up policy).
    fn on_servo_request(&mut self, req: &Request, host: &mut impl HostPort) {
        if self.pending_servo.is_some_and(|(id, _)| id == req.id) {
            return; // a retry while its operation runs: answered when done
        }
        if let Admission::Answer(response) = self.ctrl.admit_servo_request(req) {
            self.log_reply(&req.msg, &response.reply, self.ctrl.state());
            self.send_reply(response.reply, host);
            return;
        }
        let busy = self.pending_servo.is_some() || self.pending_arm.is_some();
        let op = if busy {
            Err(Refusal::Busy {
                state: self.ctrl.state(),
            })
        } else {
            bring_up_of(&req.msg)
        };
        match op {
            Ok(op) if self.servo.start_bring_up(op) => {
                self.pending_servo = Some((req.id, op));
            }
            Ok(_) => {
                let reply = self.ctrl.servo_request_done(
                    req.id,
                    Err(Refusal::Busy {
                        state: self.ctrl.state(),
                    }),
                );
                self.send_reply(reply, host);
            }
            Err(reason) => {
                let reply = self.ctrl.servo_request_done(req.id, Err(reason));
                self.log_reply(&req.msg, &reply, self.ctrl.state());
                self.send_reply(reply, host);
            }
        }
    }

    /// Answers a bring-up request once its bus operation is done.
    fn finish_servo_request(&mut self, host: &mut impl HostPort) {
        let Some((id, op)) = self.pending_servo else {
            return;
        };
        let Some(outcome) = self.servo.take_bring_up_outcome() else {
            return;
        };
        self.pending_servo = None;
        let result = match (op, outcome) {
            (BringUp::Read(servo), BringUpOutcome::Answered(reply)) => {
                ServoReport::from_reply(servo, &reply)
                    .map(Ack::Servo)
                    .ok_or(Refusal::ServoSilent { id: servo.get() })
            }
            (BringUp::Read(servo), _) => Err(Refusal::ServoSilent { id: servo.get() }),
            (_, BringUpOutcome::Cancelled) => Err(Refusal::WrongState {
                state: PlayerState::EStopped,
            }),
            (_, _) => Ok(Ack::Done),
        };
        if let Err(reason) = &result {
            warn!("bring-up {} refused: {}", id, reason);
        }
        let reply = self.ctrl.servo_request_done(id, result);
        self.send_reply(reply, host);
    }

    /// Completes an arm once its pose read is done (see the arm policy).
    fn finish_pending_arm(&mut self, host: &mut impl HostPort) {
        let Some(outcome) = self.servo.take_pose_outcome() else {
            return;
        };
        let Some(id) = self.pending_arm.take() else {
            return;
        };
        let mut pose = [0i16; MAX_JOINTS];
        let count = match outcome {
            PoseOutcome::Read { pose: read, count } => {
                pose = read;
                info!("arm: present pose read from {} servos", count);
                count
            }
            PoseOutcome::NoAnswer { joint } if self.assume_pose => {
                let n = self
                    .ctrl
                    .store()
                    .header()
                    .map_or(0, |h| usize::from(h.joint_count));
                let holding = self
                    .ctrl
                    .player()
                    .filter(|p| p.state().torque_on())
                    .map(|p| p.commanded());
                match (holding, self.ctrl.first_pose()) {
                    (Some(commanded), _) => {
                        for (d, s) in pose.iter_mut().zip(commanded) {
                            *d = *s;
                        }
                        info!(
                            "arm: servo of joint {} does not answer (no servos on this bus): arming at the commanded pose",
                            joint
                        );
                    }
                    (None, Some(first)) => {
                        pose = first;
                        info!(
                            "arm: servo of joint {} does not answer (no servos on this bus): arming at the plan's first keyframe",
                            joint
                        );
                    }
                    (None, None) => {}
                }
                n
            }
            PoseOutcome::NoAnswer { joint } => {
                warn!("arm: servo of joint {} does not answer; not arming", joint);
                self.ctrl.raise(Faults::SERVO_BUS);
                0
            }
        };
        let before = self.ctrl.state();
        let req = Request {
            id,
            msg: HostMsg::Arm,
        };
        let response = self
            .ctrl
            .handle(&req, self.ticks.stepped, pose.get(..count).unwrap_or(&[]));
        if matches!(response.reply, CtrlMsg::Ack { .. }) {
            self.monitor
                .on_arm(pose.get(..count).unwrap_or(&[]), self.ticks.stepped);
        }
        self.log_reply(&req.msg, &response.reply, before);
        self.send_reply(response.reply, host);
    }

    /// Discards a frame the link stopped delivering (see the link-loss policy).
    fn watch_link(&mut self, now: Instant, host: &impl HostPort) {
        if let Some(since) = self.partial_since {
            if now.millis_since(since) >= LINK_FRAME_TIMEOUT_MS {
                self.frames.reset();
                self.partial_since = None;
                let playing = matches!(
                    self.ctrl.state(),
                    PlayerState::Approaching | PlayerState::Playing | PlayerState::Paused
                );
                if playing {
                    self.ctrl.raise(Faults::LINK_LOST);
                }
                warn!(
                    "link: a frame was cut off (no bytes for {} ms); discarded{}",
                    LINK_FRAME_TIMEOUT_MS,
                    if playing { ", LINK_LOST flagged" } else { "" }
                );
            }
        }
        let lost = host.rx_lost();
        if lost != self.rx_lost_logged {
            warn!(
                "link: {} received bytes lost so far (overrun or full queue)",
                lost
            );
            self.rx_lost_logged = lost;
        }
    }

    /// Runs (plays of a plan) that ended so far.
    pub fn runs_ended(&self) -> u32 {
        self.runs_ended
    }

    /// Whether a servo's reply is awaited or arriving on the bus.
    pub fn awaiting_bus_reply(&self) -> bool {
        self.servo.awaiting_reply()
    }

    /// The servo-bus counters (for logs).
    pub fn bus_counters(&self) -> crate::servo::BusCounters {
        self.servo.counters()
    }
}
