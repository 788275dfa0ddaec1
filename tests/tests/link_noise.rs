//! A noisy cable: the real `regrasp push --start` uploads the example plan to the real firmware
//! under QEMU through [`FaultProxy`], which drops, duplicates or bit-flips each byte, both
//! directions, each with probability `p`; then the captured servo bus is compared with the
//! host's simulation tick for tick ([`regrasp_tests::e2e`]).
//!
//! What must hold at every rate: the plan either plays exactly as simulated or nothing plays
//! (an upload is never half-applied). At `p` = 0.5 % (1.5 % of bytes damaged) every seed
//! uploads, starts and plays; at 3 % (9 %) the push fails and its message names the damaged
//! link with its counts, not a silent controller.
//!
//! The test run checks one seed at 0.5 % and one at 3 % (with a 4 s budget instead of the
//! default 120 s, so that giving up takes less long). The sweep of the closing notes (the
//! success rate and upload time per rate, 10 seeds each) is the same code:
//! `REGRASP_LINK_SWEEP=0,0.1,0.5,1,2,3 REGRASP_LINK_SEEDS=10 cargo test -p regrasp-tests
//! --test link_noise sweep -- --nocapture` (rates in percent per fault type), or
//! `scripts/link-sweep.sh`.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::process::Command;
use std::time::{Duration, Instant};

use regrasp_host::transport::fault::{FaultCounts, FaultRates};
use regrasp_tests::binary::regrasp_binary;
use regrasp_tests::e2e::{
    assert_run_matches_simulation, number_after, superseded_in_run, ExampleRun,
};
use regrasp_tests::fault_proxy::FaultProxy;
use regrasp_tests::qemu;

/// What became of the plan on the controller.
#[derive(Debug, PartialEq)]
enum Played {
    /// It played to its end exactly as simulated (`matched` ticks on the bus).
    Exactly { matched: usize },
    /// It was never started: no goal but the held pose went out.
    Nothing,
    /// Something else: the reason. Never acceptable.
    Wrongly(String),
}

/// One push through the noisy cable.
#[derive(Debug)]
struct Outcome {
    /// Whether `regrasp push` exited 0.
    pushed: bool,
    /// Its exit status.
    status: Option<i32>,
    /// Its last line of error output (the failure message), or empty.
    message: String,
    /// The upload's time as push reports it, seconds (`None` when it failed).
    upload_s: Option<f64>,
    /// Wall time of the whole push, seconds.
    push_s: f64,
    played: Played,
    /// Damage done host to controller, and back.
    faults: (FaultCounts, FaultCounts),
}

/// Pushes the example plan with `--start` through a cable damaging each byte with probability
/// `p` per fault type, seeded `seed`, and judges what the controller did. `None` when the QEMU
/// tests are skipped.
fn push_through_noise(p: f64, seed: u64, budget_s: Option<u32>) -> Option<Outcome> {
    let regrasp = regrasp_binary();
    let run = ExampleRun::start(&format!("noise-{seed}"), false)?;
    let plan_path = run.scratch.path("example.plan");
    run.plan.write(&plan_path).expect("the plan is written");
    let proxy =
        FaultProxy::start(&run.rig.pty, FaultRates::each(p), seed).expect("the proxy starts");
    let started = Instant::now();
    let mut push = Command::new(&regrasp);
    push.arg("push")
        .arg(&plan_path)
        .args(["--port", proxy.port(), "--start"]);
    if let Some(budget) = budget_s {
        push.args(["--budget", &budget.to_string()]);
    }
    let out = push.output().expect("regrasp runs");
    let push_s = started.elapsed().as_secs_f64();
    let faults = proxy.counts();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    // A failure: its message, and the end of the firmware's log, to tell what happened.
    let message = if out.status.success() {
        String::new()
    } else {
        let log = run.rig.log();
        let tail: Vec<&str> = log
            .lines()
            .rev()
            .filter(|l| !l.contains("heartbeat"))
            .take(12)
            .collect();
        format!(
            "{}\n    firmware: {}",
            stderr.lines().last().unwrap_or(""),
            tail.into_iter()
                .rev()
                .collect::<Vec<_>>()
                .join("\n    firmware: ")
        )
    };
    let played = judge(&run, out.status.success());
    Some(Outcome {
        pushed: out.status.success(),
        status: out.status.code(),
        message,
        upload_s: number_after(&stdout, "upload: "),
        push_s,
        played,
        faults,
    })
}

/// What the controller did with the plan: started (its log says so) and then played to its
/// end tick for tick as simulated, or never started with only the held pose on the bus.
fn judge(run: &ExampleRun, pushed: bool) -> Played {
    let emu = &run.rig;
    // A push that succeeded started the plan: wait for the log to say so (the log reader may
    // lag). One that failed may still have started it (its acknowledgement lost): give the
    // last request on the link a moment, then look; that start must then play exactly too.
    let started = if pushed {
        emu.wait_for("start: done", qemu::EVENT_WAIT_LIMIT)
    } else {
        std::thread::sleep(Duration::from_millis(300));
        emu.log().contains("start: done")
    };
    if !started {
        let goals = emu.bus().goal_vectors(&run.ids);
        let first = &run.sim[0];
        return match goals.iter().find(|g| g.as_ref() != Some(first)) {
            None => Played::Nothing,
            Some(g) => Played::Wrongly(format!(
                "not started, yet a goal other than the held first pose went out: {g:?}"
            )),
        };
    }
    if !emu.wait_for("run ended", qemu::EVENT_WAIT_LIMIT) {
        return Played::Wrongly("started, but the run did not end".into());
    }
    let log = emu.log();
    if !log.contains("run ended finished") {
        return Played::Wrongly(format!(
            "the run did not finish: {}",
            log.lines().find(|l| l.contains("run ended")).unwrap_or("")
        ));
    }
    let bus = emu.settled_bus_bytes(&run.ids, &run.sim);
    let goals = regrasp_tests::servo_bus::decode(&bus).goal_vectors(&run.ids);
    let superseded = superseded_in_run(&log, "finished");
    match catch_unwind(AssertUnwindSafe(|| {
        assert_run_matches_simulation(&goals, &run.sim, superseded)
    })) {
        Ok(matched) => Played::Exactly { matched },
        Err(e) => Played::Wrongly(
            e.downcast_ref::<String>()
                .cloned()
                .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "the bus does not match the simulation".into()),
        ),
    }
}

fn describe(p: f64, seed: u64, o: &Outcome) -> String {
    format!(
        "p {:.1} % seed {seed}: push {} (status {:?}, {:.1} s{}), {:?}; damaged {} of {} bytes up, {} of {} down{}",
        p * 100.0,
        if o.pushed { "ok" } else { "failed" },
        o.status,
        o.push_s,
        o.upload_s.map(|s| format!(", upload {s:.2} s")).unwrap_or_default(),
        o.played,
        o.faults.0.faults(),
        o.faults.0.bytes,
        o.faults.1.faults(),
        o.faults.1.bytes,
        if o.message.is_empty() { String::new() } else { format!("\n    {}", o.message) }
    )
}

#[test]
fn a_push_through_a_cable_damaging_1_5_percent_of_bytes_uploads_starts_and_plays_exactly() {
    let seed = 1;
    let Some(o) = push_through_noise(0.005, seed, None) else {
        return;
    };
    let line = describe(0.005, seed, &o);
    eprintln!("link noise: {line}");
    assert!(
        o.faults.0.faults() > 0 && o.faults.1.faults() > 0,
        "no damage: {line}"
    );
    assert!(o.pushed, "the push failed: {line}");
    assert!(matches!(o.played, Played::Exactly { .. }), "{line}");
}

#[test]
fn a_push_through_a_cable_damaging_9_percent_of_bytes_fails_naming_the_damaged_link() {
    let Some(o) = push_through_noise(0.03, 7, Some(4)) else {
        return;
    };
    let line = describe(0.03, 7, &o);
    eprintln!("link noise: {line}");
    assert!(!matches!(o.played, Played::Wrongly(_)), "{line}");
    if o.pushed {
        return; // it got through after all: played exactly, checked above
    }
    assert_eq!(o.status, Some(1), "{line}");
    let said = o.message.lines().next().unwrap_or("");
    assert!(
        said.contains("the link is damaging frames")
            && said.contains("frames from the controller failed their checks")
            && said.contains("the controller threw away"),
        "the message does not name the damaged link with its counts: {line}"
    );
    assert!(
        !said.contains("is it powered"),
        "the message blames a silent controller: {line}"
    );
}

#[test]
fn the_link_test_through_a_cable_damaging_1_5_percent_of_bytes_measures_about_that() {
    let Some((images, qemu_bin)) = regrasp_tests::emulator::tools() else {
        return;
    };
    let regrasp = regrasp_binary();
    let scratch = regrasp_tests::emulator::Scratch::new("noise-link-test");
    let emu = regrasp_tests::emulator::Emulator::start(
        &qemu_bin,
        &images.elf("regrasp-mcu"),
        regrasp_tests::emulator::ServoLine::Capture(scratch.path("bus.bin")),
        false,
    );
    let proxy = FaultProxy::start(&emu.pty, FaultRates::each(0.005), 11).expect("the proxy starts");
    let out = Command::new(&regrasp)
        .args(["push", "--link-test", "--json", "--port", proxy.port()])
        .output()
        .expect("regrasp runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    assert!(out.status.success(), "{stderr}\n{}", emu.log());
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON document");
    let test = &doc["link_test"];
    let e = test["byte_error_rate"].as_f64().expect("a fitted rate");
    let (up, down) = proxy.counts();
    let injected = (up.faults() + down.faults()) as f64 / (up.bytes + down.bytes).max(1) as f64;
    eprintln!(
        "link test: fitted {:.2} %, injected {:.2} % of bytes",
        e * 100.0,
        injected * 100.0
    );
    // The fit sees what damage does to frames; the proxy counts the faults it injected. A
    // dropped or duplicated zero can spare a frame or spoil two, so the two agree loosely.
    assert!(
        e > injected / 2.0 && e < injected * 2.0,
        "fitted {e}, injected {injected}"
    );
    let usable = test["usable_chunk_len"].as_u64().expect("a chunk length");
    assert!(
        (16..=128).contains(&usable),
        "usable chunk {usable} bytes at {e}"
    );
    // Nothing was uploaded or stored: the probes are refused.
    assert!(!emu.log().contains("committed"), "{}", emu.log());
}

/// The sweep of the closing notes; does nothing unless `REGRASP_LINK_SWEEP` names the rates.
#[test]
fn sweep() {
    let Ok(rates) = std::env::var("REGRASP_LINK_SWEEP") else {
        return;
    };
    // REGRASP_LINK_FIRST_SEED: replays from a given seed (the sweep prints each run's).
    let first_seed: u64 = std::env::var("REGRASP_LINK_FIRST_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let seeds: u64 = std::env::var("REGRASP_LINK_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10);
    let mut table = vec![
        "| p per fault type | bytes damaged | pushed | played exactly | nothing played | wrong | upload s (median, max) | push s (median, max) |".to_string(),
        "| ---: | ---: | ---: | ---: | ---: | ---: | --- | --- |".to_string(),
    ];
    for rate in rates.split(',') {
        let p: f64 = rate.trim().parse::<f64>().expect("a rate in percent") / 100.0;
        let mut outcomes = Vec::new();
        for seed in first_seed..first_seed + seeds {
            let Some(o) = push_through_noise(p, seed, None) else {
                return;
            };
            eprintln!("link sweep: {}", describe(p, seed, &o));
            outcomes.push(o);
        }
        let count = |f: &dyn Fn(&Outcome) -> bool| outcomes.iter().filter(|o| f(o)).count();
        let stats = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            match (v.get(v.len() / 2), v.last()) {
                (Some(m), Some(x)) => format!("{m:.2}, {x:.2}"),
                _ => "-".into(),
            }
        };
        table.push(format!(
            "| {:.1} % | {:.1} % | {}/{seeds} | {} | {} | {} | {} | {} |",
            p * 100.0,
            p * 300.0,
            count(&|o| o.pushed),
            count(&|o| matches!(o.played, Played::Exactly { .. })),
            count(&|o| o.played == Played::Nothing),
            count(&|o| matches!(o.played, Played::Wrongly(_))),
            stats(outcomes.iter().filter_map(|o| o.upload_s).collect()),
            stats(outcomes.iter().map(|o| o.push_s).collect()),
        ));
    }
    eprintln!("{}", table.join("\n"));
}
