//! `regrasp plan FILE.csv [--hand HAND] -o PLAN`: recognition (section 5), refinement (6.1),
//! mapping (6.2) and compilation into the controller's compact plan, with the round-trip check
//! the paper does not have: the robot's own trajectory is run through forward kinematics, its
//! writhe matrices against the pen are recognised by the same pipeline, and the plan is written
//! only if the robot performs the human's primitive sequence (exit status 3 otherwise, naming
//! the first divergence, unless `--force`).

use crate::capture::CaptureReader;
use crate::error::CliError;
use crate::hand::HandModel;
use crate::mapping::compile::compile;
use crate::mapping::refine::{refine, RefineConfig, RefineReport, Rule};
use crate::mapping::roundtrip::{RoundTrip, Verdict};
use crate::mapping::{MappingConfig, Trajectory};
use crate::plot;
use crate::recognize::{recognize, Options, Recognition};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The default hand, built into the binary so `regrasp plan` works from any directory:
/// the paper's kind of hand, 20 joints on RS303MR servos (`hands/rs303-20dof`).
const DEFAULT_MAP: &str = include_str!("../../../hands/rs303-20dof/servos.toml");
const DEFAULT_URDF: &str = include_str!("../../../hands/rs303-20dof/hand.urdf");

/// Arguments of `regrasp plan`.
#[derive(clap::Args, Debug)]
#[command(after_help = "\
HAND is a hand directory holding servos.toml (the servo map, which names its URDF) or the path
of such a servos.toml; the shipped hands are hands/rs303-20dof (default, built in) and
hands/quad-16dof. The servo map gives per joint the servo id, zero offset, direction and usable
range, and per finger the contact region [l_min, l_max] and which links form its strand.

Exit status: 0 plan written; 2 bad input (capture, hand model); 3 the round trip diverged
(nothing written unless --force); 1 anything else (mapping failed, output not writable).")]
pub struct Args {
    /// The demonstration (SPEC CSV).
    pub file: PathBuf,
    /// The robot hand: a directory with servos.toml + URDF, or the servos.toml itself.
    #[arg(long, value_name = "HAND")]
    pub hand: Option<PathBuf>,
    /// Where to write the plan (binary plan container, see `regrasp simulate --help`).
    #[arg(short = 'o', long = "out", value_name = "PLAN")]
    pub out: PathBuf,
    /// Controller tick rate of the plan, Hz.
    #[arg(long, value_name = "HZ", default_value_t = 100)]
    pub tick_hz: u16,
    /// Plan id written into the plan header.
    #[arg(long, value_name = "ID", default_value_t = 1)]
    pub plan_id: u32,
    /// Write the plan even when the round trip diverges.
    #[arg(long)]
    pub force: bool,
    /// Print a JSON summary instead of the readable report.
    #[arg(long)]
    pub json: bool,
    /// Write figure 18 (refinement), the joint trajectories with their limits and the target
    /// versus achieved writhe of every IK solve (writhe_fit.svg) into DIR.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// What the controller's execution monitor does when the grasp diverges from the plan:
    /// report it and keep playing, hold the current pose, or retreat to the last pose where
    /// the grasp was as expected and hold there.
    #[arg(long, value_enum, value_name = "POLICY", default_value_t = OnDivergence::Report)]
    pub on_divergence: OnDivergence,
    /// Leave the monitor's sections (finger kinematics, pen pose, expected grasp states) out.
    #[arg(long)]
    pub no_monitor: bool,
}

/// The divergence policy, as the command line names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum OnDivergence {
    /// Report and keep playing.
    Report,
    /// Stop at the current pose, torque on.
    Hold,
    /// Play back to the last tick where the grasp was as expected, then hold.
    Retreat,
}

impl OnDivergence {
    fn policy(self) -> regrasp_core::monitor::DivergencePolicy {
        use regrasp_core::monitor::DivergencePolicy;
        match self {
            OnDivergence::Report => DivergencePolicy::ReportOnly,
            OnDivergence::Hold => DivergencePolicy::Hold,
            OnDivergence::Retreat => DivergencePolicy::Retreat,
        }
    }
}

/// Compiles `planned` into a plan for `hand`, with the execution monitor's sections
/// (kinematics of the three fingers, the pen pose, the expected grasp states predicted by the
/// controller's own monitor code on a servo model) unless `policy` is `None`. Returns the plan
/// and the number of expected states.
pub fn compile_plan(
    planned: &Planned,
    hand: &HandModel,
    tick_hz: u16,
    plan_id: u32,
    policy: Option<regrasp_core::monitor::DivergencePolicy>,
) -> Result<(crate::plan_file::Plan, usize), CliError> {
    let plan = compile(hand, &planned.trajectory, tick_hz, plan_id)
        .map_err(|e| CliError::failed(format!("compiling the plan: {e}")))?;
    let Some(policy) = policy else {
        return Ok((plan, 0));
    };
    let pen = [regrasp_core::monitor::PenPhase {
        start: 0,
        pose: crate::monitor_plan::pen_pose(&planned.trajectory.pen),
    }];
    let mut options = crate::monitor_plan::MonitorOptions::default();
    options.config.policy = policy;
    let (plan, expected) = crate::monitor_plan::attach_monitor(&plan, hand, &pen, &options)
        .map_err(|e| CliError::failed(format!("the plan's monitor sections: {e}")))?;
    Ok((plan, expected.len()))
}

/// Everything `regrasp plan` computed, for the demo and tests.
pub struct Planned {
    /// The human's recognition.
    pub recognition: Recognition,
    /// Refined task and what refinement changed.
    pub refined: crate::task::TaskModel,
    /// The report of refinement.
    pub refine_report: RefineReport,
    /// The robot trajectory.
    pub trajectory: Trajectory,
    /// The round trip.
    pub round_trip: RoundTrip,
    /// Which mapping objective was chosen (`mapping::select`).
    pub variant: crate::mapping::select::Variant,
    /// Where the chosen mapping put the pen.
    pub pen: crate::mapping::select::PenChoice,
    /// Whether eq. 18 and the clearance guard hold along the whole trajectory.
    pub safe: bool,
}

/// Loads `--hand` (or the built-in default).
pub fn load_hand(path: Option<&Path>) -> Result<HandModel, CliError> {
    match path {
        Some(p) => HandModel::load(p).map_err(|e| CliError::input(format!("--hand: {e}"))),
        None => HandModel::from_strings(
            DEFAULT_MAP,
            Path::new("hands/rs303-20dof/servos.toml"),
            DEFAULT_URDF,
            Path::new("hands/rs303-20dof/hand.urdf"),
        )
        .map_err(|e| CliError::failed(format!("built-in hand: {e}"))),
    }
}

/// Refines, maps and round-trips a recognised demonstration on `hand`.
pub fn plan_recognition(
    recognition: Recognition,
    hand: &HandModel,
    options: &Options,
) -> Result<Planned, CliError> {
    let (refined, refine_report) = refine(&recognition.task, hand, &RefineConfig::default());
    let cfg = MappingConfig::for_hand(hand, refined.finger_segments, refined.pen_segments);
    let rate = recognition.report.rate_hz.clamp(10.0, 240.0);
    let selected = crate::mapping::select::map_verified(hand, &refined, &cfg, rate, options)
        .map_err(|e| CliError::failed(format!("mapping onto {}: {e}", hand.name())))?;
    Ok(Planned {
        recognition,
        refined,
        refine_report,
        trajectory: selected.trajectory,
        round_trip: selected.round_trip,
        variant: selected.variant,
        pen: selected.pen,
        safe: selected.safe,
    })
}

/// A readable account of the mapping: refinement changes, IK residuals per primitive and
/// the round-trip verdict.
/// `each_change`: list every refinement change (otherwise only their count per rule).
pub fn summary(planned: &Planned, hand: &HandModel, each_change: bool) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "robot hand: {} ({} joints)",
        hand.name(),
        hand.joints().len()
    );
    let report = &planned.refine_report;
    let per_rule: Vec<String> = [
        (Rule::Constraint1, "constraint 1"),
        (Rule::Constraint2, "constraint 2"),
        (Rule::Constraint3, "constraint 3"),
        (Rule::MinorContacts, "minor contacts"),
        (Rule::Continuity, "continuity"),
    ]
    .iter()
    .map(|&(rule, name)| format!("{name}: {}", report.by_rule(rule).count()))
    .collect();
    let _ = writeln!(
        s,
        "refinement: {} change(s) ({}), {} posture(s) skipped",
        report.changes.len(),
        per_rule.join(", "),
        report.skipped.len()
    );
    for c in report.changes.iter().filter(|_| each_change) {
        let _ = writeln!(
            s,
            "  primitive {} {:?} {:<6} {:?} {:?}: {:+.3} -> {:+.3}",
            c.primitive + 1,
            c.end,
            c.finger.to_string(),
            c.rule,
            c.parameter,
            c.before,
            c.after
        );
    }
    let traj = &planned.trajectory;
    let _ = writeln!(
        s,
        "trajectory: {:.2} s, {} waypoints, peak speed {:.0}% of the joints' limits",
        traj.duration(),
        traj.waypoints.len(),
        100.0 * traj.max_speed_ratio(hand)
    );
    for p in &traj.primitives {
        let worst = p
            .steps
            .iter()
            .map(|st| st.relative_residual)
            .fold(0.0f64, f64::max);
        let iterations: usize = p.steps.iter().map(|st| st.iterations).sum();
        let _ = writeln!(
            s,
            "  {}. {:<9} {:<6} {} IK solves, {} iterations, worst |t_d - t(r)|/|t_d| = {:.3}",
            p.index + 1,
            p.primitive.to_string(),
            p.finger.to_string(),
            p.steps.len(),
            iterations,
            worst
        );
    }
    let _ = writeln!(
        s,
        "mapping objective: {}; pen pose: {}; eq. 18 and the clearance guard along the whole trajectory: {}",
        match planned.variant {
            crate::mapping::select::Variant::RecognitionGoals =>
                "writhe target with contact and feature goals",
            crate::mapping::select::Variant::PaperObjective => "the paper's writhe objective alone",
        },
        planned.pen.describe(),
        if planned.safe { "hold" } else { "VIOLATED" }
    );
    let rt = &planned.round_trip;
    let _ = writeln!(
        s,
        "round trip: the robot's trajectory, recognised ({} frames): {} primitive(s) vs the human's {}",
        rt.frames,
        rt.found.len(),
        rt.expected.len()
    );
    let _ = write!(s, "verdict: {}", verdict_text(rt));
    s
}

/// One line on the round trip's verdict.
pub fn verdict_text(rt: &RoundTrip) -> String {
    match &rt.verdict {
        Verdict::Same => "the robot performs the human's primitive sequence".to_string(),
        Verdict::Diverged {
            index,
            expected,
            found,
        } => {
            let show = |s: &Option<crate::mapping::roundtrip::Step>| match s {
                Some(s) => format!(
                    "{} of the {} ({} -> {})",
                    s.primitive, s.finger, s.from, s.to
                ),
                None => "nothing".to_string(),
            };
            format!(
                "DIVERGED at primitive {}: the human does {}, the robot {}",
                index + 1,
                show(expected),
                show(found)
            )
        }
    }
}

/// Runs `regrasp plan`.
pub fn run(args: &Args) -> Result<(), CliError> {
    let hand = load_hand(args.hand.as_deref())?;
    let options = Options::default();
    let reader = CaptureReader::open(&args.file)
        .map_err(|e| CliError::input(format!("{}: {e}", args.file.display())))?;
    let recognition = recognize(reader, &options)
        .map_err(|e| CliError::input(format!("{}: {e}", args.file.display())))?;
    let planned = plan_recognition(recognition, &hand, &options)?;
    let same = planned.round_trip.verdict == Verdict::Same && planned.safe;

    if let Some(dir) = &args.plot {
        write_plots(dir, &planned, &hand)?;
    }
    if args.json {
        let doc = serde_json::json!({
            "hand": hand.name(),
            "primitives": planned.recognition.report.primitives.len(),
            "duration_s": planned.trajectory.duration(),
            "waypoints": planned.trajectory.waypoints.len(),
            "refinement_changes": planned.refine_report.changes,
            "mapping_objective": planned.variant,
            "pen_pose": planned.pen,
            "safe": planned.safe,
            "round_trip": {
                "same": same,
                "verdict": verdict_text(&planned.round_trip),
                "expected": planned.round_trip.expected.len(),
                "found": planned.round_trip.found.len(),
            },
            "plan": if same || args.force { Some(args.out.display().to_string()) } else { None },
        });
        println!("{doc}");
    } else {
        println!("{}", summary(&planned, &hand, true));
    }
    if !same && !args.force {
        let why = if planned.safe {
            verdict_text(&planned.round_trip)
        } else {
            "a finger passes closer to the pen than its guard distance along the trajectory"
                .to_string()
        };
        return Err(CliError::Verification(format!(
            "{why}; no plan written (use --force to write it anyway)"
        )));
    }
    let policy = (!args.no_monitor).then(|| args.on_divergence.policy());
    let (plan, expected) = compile_plan(&planned, &hand, args.tick_hz, args.plan_id, policy)?;
    plan.write(&args.out)
        .map_err(|e| CliError::failed(format!("{}: {e}", args.out.display())))?;
    if !args.json {
        if policy.is_some() {
            println!(
                "plan written to {} (with the execution monitor: {expected} expected grasp states, on divergence: {:?})",
                args.out.display(),
                args.on_divergence
            );
        } else {
            println!("plan written to {}", args.out.display());
        }
    }
    Ok(())
}

/// Figure 18, the joint trajectories and the target versus achieved writhe into `dir`.
pub fn write_plots(dir: &Path, planned: &Planned, hand: &HandModel) -> Result<(), CliError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| CliError::failed(format!("{}: {e}", dir.display())))?;
    plot::figure18(
        &dir.join("figure18.svg"),
        &planned.recognition.task,
        &planned.refined,
    )
    .map_err(CliError::failed)?;
    plot::joint_trajectories(&dir.join("joints.svg"), hand, &planned.trajectory)
        .map_err(CliError::failed)?;
    let series = plot::writhe_fit::WritheFitSeries::from_trajectory(
        &planned.trajectory,
        planned.refined.finger_segments,
        planned.refined.pen_segments,
    )
    .map_err(CliError::failed)?;
    // The band the round trip reads the robot's matrices with.
    let scale = crate::mapping::roundtrip::threshold_scale(hand);
    plot::writhe_fit::writhe_fit(
        &dir.join("writhe_fit.svg"),
        &series,
        crate::recognize::thresholds::DEFAULT_LOW * scale,
        crate::recognize::thresholds::DEFAULT_HIGH * scale,
    )
    .map_err(CliError::failed)
}
