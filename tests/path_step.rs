//! `--path-step`: the timing grid's step on the command line (README, "The timing grid's step").

mod common;
use common::*;

/// Best of the 100 mm scan at v1000 (tests/golden/reference_placements.json).
const AT: &str = "-0.2,-0.8,0.5";

fn check(extra: &[&str]) -> (f64, f64) {
    let urdf = bundled_urdf();
    let mut args = vec![
        "check",
        urdf.to_str().unwrap(),
        "--at",
        AT,
        "--speed",
        "v1000",
        "--json",
    ];
    args.extend_from_slice(extra);
    let o = run(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["status"], "feasible", "{v}");
    (v["energy_j"].as_f64().unwrap(), v["cycle_time_s"].as_f64().unwrap())
}

#[test]
fn the_default_step_is_4mm_and_a_1mm_grid_agrees_within_the_stated_bound() {
    let default = check(&[]);
    assert_eq!(check(&["--path-step", "4mm"]), default);
    let fine = check(&["--path-step", "1mm"]);
    // The flag reaches the timing: another grid, other (close) numbers.
    assert_ne!(fine, default);
    // README: on the 50 mm scan, energies within 0.11 % and cycle times within 0.19 % of 1 mm.
    let rel = |a: f64, b: f64| (a / b - 1.0).abs();
    assert!(
        rel(default.0, fine.0) < 1.5e-3,
        "energy {} J on 4 mm, {} J on 1 mm",
        default.0,
        fine.0
    );
    assert!(
        rel(default.1, fine.1) < 2e-3,
        "cycle {} s on 4 mm, {} s on 1 mm",
        default.1,
        fine.1
    );
}

#[test]
fn steps_outside_the_verified_range_are_refused_naming_the_flag() {
    let urdf = bundled_urdf();
    for step in ["0", "-4mm", "50um", "8mm", "abc", "NaN"] {
        let o = run(&["check", urdf.to_str().unwrap(), "--at", AT, "--path-step", step]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{step}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert_eq!(err.matches("error:").count(), 1, "{step}: {err}");
        assert!(err.contains("--path-step"), "{step}: {err}");
    }
}
