//! `calibrate` end to end on generated logs: the bundled robot's ISO cube simulated with a hidden
//! drive parameter set (ps_calibrate::synthetic::HIDDEN_CHANGES), logged with the effects of a
//! real log (1.8 Hz meter with its own clock offset and drift, noise, a quantised energy counter,
//! standby segments and irregular pauses), then fitted through the binary.

mod common;

use common::{assert_input_error, bundled_urdf, repo, run, stderr, stdout};
use ps_calibrate::synthetic::{
    perturbed_drives_toml, synthesize, MeterSpec, RunSpec, HIDDEN_CHANGES, LOGGED_PLACEMENTS,
};
use std::path::{Path, PathBuf};

/// Writes the hidden drives file and one pair of logs per placement; returns the hidden drives
/// path and the (joints, power) pairs, and each pair's true clock offset at its first meter row.
fn make_logs(
    dir: &Path,
    placements: &[[f64; 3]],
    cycles: usize,
    meter: &MeterSpec,
) -> (PathBuf, Vec<(PathBuf, PathBuf, f64)>) {
    let nominal = std::fs::read_to_string(repo().join("robots/irb1600/irb1600_10_12.drives.toml")).unwrap();
    let hidden = dir.join("hidden.drives.toml");
    std::fs::write(&hidden, perturbed_drives_toml(&nominal, &HIDDEN_CHANGES).unwrap()).unwrap();
    let mut config = ps_scan::SceneConfig::new(bundled_urdf());
    config.drives = ps_model::DrivesChoice::File(hidden.clone());
    let scene = ps_scan::Scene::load(&config).unwrap();
    let scenario = &scene.scenarios[0];
    let mut pairs = Vec::new();
    for (i, at) in placements.iter().enumerate() {
        let robot_t0_s = 50.0 + 200.0 * i as f64;
        let run_spec = RunSpec {
            wobj_in_base: ps_motion::work_object_pose(*at, 0.0),
            config: ps_kinematics::Config::DEFAULT,
            cycles,
            standby_s: 4.0,
            pause_s: (0.5, 2.0),
            robot_t0_s,
            joint_log_every: 2,
        };
        let m = MeterSpec {
            offset_s: meter.offset_s + 0.9 * i as f64,
            ..meter.clone()
        };
        let logs = synthesize(scenario, &scenario.power, &run_spec, &m, 11 + i as u64).unwrap();
        let (j, p) = (
            dir.join(format!("p{i}.joints.csv")),
            dir.join(format!("p{i}.power.csv")),
        );
        std::fs::write(&j, logs.joints_csv).unwrap();
        std::fs::write(&p, logs.power_csv).unwrap();
        // t_meter = offset + (1 + drift) t_robot; the first meter row is margin_s before the run.
        let tm0 = m.offset_s + (1.0 + m.drift) * robot_t0_s - m.margin_s;
        let t_robot = (tm0 - m.offset_s) / (1.0 + m.drift);
        pairs.push((j, p, tm0 - t_robot));
    }
    (hidden, pairs)
}

fn calibrate_args(pairs: &[(PathBuf, PathBuf, f64)], out: &Path) -> Vec<String> {
    let mut a = vec!["calibrate".to_string(), bundled_urdf().display().to_string()];
    for (j, p, _) in pairs {
        a.extend([
            "--joints-csv".into(),
            j.display().to_string(),
            "--power-csv".into(),
            p.display().to_string(),
        ]);
    }
    a.extend(["--out".into(), out.display().to_string(), "--json".into()]);
    a
}

fn run_json(args: &[String]) -> serde_json::Value {
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = run(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_str(&stdout(&o)).unwrap_or_else(|e| panic!("{e}: {}", stdout(&o)))
}

fn hidden_value(name: &str) -> Option<f64> {
    HIDDEN_CHANGES.iter().find_map(|(entry, field, v)| {
        let n = match entry {
            Some(k) => format!("axis[{k}].{field}"),
            None => field.to_string(),
        };
        (n == name).then_some(*v)
    })
}

/// Energy of one placement (`check --json`) with a drives file: (motor energy, supply energy
/// including standby) in J.
fn check_energy(drives: &Path, at: [f64; 3]) -> (f64, f64) {
    let at = format!("{},{},{}", at[0], at[1], at[2]);
    let o = run(&[
        "check",
        bundled_urdf().to_str().unwrap(),
        "--at",
        &at,
        "--drives",
        drives.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let e = v["energy_j"].as_f64().unwrap();
    (e, e + v["standby_energy_j"].as_f64().unwrap())
}

/// Energies of the feasible rows of a 100 mm scan, by candidate index.
fn scan_energies(drives: &Path, out: &Path) -> std::collections::BTreeMap<u64, f64> {
    let o = run(&[
        bundled_urdf().to_str().unwrap(),
        "--grid",
        "100mm",
        "--drives",
        drives.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut r = csv::Reader::from_path(out.join("placements.csv")).unwrap();
    let h = r.headers().unwrap().clone();
    let col = |n: &str| h.iter().position(|x| x == n).unwrap();
    let (ci, cs, ce) = (col("index"), col("status"), col("energy_j"));
    r.records()
        .map(|x| x.unwrap())
        .filter(|x| &x[cs] == "feasible")
        .map(|x| (x[ci].parse().unwrap(), x[ce].parse().unwrap()))
        .collect()
}

#[test]
fn calibration_recovers_the_hidden_parameters_energies_and_ranking() {
    let dir = tempfile::tempdir().unwrap();
    // A power_w log (2 W noise), 16 cycles per placement: each log spans about 75 s, enough for
    // the drift estimate.
    let meter = MeterSpec {
        write_energy: false,
        ..MeterSpec::default()
    };
    let (hidden, pairs) = make_logs(dir.path(), &LOGGED_PLACEMENTS, 16, &meter);
    let fitted = dir.path().join("fitted.drives.toml");
    let v = run_json(&calibrate_args(&pairs, &fitted));
    // Clocks: offsets within 20 ms, drift within 150 ppm of the meter's 300 ppm.
    for (r, (_, _, offset)) in v["recordings"].as_array().unwrap().iter().zip(&pairs) {
        let a = &r["alignment"];
        let got = a["clock"]["offset_s"].as_f64().unwrap();
        assert!((got - offset).abs() < 0.02, "offset {got} vs {offset}");
        assert_eq!(a["drift_estimated"], true);
        let drift = a["clock"]["drift"].as_f64().unwrap();
        assert!((drift - meter.drift).abs() < 150e-6, "drift {drift}");
        assert_eq!(r["basis"], "power_w");
    }
    // The identifiable parameters. Supply power sees the constant power (standby plus the drive
    // losses, represented by standby_power_w) and the gear efficiencies of the gravity-loaded
    // shoulder and elbow precisely; the friction terms of an axis are separated only partly (a
    // held Coulomb term that differs from its hidden value shifts the fitted viscous one), so
    // their errors are printed, not bounded. Stated tolerances: constant power 3 W (of 272 W;
    // its error, 2.6 W against a standard error of 0.28 W, is the held parameters' bias, which
    // moves with the motion: it grew from below 2 W when the jerk sweeps' fix of 2026-12-12
    // shortened the starts and stops),
    // shoulder and elbow gear efficiency 0.03 (their standard errors are 0.005-0.006; the rest is
    // the bias of the held parameters).
    let params = v["parameters"].as_array().unwrap();
    let param = |name: &str| params.iter().find(|p| p["name"] == name).unwrap();
    for p in params.iter().filter(|p| p["status"] == "fitted") {
        let name = p["name"].as_str().unwrap();
        let hidden_v = hidden_value(name).unwrap_or(p["nominal"].as_f64().unwrap());
        let (value, se) = (p["value"].as_f64().unwrap(), p["std_error"].as_f64().unwrap());
        eprintln!(
            "{name}: fitted {value} ± {se}, hidden {hidden_v}, error {:.3e}",
            value - hidden_v
        );
    }
    for (name, tolerance) in [
        ("standby_power_w", 3.0),
        ("axis[1].gear_efficiency", 0.03),
        ("axis[2].gear_efficiency", 0.03),
    ] {
        let p = param(name);
        assert_eq!(p["status"], "fitted", "{p}");
        let (value, hidden_v) = (p["value"].as_f64().unwrap(), hidden_value(name).unwrap());
        assert!(
            (value - hidden_v).abs() < tolerance,
            "{name}: {value} vs hidden {hidden_v}"
        );
        assert!(
            (hidden_v - p["nominal"].as_f64().unwrap()).abs() > tolerance,
            "{name}: the test must move it"
        );
    }
    let cv = &v["cross_validation"];
    eprintln!("cross-validation: {cv}");
    for r in v["recordings"].as_array().unwrap() {
        eprintln!("{}: alignment {}", r["label"], r["alignment"]);
    }
    assert_eq!(cv["unit"], "cycle");
    assert_eq!(cv["folds"], 10);
    assert!(cv["mape_energy_percent"].as_f64().unwrap() < 1.0, "{cv}");
    assert!(cv["mape_energy_nominal_percent"].as_f64().unwrap() > 5.0, "{cv}");
    assert!(
        cv["rms_power_w"].as_f64().unwrap() < 0.5 * cv["rms_power_nominal_w"].as_f64().unwrap(),
        "{cv}"
    );
    // Held-out placements (not logged, between the logged ones): energy per cycle within 2 % of
    // the hidden model's.
    for at in [[0.0, -0.8, 0.7], [0.1, -0.9, 0.3], [0.5, -0.3, 0.7]] {
        let (hm, hs) = check_energy(&hidden, at);
        let (fm, fs) = check_energy(&fitted, at);
        let (nm, _) = check_energy(&repo().join("robots/irb1600/irb1600_10_12.drives.toml"), at);
        eprintln!(
            "{at:?}: hidden {hm:.2} J ({hs:.2} J at the supply), fitted {fm:.2} J ({fs:.2} J), nominal {nm:.2} J"
        );
        assert!((fm - hm).abs() / hm < 0.02, "{at:?}: motor energy {fm} vs hidden {hm}");
        assert!((fs - hs).abs() / hs < 0.02, "{at:?}: supply energy {fs} vs hidden {hs}");
    }
    // Ranking on a coarse scan: the fitted drives rank like the hidden ones; the nominal do not.
    let eh = scan_energies(&hidden, &dir.path().join("scan_hidden"));
    let ef = scan_energies(&fitted, &dir.path().join("scan_fitted"));
    let en = scan_energies(
        &repo().join("robots/irb1600/irb1600_10_12.drives.toml"),
        &dir.path().join("scan_nominal"),
    );
    assert_eq!(eh.keys().collect::<Vec<_>>(), ef.keys().collect::<Vec<_>>());
    let h: Vec<f64> = eh.values().copied().collect();
    let f: Vec<f64> = eh.keys().map(|k| ef[k]).collect();
    let n: Vec<f64> = eh.keys().map(|k| en[k]).collect();
    let (sf, sn) = (
        ps_calibrate::stats::spearman(&h, &f).unwrap(),
        ps_calibrate::stats::spearman(&h, &n).unwrap(),
    );
    eprintln!(
        "Spearman vs hidden on {} placements: nominal {sn:.4}, calibrated {sf:.4}",
        h.len()
    );
    assert!(sf >= 0.95, "calibrated Spearman {sf}");
    assert!(sn < sf, "nominal {sn} vs calibrated {sf}");
    // The scan records the fitted drives file with its hash.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("scan_fitted/summary.json")).unwrap()).unwrap();
    let rec = &summary["inputs"]["drives"];
    assert!(rec["path"].as_str().unwrap().ends_with("fitted.drives.toml"), "{rec}");
    assert_eq!(
        rec["sha256"].as_str().unwrap(),
        ps_scan::report::sha256_hex(&std::fs::read(&fitted).unwrap())
    );
}

/// A small valid pair of logs (one placement, `cycles` cycles), as text.
fn small_logs(cycles: usize, standby_s: f64, meter: &MeterSpec) -> (String, String) {
    let nominal = std::fs::read_to_string(repo().join("robots/irb1600/irb1600_10_12.drives.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let hidden = dir.path().join("hidden.drives.toml");
    std::fs::write(&hidden, perturbed_drives_toml(&nominal, &HIDDEN_CHANGES).unwrap()).unwrap();
    let mut config = ps_scan::SceneConfig::new(bundled_urdf());
    config.drives = ps_model::DrivesChoice::File(hidden);
    let scene = ps_scan::Scene::load(&config).unwrap();
    let run_spec = RunSpec {
        wobj_in_base: ps_motion::work_object_pose(LOGGED_PLACEMENTS[0], 0.0),
        config: ps_kinematics::Config::DEFAULT,
        cycles,
        standby_s,
        pause_s: (0.5, 2.0),
        robot_t0_s: 10.0,
        joint_log_every: 3,
    };
    let logs = synthesize(&scene.scenarios[0], &scene.scenarios[0].power, &run_spec, meter, 5).unwrap();
    (logs.joints_csv, logs.power_csv)
}

fn calibrate_files(dir: &Path, joints: &str, power: &str) -> (PathBuf, PathBuf, std::process::Output) {
    let (j, p) = (dir.join("j.csv"), dir.join("p.csv"));
    std::fs::write(&j, joints).unwrap();
    std::fs::write(&p, power).unwrap();
    let out = dir.join("fitted.drives.toml");
    let o = run(&[
        "calibrate",
        bundled_urdf().to_str().unwrap(),
        "--joints-csv",
        j.to_str().unwrap(),
        "--power-csv",
        p.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    (j, p, o)
}

#[test]
fn a_cumulative_energy_log_with_standby_calibrates_and_compare_reports_both_sides() {
    // Energy counter only (0.01 Wh steps), 12 cycles with standby before and after.
    let meter = MeterSpec {
        write_power: false,
        ..MeterSpec::default()
    };
    let (joints, power) = small_logs(12, 6.0, &meter);
    let dir = tempfile::tempdir().unwrap();
    let (j, p, o) = calibrate_files(dir.path(), &joints, &power);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains("energy_wh differences") && out.contains("cross-validation by cycle"),
        "{out}"
    );
    let fitted = dir.path().join("fitted.drives.toml");
    let text = std::fs::read_to_string(&fitted).unwrap();
    assert!(text.contains("# fitted standby_power_w"), "{text}");
    // compare: the fitted model against the log, side by side, and the nominal one is further off.
    let cmp = |drives: &Path| -> serde_json::Value {
        let o = run(&[
            "compare",
            bundled_urdf().to_str().unwrap(),
            "--drives",
            drives.to_str().unwrap(),
            "--joints-csv",
            j.to_str().unwrap(),
            "--power-csv",
            p.to_str().unwrap(),
            "--joints-csv",
            j.to_str().unwrap(),
            "--power-csv",
            p.to_str().unwrap(),
            "--label",
            "A",
            "--label",
            "B",
            "--json",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_str(&stdout(&o)).unwrap()
    };
    let f = cmp(&fitted);
    let n = cmp(&repo().join("robots/irb1600/irb1600_10_12.drives.toml"));
    let run0 = &f["runs"][0];
    assert_eq!(run0["label"], "A");
    assert_eq!(run0["cycles"], 12);
    let err_f = run0["energy_error"].as_f64().unwrap().abs();
    let err_n = n["runs"][0]["energy_error"].as_f64().unwrap().abs();
    assert!(err_f < 0.01 && err_n > 0.05, "fitted {err_f}, nominal {err_n}");
    // The measured side depends on the model only through the clock alignment.
    let (mf, mn) = (
        run0["measured"]["energy_per_cycle_j"].as_f64().unwrap(),
        n["runs"][0]["measured"]["energy_per_cycle_j"].as_f64().unwrap(),
    );
    assert!((mf - mn).abs() / mf < 0.005, "{mf} vs {mn}");
    let active = run0["measured"]["active_share"].as_f64().unwrap();
    assert!(active > 0.3 && active < 0.95, "{active}");
    // B is the same run as A: no difference.
    assert_eq!(f["runs"][1]["relative_to_first"]["measured"].as_f64(), Some(0.0));
}

#[test]
fn bad_logs_get_one_clear_error() {
    let (joints, power) = small_logs(12, 6.0, &MeterSpec::default());
    let dir = tempfile::tempdir().unwrap();
    // Time going backwards in the power log (rows 5 and 6 swapped).
    let mut lines: Vec<&str> = power.lines().collect();
    lines.swap(5, 6);
    let (_, p, o) = calibrate_files(dir.path(), &joints, &(lines.join("\n") + "\n"));
    assert_input_error(&o, &p, &["line 7", "does not increase"]);
    // ... and in the joint log.
    let mut jl: Vec<&str> = joints.lines().collect();
    jl.swap(10, 11);
    let (j, _, o) = calibrate_files(dir.path(), &(jl.join("\n") + "\n"), &power);
    assert_input_error(&o, &j, &["line 12"]);
    // A meter log of another day: no overlap within the searched clock offsets.
    let shifted: String = power
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                return format!("{l}\n");
            }
            let (t, rest) = l.split_once(',').unwrap();
            format!("{},{rest}\n", t.parse::<f64>().unwrap() + 86_400.0)
        })
        .collect();
    let (_, p, o) = calibrate_files(dir.path(), &joints, &shifted);
    assert_input_error(
        &o,
        &p,
        &["fewer than 8 meter intervals", "within ±300 s", "--time-offset"],
    );
    // A constant power reading.
    let constant: String = power
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                return "t,power_w\n".to_string();
            }
            format!("{},300.00\n", l.split(',').next().unwrap())
        })
        .collect();
    let (_, p, o) = calibrate_files(dir.path(), &joints, &constant);
    assert_input_error(&o, &p, &["constant"]);
    // Too short: one cycle.
    let (jshort, pshort) = small_logs(1, 1.0, &MeterSpec::default());
    let (j, _, o) = calibrate_files(dir.path(), &jshort, &pshort);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.starts_with("error: ") && err.contains("too short to fit") && !err.contains("panicked"),
        "{err}"
    );
    let _ = j;
    // A header the reader does not know.
    let (_, p, o) = calibrate_files(dir.path(), &joints, "t,watts\n0,1\n1,2\n2,3\n");
    assert_input_error(&o, &p, &["line 1", "unknown column 'watts'"]);
    // Unpaired logs.
    let o = run(&[
        "calibrate",
        bundled_urdf().to_str().unwrap(),
        "--joints-csv",
        "a.csv",
        "--joints-csv",
        "b.csv",
        "--power-csv",
        "c.csv",
        "--out",
        dir.path().join("x.toml").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("in pairs"), "{}", stderr(&o));
    // Nothing was written by any failed run.
    assert!(!dir.path().join("fitted.drives.toml").exists());
}
