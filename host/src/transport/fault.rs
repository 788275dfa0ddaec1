//! A [`Transport`] wrapper that damages the byte stream, for testing the link's robustness:
//! each byte, in each direction independently, is dropped, duplicated or has one bit flipped
//! with the stated probabilities. Deterministic for a seed (SplitMix64 per byte), so a failing
//! run can be replayed.

use super::Transport;
use std::collections::VecDeque;
use std::io;
use std::time::Duration;

/// Per-byte fault probabilities (each in `[0, 1]`; their sum at most 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultRates {
    /// The byte is lost.
    pub drop: f64,
    /// The byte arrives twice.
    pub duplicate: f64,
    /// One bit of the byte (chosen uniformly) is inverted.
    pub flip: f64,
}

impl FaultRates {
    /// No faults.
    pub const NONE: Self = Self {
        drop: 0.0,
        duplicate: 0.0,
        flip: 0.0,
    };

    /// The same rate `p` for each of the three faults.
    pub fn each(p: f64) -> Self {
        Self {
            drop: p,
            duplicate: p,
            flip: p,
        }
    }
}

/// What was done to the bytes of one direction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultCounts {
    /// Bytes offered.
    pub bytes: u64,
    /// Dropped.
    pub dropped: u64,
    /// Duplicated.
    pub duplicated: u64,
    /// Bit-flipped.
    pub flipped: u64,
}

impl FaultCounts {
    /// Bytes damaged in any way.
    pub fn faults(&self) -> u64 {
        self.dropped + self.duplicated + self.flipped
    }
}

/// SplitMix64: a small, well-mixed generator (Steele, Lea, Flood 2014).
#[derive(Clone, Debug)]
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Damages the bytes of one direction of a link: the fault model of [`FaultyTransport`], also
/// used on its own (e.g. by a proxy between two serial ports).
#[derive(Clone, Debug)]
pub struct Damager {
    rates: FaultRates,
    rng: SplitMix64,
    counts: FaultCounts,
    /// Bytes passed through untouched before faults start.
    clean_prefix: u64,
}

impl Damager {
    /// Damages bytes at `rates`; `seed` fixes which bytes are hit.
    pub fn new(rates: FaultRates, seed: u64) -> Self {
        Self {
            rates,
            rng: SplitMix64(seed),
            counts: FaultCounts::default(),
            clean_prefix: 0,
        }
    }

    /// What was done so far.
    pub fn counts(&self) -> FaultCounts {
        self.counts
    }

    /// Changes the rates from now on.
    pub fn set_rates(&mut self, rates: FaultRates) {
        self.rates = rates;
    }

    /// Appends `bytes` to `out`, damaged.
    pub fn apply(&mut self, bytes: &[u8], out: &mut VecDeque<u8>) {
        for &b in bytes {
            self.counts.bytes += 1;
            if self.counts.bytes <= self.clean_prefix {
                out.push_back(b);
                continue;
            }
            let r = self.rng.unit();
            let FaultRates {
                drop,
                duplicate,
                flip,
            } = self.rates;
            if r < drop {
                self.counts.dropped += 1;
            } else if r < drop + duplicate {
                self.counts.duplicated += 1;
                out.push_back(b);
                out.push_back(b);
            } else if r < drop + duplicate + flip {
                self.counts.flipped += 1;
                let bit = (self.rng.next_u64() % 8) as u32;
                out.push_back(b ^ (1u8 << bit));
            } else {
                out.push_back(b);
            }
        }
    }
}

/// The seed of the controller-to-host direction for a link seeded `seed` (the host-to-controller
/// direction takes `seed` itself), so the two directions are hit independently.
pub fn downstream_seed(seed: u64) -> u64 {
    seed ^ 0xD1B5_4A32_D192_ED03
}

/// A transport whose bytes are damaged both ways (see the module documentation).
pub struct FaultyTransport<T> {
    inner: T,
    up: Damager,
    down: Damager,
    /// Damaged incoming bytes not yet handed out.
    incoming: VecDeque<u8>,
}

impl<T: Transport> FaultyTransport<T> {
    /// Wraps `inner`; `seed` fixes which bytes are hit.
    pub fn new(inner: T, rates: FaultRates, seed: u64) -> Self {
        Self {
            inner,
            up: Damager::new(rates, seed),
            down: Damager::new(rates, downstream_seed(seed)),
            incoming: VecDeque::new(),
        }
    }

    /// Lets the first `up` bytes sent and `down` bytes received through untouched (e.g. to
    /// damage an upload only after its handshake and first chunks).
    pub fn with_clean_prefix(mut self, up: u64, down: u64) -> Self {
        self.up.clean_prefix = up;
        self.down.clean_prefix = down;
        self
    }

    /// Changes the rates from now on (e.g. to a clean link for checking the outcome).
    pub fn set_rates(&mut self, rates: FaultRates) {
        self.up.set_rates(rates);
        self.down.set_rates(rates);
    }

    /// What was done to the bytes sent (host to controller).
    pub fn sent_faults(&self) -> FaultCounts {
        self.up.counts()
    }

    /// What was done to the bytes received (controller to host).
    pub fn received_faults(&self) -> FaultCounts {
        self.down.counts()
    }

    /// The wrapped transport.
    pub fn into_inner(self) -> T {
        self.inner
    }
}

impl<T: Transport> Transport for FaultyTransport<T> {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        let mut out = VecDeque::with_capacity(bytes.len() + 8);
        self.up.apply(bytes, &mut out);
        let out: Vec<u8> = out.into();
        self.inner.send(&out)
    }

    fn receive(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        if self.incoming.is_empty() {
            let mut raw = vec![0u8; buf.len().max(1)];
            let n = self.inner.receive(&mut raw, timeout)?;
            self.down.apply(&raw[..n], &mut self.incoming);
        }
        let n = buf.len().min(self.incoming.len());
        for (slot, b) in buf.iter_mut().zip(self.incoming.drain(..n)) {
            *slot = b;
        }
        Ok(n)
    }
}
