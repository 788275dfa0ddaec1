//! The controller's side of the link, without hardware: requests in, answers out, and the
//! playback tick. The firmware wraps it with its UART, timer and servo bus; the host's tests
//! run it in memory against the [`crate::upload::Uploader`].
//!
//! ```text
//! firmware loop:
//!   bytes from USART1 ──▶ FrameAccumulator ──▶ Controller::handle(request, now, present pose)
//!                                                   └──▶ Response { reply ──▶ encode_frame ──▶ USART1,
//!                                                                   torque_off_now ──▶ RS30x torque off }
//!   every tick:  Controller::step(now) ──▶ Step ──▶ rs30x long packet of goals ──▶ USART2
//! ```
//!
//! Sessions: every request but a hello is refused with [`Refusal::NoHandshake`] until a hello
//! of this build's version and schema was accepted. A request with the id of the one answered
//! last is a retry: its answer is sent again from memory and nothing is executed twice.

use crate::frame::LinkCounters;
use crate::messages::{
    Ack, CtrlMsg, Faults, Hello, HelloReply, HostMsg, PlayerState, Refusal, Request, Status,
};
use crate::plan::KeyframeCursor;
use crate::store::{ChunkOutcome, PlanStore, StoreState};
use regrasp_core::playback::{
    PlayState, PlaybackError, PlaybackFault, Player, Step, Tick, MAX_JOINTS,
};

/// The answer to one request.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Response {
    /// Send this back to the host.
    pub reply: CtrlMsg,
    /// Command torque off on the servo bus now, without waiting for the next tick (e-stop).
    pub torque_off_now: bool,
}

/// What to do with a bring-up request (see [`Controller::admit_servo_request`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Admission {
    /// Send this answer; nothing is carried out.
    Answer(Response),
    /// Carry the request out on the servo bus.
    CarryOut,
}

/// The controller's session and playback logic (see the module documentation); `N` is the
/// plan store's capacity in bytes.
#[derive(Clone, Debug)]
pub struct Controller<const N: usize> {
    connected: bool,
    last: Option<(u16, CtrlMsg)>,
    store: PlanStore<N>,
    cursor: KeyframeCursor,
    player: Option<Player>,
    faults: u16,
}

impl<const N: usize> Default for Controller<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Controller<N> {
    /// A controller with no session and no plan (torque off).
    pub const fn new() -> Self {
        Self {
            connected: false,
            last: None,
            store: PlanStore::new(),
            cursor: KeyframeCursor::new(),
            player: None,
            faults: 0,
        }
    }

    /// The plan store.
    pub fn store(&self) -> &PlanStore<N> {
        &self.store
    }

    /// The player, once a plan is committed.
    pub fn player(&self) -> Option<&Player> {
        self.player.as_ref()
    }

    /// The state the host sees.
    pub fn state(&self) -> PlayerState {
        match (&self.player, self.store.state()) {
            (Some(p), _) => p.state().into(),
            (None, StoreState::Receiving { .. }) => PlayerState::Receiving,
            (None, _) => PlayerState::NoPlan,
        }
    }

    /// The status, with the link counters of the caller's frame accumulator.
    pub fn status(&self, link: LinkCounters) -> Status {
        let mut faults = self.faults;
        if self.player.as_ref().map(Player::state) == Some(PlayState::EStopped) {
            faults |= Faults::ESTOP;
        }
        Status {
            state: self.state(),
            plan_id: self.store.header().map(|h| h.plan_id),
            keyframe: self.player.as_ref().map_or(0, Player::keyframe_index),
            plan_tick: self.player.as_ref().map_or(0, Player::plan_tick),
            faults: Faults(faults),
            link,
            received: match self.store.state() {
                StoreState::Receiving { received, .. } => Some(received),
                _ => None,
            },
        }
    }

    /// Sets fault bits the firmware detects itself ([`Faults::LINK_LOST`], [`Faults::SERVO_BUS`]).
    pub fn raise(&mut self, bits: u16) {
        self.faults |= bits;
    }

    /// Stops the player where it is, as a host [`HostMsg::Stop`] does (it holds its last
    /// goals, torque on, and the run ends; a new run needs arm and start), but without a
    /// request: for the firmware's own policies, e.g. the execution monitor's hold and
    /// retreat. The session, the retry cache and the fault bits are left as they are, so a
    /// host request can never be taken for a retry of it and a host that had no session does
    /// not get one. Returns the player's state before, `None` without a plan.
    pub fn stop(&mut self) -> Option<PlayState> {
        let player = self.player.as_mut()?;
        let before = player.state();
        player.stop();
        Some(before)
    }

    /// The committed plan's first keyframe, for firmware that cannot read the servos back
    /// (under QEMU without a simulated bus) and arms as if the hand were there.
    pub fn first_pose(&self) -> Option<[i16; MAX_JOINTS]> {
        let plan = self.store.plan()?;
        plan.keyframes().next().map(|kf| kf.positions)
    }

    /// Whether request `id` is the one last carried out, so that [`Controller::handle`] would
    /// answer it from memory and carry nothing out (a retry whose first answer was lost).
    pub fn answers_from_memory(&self, id: u16) -> bool {
        self.connected && self.last.as_ref().is_some_and(|(last, _)| *last == id)
    }

    /// Carries out `request` at tick `now`; `present` is the servos' present pose in joint
    /// order (used by arm; give an empty slice if it could not be read).
    pub fn handle(&mut self, request: &Request, now: Tick, present: &[i16]) -> Response {
        if let HostMsg::Hello(hello) = &request.msg {
            self.connected = hello.check().is_ok();
            self.last = None;
            return Response {
                reply: CtrlMsg::Hello(HelloReply {
                    hello: Hello::OURS,
                    accepted: self.connected,
                    plan_capacity: u32::try_from(N).unwrap_or(u32::MAX),
                    max_joints: MAX_JOINTS as u8,
                }),
                torque_off_now: false,
            };
        }
        // E-stop acts even without a session and even as a retry: it is always safe.
        let torque_off_now = matches!(request.msg, HostMsg::EStop);
        if torque_off_now {
            if let Some(p) = self.player.as_mut() {
                p.estop();
            }
        }
        if !self.connected {
            return Response {
                reply: CtrlMsg::Refused {
                    id: request.id,
                    reason: Refusal::NoHandshake,
                },
                torque_off_now,
            };
        }
        if let Some((id, reply)) = &self.last {
            if *id == request.id {
                return Response {
                    reply: reply.clone(),
                    torque_off_now,
                };
            }
        }
        let reply = match self.execute(&request.msg, now, present) {
            Ok(ack) => CtrlMsg::Ack {
                id: request.id,
                ack,
            },
            Err(reason) => CtrlMsg::Refused {
                id: request.id,
                reason,
            },
        };
        self.last = Some((request.id, reply.clone()));
        Response {
            reply,
            torque_off_now,
        }
    }

    fn execute(&mut self, msg: &HostMsg, now: Tick, present: &[i16]) -> Result<Ack, Refusal> {
        match msg {
            HostMsg::Hello(_) => Ok(Ack::Done),
            HostMsg::GetStatus => Ok(Ack::Status(self.status(LinkCounters::default()))),
            HostMsg::BeginUpload(upload) => {
                if let Some(p) = &self.player {
                    if matches!(
                        p.state(),
                        PlayState::Armed
                            | PlayState::Approaching
                            | PlayState::Playing
                            | PlayState::Paused
                    ) {
                        return Err(Refusal::Busy {
                            state: p.state().into(),
                        });
                    }
                }
                self.player = None;
                self.cursor = KeyframeCursor::new();
                self.faults = 0;
                let received = self.store.begin(upload).map_err(Refusal::Plan)?;
                Ok(Ack::UploadOpen { received })
            }
            HostMsg::Chunk(chunk) => {
                let outcome = self.store.chunk(chunk).map_err(Refusal::Plan)?;
                let received = match self.store.state() {
                    StoreState::Receiving { received, .. } => received,
                    _ => 0,
                };
                Ok(Ack::ChunkStored {
                    received,
                    duplicate: outcome == ChunkOutcome::Duplicate,
                })
            }
            HostMsg::Commit { plan_id } => {
                let summary = self.store.commit(*plan_id).map_err(Refusal::Plan)?;
                let header = self.store.header().ok_or(Refusal::NoPlan)?;
                // A header that passed the plan checks is always playable.
                let player = Player::new(header.plan_info()).map_err(|_| Refusal::NoPlan)?;
                self.player = Some(player);
                self.cursor = KeyframeCursor::new();
                Ok(Ack::Committed(summary))
            }
            HostMsg::Arm => {
                let player = self.player.as_mut().ok_or(Refusal::NoPlan)?;
                match player.arm(present) {
                    Ok(()) => {
                        self.faults = 0;
                        self.cursor = KeyframeCursor::new();
                        Ok(Ack::Done)
                    }
                    Err(e) => Err(refusal(e, player.state())),
                }
            }
            HostMsg::Start => {
                let player = self.player.as_mut().ok_or(Refusal::NoPlan)?;
                let plan = self.store.plan().ok_or(Refusal::NoPlan)?;
                let mut source = plan.source(&mut self.cursor);
                let state = player.state();
                player
                    .start(&mut source, now)
                    .map(|()| Ack::Done)
                    .map_err(|e| refusal(e, state))
            }
            HostMsg::Pause => {
                let player = self.player.as_mut().ok_or(Refusal::NoPlan)?;
                let state = player.state();
                player
                    .pause()
                    .map(|()| Ack::Done)
                    .map_err(|e| refusal(e, state))
            }
            HostMsg::Resume => {
                let player = self.player.as_mut().ok_or(Refusal::NoPlan)?;
                let state = player.state();
                player
                    .resume(now)
                    .map(|()| Ack::Done)
                    .map_err(|e| refusal(e, state))
            }
            HostMsg::Stop => {
                if let Some(p) = self.player.as_mut() {
                    p.stop();
                }
                Ok(Ack::Done)
            }
            // Already done above, before any session check.
            HostMsg::EStop => Ok(Ack::Done),
            // Only the firmware has a servo bus: it takes these through `admit_servo_request`.
            HostMsg::ServoRead { .. }
            | HostMsg::ServoTorque { .. }
            | HostMsg::ServoMove { .. }
            | HostMsg::ServoWriteId { .. }
            | HostMsg::ServoWriteRom { .. }
            | HostMsg::ServoReboot { .. } => Err(Refusal::NoServoBus),
        }
    }

    /// Whether the firmware may carry out the bring-up request `request` on the servo bus now:
    /// [`Admission::Answer`] when the answer is already known (no session yet, a retry of the
    /// request answered last, or a plan armed or running: refused as [`Refusal::Busy`]), else
    /// [`Admission::CarryOut`], after which the firmware reports the result through
    /// [`Controller::servo_request_done`] so that a retry is answered from memory.
    pub fn admit_servo_request(&mut self, request: &Request) -> Admission {
        let answer = |reply| {
            Admission::Answer(Response {
                reply,
                torque_off_now: false,
            })
        };
        if !self.connected {
            return answer(CtrlMsg::Refused {
                id: request.id,
                reason: Refusal::NoHandshake,
            });
        }
        if let Some((id, reply)) = &self.last {
            if *id == request.id {
                return answer(reply.clone());
            }
        }
        let state = self.state();
        if matches!(
            state,
            PlayerState::Armed
                | PlayerState::Approaching
                | PlayerState::Playing
                | PlayerState::Paused
        ) {
            return answer(self.servo_request_done(request.id, Err(Refusal::Busy { state })));
        }
        Admission::CarryOut
    }

    /// The answer to bring-up request `id`, remembered for its retries.
    pub fn servo_request_done(&mut self, id: u16, result: Result<Ack, Refusal>) -> CtrlMsg {
        let reply = match result {
            Ok(ack) => CtrlMsg::Ack { id, ack },
            Err(reason) => CtrlMsg::Refused { id, reason },
        };
        self.last = Some((id, reply.clone()));
        reply
    }

    /// The playback tick: what the servos must be sent at tick `now` (`None` without a plan:
    /// keep torque off).
    pub fn step(&mut self, now: Tick) -> Option<Step> {
        let player = self.player.as_mut()?;
        let plan = self.store.plan()?;
        let mut source = plan.source(&mut self.cursor);
        let step = player.step(&mut source, now);
        if step.rate_limited != 0 {
            self.faults |= Faults::RATE_LIMITED;
        }
        if step.clamped != 0 {
            self.faults |= Faults::CLAMPED;
        }
        match step.fault {
            Some(PlaybackFault::KeyframeMissing { .. }) => self.faults |= Faults::KEYFRAME_MISSING,
            Some(PlaybackFault::KeyframeTimeNotIncreasing { .. }) => {
                self.faults |= Faults::TIME_NOT_INCREASING
            }
            None => {}
        }
        Some(step)
    }
}

fn refusal(e: PlaybackError, state: PlayState) -> Refusal {
    match e {
        PlaybackError::WrongState { state, .. } => Refusal::WrongState {
            state: state.into(),
        },
        PlaybackError::PoseLength { .. } => Refusal::PoseUnavailable,
        PlaybackError::PoseOutsideLimits {
            joint, position, ..
        } => Refusal::PoseOutsideLimits { joint, position },
        PlaybackError::Fault(PlaybackFault::KeyframeMissing { .. }) => {
            Refusal::Fault(Faults(Faults::KEYFRAME_MISSING))
        }
        PlaybackError::Fault(PlaybackFault::KeyframeTimeNotIncreasing { .. }) => {
            Refusal::Fault(Faults(Faults::TIME_NOT_INCREASING))
        }
        _ => Refusal::WrongState {
            state: state.into(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{Chunk, UploadHeader, CHUNK_LEN};
    use crate::plan::{encode_plan, encoded_plan_len, JointSpec, PlanSpec};
    use regrasp_core::playback::{Interpolation, JointLimits, Keyframe};

    extern crate std;
    use std::vec;
    use std::vec::Vec;

    const N: usize = 4096;

    fn request(id: u16, msg: HostMsg) -> Request {
        Request { id, msg }
    }

    fn a_plan() -> Vec<u8> {
        let joints = [JointSpec {
            servo_id: 1,
            limits: JointLimits {
                min: -1000,
                max: 1000,
                max_speed: 5000,
            },
        }];
        let keyframes: Vec<Keyframe> = (0..50)
            .map(|t| {
                let mut positions = [0i16; MAX_JOINTS];
                positions[0] = (t * 10) as i16;
                Keyframe { tick: t, positions }
            })
            .collect();
        let spec = PlanSpec {
            plan_id: 7,
            tick_hz: 100,
            interpolation: Interpolation::Linear,
            joints: &joints,
        };
        let mut bytes = vec![0u8; encoded_plan_len(&spec, &keyframes, &[])];
        let n = encode_plan(&spec, &keyframes, &[], &mut bytes).unwrap();
        bytes.truncate(n);
        bytes
    }

    /// A controller with `a_plan` committed, armed at its first pose and started at tick 0,
    /// after a handshake; returns it and the id of the host's last request.
    fn playing() -> (Controller<N>, u16) {
        let mut c = Controller::<N>::new();
        let plan = a_plan();
        let mut id = 0;
        let ok = |c: &mut Controller<N>, msg: HostMsg, id: &mut u16| {
            *id += 1;
            let r = c.handle(&request(*id, msg), 0, &[0]);
            assert!(
                matches!(r.reply, CtrlMsg::Ack { .. } | CtrlMsg::Hello(_)),
                "{:?}",
                r.reply
            );
        };
        ok(&mut c, HostMsg::Hello(Hello::OURS), &mut id);
        ok(
            &mut c,
            HostMsg::BeginUpload(UploadHeader {
                plan_id: 7,
                plan_len: plan.len() as u32,
                plan_crc: crate::frame::crc32(&plan),
            }),
            &mut id,
        );
        for (index, piece) in plan.chunks(CHUNK_LEN).enumerate() {
            let chunk = Chunk {
                offset: (index * CHUNK_LEN) as u32,
                data: heapless::Vec::from_slice(piece).unwrap(),
            };
            ok(&mut c, HostMsg::Chunk(chunk), &mut id);
        }
        ok(&mut c, HostMsg::Commit { plan_id: 7 }, &mut id);
        ok(&mut c, HostMsg::Arm, &mut id);
        ok(&mut c, HostMsg::Start, &mut id);
        for t in 1..=10 {
            c.step(t);
        }
        assert_eq!(c.state(), PlayerState::Playing);
        (c, id)
    }

    #[test]
    fn stop_holds_the_player_where_it_is_and_leaves_the_session_alone() {
        let (mut c, last_id) = playing();
        let before = c.step(11).unwrap();
        assert_eq!(c.stop(), Some(PlayState::Playing));
        assert_eq!(c.state(), PlayerState::Stopped);
        // Held: the goals stay those of the tick it was stopped at, torque on.
        for t in 12..40 {
            let s = c.step(t).unwrap();
            assert_eq!(s.goal, before.goal, "tick {t}");
            assert_eq!(s.torque, regrasp_core::playback::Torque::On);
        }
        // The host's last request is still answered from the cache (not executed again) ...
        let again = c.handle(&request(last_id, HostMsg::Start), 40, &[]);
        assert!(
            matches!(again.reply, CtrlMsg::Ack { id, ack: Ack::Done } if id == last_id),
            "{:?}",
            again.reply
        );
        // ... and a new request is carried out in the same session, no hello needed.
        let status = c.handle(&request(last_id + 1, HostMsg::GetStatus), 40, &[]);
        match status.reply {
            CtrlMsg::Ack {
                ack: Ack::Status(s),
                ..
            } => assert_eq!(s.state, PlayerState::Stopped),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn stop_without_a_session_does_not_open_one_and_without_a_plan_does_nothing() {
        let mut c = Controller::<N>::new();
        assert_eq!(c.stop(), None);
        let r = c.handle(&request(1, HostMsg::GetStatus), 0, &[]);
        assert!(matches!(
            r.reply,
            CtrlMsg::Refused {
                reason: Refusal::NoHandshake,
                ..
            }
        ));
        let (mut c, _) = playing();
        // A finished or e-stopped run is not revived or changed by a stop.
        c.handle(&request(900, HostMsg::EStop), 50, &[]);
        assert_eq!(c.stop(), Some(PlayState::EStopped));
        assert_eq!(c.state(), PlayerState::EStopped);
    }
}
