//! RAPID through the binary: a scan writes rapid/, the module read back as --trajectory gives the
//! same path and energy; `rapid --index`; refusals of modules with their line.

mod common;
use common::*;
use std::path::{Path, PathBuf};

/// A path with blended corners (a predefined and a non-predefined zone) and two speeds (one not
/// predefined), so the module needs declared speeddata and zonedata.
const TRAJECTORY: &str = r#"
name = "rapid round trip"
speed = "v700"
zone = "z10"
closed = true

[[target]]
name = "a"
xyz_m = [0.0, 0.0, 0.0]
rpy_deg = [180.0, 0.0, 0.0]

[[target]]
name = "b"
xyz_m = [0.3, 0.0, 0.0]
rpy_deg = [180.0, 0.0, 30.0]
zone = "z7"

[[target]]
name = "c"
xyz_m = [0.3, 0.25, 0.1]
rpy_deg = [180.0, 10.0, 30.0]
speed = "v500"

[[target]]
name = "d"
xyz_m = [0.0, 0.25, 0.1]
rpy_deg = [180.0, 0.0, 0.0]
zone = "fine"
"#;

fn json(o: &std::process::Output) -> serde_json::Value {
    assert!(!stderr(o).contains("panicked"), "{}", stderr(o));
    serde_json::from_str(&stdout(o)).unwrap_or_else(|e| panic!("{e}: {} / {}", stdout(o), stderr(o)))
}

fn at_args(p: &serde_json::Value) -> (String, String) {
    (
        format!("{},{},{}", p["x"], p["y"], p["z"]),
        format!("{}", p["yaw_deg"].as_f64().unwrap()),
    )
}

fn check(trajectory: &Path, p: &serde_json::Value, extra: &[&str]) -> serde_json::Value {
    let urdf = bundled_urdf();
    let (at, yaw) = at_args(p);
    let mut args = vec![
        "check",
        urdf.to_str().unwrap(),
        "--trajectory",
        trajectory.to_str().unwrap(),
        "--at",
        &at,
        "--yaw",
        &yaw,
        "--json",
    ];
    args.extend_from_slice(extra);
    let o = run(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    json(&o)
}

fn trace(trajectory: &Path, p: &serde_json::Value, out: &Path) -> Vec<Vec<f64>> {
    let urdf = bundled_urdf();
    let (at, yaw) = at_args(p);
    let o = run(&[
        "trace",
        urdf.to_str().unwrap(),
        "--trajectory",
        trajectory.to_str().unwrap(),
        "--at",
        &at,
        "--yaw",
        &yaw,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let mut r = csv::Reader::from_path(out).unwrap();
    r.records()
        .map(|row| row.unwrap().iter().take(4).map(|v| v.parse().unwrap()).collect())
        .collect()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

struct Scan {
    _dir: tempfile::TempDir,
    trajectory: PathBuf,
    out: PathBuf,
    summary: serde_json::Value,
}

/// Scans `trajectory` with the bundled robot on the 100 mm grid into `out` (plus `extra` flags),
/// which must succeed; returns its summary.json.
fn scan_at_100mm(trajectory: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let urdf = bundled_urdf();
    let mut args = vec![
        "scan",
        urdf.to_str().unwrap(),
        "--trajectory",
        trajectory.to_str().unwrap(),
        "--grid",
        "100mm",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    args.extend(extra);
    let o = run(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn scan() -> Scan {
    let dir = tempfile::tempdir().unwrap();
    let trajectory = dir.path().join("path.toml");
    std::fs::write(&trajectory, TRAJECTORY).unwrap();
    let out = dir.path().join("out");
    let summary = scan_at_100mm(&trajectory, &out, &[]);
    Scan {
        _dir: dir,
        trajectory,
        out,
        summary,
    }
}

#[test]
fn scan_module_read_back_gives_the_same_path_and_energy() {
    let s = scan();
    let speed = s.summary["per_speed"][0]["speed"].as_str().unwrap().to_string();
    assert_eq!(speed, "as-programmed");
    let module = s.out.join("rapid").join(format!("best_{speed}.mod"));
    let text = std::fs::read_to_string(&module).unwrap();
    // The non-predefined speed and zone are declared; the predefined ones used by name.
    for needle in [
        "PERS wobjdata ps_wobj",
        "PERS tooldata ps_tool := [TRUE,[[0,0,200],[1,0,0,0]],[2.8,[0,0,80]",
        "CONST speeddata ps_speed1 := [700,",
        "CONST zonedata ps_zone1 := [FALSE,7,",
        "MoveJ a, ",
        "MoveL b, ps_speed1, ps_zone1, ps_tool \\WObj:=ps_wobj;",
        "MoveL c, v500, z10, ps_tool",
        "MoveL d, ps_speed1, fine, ps_tool",
        "PROC main()",
    ] {
        assert!(text.contains(needle), "'{needle}' not in:\n{text}");
    }
    let best = &s.summary["per_speed"][0]["best"];
    let from_toml = check(&s.trajectory, best, &[]);
    let from_module = check(&module, best, &[]);
    let e = best["energy_j"].as_f64().unwrap();
    assert_eq!(from_toml["energy_j"].as_f64().unwrap(), e);
    let e_module = from_module["energy_j"].as_f64().unwrap();
    assert!(rel(e_module, e) < 1e-9, "module {e_module} J, scan {e} J");
    assert_eq!(from_module["samples"], from_toml["samples"]);
    assert!(
        rel(
            from_module["cycle_time_s"].as_f64().unwrap(),
            from_toml["cycle_time_s"].as_f64().unwrap()
        ) < 1e-9
    );
    // The same TCP path, sample by sample.
    let a = trace(&s.trajectory, best, &s._dir.path().join("a.csv"));
    let b = trace(&module, best, &s._dir.path().join("b.csv"));
    assert_eq!(a.len(), b.len());
    let worst = a
        .iter()
        .zip(&b)
        .flat_map(|(r, q)| r.iter().zip(q).map(|(x, y)| (x - y).abs()))
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "largest difference {worst}");
}

#[test]
fn rapid_command_writes_any_feasible_placement() {
    let s = scan();
    let worst = &s.summary["per_speed"][0]["worst"];
    let index = worst["index"].as_u64().unwrap().to_string();
    let o = run(&["rapid", s.out.to_str().unwrap(), "--index", &index]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let file = PathBuf::from(stdout(&o).trim());
    assert_eq!(
        file,
        s.out.join("rapid").join(format!("placement_{index}_as-programmed.mod"))
    );
    let e = check(&file, worst, &[])["energy_j"].as_f64().unwrap();
    assert!(rel(e, worst["energy_j"].as_f64().unwrap()) < 1e-9);
    // At another speed the moves are re-programmed.
    let o = run(&[
        "rapid",
        s.out.to_str().unwrap(),
        "--index",
        &index,
        "--speed",
        "v200",
        "--out",
        "-",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("MoveL b, v200, ps_zone1"), "{}", stdout(&o));
    // A rejected row: exit 1; an index without a row: exit 2.
    let table = std::fs::read_to_string(s.out.join("placements.csv")).unwrap();
    let rejected = table
        .lines()
        .find(|l| !l.contains(",feasible,") && !l.starts_with("index"))
        .unwrap();
    let r_index = rejected.split(',').next().unwrap();
    let o = run(&["rapid", s.out.to_str().unwrap(), "--index", r_index]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("was rejected by the scan"), "{}", stderr(&o));
    let o = run(&["rapid", s.out.to_str().unwrap(), "--index", "999999999"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--index"), "{}", stderr(&o));
    // An input changed since the scan is refused.
    std::fs::write(&s.trajectory, TRAJECTORY.replace("0.3, 0.25", "0.31, 0.25")).unwrap();
    let o = run(&["rapid", s.out.to_str().unwrap(), "--index", &index]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("has changed since the scan"), "{}", stderr(&o));
}

const MODULE: &str = "MODULE m
  PERS tooldata heavy := [TRUE,[[0,0,150],[1,0,0,0]],[6,[0,10,60],[1,0,0,0],0.02,0.03,0.01]];
  CONST robtarget p1 := [[0,0,0],[0,1,0,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];
  CONST robtarget p2 := [[300,0,0],[0,1,0,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];
  CONST robtarget p3 := [[300,200,100],[0,1,0,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];
  PROC main()
    MoveJ p1, v1000, fine, heavy;
    MoveL p2, v800, z20, heavy;
    MoveL p3, v800, fine, heavy;
    MoveL p1, v800, fine, heavy;
  ENDPROC
ENDMODULE
";

const SAME_AS_TOML: &str = r#"
name = "same"
speed = "v800"
[[target]]
xyz_m = [0.0, 0.0, 0.0]
quat_wxyz = [0.0, 1.0, 0.0, 0.0]
[[target]]
xyz_m = [0.3, 0.0, 0.0]
quat_wxyz = [0.0, 1.0, 0.0, 0.0]
zone = "z20"
[[target]]
xyz_m = [0.3, 0.2, 0.1]
quat_wxyz = [0.0, 1.0, 0.0, 0.0]
[[target]]
xyz_m = [0.0, 0.0, 0.0]
quat_wxyz = [0.0, 1.0, 0.0, 0.0]
"#;

const HEAVY_TOOL: &str = r#"
name = "heavy"
mass_kg = 6.0
com_m = [0.0, 0.01, 0.06]
inertia_kg_m2 = { ixx = 0.02, iyy = 0.03, izz = 0.01 }
[tcp]
xyz_m = [0.0, 0.0, 0.15]
rpy_deg = [0.0, 0.0, 0.0]
[[collision]]
name = "body"
shape = "cylinder"
radius_m = 0.05
length_m = 0.16
xyz_m = [0.0, 0.0, 0.08]
[[collision]]
name = "tip"
shape = "cylinder"
radius_m = 0.012
length_m = 0.04
xyz_m = [0.0, 0.0, 0.18]
"#;

#[test]
fn the_modules_tooldata_replaces_the_tools_mass_and_tcp() {
    let dir = tempfile::tempdir().unwrap();
    let (module, toml, tool) = (
        dir.path().join("m.mod"),
        dir.path().join("p.toml"),
        dir.path().join("heavy.toml"),
    );
    std::fs::write(&module, MODULE).unwrap();
    std::fs::write(&toml, SAME_AS_TOML).unwrap();
    std::fs::write(&tool, HEAVY_TOOL).unwrap();
    let at = serde_json::json!({"x": 0.6, "y": -0.1, "z": 0.3, "yaw_deg": 0.0});
    let urdf = bundled_urdf();
    let o = run(&[
        "check",
        urdf.to_str().unwrap(),
        "--trajectory",
        module.to_str().unwrap(),
        "--at",
        "0.6,-0.1,0.3",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("tooldata heavy replaces the mass"),
        "{}",
        stderr(&o)
    );
    let from_module = json(&o)["energy_j"].as_f64().unwrap();
    let from_toml = check(&toml, &at, &["--tool", tool.to_str().unwrap()])["energy_j"]
        .as_f64()
        .unwrap();
    let default_tool = check(&toml, &at, &[])["energy_j"].as_f64().unwrap();
    assert!(
        rel(from_module, from_toml) < 1e-9,
        "module {from_module} J, TOML with the same tool {from_toml} J"
    );
    assert!(rel(from_module, default_tool) > 1e-3, "the tooldata had no effect");
}

#[test]
fn modules_are_refused_with_file_line_and_reason() {
    let dir = tempfile::tempdir().unwrap();
    let urdf = bundled_urdf();
    for (edit, line, needle) in [
        (
            "    MoveL p3, v800, fine, heavy;\n",
            "    WHILE TRUE DO\n",
            "loops (WHILE)",
        ),
        ("    MoveL p3, v800, fine, heavy;\n", "    SetDO do1, 1;\n", "I/O"),
        (
            "    MoveL p3, v800, fine, heavy;\n",
            "    MoveL p3, v800, fine, heavy \\Conc;\n",
            "\\Conc",
        ),
    ]
    .map(|(a, b, n)| ((a, b), 9, n))
    {
        let file = dir.path().join("prog.mod");
        std::fs::write(&file, MODULE.replace(edit.0, edit.1)).unwrap();
        let o = run(&[
            "check",
            urdf.to_str().unwrap(),
            "--trajectory",
            file.to_str().unwrap(),
            "--at",
            "0.6,-0.1,0.3",
        ]);
        assert_input_error(&o, &file, &[&format!("prog.mod: line {line}: "), needle, "fix:"]);
    }
    // The configuration is the module's: another --config is refused, in check and in the scan.
    let file = dir.path().join("m.mod");
    std::fs::write(&file, MODULE).unwrap();
    let o = run(&[
        "check",
        urdf.to_str().unwrap(),
        "--trajectory",
        file.to_str().unwrap(),
        "--at",
        "0.6,-0.1,0.3",
        "--config",
        "front-down-noflip",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("the RAPID module programs front-up-noflip (cfx = 0)"),
        "{}",
        stderr(&o)
    );
    let o = run(&[
        "scan",
        urdf.to_str().unwrap(),
        "--trajectory",
        file.to_str().unwrap(),
        "--config",
        "all",
        "--grid",
        "200mm",
        "--out",
        dir.path().join("o").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--config"), "{}", stderr(&o));
}

const ARC_MODULE: &str = "MODULE arc
  CONST robtarget p1 := [[0,0,0],[0,1,0,0],[0,0,0,4],[9E9,9E9,9E9,9E9,9E9,9E9]];
  CONST robtarget p2 := [[150,150,0],[0,1,0,0],[0,0,0,4],[9E9,9E9,9E9,9E9,9E9,9E9]];
  CONST robtarget p3 := [[300,0,0],[0,0.9659258262890683,0.25881904510252074,0],[0,0,0,4],[9E9,9E9,9E9,9E9,9E9,9E9]];
  PROC main()
    MoveJ p1, v1000, fine, tool0;
    MoveC p2, p3, v400, fine, tool0;
    MoveL p1, v400, fine, tool0;
  ENDPROC
ENDMODULE
";

#[test]
fn movec_module_scans_writes_movec_and_reads_back_the_same() {
    let dir = tempfile::tempdir().unwrap();
    // cfx 0: the bundled arm's usual configuration (front-up-noflip).
    let module = dir.path().join("arc.mod");
    std::fs::write(&module, ARC_MODULE.replace(",4],[9E9", ",0],[9E9")).unwrap();
    let out = dir.path().join("out");
    let summary = scan_at_100mm(&module, &out, &["--tool", "none"]);
    let best = &summary["per_speed"][0]["best"];
    assert_eq!(summary["per_speed"][0]["speed"], "v400");
    let written = out.join("rapid/best_v400.mod");
    let text = std::fs::read_to_string(&written).unwrap();
    assert!(
        text.contains("MoveC p3_cir, p3, v400, fine, tool0 \\WObj:=ps_wobj;"),
        "{text}"
    );
    assert!(text.contains("CONST robtarget p3_cir := [[150,150,0],"), "{text}");
    let e0 = check(&module, best, &["--tool", "none"])["energy_j"].as_f64().unwrap();
    assert_eq!(e0, best["energy_j"].as_f64().unwrap());
    let e1 = check(&written, best, &["--tool", "none"])["energy_j"].as_f64().unwrap();
    assert!(rel(e1, e0) < 1e-9, "{e1} vs {e0}");
    // The TCP runs on the circle: centre (150, 0, 0) mm of the work object, radius 150 mm.
    let rows = trace(&written, best, &dir.path().join("t.csv"));
    let centre = [
        best["x"].as_f64().unwrap() + 0.15,
        best["y"].as_f64().unwrap(),
        best["z"].as_f64().unwrap(),
    ];
    let on_arc: Vec<f64> = rows
        .iter()
        .filter(|r| r[2] > centre[1] + 1e-3) // the arc bulges to +y; the return line is on y = 0
        .map(|r| ((r[1] - centre[0]).powi(2) + (r[2] - centre[1]).powi(2) + (r[3] - centre[2]).powi(2)).sqrt())
        .collect();
    assert!(on_arc.len() > 20);
    let worst = on_arc.iter().map(|d| (d - 0.15).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-6, "{worst}");
}

#[test]
fn movej_module_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let module = dir.path().join("j.mod");
    let text = ARC_MODULE.replace(",4],[9E9", ",0],[9E9").replace(
        "    MoveC p2, p3, v400, fine, tool0;\n",
        "    MoveJ p3, v400, z10, tool0;\n    MoveL p2, v400, fine, tool0;\n",
    );
    std::fs::write(&module, text).unwrap();
    let out = dir.path().join("out");
    let summary = scan_at_100mm(&module, &out, &[]);
    let best = &summary["per_speed"][0]["best"];
    let written = out.join("rapid/best_v400.mod");
    let text = std::fs::read_to_string(&written).unwrap();
    // The zone stays as programmed (next to a joint move the geometry runs it as a stop).
    assert!(
        text.contains("    MoveJ p3, v400, z10, ps_tool \\WObj:=ps_wobj;\n    MoveL p2,"),
        "{text}"
    );
    let e0 = check(&module, best, &[])["energy_j"].as_f64().unwrap();
    assert_eq!(e0, best["energy_j"].as_f64().unwrap());
    let e1 = check(&written, best, &[])["energy_j"].as_f64().unwrap();
    assert!(rel(e1, e0) < 1e-9, "{e1} vs {e0}");
}

/// The first joint values of a trace (q1..q6) and its energy.
fn first_joints(module: &Path, dir: &Path) -> (Vec<f64>, f64) {
    let urdf = bundled_urdf();
    let out = dir.join("t.csv");
    let o = run(&[
        "trace",
        urdf.to_str().unwrap(),
        "--trajectory",
        module.to_str().unwrap(),
        "--at",
        "0.6,-0.1,0.3",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let mut r = csv::Reader::from_path(&out).unwrap();
    let headers = r.headers().unwrap().clone();
    let row = r.records().next().unwrap().unwrap();
    let q = (1..=6)
        .map(|i| {
            row[headers.iter().position(|h| h == format!("q{i}")).unwrap()]
                .parse()
                .unwrap()
        })
        .collect();
    (q, json(&o)["energy_j"].as_f64().unwrap())
}

#[test]
fn the_first_targets_cf6_picks_the_turn_of_axis_6() {
    let dir = tempfile::tempdir().unwrap();
    let module = dir.path().join("m.mod");
    std::fs::write(&module, MODULE).unwrap();
    let (q, energy) = first_joints(&module, dir.path());
    // The same pose one turn of axis 6 away (within its +-400 degree range).
    let other = if q[5] >= 0.0 {
        q[5] - std::f64::consts::TAU
    } else {
        q[5] + std::f64::consts::TAU
    };
    let cf6 = (other / std::f64::consts::FRAC_PI_2).floor() as i64;
    let p1 = "CONST robtarget p1 := [[0,0,0],[0,1,0,0],[0,0,0,0]";
    assert!(MODULE.contains(p1));
    std::fs::write(
        &module,
        MODULE.replace(p1, &format!("CONST robtarget p1 := [[0,0,0],[0,1,0,0],[0,0,{cf6},0]")),
    )
    .unwrap();
    let (q2, energy2) = first_joints(&module, dir.path());
    assert!(
        (q2[5] - other).abs() < 1e-9,
        "axis 6 at {} rad, expected {other}",
        q2[5]
    );
    for i in 0..5 {
        assert!((q2[i] - q[i]).abs() < 1e-9);
    }
    // The same motion one turn of axis 6 apart: the same energy.
    assert!(rel(energy2, energy) < 1e-9, "{energy2} vs {energy}");
}

/// A cycle from a home position (MoveAbsJ), three linear moves, and back home (MoveAbsJ, a
/// synchronised joint move to the same joint values).
const HOME_MODULE: &str = "MODULE home
  CONST jointtarget home := [[0,10,10,0,70,0],[9E9,9E9,9E9,9E9,9E9,9E9]];
  CONST robtarget p1 := [[0,0,0],[0,1,0,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];
  CONST robtarget p2 := [[300,0,0],[0,1,0,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];
  CONST robtarget p3 := [[300,200,100],[0,1,0,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];
  PROC main()
    MoveAbsJ home, v1000, fine, tool0;
    MoveL p1, v800, fine, tool0;
    MoveL p2, v800, z20, tool0;
    MoveL p3, v800, fine, tool0;
    MoveAbsJ home, v1000, fine, tool0;
  ENDPROC
ENDMODULE
";

const HOME_DEG: [f64; 6] = [0.0, 10.0, 10.0, 0.0, 70.0, 0.0];

/// Every row of a trace CSV by column name.
fn trace_columns(module: &Path, at: &str, out: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let urdf = bundled_urdf();
    let o = run(&[
        "trace",
        urdf.to_str().unwrap(),
        "--trajectory",
        module.to_str().unwrap(),
        "--at",
        at,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let mut r = csv::Reader::from_path(out).unwrap();
    let headers = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|row| row.unwrap().iter().map(|v| v.parse().unwrap()).collect())
        .collect();
    (headers, rows)
}

#[test]
fn moveabsj_home_starts_and_ends_at_the_jointtarget_synchronised_within_the_limits() {
    let dir = tempfile::tempdir().unwrap();
    let module = dir.path().join("home.mod");
    std::fs::write(&module, HOME_MODULE).unwrap();
    let urdf = bundled_urdf();
    let robot = ps_model::load_urdf(&urdf, &ps_model::UrdfOptions::default()).unwrap();
    let drives = ps_model::Drives::load(&urdf.with_file_name("irb1600_10_12.drives.toml"), &robot).unwrap();
    let limits = ps_motion::JointLimits::new(&robot, Some(&drives));
    let home = HOME_DEG.map(f64::to_radians);
    for (at, p3_offset) in [("0.6,-0.1,0.3", [0.3, 0.2, 0.1]), ("0.5,0.1,0.5", [0.3, 0.2, 0.1])] {
        let o = run(&[
            "check",
            urdf.to_str().unwrap(),
            "--trajectory",
            module.to_str().unwrap(),
            "--at",
            at,
            "--json",
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        assert_eq!(json(&o)["status"], "feasible");
        let (h, rows) = trace_columns(&module, at, &dir.path().join("t.csv"));
        let col = |name: &str| {
            h.iter()
                .position(|c| c == name)
                .unwrap_or_else(|| panic!("no column {name}"))
        };
        let q = |row: &[f64]| -> Vec<f64> { (1..=6).map(|i| row[col(&format!("q{i}"))]).collect() };
        // At every placement the cycle starts and ends at the jointtarget's joint values.
        for row in [&rows[0], &rows[rows.len() - 1]] {
            for (i, (a, b)) in q(row).iter().zip(home).enumerate() {
                assert!(
                    (a - b).abs() < 1e-9,
                    "at {at}: axis {} at {a} rad, jointtarget {b}",
                    i + 1
                );
            }
        }
        // The return home is one synchronised joint move: after the TCP leaves p3, every moving
        // axis is at the same fraction of its way to the jointtarget.
        let origin: Vec<f64> = at.split(',').map(|v| v.parse().unwrap()).collect();
        let p3: Vec<f64> = (0..3).map(|i| origin[i] + p3_offset[i]).collect();
        let dist_p3 = |row: &[f64]| {
            ["x", "y", "z"]
                .iter()
                .enumerate()
                .map(|(i, c)| (row[col(c)] - p3[i]).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let last_near = rows
            .iter()
            .rposition(|r| dist_p3(r) < 1e-4)
            .expect("the path passes p3");
        let k0 = last_near + 1;
        let q0 = q(&rows[k0]);
        let moving: Vec<usize> = (0..6).filter(|&i| (q0[i] - home[i]).abs() > 1e-3).collect();
        assert!(moving.len() >= 3, "{q0:?}");
        assert!(rows.len() - k0 > 50, "the joint move has {} samples", rows.len() - k0);
        for (k, row) in rows.iter().enumerate().skip(k0) {
            let qk = q(row);
            let f: Vec<f64> = moving
                .iter()
                .map(|&i| 1.0 - (qk[i] - home[i]) / (q0[i] - home[i]))
                .collect();
            let spread = f.iter().cloned().fold(f64::MIN, f64::max) - f.iter().cloned().fold(f64::MAX, f64::min);
            assert!(spread < 1e-9, "at {at}, sample {k}: fractions {f:?}");
        }
        // No joint speed or acceleration limit exceeded (accelerations up to the differentiation
        // of the samples at the profile's corners).
        for (k, row) in rows.iter().enumerate() {
            for i in 0..6 {
                let (qd, qdd) = (row[col(&format!("qd{}", i + 1))], row[col(&format!("qdd{}", i + 1))]);
                assert!(qd.abs() <= limits.speed[i], "sample {k} axis {}: {qd} rad/s", i + 1);
                assert!(
                    qdd.abs() <= limits.acceleration[i] * 1.02,
                    "sample {k} axis {}: {qdd} rad/s²",
                    i + 1
                );
            }
        }
    }
}

#[test]
fn moveabsj_module_scans_writes_the_jointtarget_and_reads_back_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let module = dir.path().join("home.mod");
    std::fs::write(&module, HOME_MODULE).unwrap();
    let out = dir.path().join("out");
    let summary = scan_at_100mm(&module, &out, &[]);
    let best = &summary["per_speed"][0]["best"];
    let speed = summary["per_speed"][0]["speed"].as_str().unwrap();
    let written = out.join(format!("rapid/best_{speed}.mod"));
    let text = std::fs::read_to_string(&written).unwrap();
    assert!(
        text.contains("CONST jointtarget home := [[0,10,10,0,70,0],[9E9,9E9,9E9,9E9,9E9,9E9]];"),
        "{text}"
    );
    assert_eq!(text.matches("    MoveAbsJ home, v1000, fine, ").count(), 2, "{text}");
    let e0 = check(&module, best, &[])["energy_j"].as_f64().unwrap();
    assert_eq!(e0, best["energy_j"].as_f64().unwrap());
    let e1 = check(&written, best, &[])["energy_j"].as_f64().unwrap();
    assert!(rel(e1, e0) < 1e-9, "{e1} vs {e0}");
}

#[test]
fn a_jointtarget_outside_the_joint_limits_is_refused_with_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let urdf = bundled_urdf();
    let file = dir.path().join("far.mod");
    // Axis 1 of the IRB 1600 turns +-180 degrees: 200 is beyond it. The second MoveAbsJ (line 11).
    let text = HOME_MODULE.replacen(
        "    MoveAbsJ home, v1000, fine, tool0;\n  ENDPROC",
        "    MoveAbsJ far, v1000, fine, tool0;\n  ENDPROC",
        1,
    );
    let text = text.replace(
        "  CONST robtarget p1",
        "  VAR jointtarget far := [[200,10,10,0,70,0],[9E9,9E9,9E9,9E9,9E9,9E9]];\n  CONST robtarget p1",
    );
    assert_eq!(
        text.lines().nth(11).unwrap().trim(),
        "MoveAbsJ far, v1000, fine, tool0;"
    );
    std::fs::write(&file, text).unwrap();
    for cmd in ["check", "trace"] {
        let trace_out = dir.path().join("t.csv");
        let mut args = vec![
            cmd,
            urdf.to_str().unwrap(),
            "--trajectory",
            file.to_str().unwrap(),
            "--at",
            "0.6,-0.1,0.3",
        ];
        if cmd == "trace" {
            args.extend(["--out", trace_out.to_str().unwrap()]);
        }
        let o = run(&args);
        assert_input_error(
            &o,
            &file,
            &["far.mod: line 12: ", "axis 1 at 200", "outside its limits", "fix:"],
        );
        assert!(!trace_out.exists());
    }
}
