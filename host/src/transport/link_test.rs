//! `regrasp push --link-test`: how the link treats frames of each size, measured before an
//! upload.
//!
//! A probe is a request the controller always refuses and never acts on: a chunk at plan byte
//! `u32::MAX` (beyond any upload, so refused as out of order, or for want of an upload), with
//! `len` bytes of a pattern that exercises COBS. Each probe is sent once and ends one of four
//! ways: answered (the refusal, with its id: the frame got there and its answer got back), a
//! nak (the controller got our frame damaged), a damaged answer (ours arrived, its answer did
//! not), or silence. From how often frames of each size get through, the byte error rate `e`
//! is fitted by maximum likelihood (a frame of `n` bytes both ways gets through with
//! probability `(1 - e)^n`), and the chunk length that moves plan bytes fastest at that rate
//! is what the upload starts with.

use std::time::{Duration, Instant};

use regrasp_protocol::messages::{Chunk, CtrlMsg, HostMsg, Refusal, Request, CHUNK_LEN};
use regrasp_protocol::plan::PlanRejected;
use regrasp_protocol::upload::{wire_len, MIN_CHUNK_LEN};

use super::session::{Probe, Session, SessionError};
use super::Transport;

/// The chunk lengths probed.
pub const PROBE_LENS: [u16; 6] = [8, 16, 32, 64, 128, CHUNK_LEN as u16];

/// Bytes on the wire of a refusal of a probe (the answer), for the fit.
const ANSWER_BYTES: usize = 12;

/// Line bytes a round trip costs beyond its frames (the two ends' turnaround), for choosing
/// the chunk length: a chunk of `L` bytes then costs `L + overhead + ANSWER_BYTES +
/// TURNAROUND_BYTES` of line time per attempt.
const TURNAROUND_BYTES: f64 = 16.0;

/// How frames of one length fared.
#[derive(Clone, Debug, PartialEq)]
pub struct SizeResult {
    /// Plan bytes the probe carried.
    pub chunk_len: u16,
    /// Its frame on the wire, delimiters included.
    pub frame_len: usize,
    /// Probes sent.
    pub probes: u32,
    /// Answered intact.
    pub answered: u32,
    /// Naks: the controller got our frame damaged.
    pub naks: u32,
    /// Answers that arrived damaged.
    pub damaged_answers: u32,
    /// No answer at all.
    pub silent: u32,
    /// Median round trip of the answered ones.
    pub median_round_trip: Option<Duration>,
}

impl SizeResult {
    /// The fraction answered intact.
    pub fn success_rate(&self) -> f64 {
        f64::from(self.answered) / f64::from(self.probes.max(1))
    }
}

/// What the link test found.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkTest {
    /// Per probed length.
    pub sizes: Vec<SizeResult>,
    /// The fitted fraction of bytes damaged (either way).
    pub byte_error_rate: f64,
    /// The chunk length the upload should start with.
    pub usable_chunk_len: u16,
    /// Wall time of the test.
    pub elapsed: Duration,
}

/// The probe of `len` plan bytes, as request `id`.
pub fn probe_request(id: u16, len: u16) -> Request {
    let data = (0..len).map(|i| (i % 251) as u8).collect::<Vec<u8>>();
    Request {
        id,
        msg: HostMsg::Chunk(Chunk {
            offset: u32::MAX,
            data: heapless_data(&data),
        }),
    }
}

fn heapless_data(bytes: &[u8]) -> regrasp_protocol::heapless::Vec<u8, CHUNK_LEN> {
    let take = bytes.len().min(CHUNK_LEN);
    regrasp_protocol::heapless::Vec::from_slice(bytes.get(..take).unwrap_or(&[]))
        .unwrap_or_default()
}

/// Whether `msg` is the controller's refusal of probe `id`.
fn refuses_probe(msg: &CtrlMsg, id: u16) -> bool {
    matches!(
        msg,
        CtrlMsg::Refused {
            id: rid,
            reason: Refusal::Plan(PlanRejected::OutOfOrderChunk { .. } | PlanRejected::NoUpload)
                | Refusal::NoHandshake
        } if *rid == id
    )
}

/// Runs the test over `session` (handshake first), `probes` probes of each length in
/// [`PROBE_LENS`].
pub fn link_test<T: Transport>(
    session: &mut Session<T>,
    probes: u32,
) -> Result<LinkTest, SessionError> {
    let began = Instant::now();
    session.hello()?;
    let mut sizes = Vec::new();
    for len in PROBE_LENS {
        let mut result = SizeResult {
            chunk_len: len,
            frame_len: frame_len(len),
            probes,
            answered: 0,
            naks: 0,
            damaged_answers: 0,
            silent: 0,
            median_round_trip: None,
        };
        let mut trips = Vec::new();
        for _ in 0..probes {
            let id = session.take_id();
            match session.probe(&probe_request(id, len), &|m| refuses_probe(m, id))? {
                Probe::Answered(rtt) => {
                    result.answered += 1;
                    trips.push(rtt);
                }
                Probe::Nak => result.naks += 1,
                Probe::Damaged => result.damaged_answers += 1,
                Probe::Silent => result.silent += 1,
            }
        }
        trips.sort();
        result.median_round_trip = trips.get(trips.len() / 2).copied();
        sizes.push(result);
    }
    let byte_error_rate = fit_byte_error_rate(&sizes);
    Ok(LinkTest {
        usable_chunk_len: best_chunk_len(byte_error_rate),
        byte_error_rate,
        sizes,
        elapsed: began.elapsed(),
    })
}

/// The wire length of a probe of `len` bytes, its separator included.
fn frame_len(len: u16) -> usize {
    wire_len(&probe_request(0xFFFF, len)) as usize
}

/// The byte error rate that makes the observed successes most likely: frames of `n` bytes
/// (probe and answer) get through with probability `(1 - e)^n`, independently; a golden-
/// section search of the log-likelihood over `e` in [0, 0.5] (it is concave in `e`).
pub fn fit_byte_error_rate(sizes: &[SizeResult]) -> f64 {
    let log_likelihood = |e: f64| -> f64 {
        sizes
            .iter()
            .map(|s| {
                let n = (s.frame_len + ANSWER_BYTES) as f64;
                let p = (1.0 - e).powf(n).clamp(1e-12, 1.0 - 1e-12);
                f64::from(s.answered) * p.ln() + f64::from(s.probes - s.answered) * (1.0 - p).ln()
            })
            .sum()
    };
    let (mut lo, mut hi) = (0.0f64, 0.5f64);
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..80 {
        let a = hi - ratio * (hi - lo);
        let b = lo + ratio * (hi - lo);
        if log_likelihood(a) < log_likelihood(b) {
            lo = a;
        } else {
            hi = b;
        }
    }
    (lo + hi) / 2.0
}

/// The chunk length moving plan bytes fastest at byte error rate `e`: `L` plan bytes per
/// attempt, an attempt costing its frame, the answer and the turnaround in line time, and
/// succeeding with probability `(1 - e)^(frame + answer)`.
pub fn best_chunk_len(e: f64) -> u16 {
    (MIN_CHUNK_LEN..=CHUNK_LEN as u16)
        .map(|len| {
            let frame = frame_len(len) as f64 + ANSWER_BYTES as f64;
            let rate = f64::from(len) * (1.0 - e).powf(frame) / (frame + TURNAROUND_BYTES);
            (len, rate)
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(CHUNK_LEN as u16, |(len, _)| len)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::fault::{FaultRates, FaultyTransport};
    use crate::transport::memory::InMemoryController;
    use crate::transport::session::SessionConfig;

    #[test]
    fn a_clean_link_answers_every_probe_and_keeps_full_chunks() {
        let mut session = Session::new(InMemoryController::<4096>::new(), SessionConfig::default());
        let t = link_test(&mut session, 10).unwrap();
        assert!(t.sizes.iter().all(|s| s.answered == 10), "{t:?}");
        assert!(t.byte_error_rate < 1e-6, "{t:?}");
        assert_eq!(t.usable_chunk_len, CHUNK_LEN as u16);
    }

    #[test]
    fn the_fit_recovers_the_injected_byte_error_rate_within_its_sampling_error() {
        // Each fault type at 1 %: 3 % of bytes damaged, each way.
        let link =
            FaultyTransport::new(InMemoryController::<4096>::new(), FaultRates::each(0.01), 9);
        let config = SessionConfig {
            timeout: Duration::from_millis(5),
            ..SessionConfig::default()
        };
        let mut session = Session::new(link, config);
        let t = link_test(&mut session, 60).unwrap();
        // The damage a frame suffers is per byte, but a dropped zero merges two frames and a
        // duplicated one only adds an empty frame: the fit sees roughly the injected 3 %.
        assert!(
            (0.015..0.05).contains(&t.byte_error_rate),
            "fitted {} from {:?}",
            t.byte_error_rate,
            t.sizes
        );
        // The usable length is where L (1 - e)^(L + 24) / (L + 40) peaks: ~30 bytes at 3 %.
        assert!((16..=64).contains(&t.usable_chunk_len), "{t:?}");
        assert!(
            t.sizes[0].success_rate() > t.sizes[5].success_rate(),
            "{t:?}"
        );
    }

    #[test]
    fn the_best_chunk_length_shrinks_as_the_error_rate_grows() {
        assert_eq!(best_chunk_len(0.0), CHUNK_LEN as u16);
        let at = |e| best_chunk_len(e);
        assert!(at(0.005) > at(0.015) && at(0.015) > at(0.03) && at(0.03) > at(0.09));
        assert!(at(0.09) >= MIN_CHUNK_LEN);
    }
}
