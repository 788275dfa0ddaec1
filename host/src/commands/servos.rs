//! `regrasp servos`: bring-up of a hand's servos through the controller (see
//! [`crate::bringup`]): `scan`, `set-id`, `calibrate`, `move`, `torque`.

use std::io::BufRead;
use std::path::PathBuf;
use std::time::Duration;

use serde_json::json;

use crate::bringup::{
    self, apply_calibration, check_calibrated_map, direction_of, model_name, status_names,
    write_with_backup, BringUpError, JointCalibration, ServoBus, SetIdTiming, ALL_SERVOS,
};
use crate::error::CliError;
use crate::hand::{HandModel, MAP_FILE};
use crate::transport::serial::SerialTransport;
use crate::transport::session::{Session, SessionConfig, SessionError};
use regrasp_protocol::messages::{Refusal, ServoReport};

/// `regrasp servos --help`.
pub const LONG_ABOUT: &str = "\
Bring-up of a hand's RS30x servos through the controller: the host talks to the board, the board \
to the servo bus. Every command is refused while a plan is armed or playing (stop it first).

New servos all answer to id 1: connect them one at a time, give each its id with `set-id 1 N` \
(the servo's torque goes off, the id is written to its flash and it reboots), check with `scan`, \
then calibrate the whole hand with `calibrate --hand DIR`. mcu/README.md walks through it.";

/// Arguments of `regrasp servos`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// What to do.
    #[command(subcommand)]
    pub command: ServosCommand,
    /// Serial port of the controller's host link (e.g. /dev/ttyUSB0, or QEMU's /dev/pts/N).
    #[arg(long, value_name = "PORT", global = true, default_value = "")]
    pub port: String,
    /// Baud rate of the host link.
    #[arg(long, default_value_t = regrasp_protocol::rates::HOST_BAUD, value_name = "B", global = true)]
    pub baud: u32,
    /// Wait this long for each answer before sending the request again.
    #[arg(long, default_value_t = 500, value_name = "T", global = true)]
    pub timeout_ms: u64,
    /// Attempts per request before giving up on a silent controller.
    #[arg(long, default_value_t = 8, value_name = "N", global = true, value_parser = clap::value_parser!(u8).range(1..))]
    pub attempts: u8,
    /// Print one JSON document to stdout (human lines and prompts go to stderr).
    #[arg(long, global = true)]
    pub json: bool,
}

/// The `regrasp servos` subcommands.
#[derive(clap::Subcommand, Debug)]
pub enum ServosCommand {
    /// Lists the servos that answer: id, model, firmware, position, temperature, voltage, status.
    Scan {
        /// Ids to try, as FIRST-LAST (1-127 takes about 2 s; a silent id costs two bus timeouts).
        #[arg(long, default_value = "1-127", value_name = "FIRST-LAST")]
        ids: String,
    },
    /// Gives servo OLD the id NEW, written to its flash (refused when NEW already answers).
    SetId {
        /// The servo's id now (1 for a new servo).
        old: u8,
        /// Its new id, 1-127.
        new: u8,
    },
    /// Calibrates servos.toml: zero offsets from the URDF zero pose, then each joint's direction.
    ///
    /// Torque goes off on every servo. Hold the hand in the URDF's zero pose and press Enter:
    /// the servos' present positions become the joints' `zero_offset`s. Then, joint by joint,
    /// move the named joint by hand in its positive direction (at least 5 degrees) and press
    /// Enter: the sign of the change is its `direction`. servos.toml is replaced atomically
    /// (the old one kept as servos.toml.bak) only if every joint's range still fits the
    /// servo's +-150 degrees with its new offset.
    Calibrate {
        /// The hand's directory (holding servos.toml and its URDF).
        #[arg(long, value_name = "DIR")]
        hand: PathBuf,
    },
    /// Moves servo ID to DEG degrees (torque on first).
    Move {
        /// The servo.
        id: u8,
        /// Goal, degrees within +-150.
        #[arg(allow_negative_numbers = true)]
        deg: f64,
        /// Time to get there.
        #[arg(long, default_value_t = 1000, value_name = "MS")]
        time_ms: u32,
    },
    /// Torque on or off, for one servo (--id) or all.
    Torque {
        /// on, off or brake.
        #[arg(value_parser = ["on", "off", "brake"])]
        mode: String,
        /// Only this servo (default: every servo).
        #[arg(long)]
        id: Option<u8>,
    },
}

fn open(args: &Args) -> Result<Session<SerialTransport>, CliError> {
    if args.port.is_empty() {
        return Err(CliError::input(
            "--port is required: the controller's serial port (e.g. /dev/ttyUSB0)",
        ));
    }
    super::push::check_port(&args.port)?;
    let transport = SerialTransport::open(&args.port, args.baud)
        .map_err(|e| super::push::open_error(&args.port, e))?;
    let mut session = Session::new(
        transport,
        SessionConfig {
            timeout: Duration::from_millis(args.timeout_ms.max(1)),
            attempts: args.attempts,
            ..SessionConfig::default()
        },
    );
    session.hello().map_err(CliError::failed)?;
    Ok(session)
}

fn failed(e: BringUpError) -> CliError {
    match e {
        BringUpError::BadArgument(_) | BringUpError::Taken { .. } => CliError::input(e),
        BringUpError::Session(SessionError::Refused {
            reason: Refusal::BadServoArgument,
            ..
        }) => CliError::input(e),
        other => CliError::failed(other),
    }
}

/// One servo as JSON.
pub fn report_json(r: &ServoReport) -> serde_json::Value {
    json!({
        "id": r.id,
        "model": model_name(r.model),
        "model_number": r.model,
        "firmware": r.firmware,
        "position_deg": f64::from(r.position) / 10.0,
        "speed_dps": r.speed,
        "current_ma": r.current,
        "temperature_c": r.temperature,
        "voltage_v": f64::from(r.voltage) / 100.0,
        "torque": match r.torque { 0 => "off", 1 => "on", 2 => "brake", _ => "unknown" },
        "status": status_names(r),
    })
}

fn report_line(r: &ServoReport) -> String {
    let flags = status_names(r);
    format!(
        "servo {:3}: {} firmware {}, at {:+7.1} deg, {} C, {:.2} V, torque {}{}",
        r.id,
        model_name(r.model),
        r.firmware,
        f64::from(r.position) / 10.0,
        r.temperature,
        f64::from(r.voltage) / 100.0,
        match r.torque {
            0 => "off",
            1 => "on",
            2 => "brake",
            _ => "?",
        },
        if flags.is_empty() {
            String::new()
        } else {
            format!(", status: {}", flags.join(", "))
        }
    )
}

fn parse_ids(text: &str) -> Result<std::ops::RangeInclusive<u8>, CliError> {
    let bad = || CliError::input(format!("--ids {text}: expected FIRST-LAST within 1-127"));
    let (a, b) = text.split_once('-').unwrap_or((text, text));
    let (a, b): (u8, u8) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if a < 1 || b > 127 || a > b {
        return Err(bad());
    }
    Ok(a..=b)
}

/// Runs `regrasp servos`.
pub fn run(args: &Args) -> Result<(), CliError> {
    // The readable lines; with --json they go to stderr and stdout holds the document alone.
    let say = |line: &str| {
        if args.json {
            crate::output::error_line(line);
        } else {
            let _ = crate::output::println(line);
        }
    };
    match &args.command {
        ServosCommand::Scan { ids } => {
            let range = parse_ids(ids)?;
            let mut session = open(args)?;
            let mut bus = ServoBus::new(&mut session);
            let found = bringup::scan(&mut bus, range.clone()).map_err(failed)?;
            for r in &found {
                say(&report_line(r));
            }
            say(&format!(
                "{} servo(s) answer among ids {}-{}",
                found.len(),
                range.start(),
                range.end()
            ));
            if args.json {
                let servos: Vec<_> = found.iter().map(report_json).collect();
                crate::output::println(&json!({ "servos": servos }).to_string())?;
            }
        }
        ServosCommand::SetId { old, new } => {
            let mut session = open(args)?;
            let mut bus = ServoBus::new(&mut session);
            let report =
                bringup::set_id(&mut bus, *old, *new, SetIdTiming::default()).map_err(failed)?;
            say(&format!(
                "servo {old} is now servo {new} (written to its flash)"
            ));
            say(&report_line(&report));
            if args.json {
                crate::output::println(
                    &json!({ "old": old, "new": new, "servo": report_json(&report) }).to_string(),
                )?;
            }
        }
        ServosCommand::Move { id, deg, time_ms } => {
            if !(deg.is_finite() && (-150.0..=150.0).contains(deg)) {
                return Err(CliError::input(format!(
                    "{deg} degrees is outside the servo's +-150"
                )));
            }
            let position = (deg * 10.0).round() as i16;
            let time_10ms = u16::try_from(time_ms.div_ceil(10)).unwrap_or(u16::MAX);
            let mut session = open(args)?;
            let mut bus = ServoBus::new(&mut session);
            bus.expect(*id).map_err(failed)?;
            bus.torque(*id, 1).map_err(failed)?;
            bus.move_to(*id, position, time_10ms).map_err(failed)?;
            std::thread::sleep(Duration::from_millis(u64::from(*time_ms)));
            let report = bus.expect(*id).map_err(failed)?;
            say(&format!("servo {id} sent to {deg:+.1} deg"));
            say(&report_line(&report));
            if args.json {
                crate::output::println(
                    &json!({ "goal_deg": deg, "servo": report_json(&report) }).to_string(),
                )?;
            }
        }
        ServosCommand::Torque { mode, id } => {
            let code = match mode.as_str() {
                "off" => 0,
                "on" => 1,
                _ => 2,
            };
            let mut session = open(args)?;
            let mut bus = ServoBus::new(&mut session);
            if let Some(id) = id {
                bus.expect(*id).map_err(failed)?;
            }
            bus.torque(id.unwrap_or(ALL_SERVOS), code).map_err(failed)?;
            let whom = id.map_or("every servo".to_string(), |id| format!("servo {id}"));
            say(&format!("torque {mode}: {whom}"));
            if args.json {
                crate::output::println(&json!({ "torque": mode, "id": id }).to_string())?;
            }
        }
        ServosCommand::Calibrate { hand } => calibrate(args, hand)?,
    }
    Ok(())
}

fn prompt(text: &str, input: &mut impl BufRead) -> Result<(), CliError> {
    crate::output::error_line(text);
    let mut line = String::new();
    match input.read_line(&mut line) {
        Ok(0) => Err(CliError::input(
            "calibration cancelled: standard input ended before Enter",
        )),
        Ok(_) => Ok(()),
        Err(e) => Err(CliError::failed(format!("reading standard input: {e}"))),
    }
}

fn calibrate(args: &Args, hand_dir: &std::path::Path) -> Result<(), CliError> {
    let map_path = if hand_dir.is_dir() {
        hand_dir.join(MAP_FILE)
    } else {
        hand_dir.to_path_buf()
    };
    let hand = HandModel::load(&map_path).map_err(CliError::input)?;
    let map_text = std::fs::read_to_string(&map_path)
        .map_err(|e| CliError::input(format!("{}: {e}", map_path.display())))?;
    let mut session = open(args)?;
    let mut bus = ServoBus::new(&mut session);
    let joints = hand.joints();
    // Every servo must answer before anything changes.
    for j in joints {
        bus.expect(j.servo.id).map_err(failed)?;
    }
    bus.torque(ALL_SERVOS, 0).map_err(failed)?;
    let stdin = std::io::stdin();
    let mut input = stdin.lock();
    prompt(
        &format!(
            "torque is off on all {} servos. Hold the hand in its URDF zero pose, then press Enter.",
            joints.len()
        ),
        &mut input,
    )?;
    let mut zeros = Vec::with_capacity(joints.len());
    for j in joints {
        zeros.push(bus.expect(j.servo.id).map_err(failed)?.position);
    }
    let mut calibration = Vec::with_capacity(joints.len());
    for (j, &zero) in joints.iter().zip(&zeros) {
        prompt(
            &format!(
                "joint {} (servo {}): move it by hand in its positive direction, at least 5 degrees, then press Enter.",
                j.name, j.servo.id
            ),
            &mut input,
        )?;
        let moved = bus.expect(j.servo.id).map_err(failed)?.position;
        let direction = direction_of(&j.name, zero, moved).map_err(CliError::input)?;
        calibration.push(JointCalibration {
            joint: j.name.clone(),
            servo: j.servo.id,
            zero_offset: zero,
            direction,
        });
    }
    let new_text = apply_calibration(&map_text, &calibration)
        .map_err(|e| CliError::input(format!("{}: {e}", map_path.display())))?;
    check_calibrated_map(&map_path, &new_text).map_err(CliError::input)?;
    let backup = write_with_backup(&map_path, &new_text).map_err(failed)?;
    let say = |line: &str| {
        if args.json {
            crate::output::error_line(line);
        } else {
            let _ = crate::output::println(line);
        }
    };
    for c in &calibration {
        say(&format!(
            "{:<20} servo {:3}: zero_offset {:+5}, direction {:+}",
            c.joint,
            c.servo,
            c.zero_offset,
            c.direction.sign()
        ));
    }
    say(&format!(
        "wrote {} (the previous map is {})",
        map_path.display(),
        backup.display()
    ));
    if args.json {
        let joints: Vec<_> = calibration
            .iter()
            .map(|c| {
                json!({
                    "joint": c.joint,
                    "servo": c.servo,
                    "zero_offset": c.zero_offset,
                    "direction": c.direction.sign(),
                })
            })
            .collect();
        crate::output::println(
            &json!({ "map": map_path, "backup": backup, "joints": joints }).to_string(),
        )?;
    }
    Ok(())
}
