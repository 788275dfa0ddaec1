//! A noisy cable between `regrasp push` and the firmware under QEMU: a pty proxy that damages
//! the byte stream both ways.
//!
//! [`FaultProxy::start`] opens a new pseudo-terminal whose slave side ([`FaultProxy::port`])
//! is what the host program is given as its serial port, and forwards every byte between its
//! master side and the emulator's host-link pty, each direction through its own
//! [`Damager`] (the host's fault model: each byte dropped, duplicated or bit-flipped with the
//! stated probabilities, deterministic for a seed). Unlike the in-process
//! [`regrasp_host::transport::fault::FaultyTransport`], the program under test is the real
//! binary with its real serial port code, and the damage lands wherever the bytes happen to be
//! split into reads and writes, as on a cable.

use std::collections::VecDeque;
use std::fs::{File, OpenOptions};
use std::io::{self, Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, RawFd};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::{self, JoinHandle};

use nix::poll::{poll, PollFd, PollFlags};
use nix::sys::termios::{cfmakeraw, tcgetattr, tcsetattr, SetArg};
use regrasp_host::transport::fault::{downstream_seed, Damager, FaultCounts, FaultRates};

/// How long a forwarding thread waits for bytes before it looks whether it should stop.
const POLL_MS: i32 = 20;

/// The proxy: a pty for the host program, forwarding to the emulator's pty with damage.
pub struct FaultProxy {
    port: String,
    stop: Arc<AtomicBool>,
    up: Arc<Mutex<Damager>>,
    down: Arc<Mutex<Damager>>,
    threads: Vec<JoinHandle<()>>,
    /// Held open so that the master side never sees a hang-up between two programs using
    /// the port (and so that the slave's raw mode set here stays).
    _slave: File,
}

/// Puts a terminal in raw mode: no echo, no line editing, no translation, so bytes pass as
/// they are (the host program sets this too when it opens the port; the proxy's own side
/// must be raw before that).
fn make_raw(fd: RawFd) -> io::Result<()> {
    let mut termios = tcgetattr(fd).map_err(io::Error::from)?;
    cfmakeraw(&mut termios);
    tcsetattr(fd, SetArg::TCSANOW, &termios).map_err(io::Error::from)
}

/// Whether `fd` has bytes to read within [`POLL_MS`].
fn readable(fd: RawFd) -> bool {
    let mut fds = [PollFd::new(fd, PollFlags::POLLIN)];
    matches!(poll(&mut fds, POLL_MS), Ok(n) if n > 0)
}

/// Copies from `from` to `to` through `damager` until `stop` (or `from` fails: the emulator
/// exited).
fn forward(mut from: File, mut to: File, damager: Arc<Mutex<Damager>>, stop: Arc<AtomicBool>) {
    let mut buf = [0u8; 512];
    let mut out = VecDeque::new();
    while !stop.load(Ordering::Relaxed) {
        if !readable(from.as_raw_fd()) {
            continue;
        }
        let n = match from.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(_) => break,
        };
        damager
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .apply(&buf[..n], &mut out);
        let bytes: Vec<u8> = out.drain(..).collect();
        if to.write_all(&bytes).is_err() {
            break;
        }
    }
}

impl FaultProxy {
    /// Starts forwarding between a new pty and `target` (the emulator's pty), damaging both
    /// directions at `rates`; `seed` fixes which bytes are hit (the host-to-controller
    /// direction with `seed`, the other with [`downstream_seed`], as `FaultyTransport` does).
    pub fn start(target: &str, rates: FaultRates, seed: u64) -> io::Result<Self> {
        let pty = nix::pty::openpty(None, None).map_err(io::Error::from)?;
        // SAFETY: openpty returned two fresh descriptors that nothing else owns.
        let (master, slave) =
            unsafe { (File::from_raw_fd(pty.master), File::from_raw_fd(pty.slave)) };
        make_raw(slave.as_raw_fd())?;
        let port = std::fs::read_link(format!("/proc/self/fd/{}", slave.as_raw_fd()))?
            .to_string_lossy()
            .into_owned();
        let device = OpenOptions::new().read(true).write(true).open(target)?;
        make_raw(device.as_raw_fd())?;
        let stop = Arc::new(AtomicBool::new(false));
        let up = Arc::new(Mutex::new(Damager::new(rates, seed)));
        let down = Arc::new(Mutex::new(Damager::new(rates, downstream_seed(seed))));
        let threads = vec![
            {
                let (from, to) = (master.try_clone()?, device.try_clone()?);
                let (damager, stop) = (Arc::clone(&up), Arc::clone(&stop));
                thread::spawn(move || forward(from, to, damager, stop))
            },
            {
                let (damager, stop) = (Arc::clone(&down), Arc::clone(&stop));
                thread::spawn(move || forward(device, master, damager, stop))
            },
        ];
        Ok(Self {
            port,
            stop,
            up,
            down,
            threads,
            _slave: slave,
        })
    }

    /// The serial port to give the host program (`/dev/pts/N`).
    pub fn port(&self) -> &str {
        &self.port
    }

    /// Changes both directions' rates from now on (e.g. a clean link to check the outcome).
    pub fn set_rates(&self, rates: FaultRates) {
        for d in [&self.up, &self.down] {
            d.lock().unwrap_or_else(|e| e.into_inner()).set_rates(rates);
        }
    }

    /// What was done to the bytes from the host to the controller, and back.
    pub fn counts(&self) -> (FaultCounts, FaultCounts) {
        let get = |d: &Mutex<Damager>| d.lock().unwrap_or_else(|e| e.into_inner()).counts();
        (get(&self.up), get(&self.down))
    }
}

impl Drop for FaultProxy {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
