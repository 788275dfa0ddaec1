//! The messages between host and controller, and the handshake that keeps mismatched builds
//! from misreading each other.
//!
//! Every host message is a [`Request`] with an id; the controller answers each with exactly one
//! [`CtrlMsg::Ack`] or [`CtrlMsg::Refused`] carrying that id (or [`CtrlMsg::Hello`] for a
//! hello), and may send [`CtrlMsg::Status`] and [`CtrlMsg::Monitor`] on its own. The link is stop-and-wait (a window of
//! one): the host sends, waits for the answer or a timeout, and on a timeout sends the *same*
//! request again. The controller remembers its last answer: a request with the id it just
//! answered is answered again from memory and not executed twice, so a lost answer never
//! makes a chunk or a start happen twice.
//!
//! # Evolving the messages
//!
//! postcard has no field names or tags, so a message can only change together with both
//! ends. The rules:
//! - [`Request`]'s layout, [`HostMsg::Hello`] and [`CtrlMsg::Hello`] (variant 0 of each) and
//!   [`Hello`] / [`HelloReply`] are frozen forever: every build can decode every other build's
//!   hello, and so can say *why* it refuses it.
//! - New messages are new variants at the end of an enum; nothing is reordered.
//! - Any change to any message changes [`SCHEMA`] (and so [`SCHEMA_HASH`]); a change that
//!   breaks old peers also bumps [`PROTOCOL_VERSION`]. The test
//!   `canonical_encodings_are_pinned` in `protocol/tests/` fails when a message's encoding
//!   changes and [`SCHEMA`] was not updated with it.

use crate::frame::{LinkCounters, CRC32};
use crate::plan::PlanRejected;
use regrasp_core::monitor::{Divergence, DivergenceKind, FingerCheck, Timing, Verdict};
use regrasp_core::playback::PlayState;
use regrasp_core::taxonomy::{finger_token, Finger, FingerState, GraspState};
use serde::{Deserialize, Serialize};

/// The protocol's version: bumped when a change breaks peers built before it.
pub const PROTOCOL_VERSION: u16 = 2;

/// Most plan bytes per [`Chunk`]. A chunk may carry any number from 1 to this: the host sizes
/// chunks to the link (short ones when frames get damaged, see `upload`).
pub const CHUNK_LEN: usize = 200;

/// A description of every message's postcard layout, in order. [`SCHEMA_HASH`] is its CRC-32:
/// edit this text whenever a message changes (the pinned-encoding test will remind you), and
/// the hash changes with it, so two builds with different messages refuse each other at the
/// handshake instead of misreading frames.
pub const SCHEMA: &str = "regrasp-protocol schema 4
frame: cobs(postcard(msg) ++ crc32_iso_hdlc_le(postcard(msg))) ++ 00; max frame 256
Hello { version: u16, schema: u32 }  FROZEN
Request { id: u16, msg: HostMsg }  FROZEN
HostMsg = 0 Hello(Hello) FROZEN | 1 GetStatus | 2 BeginUpload(UploadHeader) | 3 Chunk(Chunk)
  | 4 Commit { plan_id: u32 } | 5 Arm | 6 Start | 7 Pause | 8 Resume | 9 Stop | 10 EStop
  | 11 ServoRead { id: u8 } | 12 ServoTorque { id: u8, mode: u8 } | 13 ServoMove { id: u8, position: i16, time_10ms: u16 }
  | 14 ServoWriteId { id: u8, new_id: u8 } | 15 ServoWriteRom { id: u8 } | 16 ServoReboot { id: u8 }
UploadHeader { plan_id: u32, plan_len: u32, plan_crc: u32 }
Chunk { offset: u32, data: heapless::Vec<u8, 200> }
CtrlMsg = 0 Hello(HelloReply) FROZEN | 1 Ack { id: u16, ack: Ack } | 2 Refused { id: u16, reason: Refusal }
  | 3 Status(Status) | 4 Monitor(MonitorReport) | 5 Nak { rejected: u32, accepted: u32 }
HelloReply { hello: Hello, accepted: bool, plan_capacity: u32, max_joints: u8 }  FROZEN
Ack = 0 Done | 1 ChunkStored { received: u32, duplicate: bool } | 2 Committed(PlanSummary) | 3 Status(Status)
  | 4 Servo(ServoReport) | 5 UploadOpen { received: u32 }
ServoReport { id: u8, model: u16, firmware: u8, status: u8, torque: u8, position: i16, speed: i16,
  current: u16, temperature: i16, voltage: u16 }
PlanSummary { plan_id: u32, plan_len: u32, joints: u8, keyframes: u16, tick_hz: u16, last_tick: u32 }
Refusal = 0 NoHandshake | 1 Plan(PlanRejected) | 2 NoPlan | 3 Busy { state: PlayerState }
  | 4 WrongState { state: PlayerState } | 5 PoseUnavailable | 6 PoseOutsideLimits { joint: u8, position: i16 }
  | 7 Fault(Faults) | 8 ServoSilent { id: u8 } | 9 BadServoArgument | 10 NoServoBus
PlanRejected = 0 Truncated { at: u32 } | 1 UnsupportedFormat { version: u8 } | 2 ReservedBitsSet | 3 NoJoints
  | 4 TooManyJoints { count: u8 } | 5 NoKeyframes | 6 ZeroTickRate | 7 DoesNotFit { len: u32, capacity: u32 }
  | 8 LengthMismatch { declared: u32, found: u32 } | 9 CrcMismatch { declared: u32, computed: u32 }
  | 10 LimitsInvalid { joint: u8 } | 11 BadServoId { joint: u8, id: u8 } | 12 BadVarint { at: u32 }
  | 13 TimeNotIncreasing { keyframe: u16 } | 14 KeyframeOutOfLimits { keyframe: u16, joint: u8 }
  | 15 UnknownRequiredSection { tag: u8 } | 16 BadSection { at: u32 } | 17 PlanIdMismatch { expected: u32, found: u32 }
  | 18 OutOfOrderChunk { expected: u32, found: u32 } | 19 ChunkOverflow { declared: u32 } | 20 NoUpload
PlayerState = 0 NoPlan | 1 Receiving | 2 Idle | 3 Armed | 4 Approaching | 5 Playing | 6 Paused | 7 Stopped
  | 8 Finished | 9 Faulted | 10 EStopped
Faults(u16)
Status { state: PlayerState, plan_id: Option<u32>, keyframe: u16, plan_tick: u32, faults: Faults,
  link: LinkCounters, received: Option<u32> }
LinkCounters { frames_ok: u32, overfull: u32, cobs: u32, too_short: u32, bad_crc: u32, decode: u32 }
MonitorReport { seq: u16, now: u32, time_ms: u32, plan_id: u32, plan_tick: u32, expected: ReportedState,
  measured: ReportedState, verdict: ReportVerdict, finger: Option<ReportFinger>, action: PolicyAction }
ReportedState { bits: u8, known: u8 }
ReportVerdict = 0 OnTrack | 1 OnTime | 2 Early { ticks: u32 } | 3 Late { ticks: u32 }
  | 4 Diverged { reason: DivergenceReason, since: u32 } | 5 SensorStale { servo: u8, age: u32 }
DivergenceReason = 0 ContactLost | 1 ContactGained | 2 SideChanged | 3 TransitionMissed | 4 TransitionEarly
ReportFinger = 0 Thumb | 1 Index | 2 Middle
PolicyAction = 0 None | 1 Held { plan_tick: u32 } | 2 Retreating { to_plan_tick: u32 }
";

/// CRC-32 of [`SCHEMA`]: equal hashes mean equal message layouts.
pub const SCHEMA_HASH: u32 = CRC32.checksum(SCHEMA.as_bytes());

/// The handshake: the first request of every session, answered by [`HelloReply`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Hello {
    /// [`PROTOCOL_VERSION`] of the sender.
    pub version: u16,
    /// [`SCHEMA_HASH`] of the sender.
    pub schema: u32,
}

impl Hello {
    /// This build's hello.
    pub const OURS: Hello = Hello {
        version: PROTOCOL_VERSION,
        schema: SCHEMA_HASH,
    };

    /// Whether the peer that sent `self` speaks this build's protocol.
    pub fn check(&self) -> Result<(), HandshakeError> {
        if self.version != PROTOCOL_VERSION {
            return Err(HandshakeError::VersionMismatch {
                ours: PROTOCOL_VERSION,
                theirs: self.version,
            });
        }
        if self.schema != SCHEMA_HASH {
            return Err(HandshakeError::SchemaMismatch {
                ours: SCHEMA_HASH,
                theirs: self.schema,
            });
        }
        Ok(())
    }
}

/// Why the two ends refuse each other.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum HandshakeError {
    /// Different protocol versions: update the host or reflash the controller.
    VersionMismatch {
        /// This build's version.
        ours: u16,
        /// The peer's version.
        theirs: u16,
    },
    /// Same version, different messages (a development build): rebuild both from one tree.
    SchemaMismatch {
        /// This build's schema hash.
        ours: u32,
        /// The peer's schema hash.
        theirs: u32,
    },
}

impl core::fmt::Display for HandshakeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::VersionMismatch { ours, theirs } => write!(
                f,
                "protocol version mismatch: this build speaks {ours}, the peer {theirs}"
            ),
            Self::SchemaMismatch { ours, theirs } => write!(
                f,
                "message schema mismatch: this build has {ours:#010x}, the peer {theirs:#010x} (rebuild both from the same sources)"
            ),
        }
    }
}

/// A host message with the id its answer will carry.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Request {
    /// Chosen by the host, different for consecutive requests; a retry repeats it.
    pub id: u16,
    /// The message.
    pub msg: HostMsg,
}

/// Host to controller.
// A chunk is 200 bytes inline: without allocation there is nothing to box it into, and a
// request lives on the stack only while it is handled.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum HostMsg {
    /// Opens a session (answered by [`CtrlMsg::Hello`]). Frozen.
    Hello(Hello),
    /// Asks for a [`Status`] (answered by [`Ack::Status`]).
    GetStatus,
    /// Starts an upload, discarding the stored plan (refused while a plan is playing);
    /// answered by [`Ack::UploadOpen`]. The same header as the upload in progress resumes it
    /// (a host starting again after a cut link sends only the rest).
    BeginUpload(UploadHeader),
    /// A piece of the plan (answered by [`Ack::ChunkStored`]).
    Chunk(Chunk),
    /// Checks the uploaded bytes and makes them the plan (answered by [`Ack::Committed`]).
    Commit {
        /// The upload's plan id.
        plan_id: u32,
    },
    /// Torque on, holding the servos' present pose.
    Arm,
    /// Plays the plan (armed only).
    Start,
    /// Holds; the plan clock stops.
    Pause,
    /// Continues after a pause.
    Resume,
    /// Holds and ends the run.
    Stop,
    /// Torque off at once, latched until the next arm.
    EStop,
    /// Bring-up: reads servo `id`'s model, firmware, status and present state (answered by
    /// [`Ack::Servo`], or [`Refusal::ServoSilent`]). Like every `Servo*` request, refused while
    /// a plan is armed or running.
    ServoRead {
        /// The servo, `1..=127`.
        id: u8,
    },
    /// Bring-up: torque mode of servo `id` (`0xFF`: every servo): 0 off, 1 on, 2 brake.
    ServoTorque {
        /// The servo, `1..=127` or `0xFF`.
        id: u8,
        /// 0, 1 or 2.
        mode: u8,
    },
    /// Bring-up: goal position and time of servo `id` (it moves only with torque on).
    ServoMove {
        /// The servo, `1..=127` or `0xFF`.
        id: u8,
        /// Goal, 0.1 degree, within +-1500.
        position: i16,
        /// Time to get there, 10 ms units.
        time_10ms: u16,
    },
    /// Bring-up: servo `id` answers to `new_id` from now on (until it reboots, unless
    /// [`HostMsg::ServoWriteRom`] of `new_id` follows).
    ServoWriteId {
        /// The servo's id now.
        id: u8,
        /// Its new id, `1..=127`.
        new_id: u8,
    },
    /// Bring-up: servo `id` writes its ROM area (id, limits, ...) to flash.
    ServoWriteRom {
        /// The servo.
        id: u8,
    },
    /// Bring-up: servo `id` restarts from its flash.
    ServoReboot {
        /// The servo.
        id: u8,
    },
}

impl HostMsg {
    /// Whether this is a bring-up request, which the firmware carries out on the servo bus.
    pub fn is_servo_request(&self) -> bool {
        matches!(
            self,
            HostMsg::ServoRead { .. }
                | HostMsg::ServoTorque { .. }
                | HostMsg::ServoMove { .. }
                | HostMsg::ServoWriteId { .. }
                | HostMsg::ServoWriteRom { .. }
                | HostMsg::ServoReboot { .. }
        )
    }
}

/// What an upload will send.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct UploadHeader {
    /// The plan's id (as in its header).
    pub plan_id: u32,
    /// The plan's length in bytes.
    pub plan_len: u32,
    /// CRC-32 of all the plan's bytes, checked at commit.
    pub plan_crc: u32,
}

/// Plan bytes `offset .. offset + data.len()` of an upload. Chunks are sent in order, each
/// from the end of what the controller acknowledged holding ([`Ack::ChunkStored`]'s
/// `received`), so their length can change from one to the next as the link allows.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Chunk {
    /// Where the bytes go in the plan.
    pub offset: u32,
    /// 1 to [`CHUNK_LEN`] bytes.
    pub data: heapless::Vec<u8, CHUNK_LEN>,
}

/// Controller to host.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum CtrlMsg {
    /// The answer to a hello, whether accepted or not. Frozen.
    Hello(HelloReply),
    /// Request `id` was carried out.
    Ack {
        /// The request's id.
        id: u16,
        /// What was done.
        ack: Ack,
    },
    /// Request `id` was refused; nothing changed.
    Refused {
        /// The request's id.
        id: u16,
        /// Why.
        reason: Refusal,
    },
    /// Sent by the controller on its own (the status stream).
    Status(Status),
    /// Sent by the controller on its own: the execution monitor's verdict changed (see
    /// [`MonitorReport`]). Not an answer to any request, never retried: a lost one shows as
    /// a gap in [`MonitorReport::seq`].
    Monitor(MonitorReport),
    /// A frame from the host failed its checks (COBS, CRC, length, decoding) and was thrown
    /// away: the host should send the request in flight again now instead of waiting for its
    /// timeout. Carries the controller's counts of the host's frames so far, for diagnosis.
    Nak {
        /// Frames from the host rejected (all reasons).
        rejected: u32,
        /// Frames from the host accepted.
        accepted: u32,
    },
}

impl CtrlMsg {
    /// The [`CtrlMsg::Nak`] of a link whose frames the controller counted in `counters`.
    pub fn nak(counters: &crate::frame::LinkCounters) -> Self {
        Self::Nak {
            rejected: counters.rejected(),
            accepted: counters.frames_ok,
        }
    }
}

/// The controller's answer to a hello.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct HelloReply {
    /// The controller's version and schema.
    pub hello: Hello,
    /// Whether the controller accepted the host's hello (it refuses every other request until
    /// it has accepted one).
    pub accepted: bool,
    /// Largest plan the controller can store, in bytes.
    pub plan_capacity: u32,
    /// Most joints the controller drives.
    pub max_joints: u8,
}

/// What an acknowledged request did.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Ack {
    /// Done (arm, start, pause, resume, stop, e-stop).
    Done,
    /// A chunk was stored (or had been: `duplicate`).
    ChunkStored {
        /// Plan bytes the controller holds now: where the next chunk starts.
        received: u32,
        /// Its bytes had been stored already; this copy was ignored.
        duplicate: bool,
    },
    /// The plan passed every check and is now the controller's plan.
    Committed(PlanSummary),
    /// The answer to [`HostMsg::GetStatus`].
    Status(Status),
    /// The answer to [`HostMsg::ServoRead`].
    Servo(ServoReport),
    /// An upload is open (the answer to [`HostMsg::BeginUpload`]).
    UploadOpen {
        /// Plan bytes already held: 0 for a new upload, more when the begin resumed the
        /// upload in progress. The next chunk starts here.
        received: u32,
    },
}

/// One servo as [`HostMsg::ServoRead`] found it: its memory from the model number to the
/// present voltage (`rs30x::read_bring_up`), decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ServoReport {
    /// Its id.
    pub id: u8,
    /// Model number (`rs30x::MODEL_RS303MR`, ...).
    pub model: u16,
    /// Firmware version.
    pub firmware: u8,
    /// The reply's status bits (`rs30x::status`).
    pub status: u8,
    /// Torque mode: 0 off, 1 on, 2 brake.
    pub torque: u8,
    /// Present position, 0.1 degree.
    pub position: i16,
    /// Present speed, degree per second.
    pub speed: i16,
    /// Present current (load), mA.
    pub current: u16,
    /// Present temperature, degree C.
    pub temperature: i16,
    /// Present voltage, 10 mV.
    pub voltage: u16,
}

impl ServoReport {
    /// The report in servo `id`'s reply to `rs30x::read_bring_up`; `None` for a reply that does
    /// not answer that request.
    pub fn from_reply(
        id: crate::rs30x::ServoId,
        reply: &crate::rs30x::ReturnPacket,
    ) -> Option<Self> {
        use crate::rs30x::{address, BRING_UP_READ_LEN};
        if !reply.is_reply_to(id, address::MODEL_NUMBER, BRING_UP_READ_LEN) {
            return None;
        }
        Some(Self {
            id: id.get(),
            model: reply.read_u16(address::MODEL_NUMBER)?,
            firmware: reply.read_u8(address::FIRMWARE_VERSION)?,
            status: reply.flags,
            torque: reply.read_u8(address::TORQUE_ENABLE)?,
            position: reply.read_i16(address::PRESENT_POSITION)?,
            speed: reply.read_i16(address::PRESENT_SPEED)?,
            current: reply.read_u16(address::PRESENT_CURRENT)?,
            temperature: reply.read_i16(address::PRESENT_TEMPERATURE)?,
            voltage: reply.read_u16(address::PRESENT_VOLTAGE)?,
        })
    }
}

/// A committed plan, as the controller sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PlanSummary {
    /// Plan id.
    pub plan_id: u32,
    /// Bytes.
    pub plan_len: u32,
    /// Joints.
    pub joints: u8,
    /// Keyframes.
    pub keyframes: u16,
    /// Playback rate (Hz).
    pub tick_hz: u16,
    /// Time of the last keyframe, in ticks.
    pub last_tick: u32,
}

/// Why a request was refused (each command's own errors; the wire's are
/// [`crate::frame::WireError`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Refusal {
    /// No accepted hello yet in this session.
    NoHandshake,
    /// The upload or the plan was refused.
    Plan(PlanRejected),
    /// A playback command without a committed plan.
    NoPlan,
    /// An upload while the plan is armed or playing (stop first).
    Busy {
        /// The player's state.
        state: PlayerState,
    },
    /// The command is not allowed in the player's state (e.g. start when not armed).
    WrongState {
        /// The player's state.
        state: PlayerState,
    },
    /// The servos' present pose could not be read for arming.
    PoseUnavailable,
    /// A servo is outside the plan's limits: the controller will not arm there.
    PoseOutsideLimits {
        /// Which joint.
        joint: u8,
        /// Its position.
        position: i16,
    },
    /// The plan could not be started (see the fault bits).
    Fault(Faults),
    /// Servo `id` did not answer on the bus (bring-up requests).
    ServoSilent {
        /// The servo.
        id: u8,
    },
    /// A bring-up request's id, mode or position is out of range.
    BadServoArgument,
    /// This controller has no servo bus to carry out a bring-up request on.
    NoServoBus,
}

impl core::fmt::Display for Refusal {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::NoHandshake => f.write_str("no handshake yet"),
            Self::Plan(why) => write!(f, "plan refused: {why}"),
            Self::NoPlan => f.write_str("no plan stored"),
            Self::Busy { state } => write!(f, "busy ({state:?}): stop first"),
            Self::WrongState { state } => write!(f, "not allowed while {state:?}"),
            Self::PoseUnavailable => f.write_str("the servos' present pose could not be read"),
            Self::PoseOutsideLimits { joint, position } => {
                write!(
                    f,
                    "joint {joint} is at {position}, outside the plan's limits"
                )
            }
            Self::Fault(faults) => write!(f, "playback fault {:#06x}", faults.0),
            Self::ServoSilent { id } => write!(
                f,
                "servo {id} does not answer (check its id, its power and the bus wiring)"
            ),
            Self::BadServoArgument => f.write_str(
                "servo id (1-127, or 255 for all), mode (0-2) or position (+-1500) out of range",
            ),
            Self::NoServoBus => f.write_str("this controller has no servo bus"),
        }
    }
}

/// The controller's state as the host sees it: the player's state, or what precedes having one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PlayerState {
    /// No plan stored.
    NoPlan,
    /// An upload is in progress.
    Receiving,
    /// See [`PlayState::Idle`].
    Idle,
    /// See [`PlayState::Armed`].
    Armed,
    /// See [`PlayState::Approaching`].
    Approaching,
    /// See [`PlayState::Playing`].
    Playing,
    /// See [`PlayState::Paused`].
    Paused,
    /// See [`PlayState::Stopped`].
    Stopped,
    /// See [`PlayState::Finished`].
    Finished,
    /// See [`PlayState::Faulted`].
    Faulted,
    /// See [`PlayState::EStopped`].
    EStopped,
}

impl PlayerState {
    /// The state's name in logs, status lines and reports, the player's ([`PlayState::name`])
    /// or `no-plan`, `receiving`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::NoPlan => "no-plan",
            Self::Receiving => "receiving",
            Self::Idle => PlayState::Idle.name(),
            Self::Armed => PlayState::Armed.name(),
            Self::Approaching => PlayState::Approaching.name(),
            Self::Playing => PlayState::Playing.name(),
            Self::Paused => PlayState::Paused.name(),
            Self::Stopped => PlayState::Stopped.name(),
            Self::Finished => PlayState::Finished.name(),
            Self::Faulted => PlayState::Faulted.name(),
            Self::EStopped => PlayState::EStopped.name(),
        }
    }
}

impl From<PlayState> for PlayerState {
    fn from(s: PlayState) -> Self {
        match s {
            PlayState::Idle => Self::Idle,
            PlayState::Armed => Self::Armed,
            PlayState::Approaching => Self::Approaching,
            PlayState::Playing => Self::Playing,
            PlayState::Paused => Self::Paused,
            PlayState::Stopped => Self::Stopped,
            PlayState::Finished => Self::Finished,
            PlayState::Faulted => Self::Faulted,
            PlayState::EStopped => Self::EStopped,
        }
    }
}

/// Fault and event bits of the status stream (sticky until the next arm, except where said):
/// the one fault word of the controller, its player's and its execution monitor's bits.
///
/// ```text
/// bit  0     KEYFRAME_MISSING     bit 4  ESTOP
/// bit  1     TIME_NOT_INCREASING  bit 5  LINK_LOST
/// bit  2     RATE_LIMITED         bit 6  SERVO_BUS
/// bit  3     CLAMPED              bit 7  reserved, 0
/// bit  8     DIVERGED      the execution monitor confirmed a grasp divergence
/// bit  9     SENSOR_STALE  a monitored servo stopped answering
/// DIVERGED set:  bits 10-11 finger (0 thumb, 1 index, 2 middle), bits 12-13 its expected
///                state, bits 14-15 its measured state (2 bits each: sign, then type)
/// otherwise, SENSOR_STALE set: bits 10-14 the plan joint of the first stale servo
/// ```
///
/// The monitor's time is the status' plan tick (under the hold and retreat policies the plan
/// clock stops at the divergence); the controller logs the full divergence.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Faults(pub u16);

impl Faults {
    /// The plan store could not give a keyframe (playback faulted).
    pub const KEYFRAME_MISSING: u16 = 1 << 0;
    /// Keyframe times did not increase (playback faulted).
    pub const TIME_NOT_INCREASING: u16 = 1 << 1;
    /// The plan asked for more than a velocity limit; the goal lagged.
    pub const RATE_LIMITED: u16 = 1 << 2;
    /// A target was outside a joint limit and was clamped.
    pub const CLAMPED: u16 = 1 << 3;
    /// E-stop is latched.
    pub const ESTOP: u16 = 1 << 4;
    /// The host link was lost during playback (set by the firmware).
    pub const LINK_LOST: u16 = 1 << 5;
    /// The servo bus reported errors (set by the firmware).
    pub const SERVO_BUS: u16 = 1 << 6;
    /// The execution monitor confirmed a grasp divergence (set by the firmware).
    pub const DIVERGED: u16 = 1 << 8;
    /// A monitored servo stopped answering (set by the firmware).
    pub const SENSOR_STALE: u16 = 1 << 9;
    /// The monitor's detail bits (10-15): which finger diverged and how, or which joint went
    /// stale.
    pub const MONITOR_DETAIL: u16 = 0xFC00;
    /// All the execution monitor's bits (8-15).
    pub const MONITOR: u16 = 0xFF00;

    /// Whether every bit of `bits` is set.
    pub fn contains(self, bits: u16) -> bool {
        self.0 & bits == bits
    }

    /// Whether any bit of `bits` is set.
    pub fn intersects(self, bits: u16) -> bool {
        self.0 & bits != 0
    }

    /// The monitor's bits for a first divergence.
    pub fn diverged(d: &Divergence) -> u16 {
        Self::DIVERGED
            | ((d.finger.index() as u16) << 10)
            | (u16::from(d.expected.finger(d.finger).bits()) << 12)
            | (u16::from(d.measured_finger.bits()) << 14)
    }

    /// The monitor's bits for a first stale servo at plan joint `plan_joint` (< 32).
    pub fn stale(plan_joint: u8) -> u16 {
        Self::SENSOR_STALE | ((u16::from(plan_joint) & 0x1F) << 10)
    }

    /// What the monitor's bits say.
    pub fn monitor(self) -> MonitorFault {
        let faults = self.0;
        if faults & Self::DIVERGED != 0 {
            match Finger::from_index(usize::from((faults >> 10) & 3)) {
                Some(finger) => MonitorFault::Diverged {
                    finger,
                    expected: FingerState::from_bits((faults >> 12) as u8),
                    measured: FingerState::from_bits((faults >> 14) as u8),
                    stale_too: faults & Self::SENSOR_STALE != 0,
                },
                None => MonitorFault::Quiet,
            }
        } else if faults & Self::SENSOR_STALE != 0 {
            MonitorFault::Stale {
                plan_joint: ((faults >> 10) & 0x1F) as u8,
            }
        } else {
            MonitorFault::Quiet
        }
    }
}

/// What the execution monitor's bits of a fault word say ([`Faults::monitor`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MonitorFault {
    /// Nothing.
    Quiet,
    /// A divergence of `finger`: expected and measured finger states.
    Diverged {
        /// The finger.
        finger: Finger,
        /// Its expected state.
        expected: FingerState,
        /// Its measured state.
        measured: FingerState,
        /// A servo went stale as well.
        stale_too: bool,
    },
    /// A stale servo, at this plan joint.
    Stale {
        /// The plan joint.
        plan_joint: u8,
    },
}

/// The controller's status.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Status {
    /// Playback state.
    pub state: PlayerState,
    /// The committed plan's id.
    pub plan_id: Option<u32>,
    /// The keyframe that starts the segment being played.
    pub keyframe: u16,
    /// Plan time reached (ticks).
    pub plan_tick: u32,
    /// Fault and event bits.
    pub faults: Faults,
    /// Frames received on the host link, accepted and rejected.
    pub link: LinkCounters,
    /// During an upload, the plan bytes received so far (where the next chunk starts).
    pub received: Option<u32>,
}

/// The execution monitor's report to the host, sent as [`CtrlMsg::Monitor`].
///
/// **When.** The controller sends one when the monitor's verdict *changes*, not at every
/// monitor step: at the run's first monitor step (so the host learns the run is monitored),
/// whenever the verdict's kind, finger, divergence reason or stale servo differs from the last
/// report's, and on every expected transition the monitor measures (early, on time or late),
/// which is followed by an on-track report at the next step that is on track again. Ticks and
/// ages growing inside one verdict are not news: a divergence is reported once, when it is
/// confirmed, with the tick it was first seen (`since`).
///
/// **Layout.** Fixed size, no allocation, `Copy`. Postcard encodes it in at most
/// [`MonitorReport::MAX_ENCODED_LEN`] bytes (varint integers, one-byte tags), a frame of at
/// most 49 bytes on the wire: 4.3 ms at 115200 baud.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MonitorReport {
    /// Report number in this run (0 at the run's first report, wrapping): a gap is a report
    /// lost on the link (unsolicited messages are not retried).
    pub seq: u16,
    /// Controller tick of the monitor step (the firmware's own clock at the plan's rate,
    /// counted from boot; the clock the monitor ages readings with).
    pub now: u32,
    /// Milliseconds since the controller started, at the step.
    pub time_ms: u32,
    /// The plan's id.
    pub plan_id: u32,
    /// Plan tick of the step (what the expectation is indexed with).
    pub plan_tick: u32,
    /// The plan's nominal grasp state at `plan_tick` (all three fingers known).
    pub expected: ReportedState,
    /// The measured grasp state after the step (a finger not measured yet is unknown).
    pub measured: ReportedState,
    /// The verdict.
    pub verdict: ReportVerdict,
    /// The finger the verdict is about (`None` for on track).
    pub finger: Option<ReportFinger>,
    /// What the controller's divergence policy did about it.
    pub action: PolicyAction,
}

impl MonitorReport {
    /// The longest postcard encoding of a report (all integers at their largest), without the
    /// [`CtrlMsg`] tag: seq 3 + four u32 5 each + two states 2 each + verdict 7 + finger 2 +
    /// action 6.
    pub const MAX_ENCODED_LEN: usize = 3 + 4 * 5 + 2 * 2 + 7 + 2 + 6;

    /// Whether this report says something the one before it (`previous`, `None` at the
    /// run's first step) did not: another verdict kind, finger, divergence reason or stale
    /// servo, or a measured transition. The firmware reports a step only then.
    pub fn is_news_after(&self, previous: Option<&MonitorReport>) -> bool {
        let Some(p) = previous else {
            return true;
        };
        if self.verdict.is_transition() {
            return true;
        }
        self.verdict.key() != p.verdict.key() || self.finger != p.finger
    }

    /// Whether the report is a confirmed divergence.
    pub fn is_divergence(&self) -> bool {
        matches!(self.verdict, ReportVerdict::Diverged { .. })
    }
}

/// A grasp state on the wire, with fingers that may be unknown: [`GraspState`] bits (finger
/// `f` in bits `2f` (sign, 1 = minus) and `2f + 1` (type, 1 = span)) and a mask of the known
/// fingers (bit `f`). Unknown fingers' bits are zero.
///
/// [`GraspState`]: regrasp_core::taxonomy::GraspState
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ReportedState {
    /// [`GraspState`] bits of the known fingers.
    pub bits: u8,
    /// Bit `f` set: finger `f` (thumb 0, index 1, middle 2) is known.
    pub known: u8,
}

impl ReportedState {
    /// Nothing known.
    pub const UNKNOWN: ReportedState = ReportedState { bits: 0, known: 0 };

    /// A whole grasp state.
    pub const fn of(state: GraspState) -> Self {
        Self {
            bits: state.bits(),
            known: 0b111,
        }
    }

    /// Finger states in notation order (t, i, m), each possibly unknown.
    pub fn of_fingers(fingers: [Option<FingerState>; 3]) -> Self {
        let mut out = Self::UNKNOWN;
        for (f, state) in fingers.iter().enumerate() {
            if let Some(s) = state {
                out.bits |= s.bits() << (2 * f);
                out.known |= 1 << f;
            }
        }
        out
    }

    /// One finger's state, if known.
    pub fn finger(self, finger: Finger) -> Option<FingerState> {
        let f = finger.index();
        (self.known & (1 << f) != 0).then(|| FingerState::from_bits(self.bits >> (2 * f)))
    }

    /// The grasp state, when all three fingers are known.
    pub fn state(self) -> Option<GraspState> {
        match Finger::ALL.map(|f| self.finger(f)) {
            [Some(t), Some(i), Some(m)] => Some(GraspState::new(t, i, m)),
            _ => None,
        }
    }
}

impl core::fmt::Display for ReportedState {
    /// SPEC notation, `t+p i-s m-p`; an unknown finger is its letter and `??` (`t+p i?? m-p`).
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        for (k, finger) in Finger::ALL.into_iter().enumerate() {
            if k > 0 {
                f.write_str(" ")?;
            }
            match self.finger(finger) {
                Some(s) => f.write_str(finger_token(finger, s))?,
                None => write!(f, "{}??", finger.letter())?,
            }
        }
        Ok(())
    }
}

/// The monitor's verdict in a [`MonitorReport`] (core: [`Verdict`], plus the on-time
/// transitions the core counts as on track).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ReportVerdict {
    /// Every evaluated finger is as expected, or inside an open transition window.
    OnTrack,
    /// The report's finger made an expected transition at its nominal tick.
    OnTime,
    /// The report's finger made an expected transition this many ticks before its nominal
    /// tick (within the window).
    Early {
        /// Ticks early.
        ticks: u32,
    },
    /// ... this many ticks after its nominal tick (within the window).
    Late {
        /// Ticks late.
        ticks: u32,
    },
    /// The report's finger diverged from the plan (confirmed).
    Diverged {
        /// What is wrong.
        reason: DivergenceReason,
        /// Plan tick of the first unaccepted evaluation (the report's `plan_tick` is the
        /// confirmation's).
        since: u32,
    },
    /// A servo of the report's finger has no fresh reading: the finger is not evaluated (a
    /// silent servo is never taken for a grasp change).
    SensorStale {
        /// The servo's bus id.
        servo: u8,
        /// Age of its last reading (controller ticks).
        age: u32,
    },
}

impl ReportVerdict {
    /// The verdict of a monitor step and the finger it concerns: the core's verdict, except
    /// that an on-track step in which a finger made an expected transition (`checks`, t, i,
    /// m) reports that transition (the first such finger in t, i, m order, should two make
    /// theirs in one step).
    pub fn of_step(verdict: &Verdict, checks: &[FingerCheck; 3]) -> (Self, Option<ReportFinger>) {
        match *verdict {
            Verdict::OnTrack => {
                for (finger, check) in Finger::ALL.into_iter().zip(checks) {
                    if let FingerCheck::Transition(timing) = check {
                        let v = match *timing {
                            Timing::Early(ticks) => Self::Early { ticks },
                            Timing::OnTime => Self::OnTime,
                            Timing::Late(ticks) => Self::Late { ticks },
                        };
                        return (v, Some(finger.into()));
                    }
                }
                (Self::OnTrack, None)
            }
            Verdict::Early { finger, ticks } => (Self::Early { ticks }, Some(finger.into())),
            Verdict::Late { finger, ticks } => (Self::Late { ticks }, Some(finger.into())),
            Verdict::SensorStale { finger, servo, age } => {
                (Self::SensorStale { servo, age }, Some(finger.into()))
            }
            Verdict::Diverged(d) => (
                Self::Diverged {
                    reason: d.kind.into(),
                    since: d.since,
                },
                Some(d.finger.into()),
            ),
        }
    }

    /// A measured transition (early, on time or late).
    pub fn is_transition(&self) -> bool {
        matches!(self, Self::OnTime | Self::Early { .. } | Self::Late { .. })
    }

    /// What identifies the verdict, without its growing counts.
    fn key(&self) -> (u8, u8) {
        match *self {
            Self::OnTrack => (0, 0),
            Self::OnTime => (1, 0),
            Self::Early { .. } => (2, 0),
            Self::Late { .. } => (3, 0),
            Self::Diverged { reason, .. } => (4, reason as u8),
            Self::SensorStale { servo, .. } => (5, servo),
        }
    }

    /// A short name: `on_track`, `on_time`, `early`, `late`, `diverged`, `sensor_stale`.
    pub const fn name(&self) -> &'static str {
        match self {
            Self::OnTrack => "on_track",
            Self::OnTime => "on_time",
            Self::Early { .. } => "early",
            Self::Late { .. } => "late",
            Self::Diverged { .. } => "diverged",
            Self::SensorStale { .. } => "sensor_stale",
        }
    }
}

/// Why a finger diverged (core: [`DivergenceKind`], same order).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum DivergenceReason {
    /// Contact expected, none measured.
    ContactLost = 0,
    /// No contact expected, contact measured.
    ContactGained = 1,
    /// Same type as expected, on the other side of the pen.
    SideChanged = 2,
    /// Still in the state before an expected transition that was due (a stall).
    TransitionMissed = 3,
    /// Already in the state after the next expected transition.
    TransitionEarly = 4,
}

impl From<DivergenceKind> for DivergenceReason {
    fn from(k: DivergenceKind) -> Self {
        match k {
            DivergenceKind::ContactLost => Self::ContactLost,
            DivergenceKind::ContactGained => Self::ContactGained,
            DivergenceKind::SideChanged => Self::SideChanged,
            DivergenceKind::TransitionMissed => Self::TransitionMissed,
            DivergenceKind::TransitionEarly => Self::TransitionEarly,
        }
    }
}

impl From<DivergenceReason> for DivergenceKind {
    fn from(r: DivergenceReason) -> Self {
        match r {
            DivergenceReason::ContactLost => Self::ContactLost,
            DivergenceReason::ContactGained => Self::ContactGained,
            DivergenceReason::SideChanged => Self::SideChanged,
            DivergenceReason::TransitionMissed => Self::TransitionMissed,
            DivergenceReason::TransitionEarly => Self::TransitionEarly,
        }
    }
}

/// A finger on the wire (core: [`Finger`], same order).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ReportFinger {
    /// Thumb.
    Thumb,
    /// Index finger.
    Index,
    /// Middle finger.
    Middle,
}

impl From<Finger> for ReportFinger {
    fn from(f: Finger) -> Self {
        match f {
            Finger::Thumb => Self::Thumb,
            Finger::Index => Self::Index,
            Finger::Middle => Self::Middle,
        }
    }
}

impl From<ReportFinger> for Finger {
    fn from(f: ReportFinger) -> Self {
        match f {
            ReportFinger::Thumb => Self::Thumb,
            ReportFinger::Index => Self::Index,
            ReportFinger::Middle => Self::Middle,
        }
    }
}

/// What the divergence policy did, as of a [`MonitorReport`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PolicyAction {
    /// Nothing (on track, report-only policy, or a stale servo).
    None,
    /// The player was stopped and holds its pose (torque on) at this plan tick.
    Held {
        /// Where it holds.
        plan_tick: u32,
    },
    /// The player was stopped and the hand retraces its goals back to this plan tick (the
    /// last at which the grasp was as planned), then holds.
    Retreating {
        /// The retreat's target.
        to_plan_tick: u32,
    },
}

#[cfg(feature = "use-std")]
mod std_errors {
    impl std::error::Error for super::HandshakeError {}
    impl std::error::Error for super::Refusal {}
    impl std::error::Error for crate::plan::PlanRejected {}
    impl std::error::Error for crate::plan::PlanEncodeError {}
    impl std::error::Error for crate::frame::WireError {}
    impl std::error::Error for crate::frame::EncodeError {}
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use proptest::prelude::*;
    use regrasp_core::monitor::Divergence;
    use std::string::ToString;

    fn arb_verdict() -> impl Strategy<Value = ReportVerdict> {
        prop_oneof![
            Just(ReportVerdict::OnTrack),
            Just(ReportVerdict::OnTime),
            any::<u32>().prop_map(|ticks| ReportVerdict::Early { ticks }),
            any::<u32>().prop_map(|ticks| ReportVerdict::Late { ticks }),
            (0u8..5, any::<u32>()).prop_map(|(r, since)| ReportVerdict::Diverged {
                reason: DivergenceKind::from_u8(r).unwrap().into(),
                since
            }),
            (any::<u8>(), any::<u32>())
                .prop_map(|(servo, age)| ReportVerdict::SensorStale { servo, age }),
        ]
    }

    fn arb_finger() -> impl Strategy<Value = Option<ReportFinger>> {
        prop_oneof![
            Just(None),
            (0usize..3).prop_map(|f| Some(Finger::from_index(f).unwrap().into())),
        ]
    }

    fn arb_action() -> impl Strategy<Value = PolicyAction> {
        prop_oneof![
            Just(PolicyAction::None),
            any::<u32>().prop_map(|plan_tick| PolicyAction::Held { plan_tick }),
            any::<u32>().prop_map(|to_plan_tick| PolicyAction::Retreating { to_plan_tick }),
        ]
    }

    prop_compose! {
        fn arb_report()(
            seq in any::<u16>(), now in any::<u32>(), time_ms in any::<u32>(),
            plan_id in any::<u32>(), plan_tick in any::<u32>(),
            expected in (any::<u8>(), any::<u8>()), measured in (any::<u8>(), any::<u8>()),
            verdict in arb_verdict(), finger in arb_finger(), action in arb_action(),
        ) -> MonitorReport {
            MonitorReport {
                seq, now, time_ms, plan_id, plan_tick,
                expected: ReportedState { bits: expected.0, known: expected.1 },
                measured: ReportedState { bits: measured.0, known: measured.1 },
                verdict, finger, action,
            }
        }
    }

    proptest! {
        #[test]
        fn monitor_reports_round_trip_through_postcard_within_the_stated_length(r in arb_report()) {
            let msg = CtrlMsg::Monitor(r);
            let mut buf = [0u8; 128];
            let bytes = postcard::to_slice(&msg, &mut buf).unwrap();
            prop_assert!(bytes.len() <= 1 + MonitorReport::MAX_ENCODED_LEN);
            let back: CtrlMsg = postcard::from_bytes(bytes).unwrap();
            prop_assert_eq!(back, msg);
        }

        #[test]
        fn reported_states_keep_exactly_the_known_fingers(
            states in proptest::array::uniform3(proptest::option::of(0u8..4))
        ) {
            let fingers = states.map(|s| s.map(FingerState::from_bits));
            let r = ReportedState::of_fingers(fingers);
            for f in Finger::ALL {
                prop_assert_eq!(r.finger(f), fingers[f.index()]);
            }
            prop_assert_eq!(r.state().is_some(), fingers.iter().all(Option::is_some));
        }
    }

    #[test]
    fn the_largest_report_takes_exactly_the_stated_length() {
        let r = MonitorReport {
            seq: u16::MAX,
            now: u32::MAX,
            time_ms: u32::MAX,
            plan_id: u32::MAX,
            plan_tick: u32::MAX,
            expected: ReportedState { bits: 63, known: 7 },
            measured: ReportedState { bits: 63, known: 7 },
            verdict: ReportVerdict::Diverged {
                reason: DivergenceReason::TransitionEarly,
                since: u32::MAX,
            },
            finger: Some(ReportFinger::Middle),
            action: PolicyAction::Retreating {
                to_plan_tick: u32::MAX,
            },
        };
        let mut buf = [0u8; 128];
        let n = postcard::to_slice(&r, &mut buf).unwrap().len();
        assert_eq!(n, MonitorReport::MAX_ENCODED_LEN);
        let mut frame = [0u8; crate::frame::MAX_FRAME_LEN];
        let framed = crate::frame::encode_frame(&CtrlMsg::Monitor(r), &mut frame).unwrap();
        // tag + report + CRC-32, COBS (one overhead byte under 254), the zero.
        assert_eq!(framed, 1 + n + 4 + 1 + 1);
        assert_eq!(framed, 49);
    }

    #[test]
    fn reported_states_print_in_spec_notation_with_unknown_fingers_marked() {
        let s: GraspState = "t+p i-s m-p".parse().unwrap();
        assert_eq!(ReportedState::of(s).to_string(), "t+p i-s m-p");
        assert_eq!(ReportedState::of(s).state(), Some(s));
        let partial = ReportedState::of_fingers([
            Some(s.finger(Finger::Thumb)),
            None,
            Some(s.finger(Finger::Middle)),
        ]);
        assert_eq!(partial.to_string(), "t+p i?? m-p");
        assert_eq!(partial.state(), None);
        assert_eq!(ReportedState::UNKNOWN.to_string(), "t?? i?? m??");
    }

    fn report(verdict: ReportVerdict, finger: Option<ReportFinger>) -> MonitorReport {
        MonitorReport {
            seq: 0,
            now: 0,
            time_ms: 0,
            plan_id: 1,
            plan_tick: 0,
            expected: ReportedState::UNKNOWN,
            measured: ReportedState::UNKNOWN,
            verdict,
            finger,
            action: PolicyAction::None,
        }
    }

    #[test]
    fn a_report_is_news_only_when_the_verdict_changes_or_a_transition_was_measured() {
        let on = report(ReportVerdict::OnTrack, None);
        assert!(on.is_news_after(None), "the first step is always reported");
        assert!(!on.is_news_after(Some(&on)));
        let late = report(ReportVerdict::Late { ticks: 4 }, Some(ReportFinger::Index));
        assert!(late.is_news_after(Some(&on)));
        assert!(late.is_news_after(Some(&late)), "each transition is news");
        assert!(on.is_news_after(Some(&late)), "back on track is news");
        let stale = |servo, age| {
            report(
                ReportVerdict::SensorStale { servo, age },
                Some(ReportFinger::Index),
            )
        };
        assert!(
            !stale(6, 40).is_news_after(Some(&stale(6, 16))),
            "an ageing reading is not"
        );
        assert!(
            stale(7, 16).is_news_after(Some(&stale(6, 40))),
            "another servo is"
        );
        let diverged = |reason, since| {
            report(
                ReportVerdict::Diverged { reason, since },
                Some(ReportFinger::Index),
            )
        };
        let d = diverged(DivergenceReason::TransitionMissed, 100);
        assert!(d.is_news_after(Some(&on)));
        assert!(!diverged(DivergenceReason::TransitionMissed, 100).is_news_after(Some(&d)));
        assert!(diverged(DivergenceReason::ContactLost, 100).is_news_after(Some(&d)));
        let other_finger = MonitorReport {
            finger: Some(ReportFinger::Thumb),
            ..d
        };
        assert!(other_finger.is_news_after(Some(&d)));
    }

    #[test]
    fn step_verdicts_map_to_report_verdicts_with_their_finger() {
        let none = [FingerCheck::NotEvaluated; 3];
        assert_eq!(
            ReportVerdict::of_step(&Verdict::OnTrack, &none),
            (ReportVerdict::OnTrack, None)
        );
        let on_time = [
            FingerCheck::Match,
            FingerCheck::Transition(Timing::OnTime),
            FingerCheck::Match,
        ];
        assert_eq!(
            ReportVerdict::of_step(&Verdict::OnTrack, &on_time),
            (ReportVerdict::OnTime, Some(ReportFinger::Index))
        );
        let s: GraspState = "t+p i+p m-p".parse().unwrap();
        let d = Divergence {
            finger: Finger::Index,
            kind: DivergenceKind::TransitionMissed,
            expected: s,
            measured_finger: FingerState::from_bits(2),
            measured: None,
            since: 170,
            tick: 176,
        };
        assert_eq!(
            ReportVerdict::of_step(&Verdict::Diverged(d), &none),
            (
                ReportVerdict::Diverged {
                    reason: DivergenceReason::TransitionMissed,
                    since: 170
                },
                Some(ReportFinger::Index)
            )
        );
        for k in 0..5 {
            let kind = DivergenceKind::from_u8(k).unwrap();
            assert_eq!(DivergenceKind::from(DivergenceReason::from(kind)), kind);
            assert_eq!(DivergenceReason::from(kind) as u8, k);
        }
        assert_eq!(
            ReportVerdict::of_step(
                &Verdict::SensorStale {
                    finger: Finger::Middle,
                    servo: 9,
                    age: 16
                },
                &none
            ),
            (
                ReportVerdict::SensorStale { servo: 9, age: 16 },
                Some(ReportFinger::Middle)
            )
        );
    }
}
