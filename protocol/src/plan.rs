//! The compact plan format: what the host uploads and the controller plays.
//!
//! A plan is one byte string, little endian, read without allocation:
//!
//! ```text
//! offset  size  field
//!      0     1  format version (PLAN_FORMAT_VERSION = 1)
//!      1     1  flags: bit 0 = interpolation (0 linear, 1 monotone cubic); bits 1-7 are 0
//!      2     1  joint count J, 1..=20
//!      3     1  reserved, 0
//!      4     4  plan id (chosen by the host; echoed in acknowledgements and status)
//!      8     2  tick rate (Hz) of playback
//!     10     2  keyframe count K, >= 1
//!     12     4  plan length L in bytes, this header included
//!     16     4  plan CRC: CRC-32/ISO-HDLC of bytes 0..16 followed by bytes 20..L
//!     20    8J  joints, 8 bytes each: servo id (u8, 1..=127, distinct), reserved (u8, 0),
//!               lower limit (i16), upper limit (i16), velocity limit (u16, 0.1 deg/s)
//! 20+8J      .  K keyframes, each: time step (LEB128 varint u32: ticks after the previous
//!               keyframe, >= 1; for the first keyframe its time from the plan's start), then
//!               J position deltas (zigzag LEB128 varint of the i32 difference from the previous
//!               keyframe's position; the first keyframe's against 0), in servo units (0.1 deg)
//!         .  .  sections up to L, each: tag (u8), length (LEB128 varint u32), payload
//! ```
//!
//! Sections ([`crate::section`]) extend the format without breaking it (the execution
//! monitor's kinematics, pen pose per primitive, expected grasp states): a tag without
//! [`crate::section::REQUIRED_BIT`] is optional and a decoder that does not know it skips it;
//! a tag with that bit set must be understood, and a decoder that does not know it refuses the
//! plan ([`PlanRejected::UnknownRequiredSection`]). This build knows the execution monitor's
//! sections (laid out in [`crate::monitor_section`]) and checks a required monitor completely.
//!
//! Delta encoding makes a smooth trajectory cheap: at 100 Hz a joint moves a few units per
//! keyframe, one varint byte, so a 20-joint keyframe is about 21 bytes.
//!
//! [`PlanView::parse`] checks a plan completely (length, CRC, header, every keyframe against
//! the joint limits and increasing time, the section framing) once; afterwards a
//! [`KeyframeCursor`] decodes keyframes one by one, forward, in O(1) each.

use crate::frame::CRC32;
use crate::monitor_section::{self, MonitorPlan, MonitorSectionError};
use crate::section::{self, Sections};
use crate::varint::{self, unzigzag, zigzag};
use regrasp_core::playback::{
    Interpolation, JointLimits, Keyframe, KeyframeSource, PlanInfo, MAX_JOINTS,
};
use regrasp_core::Real;
use serde::{Deserialize, Serialize};

/// The plan format this build reads and writes.
pub const PLAN_FORMAT_VERSION: u8 = 1;
/// Bytes of the fixed header, before the joint records.
pub const HEADER_LEN: usize = 20;
/// Bytes of one joint record.
pub const JOINT_RECORD_LEN: usize = 8;
/// Offset of the plan CRC in the header.
pub const CRC_OFFSET: usize = 16;
/// Highest servo id on an RS30x bus (0 addresses long packets, 255 broadcasts).
pub const MAX_SERVO_ID: u8 = 127;

/// Why a plan was refused (by the decoder, the plan store or the upload).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum PlanRejected {
    /// Shorter than its header says, or than a header.
    Truncated {
        /// Offset where more bytes were needed.
        at: u32,
    },
    /// A plan format this build does not read.
    UnsupportedFormat {
        /// The version found.
        version: u8,
    },
    /// Reserved header bits or bytes are set.
    ReservedBitsSet,
    /// No joints.
    NoJoints,
    /// More joints than [`MAX_JOINTS`].
    TooManyJoints {
        /// The count found.
        count: u8,
    },
    /// No keyframes.
    NoKeyframes,
    /// A tick rate of 0.
    ZeroTickRate,
    /// The plan is longer than the store can hold.
    DoesNotFit {
        /// The plan's length.
        len: u32,
        /// The store's capacity.
        capacity: u32,
    },
    /// The bytes do not have the length the header (or the upload) declares.
    LengthMismatch {
        /// Declared length.
        declared: u32,
        /// Length found.
        found: u32,
    },
    /// The CRC does not match the bytes.
    CrcMismatch {
        /// CRC declared.
        declared: u32,
        /// CRC of the bytes.
        computed: u32,
    },
    /// A joint's limits are unusable: lower above upper, or a velocity limit below one servo
    /// unit per tick.
    LimitsInvalid {
        /// Which joint.
        joint: u8,
    },
    /// A servo id outside `1..=127`, or used twice.
    BadServoId {
        /// Which joint.
        joint: u8,
        /// The id.
        id: u8,
    },
    /// A varint that runs past the plan or overflows.
    BadVarint {
        /// Its offset.
        at: u32,
    },
    /// A keyframe that is not later than the one before it (or whose time overflows).
    TimeNotIncreasing {
        /// The keyframe.
        keyframe: u16,
    },
    /// A keyframe position outside the joint's limits.
    KeyframeOutOfLimits {
        /// The keyframe.
        keyframe: u16,
        /// The joint.
        joint: u8,
    },
    /// A section of a required kind this build does not know.
    UnknownRequiredSection {
        /// Its tag.
        tag: u8,
    },
    /// A section whose length runs past the plan, or a required monitor section that does not
    /// decode ([`crate::monitor_section::check_required`] says why).
    BadSection {
        /// Its offset.
        at: u32,
    },
    /// The upload's plan id differs from the plan's or the commit's.
    PlanIdMismatch {
        /// Id expected.
        expected: u32,
        /// Id found.
        found: u32,
    },
    /// A chunk that starts beyond the bytes received (some are missing before it).
    OutOfOrderChunk {
        /// The offset expected: the bytes received so far.
        expected: u32,
        /// The chunk's offset.
        found: u32,
    },
    /// Chunks carry more bytes than the upload declared.
    ChunkOverflow {
        /// The declared length.
        declared: u32,
    },
    /// A chunk or commit without an upload in progress.
    NoUpload,
}

impl core::fmt::Display for PlanRejected {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::Truncated { at } => write!(f, "plan truncated at byte {at}"),
            Self::UnsupportedFormat { version } => write!(
                f,
                "plan format version {version} (this build reads {PLAN_FORMAT_VERSION})"
            ),
            Self::ReservedBitsSet => f.write_str("reserved header bits are set"),
            Self::NoJoints => f.write_str("plan has no joints"),
            Self::TooManyJoints { count } => {
                write!(
                    f,
                    "plan has {count} joints, at most {MAX_JOINTS} are supported"
                )
            }
            Self::NoKeyframes => f.write_str("plan has no keyframes"),
            Self::ZeroTickRate => f.write_str("tick rate is 0"),
            Self::DoesNotFit { len, capacity } => write!(
                f,
                "plan of {len} bytes does not fit the controller's {capacity}-byte store"
            ),
            Self::LengthMismatch { declared, found } => {
                write!(
                    f,
                    "plan length {found} differs from the declared {declared}"
                )
            }
            Self::CrcMismatch { declared, computed } => write!(
                f,
                "plan CRC {computed:#010x} differs from the declared {declared:#010x}"
            ),
            Self::LimitsInvalid { joint } => write!(
                f,
                "joint {joint}: lower limit above upper, or velocity limit below one unit per tick"
            ),
            Self::BadServoId { joint, id } => {
                write!(
                    f,
                    "joint {joint}: servo id {id} is outside 1..=127 or used twice"
                )
            }
            Self::BadVarint { at } => write!(f, "bad varint at byte {at}"),
            Self::TimeNotIncreasing { keyframe } => {
                write!(f, "keyframe {keyframe} is not later than the one before")
            }
            Self::KeyframeOutOfLimits { keyframe, joint } => {
                write!(
                    f,
                    "keyframe {keyframe}: joint {joint} is outside its limits"
                )
            }
            Self::UnknownRequiredSection { tag } => {
                write!(
                    f,
                    "plan needs section {tag:#04x}, which this build does not know"
                )
            }
            Self::BadSection { at } => write!(
                f,
                "section at byte {at} is malformed (runs past the plan, or a monitor section that does not decode)"
            ),
            Self::PlanIdMismatch { expected, found } => {
                write!(f, "plan id {found} where {expected} was expected")
            }
            Self::OutOfOrderChunk { expected, found } => {
                write!(
                    f,
                    "a chunk at byte {found} received where byte {expected} was expected next"
                )
            }
            Self::ChunkOverflow { declared } => {
                write!(f, "chunks carry more than the declared {declared} bytes")
            }
            Self::NoUpload => f.write_str("no upload in progress"),
        }
    }
}

/// One joint of a plan: which servo, and its limits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct JointSpec {
    /// RS30x servo id, `1..=127`.
    pub servo_id: u8,
    /// Position and velocity limits in servo units.
    pub limits: JointLimits,
}

/// The decoded header of a plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PlanHeader {
    /// Plan id.
    pub plan_id: u32,
    /// Interpolation between keyframes.
    pub interpolation: Interpolation,
    /// Joints, `1..=MAX_JOINTS`.
    pub joint_count: u8,
    /// Playback rate (Hz).
    pub tick_hz: u16,
    /// Keyframes, `>= 1`.
    pub keyframe_count: u16,
    /// Length of the whole plan in bytes.
    pub plan_len: u32,
    /// The plan's CRC (see the module documentation for what it covers).
    pub plan_crc: u32,
    /// Joints `0..joint_count`.
    pub joints: [JointSpec; MAX_JOINTS],
}

impl PlanHeader {
    /// The joints in use.
    pub fn joints(&self) -> &[JointSpec] {
        let n = usize::from(self.joint_count).min(MAX_JOINTS);
        self.joints.get(..n).unwrap_or(&[])
    }

    /// What the core's player needs.
    pub fn plan_info(&self) -> PlanInfo {
        let mut limits = [JointLimits::default(); MAX_JOINTS];
        for (slot, joint) in limits.iter_mut().zip(self.joints()) {
            *slot = joint.limits;
        }
        PlanInfo {
            joint_count: self.joint_count,
            tick_hz: self.tick_hz,
            interpolation: self.interpolation,
            keyframe_count: self.keyframe_count,
            limits,
        }
    }

    /// Offset of the first keyframe.
    pub fn keyframes_offset(&self) -> usize {
        HEADER_LEN + JOINT_RECORD_LEN * usize::from(self.joint_count)
    }

    /// The servo ids of the joints in use, in joint order.
    pub fn servo_ids(&self) -> heapless::Vec<u8, MAX_JOINTS> {
        self.joints().iter().map(|j| j.servo_id).collect()
    }
}

/// The plan CRC of `bytes` (a whole plan): CRC-32 of everything but the CRC field.
pub fn plan_crc(bytes: &[u8]) -> u32 {
    let mut digest = CRC32.digest();
    digest.update(bytes.get(..CRC_OFFSET).unwrap_or(bytes));
    digest.update(bytes.get(CRC_OFFSET + 4..).unwrap_or(&[]));
    digest.finalize()
}

fn read_u16(bytes: &[u8], at: usize) -> Result<u16, PlanRejected> {
    match bytes.get(at..at + 2) {
        Some(&[a, b]) => Ok(u16::from_le_bytes([a, b])),
        _ => Err(PlanRejected::Truncated { at: at as u32 }),
    }
}

fn read_u32(bytes: &[u8], at: usize) -> Result<u32, PlanRejected> {
    match bytes.get(at..at + 4) {
        Some(&[a, b, c, d]) => Ok(u32::from_le_bytes([a, b, c, d])),
        _ => Err(PlanRejected::Truncated { at: at as u32 }),
    }
}

fn read_u8(bytes: &[u8], at: usize) -> Result<u8, PlanRejected> {
    bytes
        .get(at)
        .copied()
        .ok_or(PlanRejected::Truncated { at: at as u32 })
}

/// Reads a LEB128 u32 at `*at`, advancing it.
fn read_varint(bytes: &[u8], at: &mut usize) -> Result<u32, PlanRejected> {
    let start = *at;
    varint::read(bytes, at).ok_or(PlanRejected::BadVarint { at: start as u32 })
}

fn parse_header(bytes: &[u8]) -> Result<PlanHeader, PlanRejected> {
    let version = read_u8(bytes, 0)?;
    if version != PLAN_FORMAT_VERSION {
        return Err(PlanRejected::UnsupportedFormat { version });
    }
    let flags = read_u8(bytes, 1)?;
    let joint_count = read_u8(bytes, 2)?;
    if flags & !1 != 0 || read_u8(bytes, 3)? != 0 {
        return Err(PlanRejected::ReservedBitsSet);
    }
    if joint_count == 0 {
        return Err(PlanRejected::NoJoints);
    }
    if usize::from(joint_count) > MAX_JOINTS {
        return Err(PlanRejected::TooManyJoints { count: joint_count });
    }
    let plan_id = read_u32(bytes, 4)?;
    let tick_hz = read_u16(bytes, 8)?;
    let keyframe_count = read_u16(bytes, 10)?;
    let plan_len = read_u32(bytes, 12)?;
    let plan_crc = read_u32(bytes, CRC_OFFSET)?;
    if tick_hz == 0 {
        return Err(PlanRejected::ZeroTickRate);
    }
    if keyframe_count == 0 {
        return Err(PlanRejected::NoKeyframes);
    }
    let mut joints = [JointSpec::default(); MAX_JOINTS];
    let mut seen = [false; MAX_SERVO_ID as usize + 1];
    for (joint, slot) in (0u8..).zip(joints.iter_mut().take(usize::from(joint_count))) {
        let at = HEADER_LEN + JOINT_RECORD_LEN * usize::from(joint);
        let servo_id = read_u8(bytes, at)?;
        if read_u8(bytes, at + 1)? != 0 {
            return Err(PlanRejected::ReservedBitsSet);
        }
        let min = read_u16(bytes, at + 2)? as i16;
        let max = read_u16(bytes, at + 4)? as i16;
        let max_speed = read_u16(bytes, at + 6)?;
        match seen.get_mut(usize::from(servo_id)) {
            Some(s) if servo_id >= 1 && !*s => *s = true,
            _ => {
                return Err(PlanRejected::BadServoId {
                    joint,
                    id: servo_id,
                })
            }
        }
        if min > max || max_speed < tick_hz {
            return Err(PlanRejected::LimitsInvalid { joint });
        }
        *slot = JointSpec {
            servo_id,
            limits: JointLimits {
                min,
                max,
                max_speed,
            },
        };
    }
    Ok(PlanHeader {
        plan_id,
        interpolation: if flags & 1 == 1 {
            Interpolation::MonotoneCubic
        } else {
            Interpolation::Linear
        },
        joint_count,
        tick_hz,
        keyframe_count,
        plan_len,
        plan_crc,
        joints,
    })
}

/// A checked plan: its header and its bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PlanView<'a> {
    header: PlanHeader,
    bytes: &'a [u8],
    sections_offset: usize,
}

impl<'a> PlanView<'a> {
    /// Checks `bytes` as a whole plan (see [`PlanRejected`] for everything that is checked).
    pub fn parse(bytes: &'a [u8]) -> Result<Self, PlanRejected> {
        let header = parse_header(bytes)?;
        let found = u32::try_from(bytes.len()).unwrap_or(u32::MAX);
        if header.plan_len != found {
            return Err(PlanRejected::LengthMismatch {
                declared: header.plan_len,
                found,
            });
        }
        let computed = plan_crc(bytes);
        if computed != header.plan_crc {
            return Err(PlanRejected::CrcMismatch {
                declared: header.plan_crc,
                computed,
            });
        }
        let mut view = Self {
            header,
            bytes,
            sections_offset: 0,
        };
        // Every keyframe, against the limits and the clock.
        let mut cursor = KeyframeCursor::new();
        let mut last_tick: Option<u32> = None;
        for index in 0..header.keyframe_count {
            let kf = cursor.decode_next(&view)?;
            if let Some(t) = last_tick {
                if kf.tick <= t {
                    return Err(PlanRejected::TimeNotIncreasing { keyframe: index });
                }
            }
            last_tick = Some(kf.tick);
            for (joint, (p, spec)) in (0u8..).zip(kf.positions.iter().zip(header.joints())) {
                if *p < spec.limits.min || *p > spec.limits.max {
                    return Err(PlanRejected::KeyframeOutOfLimits {
                        keyframe: index,
                        joint,
                    });
                }
            }
        }
        view.sections_offset = cursor.offset;
        // Section framing, and no required section this build does not know.
        for s in view.sections() {
            let (tag, _) = s.map_err(|e| PlanRejected::BadSection { at: e.at })?;
            if section::is_required(tag) && !section::is_monitor_tag(tag) {
                return Err(PlanRejected::UnknownRequiredSection { tag });
            }
        }
        // A required execution monitor decodes.
        monitor_section::check_required(view.sections(), &header.servo_ids()).map_err(
            |(tag, _)| PlanRejected::BadSection {
                at: section::offset_of(bytes, view.sections_offset, tag),
            },
        )?;
        Ok(view)
    }

    /// A view of bytes that [`PlanView::parse`] accepted before (the plan store keeps the
    /// header and the sections' offset so as not to check the plan again on every tick).
    pub(crate) fn from_checked(
        header: PlanHeader,
        bytes: &'a [u8],
        sections_offset: usize,
    ) -> Self {
        Self {
            header,
            bytes,
            sections_offset,
        }
    }

    pub(crate) fn sections_offset(&self) -> usize {
        self.sections_offset
    }

    /// The header.
    pub fn header(&self) -> &PlanHeader {
        &self.header
    }

    /// The plan's bytes.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// The sections after the keyframes, as `(tag, payload)`.
    pub fn sections(&self) -> Sections<'a> {
        Sections::new(self.bytes, self.sections_offset)
    }

    /// The execution monitor this plan carries: `Ok(None)` without monitor sections.
    /// `built_in` lists the finger records of the hand models the firmware was built with
    /// (see [`monitor_section::decode_kinematics`]).
    pub fn monitor<F: Real>(
        &self,
        built_in: &[&[u8]],
    ) -> Result<Option<MonitorPlan<F>>, MonitorSectionError> {
        monitor_section::decode_sections(self.sections(), &self.header.servo_ids(), built_in)
    }

    /// A keyframe source for the core's player, decoding through `cursor`.
    pub fn source<'c>(&self, cursor: &'c mut KeyframeCursor) -> PlanSource<'a, 'c> {
        PlanSource {
            view: *self,
            cursor,
        }
    }

    /// Every keyframe in order (for the host; the controller uses a [`PlanSource`]).
    pub fn keyframes(&self) -> Keyframes<'a> {
        Keyframes {
            view: *self,
            cursor: KeyframeCursor::new(),
        }
    }
}

/// Decoding state for walking a plan's keyframes forward: where the next keyframe starts and
/// what the last one was. Firmware keeps one next to its plan store.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KeyframeCursor {
    next_index: u16,
    offset: usize,
    last: Keyframe,
}

impl Default for KeyframeCursor {
    fn default() -> Self {
        Self::new()
    }
}

impl KeyframeCursor {
    /// A cursor before the first keyframe.
    pub const fn new() -> Self {
        Self {
            next_index: 0,
            offset: 0,
            last: Keyframe {
                tick: 0,
                positions: [0; MAX_JOINTS],
            },
        }
    }

    /// Decodes the keyframe after the last one.
    fn decode_next(&mut self, view: &PlanView<'_>) -> Result<Keyframe, PlanRejected> {
        let header = &view.header;
        if self.next_index >= header.keyframe_count {
            return Err(PlanRejected::Truncated {
                at: self.offset as u32,
            });
        }
        if self.next_index == 0 {
            self.offset = header.keyframes_offset();
            self.last = Keyframe {
                tick: 0,
                positions: [0; MAX_JOINTS],
            };
        }
        let mut at = self.offset;
        let dt = read_varint(view.bytes, &mut at)?;
        let keyframe = self.next_index;
        if keyframe > 0 && dt == 0 {
            return Err(PlanRejected::TimeNotIncreasing { keyframe });
        }
        let tick = self
            .last
            .tick
            .checked_add(dt)
            .ok_or(PlanRejected::TimeNotIncreasing { keyframe })?;
        let mut positions = self.last.positions;
        for (joint, p) in (0u8..).zip(positions.iter_mut().take(usize::from(header.joint_count))) {
            let delta = unzigzag(read_varint(view.bytes, &mut at)?);
            let value = i32::from(*p)
                .checked_add(delta)
                .and_then(|v| i16::try_from(v).ok());
            // A position that leaves i16 is certainly outside the joint's limits.
            *p = value.ok_or(PlanRejected::KeyframeOutOfLimits { keyframe, joint })?;
        }
        self.offset = at;
        self.next_index += 1;
        self.last = Keyframe { tick, positions };
        Ok(self.last)
    }

    /// Keyframe `index` of `view`: the last one again, the next one in O(1), a later one by
    /// decoding forward, an earlier one by starting over. `None` if out of range or the bytes
    /// do not decode (impossible for a view from [`PlanView::parse`]).
    pub fn keyframe(&mut self, view: &PlanView<'_>, index: u16) -> Option<Keyframe> {
        if index >= view.header.keyframe_count {
            return None;
        }
        if self.next_index > 0 && index == self.next_index - 1 {
            return Some(self.last);
        }
        if index < self.next_index {
            self.next_index = 0;
        }
        while self.next_index <= index {
            if self.decode_next(view).is_err() {
                *self = Self::new();
                return None;
            }
        }
        Some(self.last)
    }
}

/// A plan as the player's [`KeyframeSource`] (see [`PlanView::source`]).
#[derive(Debug)]
pub struct PlanSource<'a, 'c> {
    view: PlanView<'a>,
    cursor: &'c mut KeyframeCursor,
}

impl KeyframeSource for PlanSource<'_, '_> {
    fn keyframe(&mut self, index: u16) -> Option<Keyframe> {
        self.cursor.keyframe(&self.view, index)
    }
}

/// Every keyframe of a plan, in order (see [`PlanView::keyframes`]).
#[derive(Clone, Debug)]
pub struct Keyframes<'a> {
    view: PlanView<'a>,
    cursor: KeyframeCursor,
}

impl Iterator for Keyframes<'_> {
    type Item = Keyframe;

    fn next(&mut self) -> Option<Keyframe> {
        if self.cursor.next_index >= self.view.header.keyframe_count {
            return None;
        }
        self.cursor.decode_next(&self.view).ok()
    }
}

/// What the host puts in a plan besides its keyframes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PlanSpec<'a> {
    /// Plan id.
    pub plan_id: u32,
    /// Playback rate (Hz).
    pub tick_hz: u16,
    /// Interpolation.
    pub interpolation: Interpolation,
    /// The joints, `1..=MAX_JOINTS`.
    pub joints: &'a [JointSpec],
}

/// Why a plan could not be written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PlanEncodeError {
    /// The output is shorter than the plan.
    OutputTooSmall {
        /// Bytes needed.
        needed: usize,
    },
    /// More than 65535 keyframes.
    TooManyKeyframes,
    /// A keyframe's positions of unused joints are not 0 (they would not round-trip).
    UnusedJointNotZero {
        /// The keyframe.
        keyframe: u16,
    },
    /// The result is not a valid plan (limits, times, ids...).
    Invalid(PlanRejected),
}

impl core::fmt::Display for PlanEncodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::OutputTooSmall { needed } => write!(f, "plan needs {needed} bytes"),
            Self::TooManyKeyframes => f.write_str("more than 65535 keyframes"),
            Self::UnusedJointNotZero { keyframe } => {
                write!(
                    f,
                    "keyframe {keyframe} sets positions of joints the plan does not have"
                )
            }
            Self::Invalid(why) => write!(f, "{why}"),
        }
    }
}

/// The length of the plan [`encode_plan`] would write.
pub fn encoded_plan_len(
    spec: &PlanSpec<'_>,
    keyframes: &[Keyframe],
    sections: &[(u8, &[u8])],
) -> usize {
    let joints = spec.joints.len().min(MAX_JOINTS);
    let mut len = HEADER_LEN + JOINT_RECORD_LEN * joints;
    let mut last = Keyframe {
        tick: 0,
        positions: [0; MAX_JOINTS],
    };
    for kf in keyframes {
        len += varint::len(kf.tick.wrapping_sub(last.tick));
        for (p, q) in kf.positions.iter().zip(&last.positions).take(joints) {
            len += varint::len(zigzag(i32::from(*p) - i32::from(*q)));
        }
        last = *kf;
    }
    for (_, payload) in sections {
        len += section::encoded_len(payload.len());
    }
    len
}

/// Writes a plan into `out` and returns its length; the result is checked with
/// [`PlanView::parse`], so a plan that encodes is a plan the controller accepts.
pub fn encode_plan(
    spec: &PlanSpec<'_>,
    keyframes: &[Keyframe],
    sections: &[(u8, &[u8])],
    out: &mut [u8],
) -> Result<usize, PlanEncodeError> {
    let invalid = PlanEncodeError::Invalid;
    let joint_count = u8::try_from(spec.joints.len())
        .map_err(|_| invalid(PlanRejected::TooManyJoints { count: u8::MAX }))?;
    if usize::from(joint_count) > MAX_JOINTS {
        return Err(invalid(PlanRejected::TooManyJoints { count: joint_count }));
    }
    let keyframe_count =
        u16::try_from(keyframes.len()).map_err(|_| PlanEncodeError::TooManyKeyframes)?;
    for (index, kf) in (0u16..).zip(keyframes) {
        if kf
            .positions
            .iter()
            .skip(usize::from(joint_count))
            .any(|&p| p != 0)
        {
            return Err(PlanEncodeError::UnusedJointNotZero { keyframe: index });
        }
    }
    let len = encoded_plan_len(spec, keyframes, sections);
    let plan_len =
        u32::try_from(len).map_err(|_| PlanEncodeError::OutputTooSmall { needed: len })?;
    let out = out
        .get_mut(..len)
        .ok_or(PlanEncodeError::OutputTooSmall { needed: len })?;
    let too_small = PlanEncodeError::OutputTooSmall { needed: len };
    let mut header = [0u8; HEADER_LEN];
    header[0] = PLAN_FORMAT_VERSION;
    header[1] = u8::from(spec.interpolation == Interpolation::MonotoneCubic);
    header[2] = joint_count;
    header[4..8].copy_from_slice(&spec.plan_id.to_le_bytes());
    header[8..10].copy_from_slice(&spec.tick_hz.to_le_bytes());
    header[10..12].copy_from_slice(&keyframe_count.to_le_bytes());
    header[12..16].copy_from_slice(&plan_len.to_le_bytes());
    out.get_mut(..HEADER_LEN)
        .ok_or(too_small)?
        .copy_from_slice(&header);
    let mut at = HEADER_LEN;
    for joint in spec.joints {
        let mut rec = [0u8; JOINT_RECORD_LEN];
        rec[0] = joint.servo_id;
        rec[2..4].copy_from_slice(&joint.limits.min.to_le_bytes());
        rec[4..6].copy_from_slice(&joint.limits.max.to_le_bytes());
        rec[6..8].copy_from_slice(&joint.limits.max_speed.to_le_bytes());
        out.get_mut(at..at + JOINT_RECORD_LEN)
            .ok_or(too_small)?
            .copy_from_slice(&rec);
        at += JOINT_RECORD_LEN;
    }
    let mut last = Keyframe {
        tick: 0,
        positions: [0; MAX_JOINTS],
    };
    for kf in keyframes {
        // A time going backwards wraps here and is refused by the check below.
        varint::write(out, &mut at, kf.tick.wrapping_sub(last.tick)).ok_or(too_small)?;
        for (p, q) in kf
            .positions
            .iter()
            .zip(&last.positions)
            .take(usize::from(joint_count))
        {
            varint::write(out, &mut at, zigzag(i32::from(*p) - i32::from(*q))).ok_or(too_small)?;
        }
        last = *kf;
    }
    for (tag, payload) in sections {
        section::write(out, &mut at, *tag, payload).ok_or(too_small)?;
    }
    let crc = plan_crc(out);
    out.get_mut(CRC_OFFSET..CRC_OFFSET + 4)
        .ok_or(too_small)?
        .copy_from_slice(&crc.to_le_bytes());
    // Time steps that wrapped (a keyframe earlier than the one before) decode as a huge
    // forward step; catch them here rather than write a plan that means something else.
    for (index, pair) in (1u16..).zip(keyframes.windows(2)) {
        if let [a, b] = pair {
            if b.tick <= a.tick {
                return Err(invalid(PlanRejected::TimeNotIncreasing { keyframe: index }));
            }
        }
    }
    PlanView::parse(out).map_err(invalid)?;
    Ok(len)
}
