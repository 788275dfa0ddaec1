//! A serial port as a [`Transport`], with errors that say what to do about them.

use super::Transport;
use std::io::{self, Read, Write};
use std::path::Path;
use std::time::Duration;

/// Why a port could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// No such device.
    #[error("serial port {port} does not exist{}", list_ports(.available))]
    NotFound {
        /// The port asked for.
        port: String,
        /// The ports the system lists (USB adapters and the like).
        available: Vec<String>,
    },
    /// The device exists but could not be opened (permissions, in use by another program).
    #[error("cannot open serial port {port}: {reason}{hint}")]
    Unavailable {
        /// The port.
        port: String,
        /// What the system said.
        reason: String,
        /// What to try.
        hint: &'static str,
    },
}

fn list_ports(available: &[String]) -> String {
    if available.is_empty() {
        " (no serial ports found: is the controller plugged in?)".to_string()
    } else {
        format!(" (found: {})", available.join(", "))
    }
}

/// The serial ports the system lists.
pub fn available_ports() -> Vec<String> {
    serialport::available_ports()
        .map(|ports| ports.into_iter().map(|p| p.port_name).collect())
        .unwrap_or_default()
}

/// A serial port, 8N1, no flow control.
pub struct SerialTransport {
    port: Box<dyn serialport::SerialPort>,
    baud: u32,
}

impl SerialTransport {
    /// Opens `port` at `baud`.
    pub fn open(port: &str, baud: u32) -> Result<Self, OpenError> {
        if !Path::new(port).exists() && cfg!(unix) {
            return Err(OpenError::NotFound {
                port: port.to_string(),
                available: available_ports(),
            });
        }
        let opened = serialport::new(port, baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::from_millis(100))
            .open();
        match opened {
            Ok(port) => {
                // Bytes from before this session (an earlier run's answers) are not ours.
                let _ = port.clear(serialport::ClearBuffer::Input);
                Ok(Self { port, baud })
            }
            Err(e) => {
                let hint = match e.kind {
                    serialport::ErrorKind::Io(io::ErrorKind::NotFound) => {
                        return Err(OpenError::NotFound {
                            port: port.to_string(),
                            available: available_ports(),
                        })
                    }
                    serialport::ErrorKind::Io(io::ErrorKind::PermissionDenied) => {
                        " (on Linux, add yourself to the `dialout` group, or check the device's permissions)"
                    }
                    serialport::ErrorKind::NoDevice => {
                        " (is another program using it, e.g. a serial monitor?)"
                    }
                    _ => "",
                };
                Err(OpenError::Unavailable {
                    port: port.to_string(),
                    reason: e.description,
                    hint,
                })
            }
        }
    }
}

impl Transport for SerialTransport {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        // The port's timeout is whatever the last receive waited, perhaps a millisecond; a
        // write into a momentarily full output queue (a busy USB adapter, a pty whose reader
        // lags) gets the bytes' line time and a second more before it counts as failed.
        let line_us = bytes.len() as u64 * 10 * 1_000_000 / u64::from(self.baud.max(1));
        self.port
            .set_timeout(Duration::from_secs(1) + Duration::from_micros(line_us))
            .map_err(|e| io::Error::other(e.description))?;
        self.port.write_all(bytes)?;
        self.port.flush()
    }

    fn receive(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        if timeout.is_zero() {
            return Ok(0);
        }
        self.port
            .set_timeout(timeout)
            .map_err(|e| io::Error::other(e.description))?;
        match self.port.read(buf) {
            Ok(n) => Ok(n),
            Err(e)
                if e.kind() == io::ErrorKind::TimedOut || e.kind() == io::ErrorKind::WouldBlock =>
            {
                Ok(0)
            }
            // A pty whose other end (QEMU) is momentarily not reading reports EIO; a real
            // adapter that was unplugged does too, and keeps doing so: the session's retries
            // then run out and report a silent controller.
            Err(e) if e.raw_os_error() == Some(5) => {
                std::thread::sleep(timeout.min(Duration::from_millis(10)));
                Ok(0)
            }
            Err(e) => Err(e),
        }
    }
}
