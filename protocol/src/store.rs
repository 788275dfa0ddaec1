//! The controller's plan store: a fixed-capacity buffer that an upload fills chunk by chunk
//! and that holds a plan only once the whole of it checked out.
//!
//! `N`, the capacity in bytes, is chosen by the firmware from its RAM budget (a 20-joint,
//! 10 s, 100 Hz plan is about 21 KiB). The store is all-or-nothing: [`PlanStore::plan`]
//! returns a plan only after [`PlanStore::commit`] verified the upload's length and CRC and
//! [`PlanView::parse`] checked every keyframe; any failure empties the store, so a
//! half-uploaded or corrupted plan can never be played.

use crate::frame::crc32;
use crate::messages::{Chunk, PlanSummary, UploadHeader};
use crate::plan::{PlanHeader, PlanRejected, PlanView};

/// What the store holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum StoreState {
    /// Nothing.
    Empty,
    /// An upload in progress.
    Receiving {
        /// The upload.
        upload: UploadHeader,
        /// Plan bytes received so far: the offset of the next chunk.
        received: u32,
    },
    /// A checked plan.
    Committed,
}

/// A chunk the store took.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ChunkOutcome {
    /// Stored.
    Stored,
    /// Already stored before (a retry); ignored.
    Duplicate,
}

/// The plan store (see the module documentation).
#[derive(Clone, Debug)]
pub struct PlanStore<const N: usize> {
    bytes: heapless::Vec<u8, N>,
    state: StoreState,
    /// The committed plan's header and where its sections start (so that [`PlanStore::plan`]
    /// need not check the bytes again on every tick).
    checked: Option<(PlanHeader, usize)>,
}

impl<const N: usize> Default for PlanStore<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> PlanStore<N> {
    /// An empty store.
    pub const fn new() -> Self {
        Self {
            bytes: heapless::Vec::new(),
            state: StoreState::Empty,
            checked: None,
        }
    }

    /// The capacity in bytes.
    pub const fn capacity(&self) -> usize {
        N
    }

    /// What the store holds.
    pub fn state(&self) -> StoreState {
        self.state
    }

    /// Empties the store.
    pub fn clear(&mut self) {
        self.bytes.clear();
        self.state = StoreState::Empty;
        self.checked = None;
    }

    /// Starts an upload, discarding whatever the store held, and returns the bytes held of it
    /// (0). The header of the upload in progress resumes it instead: nothing is discarded and
    /// the bytes already received are returned, so a host cut off half-way sends only the
    /// rest (the commit's CRC still covers every byte).
    pub fn begin(&mut self, upload: &UploadHeader) -> Result<u32, PlanRejected> {
        if let StoreState::Receiving {
            upload: open,
            received,
        } = self.state
        {
            if open == *upload {
                return Ok(received);
            }
        }
        self.clear();
        let capacity = u32::try_from(N).unwrap_or(u32::MAX);
        if upload.plan_len > capacity {
            return Err(PlanRejected::DoesNotFit {
                len: upload.plan_len,
                capacity,
            });
        }
        self.state = StoreState::Receiving {
            upload: *upload,
            received: 0,
        };
        Ok(0)
    }

    /// Takes the bytes of `chunk` the store does not hold yet: a chunk starting at the bytes
    /// received is stored; one that starts earlier (a retry, perhaps cut shorter or longer by
    /// the host since) adds only its bytes beyond them, and is a duplicate if it has none; one
    /// that starts beyond them is refused (the upload stays open: the host resends from the
    /// offset in [`StoreState::Receiving`]). Bytes beyond the declared length break the
    /// upload; an empty chunk changes nothing (a duplicate).
    pub fn chunk(&mut self, chunk: &Chunk) -> Result<ChunkOutcome, PlanRejected> {
        let StoreState::Receiving { upload, received } = self.state else {
            return Err(PlanRejected::NoUpload);
        };
        if chunk.offset > received {
            return Err(PlanRejected::OutOfOrderChunk {
                expected: received,
                found: chunk.offset,
            });
        }
        let end = u64::from(chunk.offset) + chunk.data.len() as u64;
        if end > u64::from(upload.plan_len) {
            self.clear();
            return Err(PlanRejected::ChunkOverflow {
                declared: upload.plan_len,
            });
        }
        let skip = (received - chunk.offset) as usize;
        let Some(new) = chunk.data.get(skip..).filter(|new| !new.is_empty()) else {
            return Ok(ChunkOutcome::Duplicate);
        };
        if self.bytes.extend_from_slice(new).is_err() {
            // `begin` checked the length against N; unreachable, but never panic.
            self.clear();
            return Err(PlanRejected::DoesNotFit {
                len: upload.plan_len,
                capacity: u32::try_from(N).unwrap_or(u32::MAX),
            });
        }
        self.state = StoreState::Receiving {
            upload,
            received: end as u32,
        };
        Ok(ChunkOutcome::Stored)
    }

    /// Makes the uploaded bytes the plan if they are complete, match the upload's CRC and id,
    /// and are a valid plan; otherwise empties the store.
    pub fn commit(&mut self, plan_id: u32) -> Result<PlanSummary, PlanRejected> {
        let result = self.check(plan_id);
        match result {
            Ok(checked) => {
                self.checked = Some(checked);
                self.state = StoreState::Committed;
                Ok(summary(&checked.0, self.plan()))
            }
            Err(why) => {
                self.clear();
                Err(why)
            }
        }
    }

    fn check(&self, plan_id: u32) -> Result<(PlanHeader, usize), PlanRejected> {
        let StoreState::Receiving { upload, .. } = self.state else {
            return Err(PlanRejected::NoUpload);
        };
        if upload.plan_id != plan_id {
            return Err(PlanRejected::PlanIdMismatch {
                expected: upload.plan_id,
                found: plan_id,
            });
        }
        let found = u32::try_from(self.bytes.len()).unwrap_or(u32::MAX);
        if found != upload.plan_len {
            return Err(PlanRejected::LengthMismatch {
                declared: upload.plan_len,
                found,
            });
        }
        let computed = crc32(&self.bytes);
        if computed != upload.plan_crc {
            return Err(PlanRejected::CrcMismatch {
                declared: upload.plan_crc,
                computed,
            });
        }
        let view = PlanView::parse(&self.bytes)?;
        if view.header().plan_id != plan_id {
            return Err(PlanRejected::PlanIdMismatch {
                expected: plan_id,
                found: view.header().plan_id,
            });
        }
        Ok((*view.header(), view.sections_offset()))
    }

    /// The committed plan.
    pub fn plan(&self) -> Option<PlanView<'_>> {
        match (self.state, &self.checked) {
            (StoreState::Committed, Some((header, sections))) => {
                Some(PlanView::from_checked(*header, &self.bytes, *sections))
            }
            _ => None,
        }
    }

    /// The committed plan's header, without re-checking the bytes.
    pub fn header(&self) -> Option<&PlanHeader> {
        self.checked.as_ref().map(|(h, _)| h)
    }
}

/// The summary of a committed plan.
pub fn summary(header: &PlanHeader, view: Option<PlanView<'_>>) -> PlanSummary {
    let last_tick = view
        .and_then(|v| v.keyframes().last())
        .map_or(0, |kf| kf.tick);
    PlanSummary {
        plan_id: header.plan_id,
        plan_len: header.plan_len,
        joints: header.joint_count,
        keyframes: header.keyframe_count,
        tick_hz: header.tick_hz,
        last_tick,
    }
}
