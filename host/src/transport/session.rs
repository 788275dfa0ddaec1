//! Requests and answers over a [`Transport`]: stop-and-wait with resends, as the protocol
//! prescribes (see `regrasp_protocol::messages` and `regrasp_protocol::upload`).
//!
//! Every request is framed (`COBS(postcard ++ CRC-32) ++ 00`) and preceded by a `00`, so a
//! controller holding a half-received frame from a cut link drops it instead of gluing it to
//! this one (the controller does the same for its answers). The answer is the first frame that
//! decodes and carries the request's id (or, for a hello, the controller's hello); anything
//! else (a late answer to an earlier attempt) is skipped.
//!
//! **Resending.** The *same* request (same id) goes again, and the controller answers a
//! repeated id from memory without carrying it out twice, when:
//! - the controller says it threw a frame of ours away ([`CtrlMsg::Nak`]), or a frame from it
//!   fails its checks (it may have been the answer): at once, without waiting out a timeout;
//! - nothing came back within the retransmission timeout, which starts at
//!   [`SessionConfig::timeout`] and, once answers have been timed, follows the measured round
//!   trip ([`RoundTrip`]: 2 x the smoothed round trip + 4 x its deviation, TCP's estimator
//!   with Karn's rule: only answers to requests sent once are timed), never above the
//!   configured timeout nor below [`MIN_RESEND_AFTER`]; each timeout in a row doubles the wait
//!   (up to the configured timeout), so a controller gone silent is not flooded.
//!
//! **Giving up** has two causes, told apart in the error:
//! - the controller sends nothing at all (not a byte) for `attempts x timeout`:
//!   [`SessionError::NoResponse`], which asks whether it is powered and on this port;
//! - frames keep being damaged and the exchange (a whole upload, or one request) takes longer
//!   than [`SessionConfig::budget`]: [`SessionError::LinkDamaged`], which says how many frames
//!   failed their checks each way and points at the cable. Silence after damage was seen is
//!   reported so too, with its counts.
//!
//! What the controller sends on its own ([`CtrlMsg::Status`], [`CtrlMsg::Monitor`]) while the
//! session waits for an answer is not thrown away: it is kept, in order, for
//! [`Session::next_unsolicited`] (`regrasp push --watch` reads the monitor's reports so).

use super::Transport;
use regrasp_protocol::frame::{encode_frame, FeedResult, FrameAccumulator, LinkCounters};
use regrasp_protocol::messages::{
    Ack, CtrlMsg, HandshakeError, Hello, HelloReply, HostMsg, PlanSummary, Refusal, Request, Status,
};
use regrasp_protocol::upload::{Progress, UploadError, Uploader};
use regrasp_protocol::MAX_FRAME_LEN;
use std::collections::VecDeque;
use std::io;
use std::time::{Duration, Instant};

/// Unsolicited messages kept while nobody reads them; beyond this the oldest are dropped
/// (and counted in [`LinkStats::unsolicited_dropped`]). A monitored run sends a few dozen.
pub const UNSOLICITED_CAPACITY: usize = 4096;

/// The shortest wait before a resend, however fast the round trip: a controller busy with a
/// tick or a bus read answers a little late now and then, and a resend it then answers from
/// memory costs line time for nothing.
pub const MIN_RESEND_AFTER: Duration = Duration::from_millis(20);

/// How long to wait, how often to try, how long an exchange may take.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SessionConfig {
    /// The longest wait for an answer before sending the request again (the wait follows
    /// the measured round trip below this; see the module documentation).
    pub timeout: Duration,
    /// The controller is given up on as silent when not a byte comes from it for this many
    /// timeouts (at least 1).
    pub attempts: u8,
    /// The longest one exchange may take while the link is alive but damaging frames: a
    /// whole upload (handshake to commit), or one other request.
    pub budget: Duration,
}

impl Default for SessionConfig {
    fn default() -> Self {
        Self {
            timeout: Duration::from_millis(500),
            attempts: 8,
            budget: Duration::from_secs(120),
        }
    }
}

impl SessionConfig {
    /// How long a controller may stay silent before it is given up on.
    pub fn silence_limit(&self) -> Duration {
        self.timeout.saturating_mul(u32::from(self.attempts.max(1)))
    }
}

/// The round trip's estimate, for the retransmission timeout (RFC 6298's smoothing: gains
/// 1/8 for the mean and 1/4 for the deviation).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RoundTrip {
    /// Smoothed round trip, seconds (`None` before the first sample).
    smoothed: Option<f64>,
    /// Smoothed mean deviation, seconds.
    deviation: f64,
    /// Samples taken.
    samples: u64,
}

impl RoundTrip {
    /// Takes the round trip of a request sent once and answered.
    pub fn sample(&mut self, rtt: Duration) {
        let r = rtt.as_secs_f64();
        match self.smoothed {
            None => {
                self.smoothed = Some(r);
                self.deviation = r / 2.0;
            }
            Some(s) => {
                self.deviation = 0.75 * self.deviation + 0.25 * (s - r).abs();
                self.smoothed = Some(0.875 * s + 0.125 * r);
            }
        }
        self.samples += 1;
    }

    /// The smoothed round trip (`None` before the first sample).
    pub fn smoothed(&self) -> Option<Duration> {
        self.smoothed.map(Duration::from_secs_f64)
    }

    /// How long to wait for an answer before resending: `max` until the first sample, then
    /// 2 x smoothed + 4 x deviation within [`MIN_RESEND_AFTER`]..=`max`.
    pub fn resend_after(&self, max: Duration) -> Duration {
        match self.smoothed {
            None => max,
            Some(s) => Duration::from_secs_f64(2.0 * s + 4.0 * self.deviation)
                .clamp(MIN_RESEND_AFTER.min(max), max),
        }
    }
}

/// What went over the link.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Requests sent, resends included.
    pub frames_sent: u64,
    /// Resends (requests sent again: after a timeout or a sign of damage).
    pub retries: u64,
    /// Of the resends, those after a timeout.
    pub timeouts: u64,
    /// Naks: the controller said a frame of ours failed its checks.
    pub naks: u64,
    /// Bytes sent.
    pub bytes_sent: u64,
    /// Bytes received.
    pub bytes_received: u64,
    /// Frames from the controller that were rejected or not the answer waited for (kept
    /// unsolicited messages are not counted here).
    pub skipped: u64,
    /// Unsolicited messages dropped because nobody read them (see [`UNSOLICITED_CAPACITY`]).
    pub unsolicited_dropped: u64,
    /// The host's counts of the controller's frames (accepted, and rejected by reason).
    pub frames: LinkCounters,
    /// The controller's counts of our frames, from its latest nak: rejected, accepted.
    pub controller_counts: Option<(u32, u32)>,
}

impl LinkStats {
    /// Whether any frame was seen damaged, either way.
    pub fn damage_seen(&self) -> bool {
        self.frames.rejected() > 0 || self.naks > 0
    }

    /// The damage in words: "31 of 48 frames from the controller failed their checks (CRC,
    /// framing), and the controller threw away 12 of 60 of ours".
    pub fn damage_summary(&self) -> String {
        let f = &self.frames;
        let down = f.rejected();
        let mut text = format!(
            "{down} of {} frames from the controller failed their checks (CRC {}, framing {})",
            u64::from(down) + u64::from(f.frames_ok),
            f.bad_crc,
            down - f.bad_crc.min(down)
        );
        match self.controller_counts {
            Some((rejected, accepted)) => text.push_str(&format!(
                ", and the controller threw away {rejected} of {} of ours",
                u64::from(rejected) + u64::from(accepted)
            )),
            None => text.push_str(", and the controller reported none of ours damaged"),
        }
        text
    }
}

/// Why a request did not get its answer.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The transport failed.
    #[error("serial I/O: {0}")]
    Io(#[from] io::Error),
    /// Not a byte came back for the whole silence limit, and no damage was ever seen.
    #[error("no answer from the controller to {what}: nothing at all came back for {silent_ms} ms ({attempts} attempts): is it powered, running the regrasp-mcu firmware, and on this port at this baud rate?")]
    NoResponse {
        /// The request.
        what: String,
        /// Attempts made.
        attempts: u64,
        /// How long the controller was silent.
        silent_ms: u128,
    },
    /// Frames were damaged and the exchange did not get through: the cable.
    #[error("{what} did not get through ({how}): the link is damaging frames: {damage}. Check the cable, its ground and its distance from the servo power (or lower the baud rate); a plan only half uploaded is never committed")]
    LinkDamaged {
        /// The request or the upload.
        what: String,
        /// "in 120 s, 2,345 resends" or "then the controller went silent for 4000 ms".
        how: String,
        /// [`LinkStats::damage_summary`].
        damage: String,
    },
    /// The controller speaks another protocol version or schema.
    #[error("{0}; flash the controller with firmware built from the same sources as this regrasp")]
    Handshake(HandshakeError),
    /// The controller refused the host's hello although the versions match.
    #[error("the controller refused the handshake")]
    HelloRefused,
    /// The controller refused a request.
    #[error("the controller refused {what}: {reason}")]
    Refused {
        /// The request.
        what: &'static str,
        /// Why.
        reason: Refusal,
    },
    /// The controller answered something that is not an answer to the request.
    #[error("unexpected answer to {what}: {reply}")]
    Unexpected {
        /// The request.
        what: &'static str,
        /// The answer, as debug text.
        reply: String,
    },
    /// The upload failed.
    #[error("upload: {0}")]
    Upload(UploadError),
}

/// A name for a request, for messages.
pub fn request_name(msg: &HostMsg) -> &'static str {
    match msg {
        HostMsg::Hello(_) => "hello",
        HostMsg::GetStatus => "status",
        HostMsg::BeginUpload(_) => "begin upload",
        HostMsg::Chunk(_) => "chunk",
        HostMsg::Commit { .. } => "commit",
        HostMsg::Arm => "arm",
        HostMsg::Start => "start",
        HostMsg::Pause => "pause",
        HostMsg::Resume => "resume",
        HostMsg::Stop => "stop",
        HostMsg::EStop => "e-stop",
        HostMsg::ServoRead { .. } => "servo read",
        HostMsg::ServoTorque { .. } => "servo torque",
        HostMsg::ServoMove { .. } => "servo move",
        HostMsg::ServoWriteId { .. } => "servo id change",
        HostMsg::ServoWriteRom { .. } => "servo ROM write",
        HostMsg::ServoReboot { .. } => "servo reboot",
    }
}

/// A session with the controller over `T`.
pub struct Session<T> {
    transport: T,
    config: SessionConfig,
    frames: FrameAccumulator,
    pending: Vec<u8>,
    next_id: u16,
    stats: LinkStats,
    unsolicited: VecDeque<CtrlMsg>,
    round_trip: RoundTrip,
    /// When the last byte came from the controller.
    last_heard: Option<Instant>,
}

/// Whether the controller sends `msg` on its own (not as an answer).
pub fn is_unsolicited(msg: &CtrlMsg) -> bool {
    matches!(msg, CtrlMsg::Status(_) | CtrlMsg::Monitor(_))
}

/// How one probe (a request sent once, see `link_test`) ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Probe {
    /// Answered intact after this round trip.
    Answered(Duration),
    /// The controller said our frame arrived damaged.
    Nak,
    /// A frame came back damaged (the answer, most likely).
    Damaged,
    /// Nothing came back in time.
    Silent,
}

/// What came from the controller.
enum Incoming {
    /// A message.
    Msg(CtrlMsg),
    /// A frame that failed its checks.
    Damaged,
}

/// One request-answer exchange as [`Session::exchange`] runs it: what to send, what an
/// answer does, what a loss does.
trait Exchange {
    type Output;
    /// The request to send now (`None`: the exchange has nothing left to send).
    fn request(&mut self) -> Option<Request>;
    /// Whether the request now in flight has been sent before.
    fn resent(&self) -> bool;
    /// Takes a message.
    fn on_message(&mut self, msg: CtrlMsg) -> Result<Step<Self::Output>, SessionError>;
    /// The request in flight was lost (`damaged`: a sign of damage, else a timeout).
    fn on_loss(&mut self, damaged: bool);
}

/// What a message did to an exchange.
enum Step<O> {
    /// The exchange is over.
    Done(O),
    /// The request was answered; the exchange goes on with the next.
    Next,
    /// Not an answer: kept (if unsolicited) or skipped.
    NotAnswer(CtrlMsg),
}

/// A single request, resent as it is until answered.
struct Call {
    request: Request,
    sent: u64,
}

impl Exchange for Call {
    type Output = CtrlMsg;
    fn request(&mut self) -> Option<Request> {
        self.sent += 1;
        Some(self.request.clone())
    }
    fn resent(&self) -> bool {
        self.sent > 1
    }
    fn on_message(&mut self, msg: CtrlMsg) -> Result<Step<CtrlMsg>, SessionError> {
        let answers = match &msg {
            CtrlMsg::Hello(_) => matches!(self.request.msg, HostMsg::Hello(_)),
            CtrlMsg::Ack { id, .. } | CtrlMsg::Refused { id, .. } => *id == self.request.id,
            CtrlMsg::Status(_) | CtrlMsg::Monitor(_) | CtrlMsg::Nak { .. } => false,
        };
        Ok(if answers {
            Step::Done(msg)
        } else {
            Step::NotAnswer(msg)
        })
    }
    fn on_loss(&mut self, _damaged: bool) {}
}

/// An upload, its requests from the protocol's [`Uploader`].
struct Upload<'u, 'p, 'f> {
    up: &'u mut Uploader<'p>,
    progress: &'f mut dyn FnMut(u32, u32),
}

impl Exchange for Upload<'_, '_, '_> {
    type Output = PlanSummary;
    fn request(&mut self) -> Option<Request> {
        self.up.request().cloned()
    }
    fn resent(&self) -> bool {
        self.up.resent()
    }
    fn on_message(&mut self, msg: CtrlMsg) -> Result<Step<PlanSummary>, SessionError> {
        match self.up.on_reply(&msg).map_err(SessionError::Upload)? {
            Progress::Ignored => Ok(Step::NotAnswer(msg)),
            Progress::Advanced { sent, total } => {
                (self.progress)(sent, total);
                Ok(Step::Next)
            }
            Progress::Done(summary) => {
                (self.progress)(summary.plan_len, summary.plan_len);
                Ok(Step::Done(summary))
            }
        }
    }
    fn on_loss(&mut self, damaged: bool) {
        if damaged {
            self.up.on_damaged();
        } else {
            self.up.on_timeout();
        }
    }
}

impl<T: Transport> Session<T> {
    /// A session over `transport`. Request ids start from a value taken from the clock, so
    /// that two runs in a row do not reuse each other's ids.
    pub fn new(transport: T, config: SessionConfig) -> Self {
        let seed = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(1, |d| d.subsec_nanos());
        Self {
            transport,
            config: SessionConfig {
                attempts: config.attempts.max(1),
                ..config
            },
            frames: FrameAccumulator::new(),
            pending: Vec::new(),
            next_id: (seed >> 8) as u16,
            stats: LinkStats::default(),
            unsolicited: VecDeque::new(),
            round_trip: RoundTrip::default(),
            last_heard: None,
        }
    }

    /// Keeps an unsolicited message for [`Session::next_unsolicited`], or counts a skipped
    /// frame for anything else.
    fn keep(&mut self, msg: CtrlMsg) {
        if !is_unsolicited(&msg) {
            self.stats.skipped += 1;
            return;
        }
        if self.unsolicited.len() >= UNSOLICITED_CAPACITY {
            self.unsolicited.pop_front();
            self.stats.unsolicited_dropped += 1;
        }
        self.unsolicited.push_back(msg);
    }

    /// The next message the controller sent on its own ([`CtrlMsg::Status`] or
    /// [`CtrlMsg::Monitor`]), oldest first: one kept while waiting for an answer, else the
    /// next to arrive within `timeout` (`None` if none does). Anything else that arrives
    /// (a late answer to an earlier request) is skipped.
    pub fn next_unsolicited(&mut self, timeout: Duration) -> Result<Option<CtrlMsg>, SessionError> {
        if let Some(msg) = self.unsolicited.pop_front() {
            return Ok(Some(msg));
        }
        let deadline = Instant::now() + timeout;
        while let Some(incoming) = self.receive(deadline)? {
            match incoming {
                Incoming::Msg(msg) if is_unsolicited(&msg) => return Ok(Some(msg)),
                Incoming::Msg(msg) => self.note_skipped(&msg),
                Incoming::Damaged => {}
            }
        }
        Ok(None)
    }

    /// Counts a message that is not what anyone waits for (a nak's counts are kept).
    fn note_skipped(&mut self, msg: &CtrlMsg) {
        if let CtrlMsg::Nak { rejected, accepted } = msg {
            self.stats.controller_counts = Some((*rejected, *accepted));
        }
        self.stats.skipped += 1;
    }

    /// The transport.
    pub fn transport(&self) -> &T {
        &self.transport
    }

    /// The transport, mutably (e.g. to change a fault injector's rates).
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    /// What went over the link so far.
    pub fn stats(&self) -> LinkStats {
        LinkStats {
            frames: self.frames.counters(),
            ..self.stats
        }
    }

    /// The measured round trip.
    pub fn round_trip(&self) -> RoundTrip {
        self.round_trip
    }

    /// The configuration.
    pub fn config(&self) -> SessionConfig {
        self.config
    }

    /// The id for the next request (consecutive requests differ).
    pub fn take_id(&mut self) -> u16 {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1);
        id
    }

    fn send(&mut self, request: &Request) -> Result<(), SessionError> {
        let mut wire = [0u8; MAX_FRAME_LEN + 1];
        let n = encode_frame(request, &mut wire[1..])
            .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e.to_string()))?;
        self.transport.send(&wire[..n + 1])?;
        self.stats.frames_sent += 1;
        self.stats.bytes_sent += (n + 1) as u64;
        Ok(())
    }

    /// The next message or damaged frame from the controller, or `None` at `deadline`.
    fn receive(&mut self, deadline: Instant) -> Result<Option<Incoming>, SessionError> {
        loop {
            while !self.pending.is_empty() {
                let (consumed, incoming) = match self.frames.feed::<CtrlMsg>(&self.pending) {
                    FeedResult::Consumed => (self.pending.len(), None),
                    FeedResult::Rejected { remaining, .. } => {
                        self.stats.skipped += 1;
                        (
                            self.pending.len() - remaining.len(),
                            Some(Incoming::Damaged),
                        )
                    }
                    FeedResult::Success { msg, remaining } => (
                        self.pending.len() - remaining.len(),
                        Some(Incoming::Msg(msg)),
                    ),
                };
                self.pending.drain(..consumed);
                if incoming.is_some() {
                    return Ok(incoming);
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            let mut buf = [0u8; 512];
            let n = self.transport.receive(&mut buf, deadline - now)?;
            if n > 0 {
                self.last_heard = Some(Instant::now());
            }
            self.stats.bytes_received += n as u64;
            self.pending.extend_from_slice(&buf[..n]);
        }
    }

    /// Runs `exchange` to its end (see the module documentation on resending and giving
    /// up); `what` names it in errors.
    fn exchange<E: Exchange>(
        &mut self,
        exchange: &mut E,
        what: &dyn Fn() -> String,
    ) -> Result<E::Output, SessionError> {
        let began = Instant::now();
        let mut attempts = 0u64;
        let mut timeouts_in_a_row = 0u32;
        loop {
            let Some(request) = exchange.request() else {
                return Err(SessionError::Unexpected {
                    what: "exchange",
                    reply: "nothing left to send before the answer".into(),
                });
            };
            let resent = exchange.resent();
            if resent {
                self.stats.retries += 1;
            }
            attempts += 1;
            self.send(&request)?;
            let sent_at = Instant::now();
            let wait = self
                .round_trip
                .resend_after(self.config.timeout)
                .saturating_mul(1 << timeouts_in_a_row.min(16))
                .min(self.config.timeout);
            let deadline = sent_at + wait;
            loop {
                match self.receive(deadline)? {
                    Some(Incoming::Msg(CtrlMsg::Nak { rejected, accepted })) => {
                        self.stats.naks += 1;
                        self.stats.controller_counts = Some((rejected, accepted));
                        timeouts_in_a_row = 0;
                        exchange.on_loss(true);
                        break;
                    }
                    Some(Incoming::Damaged) => {
                        timeouts_in_a_row = 0;
                        exchange.on_loss(true);
                        break;
                    }
                    Some(Incoming::Msg(msg)) => match exchange.on_message(msg)? {
                        Step::Done(out) => {
                            if !resent {
                                self.round_trip.sample(sent_at.elapsed());
                            }
                            return Ok(out);
                        }
                        Step::Next => {
                            if !resent {
                                self.round_trip.sample(sent_at.elapsed());
                            }
                            timeouts_in_a_row = 0;
                            break;
                        }
                        Step::NotAnswer(msg) => self.keep(msg),
                    },
                    None => {
                        self.stats.timeouts += 1;
                        timeouts_in_a_row += 1;
                        exchange.on_loss(false);
                        let quiet_since = self.last_heard.map_or(began, |t| t.max(began));
                        let silent = quiet_since.elapsed();
                        if silent >= self.config.silence_limit() {
                            return Err(self.silence_error(what(), attempts, silent));
                        }
                        break;
                    }
                }
            }
            if began.elapsed() > self.config.budget {
                let stats = self.stats();
                if !stats.damage_seen() {
                    // Talking, undamaged, yet never answering this request.
                    return Err(SessionError::Unexpected {
                        what: "the request",
                        reply: format!(
                            "{} got no answer in the {} s budget, though the controller kept sending undamaged frames",
                            what(),
                            self.config.budget.as_secs_f64()
                        ),
                    });
                }
                return Err(SessionError::LinkDamaged {
                    what: what(),
                    how: format!(
                        "not done in the {} s budget, after {} resends",
                        self.config.budget.as_secs_f64(),
                        stats.retries
                    ),
                    damage: stats.damage_summary(),
                });
            }
        }
    }

    /// The error for a controller silent for `silent`: the cable's if damage was seen.
    fn silence_error(&self, what: String, attempts: u64, silent: Duration) -> SessionError {
        let stats = self.stats();
        if stats.damage_seen() {
            SessionError::LinkDamaged {
                what,
                how: format!(
                    "then nothing at all came back for {} ms",
                    silent.as_millis()
                ),
                damage: stats.damage_summary(),
            }
        } else {
            SessionError::NoResponse {
                what,
                attempts,
                silent_ms: silent.as_millis(),
            }
        }
    }

    /// Sends `request` once and waits (the resend timeout) for a message `answers` accepts;
    /// says how that went. Other messages are kept or skipped as while waiting for an answer.
    pub fn probe(
        &mut self,
        request: &Request,
        answers: &dyn Fn(&CtrlMsg) -> bool,
    ) -> Result<Probe, SessionError> {
        self.send(request)?;
        let sent_at = Instant::now();
        let deadline = sent_at + self.round_trip.resend_after(self.config.timeout);
        loop {
            match self.receive(deadline)? {
                None => return Ok(Probe::Silent),
                Some(Incoming::Damaged) => return Ok(Probe::Damaged),
                Some(Incoming::Msg(CtrlMsg::Nak { rejected, accepted })) => {
                    self.stats.naks += 1;
                    self.stats.controller_counts = Some((rejected, accepted));
                    return Ok(Probe::Nak);
                }
                Some(Incoming::Msg(msg)) if answers(&msg) => {
                    let rtt = sent_at.elapsed();
                    self.round_trip.sample(rtt);
                    return Ok(Probe::Answered(rtt));
                }
                Some(Incoming::Msg(msg)) => self.keep(msg),
            }
        }
    }

    /// Sends `msg` until its answer comes (see the module documentation); returns the answer.
    pub fn call(&mut self, msg: HostMsg) -> Result<CtrlMsg, SessionError> {
        let what = request_name(&msg);
        let mut call = Call {
            request: Request {
                id: self.take_id(),
                msg,
            },
            sent: 0,
        };
        self.exchange(&mut call, &|| what.to_string())
    }

    /// Opens the session: checks the controller's protocol version and schema.
    pub fn hello(&mut self) -> Result<HelloReply, SessionError> {
        match self.call(HostMsg::Hello(Hello::OURS))? {
            CtrlMsg::Hello(reply) => {
                reply.hello.check().map_err(SessionError::Handshake)?;
                if !reply.accepted {
                    return Err(SessionError::HelloRefused);
                }
                Ok(reply)
            }
            other => Err(SessionError::Unexpected {
                what: "hello",
                reply: format!("{other:?}"),
            }),
        }
    }

    /// Sends a command and returns what the controller did.
    pub fn command(&mut self, msg: HostMsg) -> Result<Ack, SessionError> {
        let what = request_name(&msg);
        match self.call(msg)? {
            CtrlMsg::Ack { ack, .. } => Ok(ack),
            CtrlMsg::Refused { reason, .. } => Err(SessionError::Refused { what, reason }),
            other => Err(SessionError::Unexpected {
                what,
                reply: format!("{other:?}"),
            }),
        }
    }

    /// The controller's status.
    pub fn status(&mut self) -> Result<Status, SessionError> {
        match self.command(HostMsg::GetStatus)? {
            Ack::Status(status) => Ok(status),
            other => Err(SessionError::Unexpected {
                what: "status",
                reply: format!("{other:?}"),
            }),
        }
    }

    /// Uploads and commits `plan` (handshake included), reporting acknowledged plan bytes to
    /// `progress(sent, total)`, its chunks starting at `chunk_len` bytes (`None`: the most a
    /// frame holds) and sized to the link from there. The controller checks the whole plan's
    /// CRC before it commits.
    pub fn upload(
        &mut self,
        plan: &[u8],
        chunk_len: Option<u16>,
        progress: &mut dyn FnMut(u32, u32),
    ) -> Result<PlanSummary, SessionError> {
        let mut up = Uploader::new(plan, self.next_id).map_err(SessionError::Upload)?;
        if let Some(len) = chunk_len {
            up = up.with_chunk_len(len);
        }
        let result = {
            let mut upload = Upload {
                up: &mut up,
                progress,
            };
            self.exchange(&mut upload, &|| "the upload".to_string())
        };
        self.next_id = up.next_id();
        result.map_err(|e| match e {
            SessionError::NoResponse {
                attempts,
                silent_ms,
                ..
            } => SessionError::NoResponse {
                what: format!("{} of the upload", up.phase()),
                attempts,
                silent_ms,
            },
            SessionError::LinkDamaged { how, damage, .. } => SessionError::LinkDamaged {
                what: format!(
                    "the upload ({} of {} plan bytes acknowledged, at {})",
                    up.acknowledged(),
                    up.upload_header().plan_len,
                    up.phase()
                ),
                how,
                damage,
            },
            other => other,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::fault::{FaultRates, FaultyTransport};
    use crate::transport::memory::InMemoryController;

    /// A controller that is alive but whose every answer arrives damaged: a frame that is
    /// valid COBS but fails its CRC, after each request.
    #[derive(Default)]
    struct Garbled {
        owed: usize,
    }

    impl Transport for Garbled {
        fn send(&mut self, _bytes: &[u8]) -> io::Result<()> {
            self.owed += 1;
            Ok(())
        }
        fn receive(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
            const DAMAGED: [u8; 8] = [0, 6, 1, 2, 3, 4, 5, 0];
            if self.owed == 0 || buf.len() < DAMAGED.len() {
                std::thread::sleep(timeout);
                return Ok(0);
            }
            self.owed -= 1;
            buf[..DAMAGED.len()].copy_from_slice(&DAMAGED);
            Ok(DAMAGED.len())
        }
    }

    #[test]
    fn a_link_that_damages_every_answer_is_named_with_its_counts_not_taken_for_silence() {
        let config = SessionConfig {
            timeout: Duration::from_millis(5),
            attempts: 2,
            budget: Duration::from_millis(100),
        };
        let mut session = Session::new(Garbled::default(), config);
        let err = session.hello().unwrap_err();
        let text = err.to_string();
        assert!(matches!(err, SessionError::LinkDamaged { .. }), "{text}");
        assert!(text.contains("the link is damaging frames"), "{text}");
        assert!(
            text.contains("frames from the controller failed their checks"),
            "{text}"
        );
        assert!(!text.contains("is it powered"), "{text}");
        // Each damaged answer triggered a resend at once: many more than the silence rule's
        // two attempts went out within the budget.
        assert!(session.stats().retries > 10, "{:?}", session.stats());
    }

    #[test]
    fn a_controller_gone_silent_gets_fewer_resends_each_wait_doubling_then_no_response() {
        let config = SessionConfig {
            timeout: Duration::from_millis(160),
            attempts: 4,
            ..SessionConfig::default()
        };
        let link = FaultyTransport::new(InMemoryController::<4096>::new(), FaultRates::NONE, 1);
        let mut session = Session::new(link, config);
        session.hello().unwrap();
        // The round trip in memory is microseconds: the resend wait is down at its floor (or
        // near it, if this process was descheduled mid-hello), far below the timeout.
        assert!(session.round_trip().resend_after(config.timeout) < config.timeout / 2);
        session.transport_mut().set_rates(FaultRates {
            drop: 1.0,
            ..FaultRates::NONE
        });
        let before = session.stats().frames_sent;
        let began = Instant::now();
        let err = session.status().unwrap_err();
        let elapsed = began.elapsed();
        let sent = session.stats().frames_sent - before;
        assert!(matches!(err, SessionError::NoResponse { .. }), "{err}");
        assert!(err.to_string().contains("is it powered"), "{err}");
        // Silence for 4 x 160 ms. Waits of 20, 40, 80, 160, 160, ... ms: about 7 sends, where
        // a fixed 20 ms wait would have sent 32.
        assert!(elapsed >= config.silence_limit(), "{elapsed:?}");
        assert!(
            (1..=9).contains(&sent),
            "{sent} requests sent to a silent controller"
        );
    }
}
