//! In-memory transports for tests of the host side of the link: the protocol's controller
//! logic behind a byte queue ([`InMemoryController`], what the firmware does with its USART1,
//! minus the hardware) and a controller that never answers ([`Silent`]).

use std::collections::VecDeque;
use std::time::Duration;

use regrasp_protocol::controller::Controller;
use regrasp_protocol::frame::{encode_frame, FeedResult, FrameAccumulator};
use regrasp_protocol::messages::{CtrlMsg, Hello, HelloReply, Request};

use super::Transport;

/// The protocol's controller logic behind an in-memory byte stream: what the firmware
/// does with its USART1, minus the hardware (and arming at the plan's first pose, as the
/// firmware does without servos). Each request advances its clock by one tick.
pub struct InMemoryController<const N: usize> {
    ctrl: Controller<N>,
    frames: FrameAccumulator,
    out: VecDeque<u8>,
    tick: u32,
    /// Answers hello with this version instead of ours.
    pub version: Option<u16>,
}

impl<const N: usize> InMemoryController<N> {
    /// A controller with an empty plan store of `N` bytes.
    pub fn new() -> Self {
        Self {
            ctrl: Controller::new(),
            frames: FrameAccumulator::new(),
            out: VecDeque::new(),
            tick: 0,
            version: None,
        }
    }
}

impl<const N: usize> InMemoryController<N> {
    /// Queues `reply`, framed and preceded by a separator, as the firmware sends it.
    fn reply(&mut self, reply: &CtrlMsg) {
        let mut frame = [0u8; 256];
        if let Ok(n) = encode_frame(reply, &mut frame[1..]) {
            self.out.extend(&frame[..n + 1]);
        }
    }
}

impl<const N: usize> Default for InMemoryController<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Transport for InMemoryController<N> {
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        let mut rest = bytes;
        while !rest.is_empty() {
            match self.frames.feed::<Request>(rest) {
                FeedResult::Consumed => break,
                FeedResult::Rejected { remaining, .. } => {
                    // As the firmware does: a nak, so the host resends at once.
                    self.reply(&CtrlMsg::nak(&self.frames.counters()));
                    rest = remaining;
                }
                FeedResult::Success { msg, remaining } => {
                    rest = remaining;
                    let pose = self.ctrl.first_pose().unwrap_or([0; 20]);
                    let joints = self
                        .ctrl
                        .store()
                        .header()
                        .map_or(0, |h| usize::from(h.joint_count));
                    let mut reply = self
                        .ctrl
                        .handle(&msg, self.tick, pose.get(..joints).unwrap_or(&[]))
                        .reply;
                    if let (Some(version), CtrlMsg::Hello(h)) = (self.version, &mut reply) {
                        *h = HelloReply {
                            hello: Hello {
                                version,
                                ..Hello::OURS
                            },
                            ..*h
                        };
                    }
                    self.reply(&reply);
                    self.tick += 1;
                    let _ = self.ctrl.step(self.tick);
                }
            }
        }
        Ok(())
    }

    fn receive(&mut self, buf: &mut [u8], _timeout: Duration) -> std::io::Result<usize> {
        let n = buf.len().min(self.out.len());
        for (slot, b) in buf.iter_mut().zip(self.out.drain(..n)) {
            *slot = b;
        }
        Ok(n)
    }
}

/// A controller that never answers.
pub struct Silent;

impl Transport for Silent {
    fn send(&mut self, _bytes: &[u8]) -> std::io::Result<()> {
        Ok(())
    }
    fn receive(&mut self, _buf: &mut [u8], timeout: Duration) -> std::io::Result<usize> {
        std::thread::sleep(timeout);
        Ok(0)
    }
}
