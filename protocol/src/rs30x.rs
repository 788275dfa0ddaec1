//! The Futaba RS30x command-servo protocol (RS301CR, RS303MR, RS304MD...): packets to the
//! servos, their replies, and the half-duplex echo of our own bytes.
//!
//! Packets (all multi-byte values little endian, checksum = XOR of every byte from the id to
//! the last data byte):
//!
//! ```text
//! short  FA AF  ID  Flags Addr Len Cnt  Data[Len*Cnt]          Sum   one servo (Cnt = 1 for a write, 0 for a request)
//! long   FA AF  00  00    Addr Len Cnt  {VID Data[Len-1]}*Cnt  Sum   Cnt servos, the same Len bytes each
//! return FD DF  ID  Flags Addr Len Cnt  Data[Len]              Sum   a servo's reply (Cnt = 1)
//! ```
//!
//! In a long packet `Len` is the length of **one servo's entry, its VID byte included** (the
//! manuals: "Length = the number of bytes of data + 1"): goal position and time for many
//! servos is `Len 05`, torque for many servos `Len 02`. A short packet carries `Len x Cnt`
//! data bytes, so a request (`Cnt 0`) carries none.
//!
//! Memory map addresses used here: model number 0x00 (u16), firmware version 0x02, servo id
//! 0x04 (ROM area, takes effect at once), goal position 0x1E (i16, 0.1 degree), goal time 0x20
//! (u16, 10 ms units), max torque 0x23, torque enable 0x24 (0 off, 1 on, 2 brake), and the
//! read-only block 42-59: present position 0x2A (i16, 0.1 degree), present time 0x2C (u16,
//! 10 ms), present speed 0x2E (i16, degree/s), present current (load) 0x30 (u16, mA), present
//! temperature 0x32 (degree C), present voltage 0x34 (u16, 10 mV).
//!
//! Reply requests go in the Flags byte of a short packet: 0x01 ACK only (the servo answers the
//! single byte 0x07), 0x03 memory 0-29, 0x05 30-59, 0x07 20-29, 0x09 42-59 (present position
//! to voltage), 0x0B 30-41, 0x0D 60-127, 0x0F `Len` bytes from `Addr`. Flags 0x40 write the
//! ROM area (4-29) to flash, 0x20 reboot, 0x10 restore factory settings; these three are sent
//! as `Addr FF, Len 00, Cnt 00` with no data.
//!
//! A reply's Flags byte carries the servo's status ([`status`]): bit 7 temperature limit error
//! (the servo has turned its torque off), bit 5 temperature alarm, bit 3 flash write error,
//! bit 1 the last packet could not be processed.
//!
//! Sources (the manual's own text was not at hand; every fact below is in at least one public
//! driver, most in several, and `protocol/tests/rs30x_vectors.rs` checks the bytes against
//! them): the `Len` of a long packet, from the manual's example `FA AF 00 00 1E 03 03 01 64 00
//! 02 64 00 05 F4 01 ED` (RS303MR/RS304MD manual Ver. 1.13 p. 23 as quoted by uPhyca/robots'
//! `LongPacketTest.java`), roboticalice/pyfrs (`setMove_multi` length 5, `setTorque_multi`
//! length 2), karakuri-products/gs2d-python (`Futaba.py`: "Length: VID+Data", burst position
//! Length 3) and Ninagawa123/ServosAreGo (`setter_futaba.cpp`: `Len = 1 + dataLength`); the
//! flag values, the addresses and the 42-59 block from kunimasa-kawasaki/RS20X30Xlib
//! (`rs20x30x_command.h`), gs2d-python and tomox84/M5S_TMFutabaRS (`MemoryMap42to59`'s field
//! offsets); the write-ROM and reboot packets from TMFutabaRS, pyfrs and ServosAreGo; the
//! status bits and the model numbers 0x3030 (RS303MR) and 0x3040 (RS304MD) from ServosAreGo
//! (which quotes the manual Ver. 1.18), the model numbers also from TMFutabaRS; a return packet
//! of the 42-59 block from the manual Ver. 1.13 p. 39 as quoted by uPhyca/robots'
//! `ReturnPacketTest.java`. The NACK value 0x08 is unconfirmed and only named, never relied on.
//! The 108-byte, 9.4 ms budget of a 20-servo long packet of position and time at 115200 baud
//! is in the project's STYLE notes.
//!
//! On the half-duplex bus every byte we send comes back to our receiver: [`EchoFilter`] removes
//! exactly those bytes and flags a mismatch (a collision or a broken line), and the parsers
//! resynchronise on the header, verify the checksum and bound every length.

/// Header of packets to the servos.
pub const COMMAND_HEADER: [u8; 2] = [0xFA, 0xAF];
/// Header of replies.
pub const RETURN_HEADER: [u8; 2] = [0xFD, 0xDF];
/// The id field of a long packet.
pub const LONG_PACKET_ID: u8 = 0x00;
/// Every servo at once (commands that need no reply).
pub const BROADCAST_ID: u8 = 0xFF;
/// Reply to an ACK request: accepted.
pub const ACK: u8 = 0x07;
/// Reply to an ACK request: the last packet was not accepted.
pub const NACK: u8 = 0x08;
/// Longest reply data accepted (the whole 128-byte memory map).
pub const MAX_RETURN_DATA: usize = 128;
/// Longest command data accepted by [`CommandParser`] (a long packet's `{ID Data}*Cnt`).
pub const MAX_COMMAND_DATA: usize = 256;
/// Bytes of a packet around its data: header 2, id, flags, addr, len, cnt, sum.
pub const PACKET_OVERHEAD: usize = 8;
/// The model number (address 0x00) of an RS303MR.
pub const MODEL_RS303MR: u16 = 0x3030;
/// The model number (address 0x00) of an RS304MD.
pub const MODEL_RS304MD: u16 = 0x3040;
/// The `Addr` byte of the write-ROM, reboot and factory-reset packets (they carry no data).
pub const NO_ADDRESS: u8 = 0xFF;
/// Bytes of the bring-up read ([`read_bring_up`]): addresses 0x00 to 0x35, from the model
/// number to the present voltage.
pub const BRING_UP_READ_LEN: u8 = 0x36;

/// Memory map addresses.
pub mod address {
    /// Model number (u16, read only).
    pub const MODEL_NUMBER: u8 = 0x00;
    /// Firmware version (u8, read only).
    pub const FIRMWARE_VERSION: u8 = 0x02;
    /// Servo id (ROM).
    pub const SERVO_ID: u8 = 0x04;
    /// Reverse (ROM).
    pub const REVERSE: u8 = 0x05;
    /// Baud rate code (ROM; 0x07 = 115200).
    pub const BAUD_RATE: u8 = 0x06;
    /// Return delay (ROM).
    pub const RETURN_DELAY: u8 = 0x07;
    /// Clockwise angle limit (i16, ROM).
    pub const CW_ANGLE_LIMIT: u8 = 0x08;
    /// Counter-clockwise angle limit (i16, ROM).
    pub const CCW_ANGLE_LIMIT: u8 = 0x0A;
    /// Goal position (i16, 0.1 degree).
    pub const GOAL_POSITION: u8 = 0x1E;
    /// Goal time (u16, 10 ms).
    pub const GOAL_TIME: u8 = 0x20;
    /// Max torque (u8, percent).
    pub const MAX_TORQUE: u8 = 0x23;
    /// Torque enable (u8: 0 off, 1 on, 2 brake).
    pub const TORQUE_ENABLE: u8 = 0x24;
    /// Present position (i16, 0.1 degree, read only).
    pub const PRESENT_POSITION: u8 = 0x2A;
    /// Present time (u16, 10 ms, read only).
    pub const PRESENT_TIME: u8 = 0x2C;
    /// Present speed (i16, degree per second, read only).
    pub const PRESENT_SPEED: u8 = 0x2E;
    /// Present current (u16, mA, read only).
    pub const PRESENT_CURRENT: u8 = 0x30;
    /// Present temperature (u16, degree C, read only).
    pub const PRESENT_TEMPERATURE: u8 = 0x32;
    /// Present voltage (u16, 10 mV, read only).
    pub const PRESENT_VOLTAGE: u8 = 0x34;
}

/// Status bits of a reply's Flags byte.
pub mod status {
    /// The temperature limit was exceeded: the servo turned its torque off.
    pub const TEMPERATURE_LIMIT_ERROR: u8 = 0x80;
    /// The temperature is near the limit.
    pub const TEMPERATURE_ALARM: u8 = 0x20;
    /// Writing the flash ROM failed.
    pub const FLASH_WRITE_ERROR: u8 = 0x08;
    /// The last packet received could not be processed.
    pub const PACKET_ERROR: u8 = 0x02;
    /// Every named bit, with its name.
    pub const NAMED: [(u8, &str); 4] = [
        (TEMPERATURE_LIMIT_ERROR, "temperature-limit-error"),
        (TEMPERATURE_ALARM, "temperature-alarm"),
        (FLASH_WRITE_ERROR, "flash-write-error"),
        (PACKET_ERROR, "packet-error"),
    ];

    /// The names of the bits set in `flags`, in [`NAMED`] order (unnamed bits are left out).
    pub fn names(flags: u8) -> impl Iterator<Item = &'static str> {
        NAMED
            .into_iter()
            .filter(move |(bit, _)| flags & bit != 0)
            .map(|(_, name)| name)
    }
}

/// Flags of a short packet.
pub mod flags {
    /// Write the RAM settings to ROM.
    pub const WRITE_ROM: u8 = 0x40;
    /// Reboot the servo.
    pub const REBOOT: u8 = 0x20;
    /// Restore factory settings.
    pub const INITIALIZE: u8 = 0x10;
    /// No reply.
    pub const NONE: u8 = 0x00;
}

/// What a read request asks the servo to return (the Flags byte).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum ReturnRequest {
    /// The single byte [`ACK`] (or [`NACK`]).
    Ack = 0x01,
    /// Memory 0..=29.
    Map00To29 = 0x03,
    /// Memory 30..=59.
    Map30To59 = 0x05,
    /// Memory 20..=29.
    Map20To29 = 0x07,
    /// Memory 42..=59: present position, time, speed, current, temperature, voltage.
    Map42To59 = 0x09,
    /// Memory 30..=41.
    Map30To41 = 0x0B,
    /// Memory 60..=127.
    Map60To127 = 0x0D,
    /// `Len` bytes from `Addr` (use [`read_memory`]).
    Specified = 0x0F,
}

impl ReturnRequest {
    /// The memory range a fixed request returns, as (first address, length); `None` for
    /// [`ReturnRequest::Ack`] and [`ReturnRequest::Specified`].
    pub fn range(self) -> Option<(u8, u8)> {
        match self {
            Self::Map00To29 => Some((0, 30)),
            Self::Map30To59 => Some((30, 30)),
            Self::Map20To29 => Some((20, 10)),
            Self::Map42To59 => Some((42, 18)),
            Self::Map30To41 => Some((30, 12)),
            Self::Map60To127 => Some((60, 68)),
            Self::Ack | Self::Specified => None,
        }
    }
}

/// A servo id, `1..=127`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ServoId(u8);

impl ServoId {
    /// `Some` for `1..=127`.
    pub const fn new(id: u8) -> Option<Self> {
        if id >= 1 && id <= 127 {
            Some(Self(id))
        } else {
            None
        }
    }

    /// The id byte.
    pub const fn get(self) -> u8 {
        self.0
    }
}

/// Torque enable values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum TorqueMode {
    /// Limp.
    Off = 0,
    /// Holding and moving.
    On = 1,
    /// Braking (short-circuited motor).
    Brake = 2,
}

/// Why a packet could not be written or read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum BusError {
    /// The output buffer is too short.
    BufferTooSmall {
        /// Bytes needed.
        needed: usize,
    },
    /// A field does not fit its byte (data longer than 255, more than 255 servos).
    FieldTooLarge,
    /// A long packet whose entries differ in length.
    MixedLengths,
    /// A long packet with servos but `Len 0`: an entry holds at least its VID byte.
    EmptyLongEntry,
    /// A packet's data is longer than this parser accepts.
    TooLong {
        /// Bytes announced.
        len: usize,
    },
    /// The checksum does not match.
    BadChecksum {
        /// Checksum computed over the bytes.
        computed: u8,
        /// Checksum received.
        received: u8,
    },
    /// The single-byte reply to an ACK request was not [`ACK`].
    NotAck {
        /// The byte received.
        byte: u8,
    },
    /// The echo of our own bytes differed from what we sent.
    EchoMismatch {
        /// The byte sent.
        sent: u8,
        /// The byte that came back.
        received: u8,
    },
    /// The echo to expect is longer than the filter holds.
    EchoTooLong,
}

impl core::fmt::Display for BusError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::BufferTooSmall { needed } => write!(f, "packet needs {needed} bytes"),
            Self::FieldTooLarge => f.write_str("length or count above 255"),
            Self::MixedLengths => f.write_str("long packet entries of different lengths"),
            Self::EmptyLongEntry => f.write_str("long packet with Len 0 (an entry needs its VID)"),
            Self::TooLong { len } => write!(f, "packet data of {len} bytes is too long"),
            Self::BadChecksum { computed, received } => write!(
                f,
                "checksum {received:#04x} received, {computed:#04x} computed"
            ),
            Self::NotAck { byte } => write!(f, "expected ACK 0x07, got {byte:#04x}"),
            Self::EchoMismatch { sent, received } => {
                write!(f, "echo {received:#04x} where {sent:#04x} was sent")
            }
            Self::EchoTooLong => f.write_str("echo longer than the filter"),
        }
    }
}

#[cfg(feature = "use-std")]
impl std::error::Error for BusError {}

/// XOR of `bytes` (the packet checksum over id..last data byte).
pub fn checksum(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0, |a, b| a ^ b)
}

/// A little writer that never panics.
struct Writer<'a> {
    out: &'a mut [u8],
    at: usize,
    needed: usize,
}

impl<'a> Writer<'a> {
    fn new(out: &'a mut [u8], needed: usize) -> Result<Self, BusError> {
        if out.len() < needed {
            return Err(BusError::BufferTooSmall { needed });
        }
        Ok(Self { out, at: 0, needed })
    }

    fn put(&mut self, bytes: &[u8]) -> Result<(), BusError> {
        let end = self.at + bytes.len();
        self.out
            .get_mut(self.at..end)
            .ok_or(BusError::BufferTooSmall {
                needed: self.needed,
            })?
            .copy_from_slice(bytes);
        self.at = end;
        Ok(())
    }

    /// Appends the checksum of bytes 2.. and returns the packet length.
    fn finish(mut self) -> Result<usize, BusError> {
        let sum = checksum(self.out.get(2..self.at).unwrap_or(&[]));
        self.put(&[sum])?;
        Ok(self.at)
    }
}

fn byte(n: usize) -> Result<u8, BusError> {
    u8::try_from(n).map_err(|_| BusError::FieldTooLarge)
}

/// A short packet to servo `id` (or [`BROADCAST_ID`]): `Len = data.len()`, `Cnt = 1` when
/// there is data, else 0. Returns the packet's length.
pub fn short_packet(
    id: u8,
    flags: u8,
    address: u8,
    data: &[u8],
    out: &mut [u8],
) -> Result<usize, BusError> {
    let len = byte(data.len())?;
    let count = u8::from(!data.is_empty());
    let mut w = Writer::new(out, PACKET_OVERHEAD + data.len())?;
    w.put(&COMMAND_HEADER)?;
    w.put(&[id, flags, address, len, count])?;
    w.put(data)?;
    w.finish()
}

/// Writes `data` at `address` of servo `id`, no reply.
pub fn write_memory(
    id: ServoId,
    address: u8,
    data: &[u8],
    out: &mut [u8],
) -> Result<usize, BusError> {
    short_packet(id.get(), flags::NONE, address, data, out)
}

/// Goal position (0.1 degree) of one servo.
pub fn write_goal_position(id: ServoId, position: i16, out: &mut [u8]) -> Result<usize, BusError> {
    write_memory(id, address::GOAL_POSITION, &position.to_le_bytes(), out)
}

/// Goal position (0.1 degree) and time to reach it (10 ms units) of one servo.
pub fn write_goal(
    id: ServoId,
    position: i16,
    time_10ms: u16,
    out: &mut [u8],
) -> Result<usize, BusError> {
    let [p0, p1] = position.to_le_bytes();
    let [t0, t1] = time_10ms.to_le_bytes();
    write_memory(id, address::GOAL_POSITION, &[p0, p1, t0, t1], out)
}

/// Torque mode of one servo (or all, with [`BROADCAST_ID`]).
pub fn write_torque(id: u8, mode: TorqueMode, out: &mut [u8]) -> Result<usize, BusError> {
    short_packet(id, flags::NONE, address::TORQUE_ENABLE, &[mode as u8], out)
}

/// Asks servo `id` for a fixed memory range or an ACK (use [`read_memory`] for a chosen range).
pub fn read_request(
    id: ServoId,
    request: ReturnRequest,
    out: &mut [u8],
) -> Result<usize, BusError> {
    let mut w = Writer::new(out, PACKET_OVERHEAD)?;
    w.put(&COMMAND_HEADER)?;
    w.put(&[id.get(), request as u8, 0, 0, 0])?;
    w.finish()
}

/// Asks servo `id` for `len` bytes from `address` (Flags 0x0F).
pub fn read_memory(id: ServoId, address: u8, len: u8, out: &mut [u8]) -> Result<usize, BusError> {
    let mut w = Writer::new(out, PACKET_OVERHEAD)?;
    w.put(&COMMAND_HEADER)?;
    w.put(&[id.get(), ReturnRequest::Specified as u8, address, len, 0])?;
    w.finish()
}

/// Asks servo `id` for its present position (the reply carries 2 bytes from 0x2A).
pub fn read_present_position(id: ServoId, out: &mut [u8]) -> Result<usize, BusError> {
    read_memory(id, address::PRESENT_POSITION, 2, out)
}

/// Asks servo `id` for addresses 0x00..[`BRING_UP_READ_LEN`]: model, firmware, id, limits,
/// torque mode and the present position-to-voltage block, in one reply.
pub fn read_bring_up(id: ServoId, out: &mut [u8]) -> Result<usize, BusError> {
    read_memory(id, address::MODEL_NUMBER, BRING_UP_READ_LEN, out)
}

/// Sets servo `id`'s id to `new_id` (RAM and the ROM area; it answers to `new_id` at once,
/// and keeps it over a power cycle only after [`write_rom`] to `new_id`).
pub fn write_servo_id(id: ServoId, new_id: ServoId, out: &mut [u8]) -> Result<usize, BusError> {
    write_memory(id, address::SERVO_ID, &[new_id.get()], out)
}

/// Writes servo `id`'s ROM area (addresses 4-29) to its flash (`FA AF ID 40 FF 00 00 Sum`).
pub fn write_rom(id: ServoId, out: &mut [u8]) -> Result<usize, BusError> {
    short_packet(id.get(), flags::WRITE_ROM, NO_ADDRESS, &[], out)
}

/// Reboots servo `id` (`FA AF ID 20 FF 00 00 Sum`): it starts again from its flash ROM.
pub fn reboot(id: ServoId, out: &mut [u8]) -> Result<usize, BusError> {
    short_packet(id.get(), flags::REBOOT, NO_ADDRESS, &[], out)
}

/// A long packet: the same `len` data bytes at `address` of every servo in `entries`. The
/// packet's `Len` byte is `len + 1`: each entry is the servo's VID and its data.
pub fn long_packet<'d>(
    address: u8,
    len: usize,
    entries: impl Iterator<Item = (ServoId, &'d [u8])> + Clone,
    out: &mut [u8],
) -> Result<usize, BusError> {
    let count = entries.clone().count();
    let len_byte = byte(len + 1)?;
    let count_byte = byte(count)?;
    let mut w = Writer::new(out, PACKET_OVERHEAD + count * (len + 1))?;
    w.put(&COMMAND_HEADER)?;
    w.put(&[LONG_PACKET_ID, 0, address, len_byte, count_byte])?;
    for (id, data) in entries {
        if data.len() != len {
            return Err(BusError::MixedLengths);
        }
        w.put(&[id.get()])?;
        w.put(data)?;
    }
    w.finish()
}

/// Goal positions of many servos in one packet (`8 + 3 n` bytes).
pub fn long_goal_positions(goals: &[(ServoId, i16)], out: &mut [u8]) -> Result<usize, BusError> {
    let mut data = [[0u8; 2]; 127];
    for (slot, (_, p)) in data.iter_mut().zip(goals) {
        *slot = p.to_le_bytes();
    }
    if goals.len() > data.len() {
        return Err(BusError::FieldTooLarge);
    }
    let entries = goals
        .iter()
        .zip(data.iter())
        .map(|((id, _), d)| (*id, &d[..]));
    long_packet(address::GOAL_POSITION, 2, entries, out)
}

/// Goal positions and one goal time (10 ms units) for many servos (`8 + 5 n` bytes: 108 for 20).
///
/// At most 127 servos (the ids there are). Written straight into `out`, entry by entry: the controller builds one every playback
/// tick, and going through [`long_packet`]'s generic entries (a scratch table of 127 entries
/// cleared each time) cost about twice the instructions.
pub fn long_goals(
    goals: &[(ServoId, i16)],
    time_10ms: u16,
    out: &mut [u8],
) -> Result<usize, BusError> {
    if goals.len() > 127 {
        return Err(BusError::FieldTooLarge);
    }
    let count = byte(goals.len())?;
    let mut w = Writer::new(out, PACKET_OVERHEAD + goals.len() * 5)?;
    w.put(&COMMAND_HEADER)?;
    w.put(&[LONG_PACKET_ID, 0, address::GOAL_POSITION, 5, count])?;
    let [t0, t1] = time_10ms.to_le_bytes();
    for (id, p) in goals {
        let [p0, p1] = p.to_le_bytes();
        w.put(&[id.get(), p0, p1, t0, t1])?;
    }
    w.finish()
}

/// One torque mode for many servos.
pub fn long_torque(ids: &[ServoId], mode: TorqueMode, out: &mut [u8]) -> Result<usize, BusError> {
    let value = [mode as u8];
    long_packet(
        address::TORQUE_ENABLE,
        1,
        ids.iter().map(|id| (*id, &value[..])),
        out,
    )
}

/// Checks the single-byte reply to an ACK request.
pub fn parse_ack(byte: u8) -> Result<(), BusError> {
    if byte == ACK {
        Ok(())
    } else {
        Err(BusError::NotAck { byte })
    }
}

/// A packet's fields, command or reply.
#[derive(Clone, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Packet<const N: usize> {
    /// Id (0 for a long packet).
    pub id: u8,
    /// Flags: a command's reply request and actions, a reply's status bits (raw).
    pub flags: u8,
    /// Address.
    pub address: u8,
    /// Len: a short packet's or a reply's data bytes per servo; a long packet's bytes per
    /// servo entry, its VID included.
    pub len: u8,
    /// Cnt.
    pub count: u8,
    /// The data (for a long packet, `{VID Data[Len-1]}*Cnt`).
    pub data: heapless::Vec<u8, N>,
}

/// A packet to the servos.
pub type Command = Packet<MAX_COMMAND_DATA>;
/// A servo's reply.
pub type ReturnPacket = Packet<MAX_RETURN_DATA>;

impl<const N: usize> Packet<N> {
    /// The little-endian i16 at memory `addr`, if the data covers it (short and return packets).
    pub fn read_i16(&self, addr: u8) -> Option<i16> {
        self.read_u16(addr)
            .map(|v| i16::from_le_bytes(v.to_le_bytes()))
    }

    /// The little-endian u16 at memory `addr`, if the data covers it (short and return packets).
    pub fn read_u16(&self, addr: u8) -> Option<u16> {
        let offset = usize::from(addr.checked_sub(self.address)?);
        match self.data.get(offset..offset + 2) {
            Some(&[a, b]) => Some(u16::from_le_bytes([a, b])),
            _ => None,
        }
    }

    /// The byte at memory `addr`, if the data covers it (short and return packets).
    pub fn read_u8(&self, addr: u8) -> Option<u8> {
        let offset = usize::from(addr.checked_sub(self.address)?);
        self.data.get(offset).copied()
    }

    /// The names of a reply's status bits that are set (see [`status`]).
    pub fn status_names(&self) -> impl Iterator<Item = &'static str> {
        status::names(self.flags)
    }

    /// Whether this reply answers a read of `len` bytes at `address` from servo `id`. The XOR
    /// checksum misses some errors in the `Len` and `Cnt` fields (they change how many bytes
    /// are read), so a reply is only trusted once it matches its request.
    pub fn is_reply_to(&self, id: ServoId, address: u8, len: u8) -> bool {
        self.id == id.get()
            && self.address == address
            && self.len == len
            && self.count == 1
            && self.data.len() == usize::from(len)
    }

    /// The present position in a reply that covers 0x2A.
    pub fn present_position(&self) -> Option<i16> {
        self.read_i16(address::PRESENT_POSITION)
    }

    /// The `(VID, data)` entries of a long packet (empty for a short one): `Cnt` entries of
    /// `Len` bytes, each a VID and `Len - 1` data bytes.
    pub fn long_entries(&self) -> impl Iterator<Item = (u8, &[u8])> + '_ {
        let stride = usize::from(self.len).max(1);
        let entries = if self.id == LONG_PACKET_ID {
            usize::from(self.count)
        } else {
            0
        };
        self.data
            .chunks(stride)
            .take(entries)
            .filter_map(|c| c.split_first().map(|(id, d)| (*id, d)))
    }
}

/// Where a parser is within a packet.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ParseState {
    Header0,
    Header1,
    Fields(u8),
    Data(usize),
    Sum,
}

/// A streaming packet parser, byte by byte, that resynchronises on the header, bounds the
/// data to `N` bytes and verifies the checksum.
#[derive(Clone, Debug)]
pub struct PacketParser<const N: usize> {
    header: [u8; 2],
    state: ParseState,
    fields: [u8; 5],
    data: heapless::Vec<u8, N>,
    errors: u32,
}

/// Parses packets to the servos (what the controller sends on the bus).
pub type CommandParser = PacketParser<MAX_COMMAND_DATA>;
/// Parses servo replies.
pub type ReplyParser = PacketParser<MAX_RETURN_DATA>;

impl CommandParser {
    /// A parser of `FA AF` packets.
    pub const fn commands() -> Self {
        Self::with_header(COMMAND_HEADER)
    }
}

impl ReplyParser {
    /// A parser of `FD DF` packets.
    pub const fn replies() -> Self {
        Self::with_header(RETURN_HEADER)
    }
}

impl<const N: usize> PacketParser<N> {
    const fn with_header(header: [u8; 2]) -> Self {
        Self {
            header,
            state: ParseState::Header0,
            fields: [0; 5],
            data: heapless::Vec::new(),
            errors: 0,
        }
    }

    /// Packets rejected so far (bad checksum, too long).
    pub fn errors(&self) -> u32 {
        self.errors
    }

    /// Forgets a partly received packet (after a timeout).
    pub fn reset(&mut self) {
        self.state = ParseState::Header0;
        self.data.clear();
    }

    /// Whether a packet is partly received.
    pub fn in_packet(&self) -> bool {
        self.state != ParseState::Header0
    }

    /// Data bytes the fields announce: `Len x Cnt` for every kind of packet (a long packet's
    /// `Len` counts each entry's VID), or an error for a long packet without room for its VIDs.
    fn data_len(&self) -> Result<usize, BusError> {
        let [id, _, _, len, count] = self.fields;
        let long = self.header == COMMAND_HEADER && id == LONG_PACKET_ID;
        if long && len == 0 && count > 0 {
            return Err(BusError::EmptyLongEntry);
        }
        Ok(usize::from(count) * usize::from(len))
    }

    /// Takes one byte; returns a packet when one is complete and its checksum matches, an
    /// error when one was rejected.
    pub fn feed(&mut self, byte: u8) -> Option<Result<Packet<N>, BusError>> {
        match self.state {
            ParseState::Header0 => {
                if byte == self.header[0] {
                    self.state = ParseState::Header1;
                }
                None
            }
            ParseState::Header1 => {
                self.state = if byte == self.header[1] {
                    ParseState::Fields(0)
                } else if byte == self.header[0] {
                    ParseState::Header1
                } else {
                    ParseState::Header0
                };
                None
            }
            ParseState::Fields(i) => {
                if let Some(slot) = self.fields.get_mut(usize::from(i)) {
                    *slot = byte;
                }
                if usize::from(i) + 1 < self.fields.len() {
                    self.state = ParseState::Fields(i + 1);
                    return None;
                }
                self.data.clear();
                let len = match self.data_len() {
                    Ok(len) => len,
                    Err(e) => {
                        self.state = ParseState::Header0;
                        self.errors = self.errors.wrapping_add(1);
                        return Some(Err(e));
                    }
                };
                if len > N {
                    self.state = ParseState::Header0;
                    self.errors = self.errors.wrapping_add(1);
                    return Some(Err(BusError::TooLong { len }));
                }
                self.state = if len == 0 {
                    ParseState::Sum
                } else {
                    ParseState::Data(len)
                };
                None
            }
            ParseState::Data(remaining) => {
                // Capacity was checked against the announced length.
                let _ = self.data.push(byte);
                self.state = if remaining <= 1 {
                    ParseState::Sum
                } else {
                    ParseState::Data(remaining - 1)
                };
                None
            }
            ParseState::Sum => {
                self.state = ParseState::Header0;
                let computed = checksum(&self.fields) ^ checksum(&self.data);
                if computed != byte {
                    self.errors = self.errors.wrapping_add(1);
                    return Some(Err(BusError::BadChecksum {
                        computed,
                        received: byte,
                    }));
                }
                let [id, flags, address, len, count] = self.fields;
                Some(Ok(Packet {
                    id,
                    flags,
                    address,
                    len,
                    count,
                    data: core::mem::take(&mut self.data),
                }))
            }
        }
    }
}

/// What the [`EchoFilter`] made of a received byte.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Echo {
    /// Our own byte coming back: drop it.
    Own,
    /// A byte from a servo: parse it.
    Received(u8),
    /// Our echo came back different (collision or a broken line); the rest of the expected
    /// echo is dropped and this byte is handed on to the parser.
    Mismatch {
        /// The byte sent.
        sent: u8,
        /// The byte received.
        received: u8,
    },
}

/// Removes the echo of what we sent on a half-duplex line, byte by byte; `N` bounds the
/// longest packet it can expect (give it the longest packet the firmware sends).
#[derive(Clone, Debug)]
pub struct EchoFilter<const N: usize> {
    expected: heapless::Vec<u8, N>,
    next: usize,
    mismatches: u32,
}

impl<const N: usize> Default for EchoFilter<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> EchoFilter<N> {
    /// A filter expecting nothing.
    pub const fn new() -> Self {
        Self {
            expected: heapless::Vec::new(),
            next: 0,
            mismatches: 0,
        }
    }

    /// Expects the echo of `sent` (call when transmitting it).
    pub fn expect_echo(&mut self, sent: &[u8]) -> Result<(), BusError> {
        self.expected.clear();
        self.next = 0;
        self.expected
            .extend_from_slice(sent)
            .map_err(|_| BusError::EchoTooLong)
    }

    /// Echo bytes still expected.
    pub fn pending(&self) -> usize {
        self.expected.len().saturating_sub(self.next)
    }

    /// Echo mismatches so far.
    pub fn mismatches(&self) -> u32 {
        self.mismatches
    }

    /// Forgets the expected echo (after a timeout: the echo will not come).
    pub fn clear(&mut self) {
        self.expected.clear();
        self.next = 0;
    }

    /// Classifies one received byte.
    pub fn filter(&mut self, byte: u8) -> Echo {
        match self.expected.get(self.next) {
            None => Echo::Received(byte),
            Some(&sent) if sent == byte => {
                self.next += 1;
                Echo::Own
            }
            Some(&sent) => {
                self.mismatches = self.mismatches.wrapping_add(1);
                self.clear();
                Echo::Mismatch {
                    sent,
                    received: byte,
                }
            }
        }
    }
}
