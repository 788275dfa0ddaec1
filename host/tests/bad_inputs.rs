//! Careless and hostile input against the `regrasp` binary, as a table: each row is a command
//! line run in a scratch directory of fixtures, with the exit status it must end with, a
//! fragment its message must contain, and the check that it wrote, replaced or left behind
//! nothing (every file of the directory hashed before and after; no temporary file).
//!
//! The rows are grouped by command; every refusal here comes before any real work (the
//! validation the commands do up front), so the table runs in seconds.

use regrasp_core::monitor::PenPhase;
use regrasp_host::hand::{hands_dir, HandModel};
use regrasp_host::monitor::{attach_monitor, pen_pose, MonitorOptions};
use regrasp_host::plan::example::index_lift;
use regrasp_host::plan::{example_plan, Plan};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::sync::OnceLock;

const REGRASP: &str = env!("CARGO_BIN_EXE_regrasp");

/// The fixtures every row's directory starts with (name -> bytes).
fn fixtures() -> &'static BTreeMap<String, Vec<u8>> {
    static FIXTURES: OnceLock<BTreeMap<String, Vec<u8>>> = OnceLock::new();
    FIXTURES.get_or_init(build_fixtures)
}

fn build_fixtures() -> BTreeMap<String, Vec<u8>> {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("good.csv");
    let status = Command::new(REGRASP)
        .args(["generate", "--duration-scale", "0.25", "-q", "-o"])
        .arg(&csv)
        .status()
        .unwrap();
    assert!(status.success());
    let mut f = BTreeMap::new();
    let good = std::fs::read_to_string(&csv).unwrap();
    f.insert("good.csv".into(), good.clone().into_bytes());
    let (header, rows) = good.split_once('\n').unwrap();
    let rows: Vec<&str> = rows.lines().collect();
    let with_t = |map: &dyn Fn(usize, f64) -> f64| -> Vec<u8> {
        let mut out = format!("{header}\n");
        for (k, r) in rows.iter().enumerate() {
            let (t, rest) = r.split_once(',').unwrap();
            let t: f64 = t.parse().unwrap();
            out.push_str(&format!("{},{rest}\n", map(k, t)));
        }
        out.into_bytes()
    };
    f.insert("ms.csv".into(), with_t(&|_, t| t * 1000.0));
    f.insert("frames.csv".into(), with_t(&|k, _| k as f64));
    f.insert(
        "gap.csv".into(),
        with_t(&|k, t| if k >= 100 { t + 18_000.0 } else { t }),
    );
    f.insert("micro.csv".into(), with_t(&|_, t| t * 1e-3));
    f.insert(
        "backwards.csv".into(),
        with_t(&|k, t| if k == 50 { 0.0 } else { t }),
    );
    let replace_sep = |sep: &str| good.replace(',', sep).into_bytes();
    f.insert("semicolon.csv".into(), replace_sep(";"));
    f.insert("tabs.csv".into(), replace_sep("\t"));
    f.insert("nul.csv".into(), replace_sep("\0"));
    let cell = |row: usize, col: usize, value: &str| -> Vec<u8> {
        let mut lines: Vec<String> = good.lines().map(String::from).collect();
        let mut cells: Vec<String> = lines[row].split(',').map(String::from).collect();
        cells[col] = value.to_string();
        lines[row] = cells.join(",");
        (lines.join("\n") + "\n").into_bytes()
    };
    f.insert("nan.csv".into(), cell(10, 5, "NaN"));
    f.insert("text.csv".into(), cell(10, 5, "abc"));
    f.insert("ragged.csv".into(), {
        let mut lines: Vec<String> = good.lines().map(String::from).collect();
        lines[7].push_str(",1");
        (lines.join("\n") + "\n").into_bytes()
    });
    f.insert(
        "missing_col.csv".into(),
        good.replacen("wrist_x", "wrist_q", 1).into_bytes(),
    );
    f.insert(
        "dup_col.csv".into(),
        good.replacen("wrist_y", "wrist_x", 1).into_bytes(),
    );
    f.insert(
        "one_frame.csv".into(),
        format!("{header}\n{}\n", rows[0]).into_bytes(),
    );
    f.insert("empty.csv".into(), Vec::new());
    f.insert(
        "binary.csv".into(),
        (0..200_000u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8 | 1)
            .filter(|&b| b != b'\n')
            .collect(),
    );
    f.insert("latin1.csv".into(), {
        let mut b = good.clone().into_bytes();
        b.splice(0..0, [0xE9u8, b'x', b',']);
        b
    });
    f.insert("zero_pen.csv".into(), {
        // pen_tip = pen_tail on one row: copy the tail's cells over the tip's.
        let cols: Vec<&str> = header.split(',').collect();
        let idx = |n: &str| cols.iter().position(|c| *c == n).unwrap();
        let mut lines: Vec<String> = good.lines().map(String::from).collect();
        let mut cells: Vec<String> = lines[12].split(',').map(String::from).collect();
        for a in ["x", "y", "z"] {
            cells[idx(&format!("pen_tip_{a}"))] = cells[idx(&format!("pen_tail_{a}"))].clone();
        }
        lines[12] = cells.join(",");
        (lines.join("\n") + "\n").into_bytes()
    });

    // Plans.
    let example = example_plan();
    let container = example.to_container();
    f.insert("good.plan".into(), container.clone());
    let mut bad = container.clone();
    bad[8] = 9;
    f.insert("version.plan".into(), bad);
    let mut bad = container.clone();
    bad[10] = 1;
    f.insert("reserved.plan".into(), bad);
    let mut bad = container.clone();
    let at = bad.len() / 2;
    bad[at] ^= 0x40;
    f.insert("flipped.plan".into(), bad);
    f.insert(
        "truncated.plan".into(),
        container[..container.len() / 3].to_vec(),
    );
    f.insert("text.plan".into(), b"hello, I am not a plan\n".to_vec());
    let trajectory = serde_json::to_value(example.to_trajectory()).unwrap();
    f.insert("good.json".into(), serde_json::to_vec(&trajectory).unwrap());
    let edit = |change: &dyn Fn(&mut serde_json::Value)| -> Vec<u8> {
        let mut v = trajectory.clone();
        change(&mut v);
        serde_json::to_vec(&v).unwrap()
    };
    f.insert(
        "days.json".into(),
        edit(&|v| {
            let n = v["keyframes"].as_array().unwrap().len();
            v["keyframes"][n - 1]["t"] = serde_json::json!(30.0 * 86_400.0);
        }),
    );
    f.insert(
        "hz0.json".into(),
        edit(&|v| v["tick_hz"] = serde_json::json!(0)),
    );
    f.insert(
        "hz5000.json".into(),
        edit(&|v| v["tick_hz"] = serde_json::json!(5000)),
    );
    f.insert(
        "unknown.json".into(),
        edit(&|v| v["colour"] = serde_json::json!("red")),
    );
    f.insert(
        "angles.json".into(),
        edit(&|v| {
            v["keyframes"][1]["deg"].as_array_mut().unwrap().pop();
        }),
    );
    f.insert(
        "outside.json".into(),
        edit(&|v| v["keyframes"][1]["deg"][0] = serde_json::json!(1000.0)),
    );
    f.insert(
        "backwards.json".into(),
        edit(&|v| v["keyframes"][2]["t"] = serde_json::json!(0.0)),
    );
    f.insert(
        "joints21.json".into(),
        edit(&|v| {
            let j = v["joints"][0].clone();
            v["joints"].as_array_mut().unwrap().push(j);
        }),
    );
    f.insert(
        "servo0.json".into(),
        edit(&|v| v["joints"][0]["servo_id"] = serde_json::json!(0)),
    );
    f.insert(
        "nokeys.json".into(),
        edit(&|v| v["keyframes"] = serde_json::json!([])),
    );
    f.insert(
        "dupfield.json".into(),
        String::from_utf8(serde_json::to_vec(&trajectory).unwrap())
            .unwrap()
            .replacen("\"tick_hz\":100", "\"tick_hz\":100,\"tick_hz\":50", 1)
            .into_bytes(),
    );
    let hand = HandModel::built_in().unwrap();
    let bare = index_lift(&hand, 7).unwrap().plan;
    let pen = [PenPhase {
        start: 0,
        pose: pen_pose(&hand.pen().nominal),
    }];
    let (monitored, _) =
        attach_monitor(&bare, &hand, &pen, &MonitorOptions::for_hand(&hand)).unwrap();
    f.insert("monitored.plan".into(), monitored.to_container());

    // Chains.
    let line = |n: usize, y: f64| -> String {
        let pts: Vec<String> = (0..n).map(|i| format!("[{i},{y},0]")).collect();
        format!("[{}]", pts.join(","))
    };
    f.insert(
        "chains.json".into(),
        format!("{{\"a\": {}, \"b\": [[0,-1,1],[0,1,1]]}}", line(3, 0.0)).into_bytes(),
    );
    f.insert(
        "dupkey.json".into(),
        format!(
            "{{\"a\": {},\n \"b\": [[0,-1,1],[0,1,1]],\n \"a\": {}}}",
            line(3, 0.0),
            line(4, 0.5)
        )
        .into_bytes(),
    );
    f.insert(
        "huge_matrix.json".into(),
        format!("{{\"a\": {}, \"b\": {}}}", line(5000, 0.0), line(5000, 1.0)).into_bytes(),
    );
    f.insert("bad_json.json".into(), b"{\"a\": [[0,0,0],[1,0,0]".to_vec());
    f.insert("no_b.json".into(), b"{\"a\": [[0,0,0],[1,0,0]]}".to_vec());
    f.insert(
        "one_point.json".into(),
        b"{\"a\": [[0,0,0]], \"b\": [[0,0,0],[1,0,0]]}".to_vec(),
    );
    f.insert(
        "two_coords.json".into(),
        b"{\"a\": [[0,0,0],[1,0]], \"b\": [[0,0,0],[1,0,0]]}".to_vec(),
    );
    f.insert(
        "string_coord.json".into(),
        b"{\"a\": [[0,0,0],[1,\"y\",0]], \"b\": [[0,0,0],[1,0,0]]}".to_vec(),
    );
    f.insert(
        "inf.json".into(),
        b"{\"a\": [[0,0,0],[1e999,0,0]], \"b\": [[0,0,1],[0,1,1]]}".to_vec(),
    );
    f.insert("array.json".into(), b"[1, 2]".to_vec());

    // Hands: the built-in one, and broken copies.
    let hand_dir = hands_dir().join("rs303-20dof");
    let map = std::fs::read_to_string(hand_dir.join("servos.toml")).unwrap();
    let urdf = std::fs::read_to_string(hand_dir.join("hand.urdf")).unwrap();
    let urdf_name = map
        .lines()
        .find_map(|l| l.strip_prefix("urdf = \""))
        .and_then(|r| r.strip_suffix('"'))
        .unwrap()
        .to_string();
    let mut hand_variant = |name: &str, map: String, urdf: String| {
        f.insert(format!("{name}/servos.toml"), map.into_bytes());
        f.insert(format!("{name}/{urdf_name}"), urdf.into_bytes());
    };
    hand_variant("hand", map.clone(), urdf.clone());
    let first_servo = map
        .lines()
        .find(|l| l.trim_start().starts_with("servo ="))
        .unwrap()
        .to_string();
    hand_variant(
        "servo0",
        map.replacen(&first_servo, "servo = 0", 1),
        urdf.clone(),
    );
    hand_variant(
        "servo200",
        map.replacen(&first_servo, "servo = 200", 1),
        urdf.clone(),
    );
    hand_variant(
        "truncated",
        map.clone(),
        urdf[..urdf.len() * 2 / 3].to_string(),
    );
    let first_joint_end = urdf.find("</joint>").unwrap();
    let first_joint_start = urdf[..first_joint_end].rfind("<joint").unwrap();
    let first_joint_name = urdf[first_joint_start..]
        .split('"')
        .nth(1)
        .unwrap()
        .to_string();
    // A second revolute joint mimicking the first.
    let mimic = urdf.replacen(
        "</joint>",
        &format!("  <mimic joint=\"{first_joint_name}\"/>\n  </joint>"),
        2,
    );
    let mimic = mimic.replacen(
        &format!("  <mimic joint=\"{first_joint_name}\"/>\n  </joint>"),
        "</joint>",
        1,
    );
    hand_variant("mimic", map.clone(), mimic);
    let joint_text = &urdf[first_joint_start..first_joint_end + "</joint>".len()];
    let dup = urdf.replacen(joint_text, &format!("{joint_text}\n  {joint_text}"), 1);
    hand_variant("dupjoint", map.clone(), dup);
    hand_variant("dupkey", format!("name = \"again\"\n{map}"), urdf.clone());
    // 22 joints: two more revolute joints on the root link, with servos.
    let root = urdf
        .split("<link name=\"")
        .nth(1)
        .and_then(|r| r.split('"').next())
        .unwrap()
        .to_string();
    let mut extra_urdf = String::new();
    let mut extra_map = String::new();
    for k in 1..=2 {
        extra_urdf.push_str(&format!(
            "  <link name=\"extra{k}\"/>\n  <joint name=\"extra{k}\" type=\"revolute\">\n    <parent link=\"{root}\"/>\n    <child link=\"extra{k}\"/>\n    <origin xyz=\"0 0 0.3\" rpy=\"0 0 0\"/>\n    <axis xyz=\"0 0 1\"/>\n    <limit lower=\"-1\" upper=\"1\" velocity=\"3\" effort=\"1\"/>\n  </joint>\n"
        ));
        extra_map.push_str(&format!(
            "\n[[joint]]\nname = \"extra{k}\"\nservo = {}\nrange_deg = [-50, 50]\n",
            100 + k
        ));
    }
    let big_urdf = urdf.replacen("</robot>", &format!("{extra_urdf}</robot>"), 1);
    hand_variant("joints22", format!("{map}{extra_map}"), big_urdf);
    // Five revolute joints on the index finger (its fixed tip joint made revolute, with a
    // servo; a pinky joint made fixed to stay at 20): more than the monitor's four a finger.
    let tip_joint = "<joint name=\"index_tip_fixed\" type=\"fixed\">";
    assert!(
        urdf.contains(tip_joint) && urdf.contains("<joint name=\"pinky_dip\" type=\"revolute\">")
    );
    let five_urdf = urdf
        .replacen(tip_joint, "<joint name=\"index_tip_fixed\" type=\"revolute\">\n    <axis xyz=\"0 1 0\"/>\n    <limit lower=\"0\" upper=\"1\" effort=\"0.6\" velocity=\"4.0\"/>", 1)
        .replacen("<joint name=\"pinky_dip\" type=\"revolute\">", "<joint name=\"pinky_dip\" type=\"fixed\">", 1);
    let pinky_dip = map.find("name = \"pinky_dip\"").unwrap();
    let entry_start = map[..pinky_dip].rfind("[[joint]]").unwrap();
    let entry_end = pinky_dip + map[pinky_dip..].find("[[").unwrap();
    let five_map = format!(
        "{}[[joint]]\nname = \"index_tip_fixed\"\nservo = 99\nrange_deg = [0.0, 50.0]\n\n{}",
        &map[..entry_start],
        &map[entry_end..]
    );
    hand_variant("joints5", five_map, five_urdf);
    // A finger lying along the pen's axis in every frame: the wrist and the index landmarks
    // on the pen's line beyond its tip, where the Gauss integral of collinear strands is 0.
    f.insert("axis.csv".into(), {
        let cols: Vec<&str> = header.split(',').collect();
        let idx = |n: &str| cols.iter().position(|c| *c == n).unwrap();
        let mut out = format!("{header}\n");
        for r in &rows {
            let mut cells: Vec<String> = r.split(',').map(String::from).collect();
            let end = |name: &str| -> [f64; 3] {
                ["x", "y", "z"].map(|a| cells[idx(&format!("{name}_{a}"))].parse().unwrap())
            };
            let (tip, tail) = (end("pen_tip"), end("pen_tail"));
            for (name, s) in [
                ("wrist", 1.6),
                ("index_mcp", 1.5),
                ("index_pip", 1.4),
                ("index_dip", 1.3),
                ("index_tip", 1.2),
            ] {
                for (k, a) in ["x", "y", "z"].iter().enumerate() {
                    cells[idx(&format!("{name}_{a}"))] =
                        format!("{}", tail[k] + s * (tip[k] - tail[k]));
                }
            }
            out.push_str(&cells.join(","));
            out.push('\n');
        }
        out.into_bytes()
    });
    // Text files as some editors save them: a byte-order mark first, or Latin-1.
    let with_bom = |bytes: &[u8]| [b"\xef\xbb\xbf".as_slice(), bytes].concat();
    f.insert("bom_chains.json".into(), with_bom(&f["chains.json"]));
    f.insert("bom_trajectory.json".into(), with_bom(&f["good.json"]));
    f.insert("bom.csv".into(), with_bom(&f["good.csv"]));
    f.insert(
        "latin1_chains.json".into(),
        b"{\"a\": [[0,0,0],[1,0,0]],\n \"b\": [[0,-1,1],[0,1,1]],\n \"note\": \"caf\xe9\"}"
            .to_vec(),
    );
    f
}

/// A JSON trajectory of 70,000 keyframes (more than a plan's u16 count), from `good.json`.
fn many_keyframes(dir: &Path) {
    let mut v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("good.json")).unwrap()).unwrap();
    let first = v["keyframes"][0].clone();
    let keyframes: Vec<serde_json::Value> = (0..70_000)
        .map(|k| {
            let mut frame = first.clone();
            frame["t"] = serde_json::json!(f64::from(k) * 0.02);
            frame
        })
        .collect();
    v["keyframes"] = serde_json::Value::Array(keyframes);
    std::fs::write(dir.join("many.json"), serde_json::to_vec(&v).unwrap()).unwrap();
}

/// Every file under `dir` (relative path -> bytes), directories as empty entries ending in /.
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let entry = entry.unwrap();
            let path = entry.path();
            let rel = path.strip_prefix(dir).unwrap().display().to_string();
            let meta = std::fs::symlink_metadata(&path).unwrap();
            if meta.file_type().is_symlink() {
                out.insert(
                    format!("{rel} -> {}", std::fs::read_link(&path).unwrap().display()),
                    Vec::new(),
                );
            } else if meta.is_dir() {
                out.insert(format!("{rel}/"), Vec::new());
                stack.push(path);
            } else {
                out.insert(rel, std::fs::read(&path).unwrap());
            }
        }
    }
    out
}

/// One row: arguments (`@` stands for the scratch directory), the expected exit status and
/// message fragment; `setup` may add to the directory (links, extra files).
struct Row {
    args: &'static str,
    status: i32,
    message: &'static str,
    setup: Option<fn(&Path)>,
}

const fn row(args: &'static str, status: i32, message: &'static str) -> Row {
    Row {
        args,
        status,
        message,
        setup: None,
    }
}

const fn with(args: &'static str, status: i32, message: &'static str, setup: fn(&Path)) -> Row {
    Row {
        args,
        status,
        message,
        setup: Some(setup),
    }
}

fn link(dir: &Path, name: &str, to: &str) {
    std::os::unix::fs::symlink(to, dir.join(name)).unwrap();
}

const ROWS: &[Row] = &[
    // --- recognize: the capture ---
    row("recognize missing.csv", 2, "no such file"),
    row("recognize hand", 2, "is a directory"),
    row("recognize /dev/zero", 2, "longer than 65536 bytes"),
    row("recognize empty.csv", 2, "empty"),
    row(
        "recognize semicolon.csv",
        2,
        "separated by `;`, expected `,`",
    ),
    row("recognize tabs.csv", 2, "separated by tabs"),
    row("recognize nul.csv", 2, "separated by NUL bytes"),
    row("recognize ms.csv", 2, "not milliseconds or frame numbers"),
    row("recognize frames.csv", 2, "more than 0.5 s between frames"),
    row("recognize gap.csv", 2, "line 102, column `t`: 18000"),
    row("recognize micro.csv", 2, "above 10000 Hz"),
    row("recognize backwards.csv", 2, "does not increase"),
    row(
        "recognize nan.csv",
        2,
        "line 11, column `thumb_cmc_y`: NaN is not a finite number",
    ),
    row("recognize text.csv", 2, "`abc` is not a number"),
    row(
        "recognize ragged.csv",
        2,
        "line 8: 71 fields where the header has 70",
    ),
    row("recognize missing_col.csv", 2, "missing column wrist_x"),
    row("recognize dup_col.csv", 2, "column `wrist_x` appears twice"),
    row("recognize one_frame.csv", 2, "at least 2 are needed"),
    row("recognize binary.csv", 2, "line 1, field 1: not UTF-8 text"),
    row("recognize latin1.csv", 2, "UTF-8"),
    row("recognize zero_pen.csv", 2, "zero length"),
    row(
        "recognize good.csv --debounce-ms 1e9",
        2,
        "debounce in milliseconds",
    ),
    row(
        "recognize good.csv --debounce-ms -1",
        2,
        "debounce in milliseconds",
    ),
    row(
        "recognize good.csv --debounce-ms nan",
        2,
        "debounce in milliseconds",
    ),
    row(
        "recognize good.csv --debounce-ms 50000",
        2,
        "as long as the recording",
    ),
    row("recognize good.csv --low 0.5 --high 0.1", 2, "threshold"),
    row("recognize good.csv --low 0.5", 2, "--high"),
    row("recognize good.csv --finger-segments 0", 2, "at least 1"),
    row("recognize good.csv --pen-segments 5000", 2, "at most 1000"),
    row(
        "recognize good.csv --plot good.plan",
        2,
        "is a file, not a directory",
    ),
    row(
        "recognize good.csv --plot good.csv",
        2,
        "is a file, not a directory",
    ),
    row(
        "recognize good.csv --plot out --heatmap-frames 99999",
        2,
        "past the last frame",
    ),
    row("recognize good.csv --heatmap-frames 3", 2, "--plot"),
    row("recognize", 2, "FILE"),
    with(
        "recognize zero_link.csv",
        2,
        "longer than 65536 bytes",
        |d| link(d, "zero_link.csv", "/dev/zero"),
    ),
    // --- generate ---
    row(
        "generate -o same.csv --truth same.csv",
        2,
        "name the same file",
    ),
    row(
        "generate -o same.csv --truth ./same.csv",
        2,
        "name the same file",
    ),
    row(
        "generate -o new.csv --truth nodir/truth.json",
        2,
        "does not exist",
    ),
    row(
        "generate -o good.csv --truth nodir/truth.json",
        2,
        "does not exist",
    ),
    row("generate -o hand", 2, "is a directory"),
    row("generate -o nodir/x.csv", 2, "does not exist"),
    row(
        "generate -o good.plan/x.csv",
        2,
        "is a file, not a directory",
    ),
    row("generate -o", 2, "value is required"),
    row("generate -o x.csv --decimals 0", 2, "not in 4..=17"),
    row("generate -o x.csv --decimals 3", 2, "not in 4..=17"),
    row("generate -o x.csv --decimals 18", 2, "not in 4..=17"),
    row("generate -o x.csv --rate 0", 2, "rate"),
    row("generate -o x.csv --rate 1e9", 2, "rate"),
    row("generate -o x.csv --rate nan", 2, "rate"),
    row("generate -o x.csv --hand-size 5", 2, "hand"),
    row("generate -o x.csv --noise-mm -1", 2, "noise"),
    row("generate -o x.csv --duration-scale 0", 2, "duration"),
    row("generate -o x.csv --duration-scale 1e12", 2, "duration"),
    row("generate -o x.csv --sequence nope", 2, "invalid value"),
    row(
        "generate -o x.csv --rate 1000 --duration-scale 2000",
        2,
        "more than the 2000000 a capture may have",
    ),
    with(
        "generate -o link.csv --truth good.csv",
        2,
        "name the same file",
        |d| link(d, "link.csv", "good.csv"),
    ),
    with(
        "generate -o good.csv --truth hard.csv",
        2,
        "name the same file",
        |d| std::fs::hard_link(d.join("good.csv"), d.join("hard.csv")).unwrap(),
    ),
    // --- writhe ---
    row("writhe missing.json", 2, "no such file"),
    row("writhe hand", 2, "is a directory"),
    row("writhe /dev/zero", 2, "larger than the 64 MiB limit"),
    row("writhe bad_json.json", 2, "line 1"),
    row("writhe dupkey.json", 2, "\"a\" appears twice"),
    row("writhe dupkey.json --total", 2, "line 3"),
    row("writhe no_b.json", 2, "missing key \"b\""),
    row("writhe one_point.json", 2, "strand a has 1 point"),
    row(
        "writhe two_coords.json",
        2,
        "strand a, point 1: expected [x, y, z]",
    ),
    row(
        "writhe string_coord.json",
        2,
        "coordinate y is not a number",
    ),
    row("writhe inf.json", 2, "line 1"),
    row("writhe array.json", 2, "expected a JSON object"),
    row("writhe huge_matrix.json", 2, "use --total"),
    row(
        "writhe huge_matrix.json --json",
        2,
        "more than the limit of 16777216 cells",
    ),
    row("writhe good.csv", 2, "invalid JSON"),
    row(
        "writhe latin1_chains.json",
        2,
        "latin1_chains.json: line 3: not UTF-8 text",
    ),
    with(
        "simulate many.json",
        2,
        "many.json: JSON trajectory: more than 65535 keyframes",
        many_keyframes,
    ),
    // --- simulate: plan files ---
    row(
        "simulate missing.plan",
        2,
        "missing.plan: cannot read: no such file",
    ),
    row("simulate hand", 2, "is a directory"),
    row("simulate /dev/zero", 2, "larger than the 64 MiB limit"),
    row("simulate text.plan", 2, "text.plan: not a plan file"),
    row("simulate good.csv", 2, "not a plan file"),
    row("simulate truncated.plan", 2, "truncated.plan: invalid plan"),
    row("simulate version.plan", 2, "container version 9"),
    row(
        "simulate reserved.plan",
        2,
        "reserved bytes 10-11 are 0x0001",
    ),
    row("simulate flipped.plan", 2, "flipped.plan: invalid plan"),
    row("simulate days.json", 2, "past the limit of 3600 s"),
    row("simulate hz0.json", 2, "tick_hz 0 is outside 1 to 1000"),
    row(
        "simulate hz5000.json",
        2,
        "tick_hz 5000 is outside 1 to 1000",
    ),
    row("simulate dupfield.json", 2, "duplicate field `tick_hz`"),
    row("simulate unknown.json", 2, "unknown field `colour`"),
    row("simulate angles.json", 2, "keyframe 1 has 19 angles"),
    row("simulate outside.json", 2, "keyframe 1"),
    row("simulate backwards.json", 2, "keyframe 2"),
    row("simulate joints21.json", 2, "21 joints"),
    row("simulate servo0.json", 2, "servo"),
    row("simulate nokeys.json", 2, "no keyframes"),
    // --- simulate: options ---
    row(
        "simulate good.plan --baud 0",
        2,
        "0 is not in 300..=12000000",
    ),
    row(
        "simulate monitored.plan --monitor --servo-lag-ms -5",
        2,
        "--servo-lag-ms",
    ),
    row("simulate good.plan --monitor", 2, "no monitor sections"),
    row(
        "simulate monitored.plan --monitor --silent 200@1",
        2,
        "servo 200 is not read by the plan's monitor",
    ),
    row(
        "simulate monitored.plan --monitor --silent x@1",
        2,
        "`x` is not a servo id",
    ),
    row(
        "simulate monitored.plan --monitor --silent 6",
        2,
        "expected NAME@SECONDS",
    ),
    row(
        "simulate monitored.plan --monitor --stall index@1e9",
        2,
        "within the plan",
    ),
    row(
        "simulate monitored.plan --monitor --stall ring@1",
        2,
        "not thumb, index or middle",
    ),
    row(
        "simulate monitored.plan --monitor --stall index@-1",
        2,
        "within the plan",
    ),
    row("simulate good.plan --summary", 2, "--json"),
    row(
        "simulate text.plan --example-plan out.plan",
        2,
        "not a plan file",
    ),
    row(
        "simulate good.plan --example-plan good.plan",
        2,
        "the plan this command reads",
    ),
    row("simulate --example-plan nodir/x.plan", 2, "does not exist"),
    row("simulate --example-plan hand", 2, "is a directory"),
    // --- push: refused before the port is touched ---
    row("push missing.plan --port /dev/null", 2, "no such file"),
    row(
        "push days.json --port /dev/null",
        2,
        "past the limit of 3600 s",
    ),
    row("push good.plan --port /dev/null", 2, "not a serial port"),
    row(
        "push /dev/zero --port /dev/null",
        2,
        "larger than the 64 MiB limit",
    ),
    with(
        "push many.json --port /dev/null",
        2,
        "many.json: JSON trajectory: more than 65535 keyframes",
        many_keyframes,
    ),
    row(
        "push good.plan --port good.csv",
        2,
        "a regular file, not a serial port",
    ),
    row(
        "push good.plan --port hand",
        2,
        "a directory, not a serial port",
    ),
    row(
        "push good.plan --port /dev/regrasp-no-such-port",
        2,
        "does not exist",
    ),
    row(
        "push good.plan --port /dev/null --baud 0",
        2,
        "0 is not in 300..=12000000",
    ),
    row(
        "push good.plan --port /dev/null --timeout-ms 0",
        2,
        "0 is not in 1..=60000",
    ),
    row(
        "push good.plan --port /dev/null --attempts 0",
        2,
        "0 is not in 1..=255",
    ),
    row(
        "push good.plan --port /dev/null --watch-for -1",
        2,
        "not a number of seconds",
    ),
    row("push good.plan", 2, "--port"),
    // --- plan: refused before the mapping ---
    row("plan missing.csv -o p.plan", 2, "no such file"),
    row(
        "plan good.csv -o good.csv",
        2,
        "the capture this command reads",
    ),
    row(
        "plan good.csv -o p.plan --plot p.plan",
        2,
        "name the same file",
    ),
    row("plan good.csv -o nodir/p.plan", 2, "does not exist"),
    row("plan good.csv -o hand", 2, "is a directory"),
    row(
        "plan good.csv -o p.json",
        2,
        "a JSON trajectory holds keyframes only, not the execution monitor's",
    ),
    row(
        "plan good.csv -o p.plan --plot good.plan",
        2,
        "is a file, not a directory",
    ),
    row(
        "plan good.csv -o p.plan --tick-hz 0",
        2,
        "0 is not in 1..=1000",
    ),
    row(
        "plan good.csv -o p.plan --tick-hz 5000",
        2,
        "5000 is not in 1..=1000",
    ),
    row("plan good.csv -o p.plan --hand nohand", 2, "no such file"),
    row(
        "plan good.csv -o p.plan --hand servo0",
        2,
        "servo = 0 is not an RS30x servo id",
    ),
    row(
        "plan good.csv -o p.plan --hand servo200",
        2,
        "servo = 200 is not an RS30x servo id",
    ),
    row(
        "plan good.csv -o p.plan --hand truncated",
        2,
        "before end of input",
    ),
    row("plan good.csv -o p.plan --hand mimic", 2, "(<mimic>)"),
    row(
        "plan good.csv -o p.plan --hand dupjoint",
        2,
        "is defined twice in the URDF",
    ),
    row("plan good.csv -o p.plan --hand dupkey", 2, "duplicate key"),
    row(
        "plan good.csv -o p.plan --hand joints22",
        2,
        "22 joints, but a plan drives at most 20",
    ),
    row(
        "plan good.csv -o p.plan --hand joints5",
        2,
        "index: a finger chain has at most 4 revolute joints, found 5",
    ),
    with(
        "plan good.csv -o p.plan --hand zerourdf",
        2,
        "larger than the 16 MiB limit",
        |d| {
            std::fs::create_dir(d.join("zerourdf")).unwrap();
            std::fs::copy(d.join("hand/servos.toml"), d.join("zerourdf/servos.toml")).unwrap();
            link(d, "zerourdf/hand.urdf", "/dev/zero");
        },
    ),
    row("plan semicolon.csv -o p.plan", 2, "separated by `;`"),
    row("plan ms.csv -o p.plan", 2, "not milliseconds"),
    row("plan /dev/zero -o p.plan", 2, "longer than 65536 bytes"),
    with(
        "plan good.csv -o p.plan --hand zerohand",
        2,
        "larger than the 1 MiB limit",
        |d| {
            std::fs::create_dir(d.join("zerohand")).unwrap();
            link(d, "zerohand/servos.toml", "/dev/zero");
        },
    ),
    // --- servos: refused before the bus is touched ---
    row(
        "servos scan --port /dev/null",
        2,
        "--port /dev/null: this device is not a serial port",
    ),
    row(
        "servos scan --port good.csv",
        2,
        "a regular file, not a serial port",
    ),
    row(
        "servos scan --port hand",
        2,
        "a directory, not a serial port",
    ),
    row(
        "servos scan --ids 0-300 --port /dev/null",
        2,
        "within 1-127",
    ),
    row(
        "servos move 3 999 --port /dev/null",
        2,
        "outside the servo's +-150",
    ),
    row("servos scan", 2, "--port is required"),
    // --- export: refused before the mapping ---
    row(
        "export missing.csv --mcap x.mcap",
        2,
        "missing.csv: cannot read",
    ),
    row(
        "export good.csv --mcap good.csv",
        2,
        "the capture this command reads",
    ),
    row("export good.csv --mcap nodir/x.mcap", 2, "does not exist"),
    row(
        "export good.csv --mcap x.mcap --follow-joint-trajectory x.mcap",
        2,
        "name the same file",
    ),
    row(
        "export good.csv --mcap x.mcap --tick-hz 0",
        2,
        "--tick-hz 0 is outside 1 to 1000",
    ),
    row(
        "export good.csv --mcap x.mcap --start-time -1",
        2,
        "--start-time -1",
    ),
    row(
        "export good.csv --mcap x.mcap --start-time nan",
        2,
        "--start-time NaN",
    ),
    row(
        "export good.csv --mcap x.mcap --plan missing.plan",
        2,
        "missing.plan: cannot read",
    ),
    row(
        "export good.csv --mcap x.mcap --plan text.plan",
        2,
        "text.plan: not a plan file",
    ),
    row(
        "export good.csv --mcap x.mcap --hand servo0",
        2,
        "servo = 0 is not an RS30x servo id",
    ),
    row(
        "plan good.csv -o p.plan --mcap p.plan",
        2,
        "name the same file",
    ),
    row(
        "plan good.csv -o p.plan --mcap nodir/x.mcap",
        2,
        "does not exist",
    ),
    // --- demo ---
    row("demo --out good.csv", 2, "is a file, not a directory"),
    row("demo --out good.csv/sub", 2, "is a file"),
    row("demo --out d --mcap nodir/x.mcap", 2, "does not exist"),
    row(
        "demo --out d --follow-joint-trajectory good.plan/x.yaml",
        2,
        "is a file, not a directory",
    ),
    // --- the command line itself ---
    row("taxonomy --bogus", 2, "unexpected argument"),
    row("nonsense", 2, "unrecognized subcommand"),
];

fn run_row(r: &Row) -> Result<(), String> {
    let dir = fixture_dir();
    if let Some(setup) = r.setup {
        setup(dir.path());
    }
    let before = snapshot(dir.path());
    let out = Command::new(REGRASP)
        .args(r.args.split_whitespace())
        .current_dir(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let mut problems = Vec::new();
    if out.status.code() != Some(r.status) {
        problems.push(format!(
            "exit status {:?}, expected {}",
            out.status.code(),
            r.status
        ));
    }
    if !stderr.contains(r.message) {
        problems.push(format!("stderr lacks {:?}", r.message));
    }
    for leak in [
        "os error",
        "panicked",
        "regrasp_host::",
        "typewriter",
        "RUST_BACKTRACE",
    ] {
        if stderr.contains(leak) {
            problems.push(format!("stderr leaks {leak:?}"));
        }
    }
    let after = snapshot(dir.path());
    if before != after {
        let added: Vec<&String> = after.keys().filter(|k| !before.contains_key(*k)).collect();
        let removed: Vec<&String> = before.keys().filter(|k| !after.contains_key(*k)).collect();
        let changed: Vec<&String> = before
            .iter()
            .filter(|(k, v)| after.get(*k).is_some_and(|w| w != *v))
            .map(|(k, _)| k)
            .collect();
        problems.push(format!(
            "the directory changed: added {added:?}, removed {removed:?}, changed {changed:?}"
        ));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "`regrasp {}`: {}\n  stderr: {}\n  stdout: {}",
            r.args,
            problems.join("; "),
            stderr.trim(),
            stdout.chars().take(300).collect::<String>()
        ))
    }
}

#[test]
fn every_bad_input_is_refused_with_its_status_and_message_and_nothing_is_written() {
    assert!(ROWS.len() >= 100, "{} rows", ROWS.len());
    let failures: Vec<String> = ROWS.iter().filter_map(|r| run_row(r).err()).collect();
    assert!(
        failures.is_empty(),
        "{} of {} rows failed:\n{}",
        failures.len(),
        ROWS.len(),
        failures.join("\n")
    );
}

#[test]
fn the_fixtures_themselves_are_good_input() {
    // The table's refusals mean something only if the unbroken fixtures are accepted (and
    // a byte-order mark before a text file is no reason to refuse it).
    let dir = fixture_dir();
    for args in [
        "recognize good.csv --json",
        "simulate good.plan --json --summary",
        "simulate good.json --json --summary",
        "simulate monitored.plan --monitor --json --summary",
        "writhe chains.json --json",
        "writhe huge_matrix.json --total --json",
        "writhe bom_chains.json --json",
        "simulate bom_trajectory.json --json --summary",
        "recognize bom.csv --json",
    ] {
        let out = Command::new(REGRASP)
            .args(args.split_whitespace())
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "`regrasp {args}`: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert!(HandModel::load(dir.path().join("hand")).is_ok());
    let _: Plan = Plan::read(&dir.path().join("good.plan")).unwrap();
}

/// A scratch directory holding every fixture.
fn fixture_dir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes) in fixtures() {
        let path = dir.path().join(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, bytes).unwrap();
    }
    dir
}

#[test]
fn a_closed_stdout_ends_a_command_quietly_with_the_status_it_would_have_had() {
    // The reader goes away before the first byte (the hardest case: every write fails with
    // EPIPE); `regrasp ... | head` must not turn into exit 101 and a panic message.
    let dir = fixture_dir();
    for args in [
        "simulate good.plan --json",
        "simulate good.plan",
        "writhe huge_matrix.json --total --json",
        "writhe chains.json --json",
        "recognize good.csv --json",
        "recognize good.csv",
        "taxonomy --json",
        "taxonomy",
        "--help",
        "simulate --help",
    ] {
        let mut child = Command::new(REGRASP)
            .args(args.split_whitespace())
            .current_dir(dir.path())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "`regrasp {args}`: {stderr}");
        for bad in ["panicked", "Broken pipe", "broken pipe", "failed printing"] {
            assert!(!stderr.contains(bad), "`regrasp {args}`: {stderr}");
        }
    }
}

#[test]
fn an_output_that_is_a_device_or_a_link_is_written_through_and_never_replaced() {
    use std::os::unix::fs::FileTypeExt;
    let dir = fixture_dir();
    let d = dir.path();
    link(d, "full.csv", "/dev/full");
    link(d, "null.csv", "/dev/null");
    link(d, "target.csv", "good.csv");
    let run = |args: &str| {
        Command::new(REGRASP)
            .args(args.split_whitespace())
            .current_dir(d)
            .output()
            .unwrap()
    };
    // A full device: the write fails (status 1, the reason in words), nothing replaces it.
    let out = run("generate -q -o full.csv");
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no space left"));
    let out = run("simulate --example-plan full.csv");
    assert_eq!(out.status.code(), Some(1));
    // A sink: the command succeeds and writes into it.
    assert!(run("generate -q -o null.csv").status.success());
    for (link_name, device) in [("full.csv", "/dev/full"), ("null.csv", "/dev/null")] {
        let meta = std::fs::symlink_metadata(d.join(link_name)).unwrap();
        assert!(meta.file_type().is_symlink(), "{link_name} was replaced");
        assert!(std::fs::metadata(device)
            .unwrap()
            .file_type()
            .is_char_device());
    }
    // Standard output named as a file, when it is a pipe (its link names `pipe:[N]`).
    let out = run("simulate --example-plan /dev/stdout");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // (Its report goes to stdout too, so the plan is somewhere in it.)
    assert!(
        out.stdout.windows(8).any(|w| w == b"RGPLAN\r\n"),
        "no plan on stdout"
    );
    let out = run("generate -q --duration-scale 0.25 -o /dev/stdout");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.stdout.starts_with(b"t,wrist_x,"));
    // A link to a regular file: the file it names gets the output, the link stays.
    let before = std::fs::read(d.join("good.csv")).unwrap();
    assert!(
        run("generate -q --seed 9 --duration-scale 0.25 -o target.csv")
            .status
            .success()
    );
    assert!(std::fs::symlink_metadata(d.join("target.csv"))
        .unwrap()
        .file_type()
        .is_symlink());
    assert_ne!(std::fs::read(d.join("good.csv")).unwrap(), before);
    let leftovers: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn a_finger_along_the_pen_axis_gets_a_warning_in_the_report_and_the_json() {
    // Collinear strands have a Gauss linking integral of exactly 0: the finger's sign is
    // undefined and the report must say it was chosen by convention.
    let dir = fixture_dir();
    let out = Command::new(REGRASP)
        .args(["recognize", "axis.csv", "--json"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let warnings: Vec<&str> = json["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|w| w.as_str())
        .collect();
    assert!(
        warnings
            .iter()
            .any(|w| w.starts_with("index:") && w.contains("writhe is zero")),
        "{warnings:?}"
    );
    let text = Command::new(REGRASP)
        .args(["recognize", "axis.csv"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&text.stdout).contains("warning: index: the total writhe is zero")
    );
    // The unbroken capture has no such warning.
    let good = Command::new(REGRASP)
        .args(["recognize", "good.csv", "--json"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    let json: serde_json::Value = serde_json::from_slice(&good.stdout).unwrap();
    assert_eq!(json["warnings"], serde_json::json!([]));
}

#[test]
fn the_fewest_decimals_generate_takes_still_make_a_capture_recognize_reads() {
    // `--decimals 0` used to write a file recognize refused; the smallest value generate
    // accepts now must give a capture that recognize takes.
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("coarse.csv");
    let out = Command::new(REGRASP)
        .args(["generate", "-q", "--decimals", "4", "-o"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = Command::new(REGRASP)
        .arg("recognize")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_monitored_plan_is_refused_as_json_instead_of_losing_its_monitor_silently() {
    // Found by the plan_file fuzz target on its seed (the demo's monitored plan): the JSON
    // trajectory has no form for sections, and writing one dropped the monitor without a word.
    let monitored = Plan::from_file_bytes(&fixtures()["monitored.plan"]).unwrap();
    assert!(monitored.view().sections().count() > 0);
    let err = monitored
        .file_bytes(Path::new("monitored.json"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("holds keyframes only"), "{err}");
    // Its keyframes still go to JSON and back unchanged, and the binary form keeps everything.
    let again = Plan::from_trajectory(&monitored.to_trajectory()).unwrap();
    assert!(again.view().keyframes().eq(monitored.view().keyframes()));
    let binary = monitored.file_bytes(Path::new("monitored.plan")).unwrap();
    assert_eq!(
        Plan::from_file_bytes(&binary).unwrap().bytes(),
        monitored.bytes()
    );
}

#[test]
fn an_interrupted_command_leaves_neither_its_temporary_file_nor_its_output() {
    // Ctrl-C (SIGINT) or `kill` (SIGTERM) while generate writes a long capture: the handler
    // removes the temporary file and exits 130; no half-written capture appears.
    let dir = tempfile::tempdir().unwrap();
    let temporary = |d: &Path| {
        std::fs::read_dir(d)
            .unwrap()
            .any(|e| e.unwrap().file_name().to_string_lossy().ends_with(".tmp"))
    };
    for signal in ["INT", "TERM"] {
        let mut child = Command::new(REGRASP)
            .args([
                "generate",
                "-q",
                "--duration-scale",
                "1000",
                "-o",
                "long.csv",
            ])
            .current_dir(dir.path())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // The command is writing once its temporary file exists.
        while !temporary(dir.path()) && child.try_wait().unwrap().is_none() {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let status = Command::new("kill")
            .arg(format!("-{signal}"))
            .arg(child.id().to_string())
            .status()
            .unwrap();
        assert!(status.success());
        let out = child.wait_with_output().unwrap();
        assert_eq!(out.status.code(), Some(130), "SIG{signal}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("interrupted"));
        let left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(left.is_empty(), "SIG{signal} left {left:?}");
    }
}

#[test]
fn a_disk_that_fills_midway_keeps_the_old_outputs_and_leaves_no_partial_file() {
    // A write that fails part way through a regular file, as on a full disk: the shell's file
    // size limit (`ulimit -f`, with SIGXFSZ ignored so the write returns EFBIG instead of
    // killing the process) stops every output after its first kilobytes. Each command must
    // fail with status 1 naming the file, keep what was there before byte for byte, and leave
    // neither a truncated output nor its temporary file (nor a directory it created).
    let dir = fixture_dir();
    let d = dir.path();
    std::fs::write(d.join("old.csv"), b"the old capture\n").unwrap();
    std::fs::write(d.join("old.plan"), b"the old plan\n").unwrap();
    let before = snapshot(d);
    for (args, file) in [
        ("generate -q -o old.csv", "old.csv"),
        ("simulate --example-plan old.plan", "old.plan"),
        ("plan -q good.csv -o old.plan", "old.plan"),
        ("demo -q --out new-demo", "new-demo/"),
    ] {
        let out = Command::new("sh")
            .arg("-c")
            .arg(format!("ulimit -f 4; trap '' XFSZ; exec \"$0\" {args}"))
            .arg(REGRASP)
            .current_dir(d)
            .stdout(std::process::Stdio::null())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "`regrasp {args}`: {stderr}");
        assert!(
            stderr.contains("file too large") && stderr.contains(file),
            "`regrasp {args}` does not say which file could not be written and why: {stderr}"
        );
        assert_eq!(
            snapshot(d),
            before,
            "`regrasp {args}` changed the directory: {stderr}"
        );
    }
}
