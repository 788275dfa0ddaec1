//! The end-to-end rig of the upload tests: the example plan, what the host simulates of it,
//! and the firmware in QEMU with its servo bus captured to a file; and the comparison of a
//! captured run with the simulation, tick for tick (`e2e_push`, `link_noise`).
//!
//! Emulated time is not compared at all. The firmware steps every plan tick exactly once, in
//! order (see `mcu/src/app.rs`), so the *sequence* of goal vectors on the bus is what the
//! simulation computes, whatever the host's scheduling. The QEMU board keeps a real line's
//! time, on which 20 servos' goals take 9.4 ms of each 10 ms tick: when a busy host makes the
//! emulated controller late, a tick's goal packet can be superseded by the next one before the
//! line is free, as on a real bus. A tick may be missing from the bus only so, and the
//! firmware's own count of superseded packets must equal the missing ticks.

use std::path::{Path, PathBuf};
use std::thread;
use std::time::{Duration, Instant};

use regrasp_host::plan::simulate::simulate;
use regrasp_host::plan::{example_plan, Plan};

use crate::emulator::{tools, Emulator, Scratch, ServoLine};
use crate::qemu::{self, Images};
use crate::servo_bus::{decode, walk_per_manual, Decoded};

/// The firmware in QEMU with its servo bus captured to a file: the shared [`Emulator`], and
/// the capture read back.
pub struct Rig {
    pub emu: Emulator,
    pub bus: PathBuf,
}

impl std::ops::Deref for Rig {
    type Target = Emulator;
    fn deref(&self) -> &Emulator {
        &self.emu
    }
}

/// The example plan, what the host simulates of it, its servo ids, and the firmware in QEMU
/// waiting for it (under `-icount` when `icount`), its bus captured in `scratch`.
/// (Destructured with `scratch` first and `rig` last, so that the emulator, which writes the
/// capture into the scratch directory, is dropped first.)
pub struct ExampleRun {
    pub scratch: Scratch,
    pub images: Images,
    pub plan: Plan,
    pub sim: Vec<Vec<i16>>,
    pub ids: Vec<u8>,
    pub rig: Rig,
}

impl ExampleRun {
    /// `None` when the QEMU tests are skipped.
    pub fn start(name: &str, icount: bool) -> Option<Self> {
        let (images, qemu_bin) = tools()?;
        let scratch = Scratch::new(&format!("e2e-{name}"));
        let plan = example_plan();
        let sim = simulated_goals(&plan);
        let ids = servo_ids(&plan);
        let rig = Rig::start(
            &qemu_bin,
            &images.elf("regrasp-mcu"),
            scratch.path("bus.bin"),
            icount,
        );
        Some(Self {
            scratch,
            images,
            plan,
            sim,
            ids,
            rig,
        })
    }
}

impl Rig {
    pub fn start(qemu_bin: &Path, elf: &Path, bus: PathBuf, icount: bool) -> Self {
        let emu = Emulator::start(qemu_bin, elf, ServoLine::Capture(bus.clone()), icount);
        Self { emu, bus }
    }

    pub fn bus(&self) -> Decoded {
        decode(&self.bus_bytes())
    }

    pub fn bus_bytes(&self) -> Vec<u8> {
        std::fs::read(&self.bus).unwrap_or_default()
    }

    /// The capture once the run's last tick is on it: it ends at a packet boundary and its
    /// goal packets (for servos `ids`) end with at least as many copies of the simulation's
    /// last pose as the simulation ends with. The firmware logs the end of a run when the
    /// player finishes, while the last tick's goal packet may still wait for the line (the
    /// QEMU board keeps a real line's time) or be leaving USART2 byte by byte, so a capture
    /// read right then can lack it or stop inside it: an artefact of reading, not a fault of
    /// the firmware. Waits for that event, bounded by [`qemu::EVENT_WAIT_LIMIT`]; a capture
    /// that never gets there is returned as it is, for the comparison to report.
    pub fn settled_bus_bytes(&self, ids: &[u8], sim: &[Vec<i16>]) -> Vec<u8> {
        let Some(last) = sim.last() else {
            return self.bus_bytes();
        };
        let wanted = sim.iter().rev().take_while(|g| *g == last).count();
        let end = Instant::now() + qemu::EVENT_WAIT_LIMIT;
        loop {
            let bytes = self.bus_bytes();
            let complete = match walk_per_manual(&bytes, true) {
                Ok(packets) => {
                    let at_boundary = packets.last().map_or(0, |p| p.start + p.len) == bytes.len();
                    let goals = decode(&bytes).goal_vectors(ids);
                    let trailing = goals
                        .iter()
                        .rev()
                        .take_while(|g| g.as_ref() == Some(last))
                        .count();
                    at_boundary && trailing >= wanted
                }
                // Not a cut: a fault the strict walk names.
                Err(_) => true,
            };
            if complete || Instant::now() >= end {
                return bytes;
            }
            thread::sleep(Duration::from_millis(20));
        }
    }
}

/// The plan's servo ids, in joint order.
pub fn servo_ids(plan: &Plan) -> Vec<u8> {
    plan.view()
        .header()
        .joints()
        .iter()
        .map(|j| j.servo_id)
        .collect()
}

/// The host's simulation: the goals of every tick, from the start of the run to the finish.
pub fn simulated_goals(plan: &Plan) -> Vec<Vec<i16>> {
    let sim = simulate(plan, 115_200).expect("the example plan simulates");
    assert!(sim.checks.ok, "the host's simulation fails its own checks");
    sim.ticks
        .expect("per-tick records")
        .into_iter()
        .map(|t| t.goals)
        .collect()
}

/// How a run's goal packets line up with the simulation's ticks.
#[derive(Debug)]
pub struct Alignment {
    /// Leading first poses in the simulation.
    pub sim_lead: usize,
    /// Leading first poses on the bus: held from arm until start, then the simulation's lead
    /// but for any of its ticks superseded (invisible among the identical poses).
    pub bus_lead: usize,
    /// For each goal packet after the bus's lead, the simulated tick it is, while the plan
    /// plays (packets after the simulation's last tick are not in it).
    pub ticks: Vec<usize>,
    /// Simulated ticks after the lead that no goal packet carried, before the last one sent.
    pub skipped: usize,
}

/// Lines one run's goal packets up with the simulation. The firmware holds the first pose
/// from arm until start, and the last pose after the finish, so the bus stream must be: the
/// first pose some number of times (at least as often as the simulation starts with it), then
/// the simulation's ticks after its leading first poses, in order, then only the last pose. A
/// tick may be missing only when its goal packet was superseded: the next tick's goals
/// replaced it while the line was still busy (20 servos' goals hold a 115200-baud line 9.4 ms
/// of each 10 ms tick, and the QEMU board keeps that time), which happens when the emulated
/// controller runs late because the host is busy. The firmware counts every supersession; the
/// callers check [`Alignment::skipped`] against its count, so a packet lined up with the wrong
/// tick cannot pass.
pub fn align_with_simulation(goals: &[Option<Vec<i16>>], sim: &[Vec<i16>]) -> Alignment {
    let first = &sim[0];
    let last = sim.last().unwrap();
    let goals: Vec<&Vec<i16>> = goals
        .iter()
        .enumerate()
        .map(|(k, g)| {
            g.as_ref()
                .unwrap_or_else(|| panic!("goal packet {k} is not for the plan's servos in order"))
        })
        .collect();
    let sim_lead = sim.iter().take_while(|g| *g == first).count();
    let bus_lead = goals.iter().take_while(|g| **g == first).count();
    let mut ticks = Vec::new();
    let mut next = sim_lead;
    let mut skipped = 0;
    for (k, bus) in goals[bus_lead..].iter().enumerate() {
        if next >= sim.len() {
            assert_eq!(
                *bus,
                last,
                "after the finish, goal packet {} is not the last pose",
                bus_lead + k
            );
            continue;
        }
        let Some(gap) = sim[next..].iter().position(|want| want == *bus) else {
            panic!(
                "goal packet {} is no simulated tick from {next} on: {bus:?} (tick {next}: {:?})",
                bus_lead + k,
                sim[next]
            );
        };
        skipped += gap;
        next += gap;
        ticks.push(next);
        next += 1;
    }
    Alignment {
        sim_lead,
        bus_lead,
        ticks,
        skipped,
    }
}

/// [`align_with_simulation`] for a run that played to its end: every simulated tick after the
/// lead is on the bus but for `superseded` (the firmware's own count for the run, see
/// [`assert_skips_are_supersessions`]). Returns the number of simulated ticks whose goal
/// packet is on the bus.
pub fn assert_run_matches_simulation(
    goals: &[Option<Vec<i16>>],
    sim: &[Vec<i16>],
    superseded: usize,
) -> usize {
    let a = align_with_simulation(goals, sim);
    assert_eq!(
        a.ticks.last().map(|t| t + 1),
        Some(sim.len()),
        "the bus ends before the simulation's last tick {}: {a:?}",
        sim.len() - 1
    );
    assert_skips_are_supersessions(&a, superseded);
    sim.len() - superseded
}

/// Every simulated tick missing from the bus is one of the `superseded` goal packets the
/// firmware counted: those after the lead exactly, and the rest of the count within the lead
/// (its ticks all carry the first pose, so a superseded one only shortens the bus's lead).
pub fn assert_skips_are_supersessions(a: &Alignment, superseded: usize) {
    let in_lead = superseded.checked_sub(a.skipped).unwrap_or_else(|| {
        panic!(
            "{} simulated ticks are missing from the bus, the firmware superseded only {superseded} goal packets",
            a.skipped
        )
    });
    assert!(
        in_lead <= a.sim_lead && a.bus_lead + in_lead >= a.sim_lead,
        "the bus starts with {} first poses, the simulation with {}; {in_lead} of the firmware's \
         {superseded} superseded packets are not after the lead",
        a.bus_lead,
        a.sim_lead
    );
}

/// The goal packets the firmware says it superseded in the first run that ended `how`
/// (`finished`, `e-stopped`, ...), from its log line `run ended HOW at plan tick T: N ticks,
/// G goal packets sent, S superseded`.
pub fn superseded_in_run(log: &str, how: &str) -> usize {
    let line = log
        .lines()
        .find(|l| l.contains(&format!("run ended {how}")))
        .unwrap_or_else(|| panic!("no run ended {how} in the firmware's log:\n{log}"));
    number_after(line, "goal packets sent, ").unwrap_or_else(|| panic!("no count in {line}"))
        as usize
}

pub fn number_after(text: &str, prefix: &str) -> Option<f64> {
    let rest = text.split(prefix).nth(1)?;
    rest.split(|c: char| !(c.is_ascii_digit() || c == '.'))
        .next()?
        .parse()
        .ok()
}

/// The comparison's own logic, without QEMU: poses are single-joint vectors.
#[cfg(test)]
mod tests {
    use super::{align_with_simulation, assert_run_matches_simulation};

    fn poses(v: &[i16]) -> Vec<Vec<i16>> {
        v.iter().map(|&p| vec![p]).collect()
    }

    fn bus(v: &[i16]) -> Vec<Option<Vec<i16>>> {
        v.iter().map(|&p| Some(vec![p])).collect()
    }

    #[test]
    fn ticks_missing_from_the_bus_pass_only_as_the_firmwares_superseded_packets() {
        // Simulated: lead of three first poses, then 1, 2, 3, 4. On the bus: a hold of two
        // first poses (one lead tick superseded), tick 2 superseded, the last pose held.
        let sim = poses(&[0, 0, 0, 1, 2, 3, 4]);
        let goals = bus(&[0, 0, 1, 3, 4, 4]);
        let a = align_with_simulation(&goals, &sim);
        assert_eq!(a.skipped, 1);
        assert_eq!(a.ticks, vec![3, 5, 6]);
        assert_eq!(assert_run_matches_simulation(&goals, &sim, 2), 5);
    }

    #[test]
    #[should_panic(expected = "the firmware superseded only 0")]
    fn a_tick_missing_without_a_supersession_fails() {
        let sim = poses(&[0, 1, 2, 3]);
        assert_run_matches_simulation(&bus(&[0, 0, 1, 3]), &sim, 0);
    }

    #[test]
    #[should_panic(expected = "no simulated tick")]
    fn a_goal_the_simulation_never_had_fails() {
        let sim = poses(&[0, 1, 2, 3]);
        assert_run_matches_simulation(&bus(&[0, 1, 7, 3]), &sim, 1);
    }

    #[test]
    #[should_panic(expected = "not after the lead")]
    fn a_supersession_count_the_lead_cannot_hold_fails() {
        // Two lead ticks cannot hide three supersessions.
        let sim = poses(&[0, 0, 1, 2]);
        assert_run_matches_simulation(&bus(&[0, 0, 1, 2]), &sim, 3);
    }
}
