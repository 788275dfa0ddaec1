//! The host's side of an upload, without I/O: which request to send, what to make of each
//! answer, how long a chunk the link bears. `regrasp push` drives it over a serial port; the
//! tests drive it against a [`crate::controller::Controller`] in memory through a lossy link.
//!
//! ```text
//! loop {
//!     let Some(request) = uploader.request() else { break };    // None once done
//!     send(encode_frame(request));
//!     match receive_until(timeout) {
//!         Some(Nak) | Some(damaged frame) => uploader.on_damaged(), // resend now, shorter
//!         Some(msg) => uploader.on_reply(&msg)?,                 // progress, or a refusal
//!         None => uploader.on_timeout(),                         // resend, shorter
//!     }
//! }
//! ```
//!
//! Sequence: hello (version and schema checked, and the plan checked against the controller's
//! capacity before a byte of it is sent), begin, chunks, commit. Stop-and-wait: one request in
//! flight; a resend of the same request keeps its id, which the controller answers from
//! memory if it had carried it out already. Answers with another id (late answers to an
//! earlier attempt) are ignored.
//!
//! **Chunks sized to the link.** A frame is lost when any of its bytes is damaged, so on a
//! link that damages a fraction `e` of bytes a frame of `n` bytes gets through with
//! probability `(1 - e)^n`: at `e` = 1.5 %, a 200-byte chunk 3 times in 100, a 30-byte one
//! 60 times. Each chunk starts where the controller's last acknowledgement says its bytes end
//! (`received`), so its length is free: [`ChunkLen`] halves it on every lost or damaged
//! attempt (down to [`MIN_CHUNK_LEN`]) and doubles it after [`GROW_AFTER`] clean ones in a
//! row (up to [`CHUNK_LEN`]). A clean link keeps 200-byte chunks; a damaged one settles
//! where frames get through.
//!
//! **Giving up** is the caller's: the uploader never stops trying. The host gives up on a
//! controller that sends nothing at all for a while, and bounds the whole upload by a time
//! budget (see `regrasp_host::transport::session`), saying which of the two it was.
//!
//! **Resuming.** A begin with the header of the upload the controller has in progress keeps
//! its bytes ([`Ack::UploadOpen`]'s `received`): a new upload of the same plan after a cut
//! link sends only the rest.

use crate::frame::{crc32, encode_frame, MAX_FRAME_LEN};
use crate::messages::{
    Ack, Chunk, CtrlMsg, HandshakeError, Hello, HelloReply, HostMsg, PlanSummary, Refusal, Request,
    UploadHeader, CHUNK_LEN,
};
use crate::plan::{PlanRejected, PlanView};

/// The shortest chunk the uploader cuts down to: below it the frame's own 12 or so bytes
/// (id, offset, CRC, COBS, delimiters) are most of what is sent.
pub const MIN_CHUNK_LEN: u16 = 8;

/// Clean chunks in a row after which the chunk length doubles.
pub const GROW_AFTER: u8 = 4;

/// The chunk length for the next chunk, adapted to the link (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ChunkLen {
    len: u16,
    clean_in_a_row: u8,
}

impl Default for ChunkLen {
    fn default() -> Self {
        Self::starting_at(CHUNK_LEN as u16)
    }
}

impl ChunkLen {
    /// Starts at `len` bytes, brought within [`MIN_CHUNK_LEN`]..=[`CHUNK_LEN`].
    pub fn starting_at(len: u16) -> Self {
        Self {
            len: len.clamp(MIN_CHUNK_LEN, CHUNK_LEN as u16),
            clean_in_a_row: 0,
        }
    }

    /// The length now.
    pub fn get(&self) -> u16 {
        self.len
    }

    /// A chunk got through on its first attempt.
    pub fn on_clean(&mut self) {
        self.clean_in_a_row = self.clean_in_a_row.saturating_add(1);
        if self.clean_in_a_row >= GROW_AFTER {
            self.len = self.len.saturating_mul(2).min(CHUNK_LEN as u16);
            self.clean_in_a_row = 0;
        }
    }

    /// An attempt was lost or damaged.
    pub fn on_loss(&mut self) {
        self.len = (self.len / 2).max(MIN_CHUNK_LEN);
        self.clean_in_a_row = 0;
    }
}

/// Where an upload is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Phase {
    /// Sending the hello.
    Handshake,
    /// Sending the upload header.
    Begin,
    /// Sending the chunk starting at this plan byte.
    Chunk(u32),
    /// Asking the controller to commit.
    Commit,
    /// The plan is committed.
    Done,
}

impl core::fmt::Display for Phase {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Handshake => f.write_str("the handshake"),
            Self::Begin => f.write_str("the upload's begin"),
            Self::Chunk(at) => write!(f, "the chunk at plan byte {at}"),
            Self::Commit => f.write_str("the commit"),
            Self::Done => f.write_str("the end of the upload"),
        }
    }
}

/// Why an upload failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum UploadError {
    /// The plan given to the uploader is not a valid plan.
    InvalidPlan(PlanRejected),
    /// The controller speaks another protocol version or schema.
    Handshake(HandshakeError),
    /// The controller's store is smaller than the plan.
    DoesNotFit {
        /// The plan's length.
        len: u32,
        /// The controller's capacity.
        capacity: u32,
    },
    /// The plan has more joints than the controller drives.
    TooManyJoints {
        /// The plan's joints.
        joints: u8,
        /// The controller's maximum.
        max: u8,
    },
    /// The controller refused a request.
    Refused {
        /// Where.
        phase: Phase,
        /// Why.
        reason: Refusal,
    },
    /// The controller acknowledged holding more bytes than the plan has.
    BadProgress {
        /// What it reported.
        received: u32,
        /// The plan's length.
        len: u32,
    },
    /// The controller committed a different plan than the one sent.
    WrongCommit {
        /// What it reported.
        summary: PlanSummary,
    },
}

impl core::fmt::Display for UploadError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::InvalidPlan(why) => write!(f, "invalid plan: {why}"),
            Self::Handshake(why) => write!(f, "{why}"),
            Self::DoesNotFit { len, capacity } => write!(
                f,
                "the plan ({len} bytes) does not fit the controller's plan store ({capacity} bytes)"
            ),
            Self::TooManyJoints { joints, max } => write!(
                f,
                "the plan drives {joints} joints, the controller at most {max}"
            ),
            Self::Refused { phase, reason } => {
                write!(f, "the controller refused {phase}: {reason}")
            }
            Self::BadProgress { received, len } => write!(
                f,
                "the controller reports holding {received} bytes of a {len}-byte plan"
            ),
            Self::WrongCommit { summary } => write!(
                f,
                "the controller committed plan {} ({} bytes), not the one sent",
                summary.plan_id, summary.plan_len
            ),
        }
    }
}

#[cfg(feature = "use-std")]
impl std::error::Error for UploadError {}

/// What an answer did to the upload.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Progress {
    /// Not an answer to the request in flight (a late or unsolicited message); still waiting.
    Ignored,
    /// The next request is ready; `sent` of `total` plan bytes are acknowledged.
    Advanced {
        /// Plan bytes acknowledged.
        sent: u32,
        /// Plan bytes in all.
        total: u32,
    },
    /// The plan is committed.
    Done(PlanSummary),
}

/// Resends of the upload's requests, by cause.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Resends {
    /// After a timeout (nothing came back in time).
    pub timeouts: u32,
    /// After a sign of damage (a [`CtrlMsg::Nak`], or a frame that failed its checks).
    pub damaged: u32,
}

/// The host's upload state machine (see the module documentation).
#[derive(Clone, Debug)]
pub struct Uploader<'a> {
    plan: &'a [u8],
    upload: UploadHeader,
    joints: u8,
    phase: Phase,
    next_id: u16,
    in_flight: Option<Request>,
    /// Whether the request in flight has been sent more than once.
    resent: bool,
    chunk_len: ChunkLen,
    resends: Resends,
    controller: Option<HelloReply>,
}

impl<'a> Uploader<'a> {
    /// An upload of `plan` (checked here, so a bad file fails before the port is touched);
    /// request ids start at `first_id`.
    pub fn new(plan: &'a [u8], first_id: u16) -> Result<Self, UploadError> {
        let view = PlanView::parse(plan).map_err(UploadError::InvalidPlan)?;
        Ok(Self {
            plan,
            upload: UploadHeader {
                plan_id: view.header().plan_id,
                plan_len: view.header().plan_len,
                plan_crc: crc32(plan),
            },
            joints: view.header().joint_count,
            phase: Phase::Handshake,
            next_id: first_id,
            in_flight: None,
            resent: false,
            chunk_len: ChunkLen::default(),
            resends: Resends::default(),
            controller: None,
        })
    }

    /// Starts with chunks of `len` bytes (e.g. what a link test found usable) instead of
    /// [`CHUNK_LEN`].
    pub fn with_chunk_len(mut self, len: u16) -> Self {
        self.chunk_len = ChunkLen::starting_at(len);
        self
    }

    /// Where the upload is.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The controller's hello, once answered.
    pub fn controller(&self) -> Option<&HelloReply> {
        self.controller.as_ref()
    }

    /// What the upload announces (id, length, CRC).
    pub fn upload_header(&self) -> &UploadHeader {
        &self.upload
    }

    /// The length of the next new chunk.
    pub fn chunk_len(&self) -> u16 {
        self.chunk_len.get()
    }

    /// Resends so far, by cause.
    pub fn resends(&self) -> Resends {
        self.resends
    }

    /// Whether the request in flight has been sent more than once (its answer's delay then
    /// says nothing about the link's round trip: which attempt does it answer?).
    pub fn resent(&self) -> bool {
        self.resent
    }

    /// The id the next request after the upload may use.
    pub fn next_id(&self) -> u16 {
        self.next_id
    }

    /// The request to send now: the same one until it is answered or found lost (after
    /// [`Uploader::on_timeout`] or [`Uploader::on_damaged`] a chunk may come back shorter,
    /// under a new id). `None` once the plan is committed.
    pub fn request(&mut self) -> Option<&Request> {
        if self.in_flight.is_none() {
            let msg = match self.phase {
                Phase::Handshake => HostMsg::Hello(Hello::OURS),
                Phase::Begin => HostMsg::BeginUpload(self.upload),
                Phase::Chunk(offset) => {
                    let start = offset as usize;
                    let end = (start + usize::from(self.chunk_len.get())).min(self.plan.len());
                    let bytes = self.plan.get(start..end).unwrap_or(&[]);
                    let data = heapless::Vec::from_slice(bytes).unwrap_or_default();
                    HostMsg::Chunk(Chunk { offset, data })
                }
                Phase::Commit => HostMsg::Commit {
                    plan_id: self.upload.plan_id,
                },
                Phase::Done => return None,
            };
            let id = self.next_id;
            self.next_id = self.next_id.wrapping_add(1);
            self.in_flight = Some(Request { id, msg });
        }
        self.in_flight.as_ref()
    }

    /// Bytes of the plan the controller acknowledged holding so far.
    pub fn acknowledged(&self) -> u32 {
        match self.phase {
            Phase::Handshake | Phase::Begin => 0,
            Phase::Chunk(offset) => offset,
            Phase::Commit | Phase::Done => self.upload.plan_len,
        }
    }

    fn advance(&mut self, phase: Phase) -> Progress {
        self.phase = phase;
        self.in_flight = None;
        self.resent = false;
        Progress::Advanced {
            sent: self.acknowledged(),
            total: self.upload.plan_len,
        }
    }

    /// The phase after the controller acknowledged holding `received` bytes.
    fn after_received(&self, received: u32) -> Result<Phase, UploadError> {
        let len = self.upload.plan_len;
        match received {
            r if r > len => Err(UploadError::BadProgress { received, len }),
            r if r == len => Ok(Phase::Commit),
            r => Ok(Phase::Chunk(r)),
        }
    }

    /// Takes a message from the controller.
    pub fn on_reply(&mut self, msg: &CtrlMsg) -> Result<Progress, UploadError> {
        let Some(request) = &self.in_flight else {
            return Ok(Progress::Ignored);
        };
        let id = request.id;
        match (self.phase, msg) {
            (Phase::Handshake, CtrlMsg::Hello(reply)) => {
                reply.hello.check().map_err(UploadError::Handshake)?;
                self.controller = Some(*reply);
                if !reply.accepted {
                    // Same version and schema but refused: a controller bug; report it as
                    // the handshake failing from its side.
                    return Err(UploadError::Refused {
                        phase: Phase::Handshake,
                        reason: Refusal::NoHandshake,
                    });
                }
                if self.upload.plan_len > reply.plan_capacity {
                    return Err(UploadError::DoesNotFit {
                        len: self.upload.plan_len,
                        capacity: reply.plan_capacity,
                    });
                }
                if self.joints > reply.max_joints {
                    return Err(UploadError::TooManyJoints {
                        joints: self.joints,
                        max: reply.max_joints,
                    });
                }
                Ok(self.advance(Phase::Begin))
            }
            // The controller holds fewer bytes than acknowledged before (it cannot, but if
            // it did, the upload would go on from where it really is).
            (
                Phase::Chunk(_),
                CtrlMsg::Refused {
                    id: rid,
                    reason: Refusal::Plan(PlanRejected::OutOfOrderChunk { expected, .. }),
                },
            ) if *rid == id => {
                let next = self.after_received(*expected)?;
                Ok(self.advance(next))
            }
            (phase, CtrlMsg::Refused { id: rid, reason }) if *rid == id => {
                Err(UploadError::Refused {
                    phase,
                    reason: *reason,
                })
            }
            (
                Phase::Begin,
                CtrlMsg::Ack {
                    id: rid,
                    ack: Ack::UploadOpen { received },
                },
            ) if *rid == id => {
                let next = self.after_received(*received)?;
                Ok(self.advance(next))
            }
            (
                Phase::Chunk(_),
                CtrlMsg::Ack {
                    id: rid,
                    ack: Ack::ChunkStored { received, .. },
                },
            ) if *rid == id => {
                let next = self.after_received(*received)?;
                if !self.resent {
                    self.chunk_len.on_clean();
                }
                Ok(self.advance(next))
            }
            (
                Phase::Commit,
                CtrlMsg::Ack {
                    id: rid,
                    ack: Ack::Committed(summary),
                },
            ) if *rid == id => {
                if summary.plan_id != self.upload.plan_id
                    || summary.plan_len != self.upload.plan_len
                {
                    return Err(UploadError::WrongCommit { summary: *summary });
                }
                self.advance(Phase::Done);
                Ok(Progress::Done(*summary))
            }
            _ => Ok(Progress::Ignored),
        }
    }

    /// No answer came in time: the request is to be sent again (a chunk shorter, as a new
    /// request, when it can be).
    pub fn on_timeout(&mut self) {
        if self.phase != Phase::Done {
            self.resends.timeouts = self.resends.timeouts.saturating_add(1);
            self.on_loss();
        }
    }

    /// The controller said it threw a frame of ours away ([`CtrlMsg::Nak`]), or a frame from
    /// it failed its checks (perhaps the answer): the request is to be sent again now, as for
    /// a timeout.
    pub fn on_damaged(&mut self) {
        if self.phase != Phase::Done {
            self.resends.damaged = self.resends.damaged.saturating_add(1);
            self.on_loss();
        }
    }

    fn on_loss(&mut self) {
        self.resent = true;
        if let Phase::Chunk(_) = self.phase {
            self.chunk_len.on_loss();
            let too_long = self.in_flight.as_ref().is_some_and(|r| {
                matches!(&r.msg, HostMsg::Chunk(c) if c.data.len() > usize::from(self.chunk_len.get()))
            });
            if too_long {
                self.in_flight = None; // rebuilt shorter, under a new id
            }
        }
    }
}

/// Bytes on the wire for a clean upload (no retries), both directions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WireCost {
    /// Request/answer exchanges (hello, begin, chunks, commit).
    pub exchanges: u32,
    /// Frame bytes host to controller.
    pub host_bytes: u32,
    /// Frame bytes controller to host.
    pub controller_bytes: u32,
}

impl WireCost {
    /// Microseconds to move these bytes at `baud` (8N1: 10 bits a byte), plus
    /// `turnaround_us` per exchange for the two ends to react.
    pub fn micros(&self, baud: u32, turnaround_us: u32) -> u64 {
        let bits = 10 * (u64::from(self.host_bytes) + u64::from(self.controller_bytes));
        bits * 1_000_000 / u64::from(baud.max(1))
            + u64::from(self.exchanges) * u64::from(turnaround_us)
    }
}

/// Frames a clean upload of `plan` would send and receive, counted by encoding every one of
/// them (requests by the [`Uploader`], answers as a controller with room for the plan sends
/// them).
pub fn wire_cost(plan: &[u8]) -> Result<WireCost, UploadError> {
    let mut up = Uploader::new(plan, 1)?;
    let mut cost = WireCost {
        exchanges: 0,
        host_bytes: 0,
        controller_bytes: 0,
    };
    let view = PlanView::parse(plan).map_err(UploadError::InvalidPlan)?;
    let summary = crate::store::summary(view.header(), Some(view));
    while let Some(request) = up.request() {
        let request = request.clone();
        cost.exchanges += 1;
        cost.host_bytes += wire_len(&request);
        let reply = match &request.msg {
            HostMsg::Hello(_) => CtrlMsg::Hello(HelloReply {
                hello: Hello::OURS,
                accepted: true,
                plan_capacity: u32::MAX,
                max_joints: u8::MAX,
            }),
            HostMsg::Chunk(c) => CtrlMsg::Ack {
                id: request.id,
                ack: Ack::ChunkStored {
                    received: c.offset + c.data.len() as u32,
                    duplicate: false,
                },
            },
            HostMsg::BeginUpload(_) => CtrlMsg::Ack {
                id: request.id,
                ack: Ack::UploadOpen { received: 0 },
            },
            HostMsg::Commit { .. } => CtrlMsg::Ack {
                id: request.id,
                ack: Ack::Committed(summary),
            },
            _ => CtrlMsg::Ack {
                id: request.id,
                ack: Ack::Done,
            },
        };
        cost.controller_bytes += wire_len(&reply);
        if let Progress::Done(_) = up.on_reply(&reply)? {
            break;
        }
    }
    Ok(cost)
}

/// A message's bytes on the wire: its frame and the separator sent before it (0 for a
/// message too long to frame).
pub fn wire_len<T: serde::Serialize>(msg: &T) -> u32 {
    encode_frame(msg, &mut [0u8; MAX_FRAME_LEN]).map_or(0, |n| n as u32 + 1)
}
