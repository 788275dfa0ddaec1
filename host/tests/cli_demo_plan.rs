//! `regrasp demo` and `regrasp plan` as a user runs them: exit statuses, the files they promise,
//! and the plan refusal rule (exit 3, nothing written, unless `--force`).

use std::path::Path;
use std::process::Command;

fn regrasp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_regrasp"))
}

fn example() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/demos/interdigital_step.csv")
}

#[test]
fn demo_recognises_the_ground_truth_and_writes_every_promised_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = regrasp()
        .args(["demo", "--out"])
        .arg(dir.path())
        .output()
        .expect("run demo");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "demo failed: {stdout}");
    assert!(stdout.contains("Verdict: the recognised primitive sequence equals the ground truth."));
    assert!(stdout.contains("round trip:"), "{stdout}");
    for name in [
        "demonstration.csv",
        "truth.json",
        "recognition.json",
        "figure16.svg",
        "figure18.svg",
        "joints.svg",
        "writhe_fit.svg",
        "demo.plan",
        "report.md",
    ] {
        let path = dir.path().join(name);
        let len = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        assert!(len > 0, "{name} missing or empty");
    }
    // The written plan passes the controller-playback checks of `regrasp simulate`.
    let sim = regrasp()
        .arg("simulate")
        .arg(dir.path().join("demo.plan"))
        .output()
        .expect("run simulate");
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    // The plan carries the execution monitor, and the controller's monitor code run on the
    // simulated servos following it finds no divergence.
    let monitored = regrasp()
        .arg("simulate")
        .arg(dir.path().join("demo.plan"))
        .arg("--monitor")
        .output()
        .expect("run simulate --monitor");
    let report = String::from_utf8_lossy(&monitored.stdout);
    assert!(monitored.status.success(), "{report}");
    assert!(report.contains("0 diverged"), "{report}");
    // The capture the demo wrote is a valid SPEC file that recognises to the same primitives.
    let rec = regrasp()
        .arg("recognize")
        .arg(dir.path().join("demonstration.csv"))
        .arg("--json")
        .output()
        .expect("run recognize");
    assert!(rec.status.success());
    let doc: serde_json::Value = serde_json::from_slice(&rec.stdout).expect("json");
    assert_eq!(doc["primitives"].as_array().map(Vec::len), Some(6));
}

#[test]
fn plan_writes_only_a_round_tripped_plan_unless_forced() {
    let dir = tempfile::tempdir().expect("tempdir");
    let plan = dir.path().join("out.plan");
    let out = regrasp()
        .arg("plan")
        .arg(example())
        .arg("-o")
        .arg(&plan)
        .output()
        .expect("run plan");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    match out.status.code() {
        Some(0) => {
            assert!(stdout.contains("the robot performs the human's primitive sequence"));
            assert!(plan.exists());
        }
        Some(3) => {
            assert!(stderr.contains("DIVERGED at primitive"), "{stderr}");
            assert!(
                !plan.exists(),
                "a diverged plan was written without --force"
            );
            let forced = regrasp()
                .arg("plan")
                .arg(example())
                .arg("-o")
                .arg(&plan)
                .arg("--force")
                .output()
                .expect("run plan --force");
            assert!(forced.status.success());
            assert!(plan.exists());
        }
        other => panic!("unexpected exit {other:?}: {stderr}"),
    }
}

#[test]
fn plan_refuses_a_missing_hand_with_exit_status_2() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = regrasp()
        .arg("plan")
        .arg(example())
        .args(["--hand", "/nonexistent/hand", "-o"])
        .arg(dir.path().join("p.plan"))
        .output()
        .expect("run plan");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--hand"));
    assert!(out.stdout.is_empty());
}
