//! Trajectory playback: keyframes in, servo goal positions out, one tick at a time.
//!
//! The same [`Player`] runs on the servo controller (fed from the plan store) and on the host
//! (`regrasp simulate`), so the host's simulation *is* what the controller will send. For that
//! to hold bit for bit, playback computes in integers wherever it can: positions are servo
//! units (0.1 degree, `i16`), time is plan ticks (`u32`), interpolation is fixed point (32-bit
//! products into 64-bit sums, one basis per tick for all joints). The one exception is a
//! pchip tangent, once per joint and keyframe: `f32` with `+`, `*` and `/` only, which IEEE 754
//! rounds identically on the host and on the controller's FPU (see `pchip_slope`). No clock:
//! the caller passes the tick count `now` to every call.
//!
//! # States
//!
//! ```text
//!            arm(pose)             start            (at keyframe 0)           (end reached)
//!   Idle ──────────────▶ Armed ─────────▶ Approaching ───────────▶ Playing ──────────────▶ Finished
//!    ▲  torque off          hold            │  ▲                     │  ▲                  hold
//!    │                                pause │  │ resume        pause │  │ resume
//!    │                                      ▼  │                     ▼  │
//!    │                                     Paused (hold, plan clock frozen)
//!    │
//!  stop: any moving/armed state ──▶ Stopped (hold, torque on; re-arm to play again)
//!  estop: any state ──▶ EStopped (torque off, latched: only arm() leaves it)
//!  a keyframe the source cannot give ──▶ Faulted (hold, torque on; re-arm to leave)
//! ```
//!
//! - **Start only when armed.** `arm` takes the pose the servos are at (read back from them on
//!   the controller) and holds it; `start` then *approaches* keyframe 0 at no more than the
//!   velocity limits before the plan clock starts, so a hand that is not at the plan's first
//!   pose never jumps to it.
//! - **Pause** holds the last commanded position and freezes the plan clock. **Resume**
//!   continues from the frozen plan time and the held position: the output after a pause is
//!   the output without the pause, shifted in time (a property test proves it).
//! - **Stop** holds and ends the run. **E-stop** commands torque off from the very next
//!   [`Player::step`] on (latency 0 ticks in the player: no goal position is ever emitted
//!   after [`Player::estop`] returns) and stays latched until [`Player::arm`].
//!
//! # Limits
//!
//! Every goal is clamped to the plan's joint limits, and every tick's change of goal is at
//! most `floor(max_speed / tick_hz)` units per elapsed tick ([`PlanInfo::max_step`]). When the
//! plan itself asks for more than the velocity limit, the goal *lags*: it moves at the limit
//! toward the interpolated target and catches up where the plan slows down; the joint is
//! flagged in [`Step::rate_limited`] on every tick this happens, and the run only finishes
//! once every joint has reached the last keyframe. Keyframes outside the joint limits (which
//! the plan decoder already refuses) are clamped and flagged in [`Step::clamped`].
//!
//! # Interpolation
//!
//! - [`Interpolation::Linear`]: `p = p0 + round((p1 - p0) * u / h)`.
//! - [`Interpolation::MonotoneCubic`]: cubic Hermite with Fritsch-Butland tangents (the
//!   tangents of MATLAB's `pchip`) at interior keyframes and zero tangents at the first and last
//!   keyframe (the hand starts and ends at rest). The interpolant is monotone between
//!   keyframes, so it never overshoots them; the evaluated integer is additionally clamped to
//!   the segment's end values, so that holds exactly despite rounding.

/// Most joints a plan can drive (the robot hand's 20 servos).
pub const MAX_JOINTS: usize = 20;

/// A moment in playback, in ticks of the plan's tick rate.
pub type Tick = u32;

/// Largest `now` step that counts as time moving forward. A `now` that is "behind" the
/// previous one by wrapping arithmetic (more than this ahead) is taken as a clock that went
/// backwards and advances nothing.
pub const MAX_ELAPSED: Tick = Tick::MAX / 2;

/// One joint's limits, in servo units.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct JointLimits {
    /// Lowest position the joint may be commanded to (0.1 degree).
    pub min: i16,
    /// Highest position the joint may be commanded to (0.1 degree).
    pub max: i16,
    /// Highest speed (0.1 degree per second).
    pub max_speed: u16,
}

/// How positions between two keyframes are computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum Interpolation {
    /// Straight lines between keyframes (velocity jumps at keyframes).
    Linear,
    /// Monotone cubic Hermite (`pchip`): smooth, never overshoots a keyframe.
    #[default]
    MonotoneCubic,
}

/// What the player needs to know about a plan besides its keyframes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PlanInfo {
    /// Joints driven, `1..=MAX_JOINTS`; keyframes carry this many positions.
    pub joint_count: u8,
    /// Ticks per second (the controller's playback rate).
    pub tick_hz: u16,
    /// Interpolation between keyframes.
    pub interpolation: Interpolation,
    /// Keyframes in the plan, at least one.
    pub keyframe_count: u16,
    /// Limits of joints `0..joint_count` (the rest is ignored).
    pub limits: [JointLimits; MAX_JOINTS],
}

/// Why a [`PlanInfo`] cannot be played.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum PlanInfoError {
    /// `joint_count` is 0 or above [`MAX_JOINTS`].
    JointCount {
        /// The count found.
        count: u8,
    },
    /// A tick rate of 0.
    ZeroTickRate,
    /// A plan without keyframes.
    NoKeyframes,
    /// `min > max` for a joint.
    LimitsInverted {
        /// Which joint.
        joint: u8,
        /// Its lower limit.
        min: i16,
        /// Its upper limit.
        max: i16,
    },
    /// A velocity limit below one servo unit per tick: the joint could never move.
    SpeedBelowOneUnitPerTick {
        /// Which joint.
        joint: u8,
        /// Its velocity limit (0.1 degree per second).
        max_speed: u16,
        /// The plan's tick rate.
        tick_hz: u16,
    },
}

impl core::fmt::Display for PlanInfoError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::JointCount { count } => {
                write!(f, "joint count {count} is outside 1..={MAX_JOINTS}")
            }
            Self::ZeroTickRate => f.write_str("tick rate is 0"),
            Self::NoKeyframes => f.write_str("plan has no keyframes"),
            Self::LimitsInverted { joint, min, max } => {
                write!(f, "joint {joint}: lower limit {min} is above upper limit {max}")
            }
            Self::SpeedBelowOneUnitPerTick {
                joint,
                max_speed,
                tick_hz,
            } => write!(
                f,
                "joint {joint}: velocity limit {max_speed} (0.1 deg/s) is below one unit per tick at {tick_hz} Hz"
            ),
        }
    }
}

impl PlanInfo {
    /// Checks that the plan can be played (see [`PlanInfoError`]).
    pub fn validate(&self) -> Result<(), PlanInfoError> {
        if self.joint_count == 0 || usize::from(self.joint_count) > MAX_JOINTS {
            return Err(PlanInfoError::JointCount {
                count: self.joint_count,
            });
        }
        if self.tick_hz == 0 {
            return Err(PlanInfoError::ZeroTickRate);
        }
        if self.keyframe_count == 0 {
            return Err(PlanInfoError::NoKeyframes);
        }
        for (joint, lim) in (0u8..).zip(self.joint_limits()) {
            if lim.min > lim.max {
                return Err(PlanInfoError::LimitsInverted {
                    joint,
                    min: lim.min,
                    max: lim.max,
                });
            }
            if lim.max_speed < self.tick_hz {
                return Err(PlanInfoError::SpeedBelowOneUnitPerTick {
                    joint,
                    max_speed: lim.max_speed,
                    tick_hz: self.tick_hz,
                });
            }
        }
        Ok(())
    }

    /// The limits of the joints in use (`joint_count` entries, at most [`MAX_JOINTS`]).
    pub fn joint_limits(&self) -> &[JointLimits] {
        let n = usize::from(self.joint_count).min(MAX_JOINTS);
        self.limits.get(..n).unwrap_or(&[])
    }

    /// Largest change of goal per tick for `joint`: `floor(max_speed / tick_hz)` servo units
    /// (0 for a joint that does not exist or a tick rate of 0).
    pub fn max_step(&self, joint: usize) -> u16 {
        match (self.joint_limits().get(joint), self.tick_hz) {
            (Some(lim), hz) if hz > 0 => lim.max_speed / hz,
            _ => 0,
        }
    }
}

/// One keyframe: a time and a position per joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Keyframe {
    /// Plan time of this keyframe, in ticks from the plan's start.
    pub tick: Tick,
    /// Positions of joints `0..joint_count` in servo units; the rest is ignored (0).
    pub positions: [i16; MAX_JOINTS],
}

impl Keyframe {
    /// A keyframe from a slice of positions; `None` if there are more than [`MAX_JOINTS`].
    pub fn from_slice(tick: Tick, positions: &[i16]) -> Option<Self> {
        let mut out = [0i16; MAX_JOINTS];
        out.get_mut(..positions.len())?.copy_from_slice(positions);
        Some(Self {
            tick,
            positions: out,
        })
    }
}

/// Where the player gets its keyframes: the controller's plan store, or a slice on the host.
///
/// The player asks for keyframes in increasing index order (0, 1, 2, then one more each time
/// it enters a new segment), so a delta-encoded source only has to decode forward.
pub trait KeyframeSource {
    /// Keyframe `index` (`0..keyframe_count`), or `None` if the source cannot give it (out of
    /// range, or its bytes do not decode): the player then holds position and faults.
    fn keyframe(&mut self, index: u16) -> Option<Keyframe>;
}

/// A [`KeyframeSource`] over a slice of keyframes (the host's tests and JSON trajectories).
#[derive(Clone, Copy, Debug)]
pub struct SliceSource<'a> {
    keyframes: &'a [Keyframe],
}

impl<'a> SliceSource<'a> {
    /// Wraps a slice of keyframes.
    pub fn new(keyframes: &'a [Keyframe]) -> Self {
        Self { keyframes }
    }
}

impl KeyframeSource for SliceSource<'_> {
    fn keyframe(&mut self, index: u16) -> Option<Keyframe> {
        self.keyframes.get(usize::from(index)).copied()
    }
}

impl<S: KeyframeSource + ?Sized> KeyframeSource for &mut S {
    fn keyframe(&mut self, index: u16) -> Option<Keyframe> {
        (**self).keyframe(index)
    }
}

/// The player's state (see the module documentation for the diagram).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum PlayState {
    /// Torque off, nothing commanded; waiting for `arm`.
    Idle,
    /// Torque on, holding the armed pose; waiting for `start`.
    Armed,
    /// Moving from the armed pose to keyframe 0 at the velocity limits; plan clock held at
    /// keyframe 0's time.
    Approaching,
    /// Following the plan.
    Playing,
    /// Holding; plan clock frozen; `resume` continues.
    Paused,
    /// Holding after `stop`; the run is over.
    Stopped,
    /// Holding the last keyframe; the run is over.
    Finished,
    /// Holding after the keyframe source failed; see [`Step::fault`].
    Faulted,
    /// Torque off, latched until `arm`.
    EStopped,
}

impl PlayState {
    /// The state's name in logs and reports (one word: `idle`, `armed`, `approaching`,
    /// `playing`, `paused`, `stopped`, `finished`, `faulted`, `estopped`).
    pub const fn name(self) -> &'static str {
        match self {
            PlayState::Idle => "idle",
            PlayState::Armed => "armed",
            PlayState::Approaching => "approaching",
            PlayState::Playing => "playing",
            PlayState::Paused => "paused",
            PlayState::Stopped => "stopped",
            PlayState::Finished => "finished",
            PlayState::Faulted => "faulted",
            PlayState::EStopped => "estopped",
        }
    }

    /// Whether the servos' torque is on in this state.
    pub fn torque_on(self) -> bool {
        !matches!(self, PlayState::Idle | PlayState::EStopped)
    }
}

/// What the servos must do this tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum Torque {
    /// Torque off (servos limp): send no goal positions.
    Off,
    /// Torque on: send [`Step::goals`].
    On,
}

/// A playback command, named in [`PlaybackError::WrongState`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PlayerCommand {
    /// [`Player::arm`]
    Arm,
    /// [`Player::start`]
    Start,
    /// [`Player::pause`]
    Pause,
    /// [`Player::resume`]
    Resume,
}

/// Why the keyframe source stopped a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PlaybackFault {
    /// The source had no keyframe `index` although the plan has `keyframe_count` of them.
    KeyframeMissing {
        /// The keyframe asked for.
        index: u16,
    },
    /// Keyframe `index` is not later than the one before it.
    KeyframeTimeNotIncreasing {
        /// The offending keyframe.
        index: u16,
    },
}

/// Why a command was refused; the player's state is unchanged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum PlaybackError {
    /// The command is not allowed in the current state (e.g. start when not armed).
    WrongState {
        /// What was asked.
        command: PlayerCommand,
        /// The state it was asked in.
        state: PlayState,
    },
    /// `arm` got a pose with the wrong number of joints.
    PoseLength {
        /// The plan's joint count.
        expected: u8,
        /// Positions given.
        found: usize,
    },
    /// `arm` got a pose outside the plan's limits: holding it would command a position outside
    /// the limits, and clamping it would jump. Move the joint into its range first.
    PoseOutsideLimits {
        /// Which joint.
        joint: u8,
        /// Its position.
        position: i16,
        /// Its limits.
        limits: JointLimits,
    },
    /// `start` could not read keyframe 0.
    Fault(PlaybackFault),
}

impl core::fmt::Display for PlaybackError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::WrongState { command, state } => {
                write!(f, "{command:?} is not allowed while {state:?}")
            }
            Self::PoseLength { expected, found } => {
                write!(f, "pose has {found} joints, the plan has {expected}")
            }
            Self::PoseOutsideLimits {
                joint,
                position,
                limits,
            } => write!(
                f,
                "joint {joint} is at {position}, outside its limits {}..={}",
                limits.min, limits.max
            ),
            Self::Fault(fault) => write!(f, "{fault:?}"),
        }
    }
}

/// What one call of [`Player::step`] says the servos must do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Step {
    /// The player's state after this step.
    pub state: PlayState,
    /// Torque on (send the goals) or off (send torque off, no goals).
    pub torque: Torque,
    /// Goal positions of joints `0..joint_count` (see [`Step::goals`]); the held position when
    /// torque is off.
    pub goal: [i16; MAX_JOINTS],
    /// Joints in use.
    pub joint_count: u8,
    /// Plan time reached, in ticks (frozen while approaching, paused or stopped).
    pub plan_tick: Tick,
    /// Index of the keyframe that starts the current segment.
    pub keyframe: u16,
    /// Bit `j` set: joint `j`'s goal was held back by its velocity limit this step.
    pub rate_limited: u32,
    /// Bit `j` set: joint `j`'s target was outside its limits and was clamped this step.
    pub clamped: u32,
    /// Why the run stopped, when `state` is [`PlayState::Faulted`].
    pub fault: Option<PlaybackFault>,
}

impl Step {
    /// The goal positions of the joints in use.
    pub fn goals(&self) -> &[i16] {
        let n = usize::from(self.joint_count).min(MAX_JOINTS);
        self.goal.get(..n).unwrap_or(&[])
    }
}

/// Fixed-point scale of the segment parameter `s = u / h` (Q24).
const S_SHIFT: u32 = 24;
/// Fixed-point scale of segment tangents (Q8 servo units).
const M_SHIFT: u32 = 8;

/// The segment being played: keyframes `index ..= index + 2` (the one before was only needed
/// for the start tangent), the pchip tangent at its end in servo units per tick (kept so that
/// the next segment starts with it instead of computing it again), and the Hermite tangents
/// at both ends multiplied by the segment length, in Q8 servo units, as interpolation uses
/// them.
#[derive(Clone, Copy, Debug)]
struct Segment {
    index: u16,
    start: Keyframe,
    end: Option<Keyframe>,
    next: Option<Keyframe>,
    slope_end: [f32; MAX_JOINTS],
    tangent_start: [i32; MAX_JOINTS],
    tangent_end: [i32; MAX_JOINTS],
}

/// The playback state machine (see the module documentation).
#[derive(Clone, Debug)]
pub struct Player {
    info: PlanInfo,
    state: PlayState,
    paused_from: PlayState,
    commanded: [i16; MAX_JOINTS],
    plan_tick: Tick,
    last_now: Tick,
    segment: Option<Segment>,
    fault: Option<PlaybackFault>,
}

impl Player {
    /// A player for a plan, `Idle` (torque off) until armed.
    pub fn new(info: PlanInfo) -> Result<Self, PlanInfoError> {
        info.validate()?;
        Ok(Self {
            info,
            state: PlayState::Idle,
            paused_from: PlayState::Playing,
            commanded: [0; MAX_JOINTS],
            plan_tick: 0,
            last_now: 0,
            segment: None,
            fault: None,
        })
    }

    /// The plan's description.
    pub fn info(&self) -> &PlanInfo {
        &self.info
    }

    /// The current state.
    pub fn state(&self) -> PlayState {
        self.state
    }

    /// Plan time reached, in ticks.
    pub fn plan_tick(&self) -> Tick {
        self.plan_tick
    }

    /// Index of the keyframe that starts the current segment (0 before start).
    pub fn keyframe_index(&self) -> u16 {
        self.segment.map_or(0, |s| s.index)
    }

    /// The last commanded positions of the joints in use.
    pub fn commanded(&self) -> &[i16] {
        let n = usize::from(self.info.joint_count).min(MAX_JOINTS);
        self.commanded.get(..n).unwrap_or(&[])
    }

    /// Torque on, holding `present` (the pose the servos are at). Allowed in every state but
    /// `Approaching`, `Playing` and `Paused` (stop first); this is also the only way out of
    /// `EStopped` and `Faulted`. Resets the run to the plan's start.
    pub fn arm(&mut self, present: &[i16]) -> Result<(), PlaybackError> {
        if matches!(
            self.state,
            PlayState::Approaching | PlayState::Playing | PlayState::Paused
        ) {
            return Err(PlaybackError::WrongState {
                command: PlayerCommand::Arm,
                state: self.state,
            });
        }
        if present.len() != usize::from(self.info.joint_count) {
            return Err(PlaybackError::PoseLength {
                expected: self.info.joint_count,
                found: present.len(),
            });
        }
        for ((joint, &position), &limits) in (0u8..).zip(present).zip(self.info.joint_limits()) {
            if position < limits.min || position > limits.max {
                return Err(PlaybackError::PoseOutsideLimits {
                    joint,
                    position,
                    limits,
                });
            }
        }
        for (c, &p) in self.commanded.iter_mut().zip(present) {
            *c = p;
        }
        self.state = PlayState::Armed;
        self.plan_tick = 0;
        self.segment = None;
        self.fault = None;
        Ok(())
    }

    /// Starts the run at tick `now`: approaches keyframe 0, then plays. Only when `Armed`.
    pub fn start<S: KeyframeSource + ?Sized>(
        &mut self,
        source: &mut S,
        now: Tick,
    ) -> Result<(), PlaybackError> {
        if self.state != PlayState::Armed {
            return Err(PlaybackError::WrongState {
                command: PlayerCommand::Start,
                state: self.state,
            });
        }
        let segment = self.load_segment(source, 0).map_err(PlaybackError::Fault)?;
        self.plan_tick = segment.start.tick;
        self.segment = Some(segment);
        self.last_now = now;
        self.state = PlayState::Approaching;
        Ok(())
    }

    /// Holds the last commanded position and freezes the plan clock.
    pub fn pause(&mut self) -> Result<(), PlaybackError> {
        match self.state {
            PlayState::Playing | PlayState::Approaching => {
                self.paused_from = self.state;
                self.state = PlayState::Paused;
                Ok(())
            }
            state => Err(PlaybackError::WrongState {
                command: PlayerCommand::Pause,
                state,
            }),
        }
    }

    /// Continues a paused run from where it was, at tick `now` (time spent paused does not
    /// advance the plan).
    pub fn resume(&mut self, now: Tick) -> Result<(), PlaybackError> {
        if self.state != PlayState::Paused {
            return Err(PlaybackError::WrongState {
                command: PlayerCommand::Resume,
                state: self.state,
            });
        }
        self.state = self.paused_from;
        self.last_now = now;
        Ok(())
    }

    /// Holds position and ends the run (torque stays on). Always accepted; does nothing when
    /// torque is off or the run is already over.
    pub fn stop(&mut self) {
        if matches!(
            self.state,
            PlayState::Armed | PlayState::Approaching | PlayState::Playing | PlayState::Paused
        ) {
            self.state = PlayState::Stopped;
        }
    }

    /// Emergency stop: torque off from the next [`step`](Self::step) on, latched until
    /// [`arm`](Self::arm). Always accepted.
    pub fn estop(&mut self) {
        self.state = PlayState::EStopped;
    }

    /// Advances to tick `now` and says what the servos must do. Calling it twice with the
    /// same `now` gives the same answer; a `now` behind the last one advances nothing.
    pub fn step<S: KeyframeSource + ?Sized>(&mut self, source: &mut S, now: Tick) -> Step {
        let elapsed = now.wrapping_sub(self.last_now);
        let elapsed = if elapsed > MAX_ELAPSED { 0 } else { elapsed };
        if elapsed > 0 {
            self.last_now = now;
        }
        let mut rate_limited = 0u32;
        let mut clamped = 0u32;
        match self.state {
            PlayState::Approaching => {
                if let Some(seg) = self.segment {
                    let target = seg.start.positions;
                    self.move_toward(&target, elapsed, &mut rate_limited, &mut clamped);
                    // Being held back on the way to keyframe 0 is the approach itself, not a
                    // plan asking for too much.
                    rate_limited = 0;
                    if self.at(&target) {
                        self.state = PlayState::Playing;
                    }
                }
            }
            PlayState::Playing => self.play(source, elapsed, &mut rate_limited, &mut clamped),
            _ => {}
        }
        Step {
            state: self.state,
            torque: if self.state.torque_on() {
                Torque::On
            } else {
                Torque::Off
            },
            goal: self.commanded,
            joint_count: self.info.joint_count,
            plan_tick: self.plan_tick,
            keyframe: self.keyframe_index(),
            rate_limited,
            clamped,
            fault: self.fault,
        }
    }

    fn play<S: KeyframeSource + ?Sized>(
        &mut self,
        source: &mut S,
        elapsed: Tick,
        rate_limited: &mut u32,
        clamped: &mut u32,
    ) {
        let Some(seg) = self.segment.as_mut() else {
            return;
        };
        let last_tick = self.plan_tick.saturating_add(elapsed);
        // Enter every segment whose start has been reached.
        while let Some(end) = seg.end {
            if last_tick < end.tick {
                break;
            }
            if let Err(fault) = advance_segment(&self.info, source, seg) {
                self.fault = Some(fault);
                self.state = PlayState::Faulted;
                return;
            }
        }
        // Past the last keyframe the clock stops there: the plan is over once the goals
        // reach it.
        self.plan_tick = match seg.end {
            Some(_) => last_tick,
            None => seg.start.tick,
        };
        let target = interpolate(&self.info, seg, self.plan_tick);
        let finishing = seg.end.is_none();
        let last = seg.start.positions;
        self.move_toward(&target, elapsed, rate_limited, clamped);
        if finishing && self.at(&last) {
            self.state = PlayState::Finished;
        }
    }

    /// Whether the commanded pose equals `target` (after clamping it to the limits).
    fn at(&self, target: &[i16; MAX_JOINTS]) -> bool {
        self.commanded
            .iter()
            .zip(target)
            .zip(self.info.joint_limits())
            .all(|((&c, &t), lim)| c == t.clamp(lim.min, lim.max))
    }

    /// Moves the commanded pose toward `target`, clamped to the joint limits and at most
    /// `max_step * elapsed` per joint.
    fn move_toward(
        &mut self,
        target: &[i16; MAX_JOINTS],
        elapsed: Tick,
        rate_limited: &mut u32,
        clamped: &mut u32,
    ) {
        if elapsed == 0 {
            return;
        }
        let hz = u32::from(self.info.tick_hz.max(1));
        let limits = self.info.joint_limits();
        for (joint, ((c, &t), lim)) in self
            .commanded
            .iter_mut()
            .zip(target)
            .zip(limits)
            .enumerate()
        {
            let bit = 1u32 << joint;
            let bounded = t.clamp(lim.min, lim.max);
            if bounded != t {
                *clamped |= bit;
            }
            // `PlanInfo::max_step` for this joint, from the limits the loop already holds (the
            // call, with its lookup, costs ~12 instructions per joint and tick). No move within
            // i16 is longer than 65535 units, so the product saturates there.
            let per_tick = u32::from(lim.max_speed) / hz;
            let max_move =
                i32::try_from(per_tick.saturating_mul(elapsed).min(0xFFFF)).unwrap_or(0xFFFF);
            let want = i32::from(bounded) - i32::from(*c);
            let moved = want.clamp(-max_move, max_move);
            if moved != want {
                *rate_limited |= bit;
            }
            // `c + moved` lies between `c` and `bounded`, both i16 within the limits.
            let next = (i32::from(*c) + moved).clamp(i32::from(lim.min), i32::from(lim.max));
            *c = i16::try_from(next).unwrap_or(*c);
        }
    }

    /// Reads the window of keyframes around segment `index` from the source (the start of a
    /// run; playing on, [`advance_segment`] reuses what the window already holds) and
    /// computes its tangents.
    fn load_segment<S: KeyframeSource + ?Sized>(
        &self,
        source: &mut S,
        index: u16,
    ) -> Result<Segment, PlaybackFault> {
        let count = self.info.keyframe_count;
        let mut fetch = |i: u16| fetch_keyframe(source, count, i);
        let prev = match index.checked_sub(1) {
            Some(i) => fetch(i)?,
            None => None,
        };
        let start = fetch(index)?.ok_or(PlaybackFault::KeyframeMissing { index })?;
        let end = fetch(index.saturating_add(1))?;
        let next = match (end, index.checked_add(2)) {
            (Some(_), Some(i)) => fetch(i)?,
            _ => None,
        };
        // Times must increase along the window.
        let window = [prev, Some(start), end, next];
        let mut last: Option<Tick> = None;
        for (offset, kf) in (0u16..).zip(window) {
            if let Some(kf) = kf {
                if last.is_some_and(|t| kf.tick <= t) {
                    return Err(PlaybackFault::KeyframeTimeNotIncreasing {
                        index: index.saturating_add(offset).saturating_sub(1),
                    });
                }
                last = Some(kf.tick);
            }
        }
        let mut segment = Segment {
            index,
            start,
            end,
            next,
            slope_end: [0.0; MAX_JOINTS],
            tangent_start: [0; MAX_JOINTS],
            tangent_end: [0; MAX_JOINTS],
        };
        if self.info.interpolation == Interpolation::MonotoneCubic {
            let joints = usize::from(self.info.joint_count).min(MAX_JOINTS);
            let start_slopes: [f32; MAX_JOINTS] = core::array::from_fn(|joint| match prev {
                Some(p) if joint < joints => slope_at(&p, &start, end.as_ref(), joint),
                _ => 0.0,
            });
            set_tangents(&mut segment, &start_slopes, joints);
        }
        Ok(segment)
    }
}

/// Keyframe `index` of a plan of `count` (`None` past the end), or the fault of a source that
/// cannot give it.
fn fetch_keyframe<S: KeyframeSource + ?Sized>(
    source: &mut S,
    count: u16,
    index: u16,
) -> Result<Option<Keyframe>, PlaybackFault> {
    if index >= count {
        Ok(None)
    } else {
        source
            .keyframe(index)
            .map(Some)
            .ok_or(PlaybackFault::KeyframeMissing { index })
    }
}

/// Moves `seg` on to the next segment in place: its end becomes the start, one keyframe more
/// is read (the only one the window lacks), and the start tangents are the end tangents the
/// segment before already computed. On a fault `seg` is left as it was.
fn advance_segment<S: KeyframeSource + ?Sized>(
    info: &PlanInfo,
    source: &mut S,
    seg: &mut Segment,
) -> Result<(), PlaybackFault> {
    let index = seg.index.saturating_add(1);
    let Some(start) = seg.end else {
        return Err(PlaybackFault::KeyframeMissing { index });
    };
    let end = seg.next;
    let next = match (end, index.checked_add(2)) {
        (Some(_), Some(i)) => fetch_keyframe(source, info.keyframe_count, i)?,
        _ => None,
    };
    if let (Some(e), Some(n)) = (end, next) {
        if n.tick <= e.tick {
            return Err(PlaybackFault::KeyframeTimeNotIncreasing {
                index: index.saturating_add(2),
            });
        }
    }
    let start_slopes = seg.slope_end;
    seg.index = index;
    seg.start = start;
    seg.end = end;
    seg.next = next;
    if info.interpolation == Interpolation::MonotoneCubic {
        set_tangents(
            seg,
            &start_slopes,
            usize::from(info.joint_count).min(MAX_JOINTS),
        );
    }
    Ok(())
}

/// The pchip tangent at `mid`, the keyframe between `before` and `after` (0 at the plan's last
/// keyframe, where `after` is `None`), for `joint`, in servo units per tick.
fn slope_at(before: &Keyframe, mid: &Keyframe, after: Option<&Keyframe>, joint: usize) -> f32 {
    let Some(after) = after else {
        return 0.0;
    };
    let p = |kf: &Keyframe| i32::from(kf.positions.get(joint).copied().unwrap_or(0));
    pchip_slope(
        mid.tick.wrapping_sub(before.tick),
        p(mid) - p(before),
        after.tick.wrapping_sub(mid.tick),
        p(after) - p(mid),
    )
}

/// Sets `seg`'s end slopes from its window and both scaled tangents of joints `0..joints`,
/// with `start_slopes` the pchip tangents at its start.
fn set_tangents(seg: &mut Segment, start_slopes: &[f32; MAX_JOINTS], joints: usize) {
    let Some(end) = seg.end else {
        seg.slope_end = [0.0; MAX_JOINTS];
        seg.tangent_start = [0; MAX_JOINTS];
        seg.tangent_end = [0; MAX_JOINTS];
        return;
    };
    let h = end.tick.wrapping_sub(seg.start.tick);
    for joint in 0..joints {
        let slope_end = slope_at(&seg.start, &end, seg.next.as_ref(), joint);
        let p = |kf: &Keyframe| i32::from(kf.positions.get(joint).copied().unwrap_or(0));
        let delta = p(&end) - p(&seg.start);
        let slope_start = start_slopes.get(joint).copied().unwrap_or(0.0);
        if let Some(slot) = seg.slope_end.get_mut(joint) {
            *slot = slope_end;
        }
        if let Some(slot) = seg.tangent_start.get_mut(joint) {
            *slot = scaled_tangent(slope_start, h, delta);
        }
        if let Some(slot) = seg.tangent_end.get_mut(joint) {
            *slot = scaled_tangent(slope_end, h, delta);
        }
    }
}

/// The plan's (unclamped) position of every joint at plan time `t` within `seg`.
fn interpolate(info: &PlanInfo, seg: &Segment, t: Tick) -> [i16; MAX_JOINTS] {
    let mut out = seg.start.positions;
    let Some(end) = seg.end else {
        return out;
    };
    let h = end.tick.wrapping_sub(seg.start.tick).max(1);
    let u = t.saturating_sub(seg.start.tick).min(h);
    let n = usize::from(info.joint_count).min(MAX_JOINTS);
    let joints = out
        .iter_mut()
        .zip(&end.positions)
        .zip(seg.tangent_start.iter().zip(&seg.tangent_end))
        .take(n);
    match info.interpolation {
        Interpolation::Linear => {
            let ratio = LinearRatio::new(u, h);
            for ((slot, &p1), _) in joints {
                let p0 = i32::from(*slot);
                let value = p0 + ratio.of(i32::from(p1) - p0);
                *slot = clamp_between(value, p0, i32::from(p1));
            }
        }
        Interpolation::MonotoneCubic => {
            let basis = HermiteBasis::at(u, h);
            for ((slot, &p1), (&m0, &m1)) in joints {
                let p0 = i32::from(*slot);
                let value = p0 + basis.offset(i32::from(p1) - p0, m0, m1);
                *slot = clamp_between(value, p0, i32::from(p1));
            }
        }
    }
    out
}

/// `value` clamped between the segment's end values `p0` and `p1` (both `i16`).
fn clamp_between(value: i32, p0: i32, p1: i32) -> i16 {
    let v = value.clamp(p0.min(p1), p0.max(p1));
    i16::try_from(v).unwrap_or(0)
}

/// `round(delta * u / h)` (halves up) for every joint of one tick: the quotient by `2 h` is
/// done in 32 bits (one hardware divide on the Cortex-M4) whenever `2 |delta| u + h` fits,
/// which holds for any segment shorter than 2^14 ticks, and in 64 bits otherwise.
#[derive(Clone, Copy)]
struct LinearRatio {
    u: i64,
    h: i64,
    /// `u` and `2 h` when `2 * 65535 * u + h` fits in an `i32`.
    narrow: Option<(i32, i32)>,
}

impl LinearRatio {
    fn new(u: Tick, h: Tick) -> Self {
        let (u, h) = (i64::from(u), i64::from(h.max(1)));
        let fits = 2 * 0xFFFF * u + h <= i64::from(i32::MAX) && 2 * h <= i64::from(i32::MAX);
        let narrow = fits.then(|| (u as i32, 2 * h as i32));
        Self { u, h, narrow }
    }

    /// `round(delta * u / h)` for `|delta| <= 65535`.
    fn of(self, delta: i32) -> i32 {
        match self.narrow {
            Some((u, two_h)) => (2 * delta * u + two_h / 2).div_euclid(two_h),
            None => {
                let q = (2 * i64::from(delta) * self.u + self.h).div_euclid(2 * self.h);
                i32::try_from(q).unwrap_or(0)
            }
        }
    }
}

/// The cubic Hermite basis at `u` ticks into a segment of `h`, in Q24: the same for every
/// joint of one tick, so it is computed once per tick.
#[derive(Clone, Copy)]
struct HermiteBasis {
    /// `3s^2 - 2s^3`, the weight of the end difference.
    h01: i32,
    /// `s^3 - 2s^2 + s`, the weight of the start tangent.
    h10: i32,
    /// `s^3 - s^2`, the weight of the end tangent.
    h11: i32,
}

impl HermiteBasis {
    fn at(u: Tick, h: Tick) -> Self {
        let h = h.max(1);
        let u = u.min(h);
        // s = u / h in Q24, at most 2^24; a 32-bit divide when u << 24 fits in 32 bits.
        let s = if u < (1 << (32 - S_SHIFT)) {
            (u << S_SHIFT) / h
        } else {
            u32::try_from((u64::from(u) << S_SHIFT) / u64::from(h)).unwrap_or(1 << S_SHIFT)
        };
        let s = u64::from(s);
        let s2 = (s * s) >> S_SHIFT;
        let s3 = (s2 * s) >> S_SHIFT;
        let q24 = |v: u64| i32::try_from(v).unwrap_or(0);
        let (s, s2, s3) = (q24(s), q24(s2), q24(s3));
        Self {
            h01: 3 * s2 - 2 * s3,
            h10: s3 - 2 * s2 + s,
            h11: s3 - s2,
        }
    }

    /// The offset from `p0` for end difference `delta` and tangents `m0`, `m1` (times `h`,
    /// Q8), rounded to nearest: `h01 delta + h10 m0 + h11 m1`, three 32 x 32 -> 64 bit
    /// products.
    fn offset(self, delta: i32, m0: i32, m1: i32) -> i32 {
        // Q24 * Q8 = Q32.
        let total = i64::from(self.h01) * i64::from(delta << M_SHIFT)
            + i64::from(self.h10) * i64::from(m0)
            + i64::from(self.h11) * i64::from(m1);
        let half = 1i64 << (S_SHIFT + M_SHIFT - 1);
        i32::try_from((total + half) >> (S_SHIFT + M_SHIFT)).unwrap_or(0)
    }
}

/// The pchip (Fritsch-Butland) tangent at the middle of three keyframes `h0` and `h1` ticks
/// apart whose positions differ by `d0` and `d1`, in servo units per tick: 0 where the slopes
/// on either side differ in sign or one is flat, else the weighted harmonic mean
/// `3 (h0 + h1) d0 d1 / ((2 h1 + h0) h0 d1 + (h1 + 2 h0) h1 d0)` of the slopes `d0 / h0` and
/// `d1 / h1`, whose magnitude is at most three times the smaller one.
///
/// In `f32`, with `+`, `*` and `/` only: IEEE 754 rounds each of them exactly the same way on
/// the host and on the Cortex-M4F's FPU (single precision in hardware), and Rust never fuses
/// them, so the controller and the host's simulation get the same bits. The exact rational in
/// `i128` it replaces cost about 700 instructions per tangent on the controller (software
/// 128-bit division), two per joint and segment.
fn pchip_slope(h0: Tick, d0: i32, h1: Tick, d1: i32) -> f32 {
    if h0 == 0 || h1 == 0 || d0 == 0 || d1 == 0 || (d0 > 0) != (d1 > 0) {
        return 0.0;
    }
    let (h0, h1) = (h0 as f32, h1 as f32);
    let (d0, d1) = (d0 as f32, d1 as f32);
    let num = 3.0 * (h0 + h1) * d0 * d1;
    let den = (2.0 * h1 + h0) * h0 * d1 + (h1 + 2.0 * h0) * h1 * d0;
    num / den
}

/// A tangent of `slope` units per tick at one end of a segment of `h` ticks and end
/// difference `delta`, times `h`, in Q8 units, rounded to nearest and bounded by
/// `3 |delta|` (the bound pchip's tangents meet, which keeps the cubic monotone and the
/// value within 26 bits).
fn scaled_tangent(slope: f32, h: Tick, delta: i32) -> i32 {
    let bound = (3 * delta.saturating_abs().min(0xFFFF)) << M_SHIFT;
    let x = slope * h as f32 * (1u32 << M_SHIFT) as f32;
    let rounded = if x >= 0.0 { x + 0.5 } else { x - 0.5 };
    // `as` saturates (and maps NaN to 0): the clamp then bounds it.
    (rounded as i32).clamp(-bound, bound)
}
