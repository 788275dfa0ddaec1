//! `regrasp demo`: the whole pipeline on the built-in demonstration, with no input files.
//!
//! The demonstration is the Interdigital Step of the paper's section 7, generated in memory by
//! [`crate::synth::demo`] (a kinematic MediaPipe-proportioned hand walking a pen between its
//! fingers: index detaching, crossover, attaching, then thumb detaching, crossover, attaching),
//! with a fixed seed so every run prints the same thing. It runs through exactly the code that
//! `regrasp recognize` runs on a real capture, then checks the recognised primitives against the
//! generator's ground truth.
//!
//! Then the mapping half (section 6): refinement, IK in topology space onto the built-in robot
//! hand (`hands/rs303-20dof`), the round-trip check (the robot's own trajectory recognised by
//! the same pipeline), compilation into the controller's plan, and playback of that plan with
//! the controller's own player ([`super::simulate::simulate`]).
//!
//! `--out DIR` (default `regrasp-demo`) receives: `demonstration.csv` (the capture, SPEC CSV, to
//! feed `regrasp recognize` yourself), `truth.json`, `recognition.json` (the SPEC document),
//! `figure16.svg` (the paper's figure 16) and writhe-matrix heatmaps of the primitives' first and
//! last frames, `figure18.svg` (refinement), `joints.svg` (the robot's joint trajectories),
//! `demo.plan` (the compiled plan, for `regrasp simulate` / `regrasp push`), and `report.md`
//! tying them together.

use crate::capture::{CaptureWriter, Precision};
use crate::error::CliError;
use crate::plot;
use crate::recognize::{recognize_frames, Options, Recognition};
use crate::synth::{self, Demonstration};
use std::fmt::Write as _;
use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Arguments of `regrasp demo`.
#[derive(clap::Args, Debug)]
#[command(after_help = "\
Exit status: 0 when the recognised primitives equal the demonstration's ground truth,
1 when they do not (or an output cannot be written). The mapping's round-trip verdict is
reported; `regrasp plan` is the command that refuses a plan whose round trip diverges.

Example:
  regrasp demo --out /tmp/demo && ls /tmp/demo")]
pub struct Args {
    /// Directory for the report, the capture and the plots (created if missing).
    #[arg(long, value_name = "DIR", default_value = "regrasp-demo")]
    pub out: PathBuf,
    /// Print the recognition as the SPEC JSON document instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// Runs `regrasp demo`.
pub fn run(args: &Args) -> Result<(), CliError> {
    let demo = synth::demo().map_err(|e| CliError::failed(format!("built-in demo: {e}")))?;
    let options = Options::default();
    let rec = recognize_frames(demo.frames(), &options)
        .map_err(|e| CliError::failed(format!("recognising the built-in demo: {e}")))?;
    let verdict = compare_with_truth(&demo, &rec);

    fs::create_dir_all(&args.out).map_err(|e| io_error(&args.out, e))?;
    write_outputs(&args.out, &demo, &rec, &options, &verdict)?;
    let mapping = map_and_play(&args.out, rec.clone(), &options)?;
    append_report(&args.out, &mapping.text)?;

    if args.json {
        println!("{}", rec.report.to_json());
    } else {
        println!(
            "Built-in demonstration: {} ({} frames at {} Hz, hand size {}, landmark noise {} mm)\n",
            demo.sequence().name(),
            demo.len(),
            demo.config().rate_hz,
            demo.config().hand_size,
            demo.config().noise_mm,
        );
        print!("{}", rec.report.summary());
        println!("\n{}", verdict.text);
        println!(
            "\nMapping onto the robot hand (section 6):\n{}",
            mapping.text
        );
        println!(
            "Report, capture, plan and plots written to {}",
            args.out.display()
        );
    }
    if verdict.matches {
        Ok(())
    } else {
        Err(CliError::failed(
            "the recognised primitives differ from the demonstration's ground truth",
        ))
    }
}

/// Whether recognition found the primitives the generator scripted, and a readable account.
struct Verdict {
    matches: bool,
    text: String,
}

/// Compares primitive, major finger and states in order, and checks that every recognised
/// state change falls inside the scripted motion that caused it.
fn compare_with_truth(demo: &Demonstration, rec: &Recognition) -> Verdict {
    let truth = demo.truth();
    let got = &rec.report.primitives;
    let mut text = String::new();
    let mut matches = got.len() == truth.primitives.len();
    let _ = writeln!(
        text,
        "Ground truth: {} primitives; recognised: {}.",
        truth.primitives.len(),
        got.len()
    );
    for (k, want) in truth.primitives.iter().enumerate() {
        let line = match got.get(k) {
            Some(p) => {
                let same = p.primitive == want.primitive
                    && p.finger == want.finger
                    && p.initial_state == want.initial_state
                    && p.final_state == want.final_state;
                let inside = want.start <= p.event && p.event <= want.end;
                matches &= same && inside;
                format!(
                    "  {} {:<10} {:<6} state change at frame {:>4}, scripted motion {:>4}..{:<4} {}",
                    if same && inside { "ok  " } else { "DIFF" },
                    want.primitive.to_string(),
                    want.finger.to_string(),
                    p.event,
                    want.start,
                    want.end,
                    if inside { "" } else { "(outside the motion)" },
                )
            }
            None => format!(
                "  MISS {} of the {} (scripted motion {}..{})",
                want.primitive, want.finger, want.start, want.end
            ),
        };
        let _ = writeln!(text, "{}", line.trim_end());
    }
    let _ = write!(
        text,
        "Verdict: {}",
        if matches {
            "the recognised primitive sequence equals the ground truth."
        } else {
            "MISMATCH between recognition and ground truth."
        }
    );
    Verdict { matches, text }
}

/// The mapping half's account, for the terminal and the report.
struct MappingOutcome {
    text: String,
}

/// Refines, maps, round-trips, compiles and plays the recognised task; writes the plan and the
/// mapping plots into `dir`.
fn map_and_play(
    dir: &Path,
    rec: Recognition,
    options: &Options,
) -> Result<MappingOutcome, CliError> {
    let hand = super::plan::load_hand(None)?;
    let planned = super::plan::plan_recognition(rec, &hand, options)?;
    super::plan::write_plots(dir, &planned, &hand)?;
    let mut text = super::plan::summary(&planned, &hand, false);
    let (plan, expected) = super::plan::compile_plan(
        &planned,
        &hand,
        100,
        1,
        Some(regrasp_core::monitor::DivergencePolicy::ReportOnly),
    )?;
    let plan_path = dir.join("demo.plan");
    plan.write(&plan_path)
        .map_err(|e| io_error(&plan_path, e))?;
    let sim = super::simulate::simulate(&plan, 115_200)?;
    let _ = write!(
        text,
        "\nplan: {} keyframes, {} bytes with the execution monitor ({expected} expected grasp \
         states); played by the controller's player: {} ticks ({:.2} s), checks {}",
        sim.plan.keyframes,
        sim.plan.plan_bytes,
        sim.playback.ticks,
        sim.playback.duration_s,
        if sim.checks.ok { "passed" } else { "FAILED" }
    );
    let _ = writeln!(
        text,
        "\nupload at 115200 baud: {:.2} s of line time",
        sim.upload.seconds
    );
    Ok(MappingOutcome { text })
}

fn append_report(dir: &Path, mapping: &str) -> Result<(), CliError> {
    let path = dir.join("report.md");
    let mut md = fs::read_to_string(&path).map_err(|e| io_error(&path, e))?;
    let _ = writeln!(
        md,
        "\n## Mapping onto the robot hand\n\n```\n{mapping}```\n\n![figure 18](figure18.svg)\n\n![joints](joints.svg)\n\n![target versus achieved writhe](writhe_fit.svg)"
    );
    write_file(&path, &md)
}

fn io_error(path: &Path, e: impl std::fmt::Display) -> CliError {
    CliError::failed(format!("{}: {e}", path.display()))
}

fn write_file(path: &Path, contents: &str) -> Result<(), CliError> {
    fs::write(path, contents).map_err(|e| io_error(path, e))
}

fn write_outputs(
    dir: &Path,
    demo: &Demonstration,
    rec: &Recognition,
    options: &Options,
    verdict: &Verdict,
) -> Result<(), CliError> {
    let csv_path = dir.join("demonstration.csv");
    let file = fs::File::create(&csv_path).map_err(|e| io_error(&csv_path, e))?;
    let mut writer = CaptureWriter::new(BufWriter::new(file), Precision::Decimals(6))
        .map_err(|e| io_error(&csv_path, e))?;
    for frame in demo.frames() {
        writer.write(&frame).map_err(|e| io_error(&csv_path, e))?;
    }
    writer
        .finish()
        .and_then(|mut out| out.flush())
        .map_err(|e| io_error(&csv_path, e))?;

    let truth = serde_json::to_string_pretty(&demo.truth().to_json())
        .map_err(|e| CliError::failed(format!("ground truth as JSON: {e}")))?;
    write_file(&dir.join("truth.json"), &truth)?;
    write_file(&dir.join("recognition.json"), &rec.report.to_json())?;

    plot::figure16(&dir.join("figure16.svg"), rec).map_err(CliError::failed)?;
    let wanted = plot::default_heatmap_frames(rec);
    let heatmaps = plot::write_heatmaps(dir, rec, demo.frames(), &wanted, options)
        .map_err(CliError::failed)?;

    let mut md = String::new();
    let _ = writeln!(md, "# regrasp demo: {}\n", demo.sequence().name());
    let _ = writeln!(
        md,
        "{} frames at {} Hz, hand size {}, landmark noise {} mm, seed {}.\n",
        demo.len(),
        demo.config().rate_hz,
        demo.config().hand_size,
        demo.config().noise_mm,
        demo.config().seed
    );
    let _ = writeln!(md, "## Recognition\n\n```\n{}```\n", rec.report.summary());
    let _ = writeln!(
        md,
        "## Against the ground truth\n\n```\n{}\n```\n",
        verdict.text
    );
    let _ = writeln!(md, "## Figures\n\n![figure 16](figure16.svg)\n");
    for path in &heatmaps {
        if let Some(name) = path.file_name().and_then(|n| n.to_str()) {
            let _ = writeln!(md, "![{name}]({name})");
        }
    }
    write_file(&dir.join("report.md"), &md)
}
