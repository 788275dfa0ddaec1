//! The host's link to the servo controller: byte transports and the request/answer session
//! over them.
//!
//! | module | what |
//! | --- | --- |
//! | [`serial`] | a serial port (a USB-UART adapter, or QEMU's pty) through the `serialport` crate |
//! | [`fault`] | a transport wrapper that drops, duplicates and bit-flips bytes at stated rates, for testing the link's robustness |
//! | [`session`] | stop-and-wait requests with retries, the handshake, the upload (the protocol's [`regrasp_protocol::upload::Uploader`]) and commands |
//! | [`link_test`] | `push --link-test`: probes of each frame size, the byte error rate fitted, the chunk length to start the upload with |
//! | [`push`] | a plan pushed: upload, commit verified against the plan sent, arm and start |
//! | [`watch`] | a started run watched: the monitor's reports and the status until the run ends |
//! | [`memory`] | in-memory transports for tests: the protocol's controller behind a byte queue, a silent controller |
//!
//! The protocol itself (frames, messages, the upload state machine) is `regrasp-protocol`,
//! shared with the firmware; this module only adds the I/O.

pub mod fault;
pub mod link_test;
pub mod memory;
pub mod push;
pub mod serial;
pub mod session;
pub mod watch;

use std::io;
use std::time::Duration;

/// A byte stream to the controller.
pub trait Transport {
    /// Sends all of `bytes`.
    fn send(&mut self, bytes: &[u8]) -> io::Result<()>;

    /// Waits up to `timeout` for bytes and moves what arrived into `buf`; `Ok(0)` when none
    /// came in time.
    fn receive(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize>;
}

impl<T: Transport + ?Sized> Transport for &mut T {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        (**self).send(bytes)
    }
    fn receive(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        (**self).receive(buf, timeout)
    }
}

impl<T: Transport + ?Sized> Transport for Box<T> {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        (**self).send(bytes)
    }
    fn receive(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        (**self).receive(buf, timeout)
    }
}
