//! Hostile-user checks of the scan's output folder through the real binary (task A7): signals in
//! the last phase, where placements.csv is written on a thread of its own beside the heat map,
//! traces, summary and modules; and the findings of that review, each a test that failed before
//! its fix.

mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Coarse enough to take a second or two; two speeds, so the last phase writes several traces.
const COARSE_GRID: &str = "100mm";
/// How often the staging folder is looked at while waiting for the last phase.
const POLL: Duration = Duration::from_millis(1);

fn scan_args<'a>(out: &'a Path, extra: &[&'a str]) -> Vec<String> {
    let mut args = vec![
        bundled_urdf().to_string_lossy().into_owned(),
        "--grid".into(),
        COARSE_GRID.into(),
        "--speed".into(),
        "v500,v1000".into(),
        "--quiet".into(),
        "--out".into(),
        out.to_string_lossy().into_owned(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

fn spawn_scan(out: &Path, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_placement-scan"))
        .args(scan_args(out, extra))
        .current_dir(repo())
        .stderr(Stdio::piped())
        .spawn()
        .expect("binary runs")
}

/// Every file under `dir` with its bytes, by relative path.
fn contents(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<(PathBuf, Vec<u8>)>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.push((p.strip_prefix(root).unwrap().to_path_buf(), std::fs::read(&p).unwrap()));
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

/// Waits until the staging folder beside `out` holds one of the final tables being written
/// (the rows are done: the last phase has begun) or the run has ended.
fn wait_for_the_last_phase(parent: &Path, child: &mut Child) {
    let deadline = Instant::now() + Duration::from_secs(120);
    while Instant::now() < deadline && child.try_wait().unwrap().is_none() {
        for n in names(parent).iter().filter(|n| n.contains(".staging.")) {
            if let Ok(inner) = std::fs::read_dir(parent.join(n)) {
                let names: Vec<String> = inner
                    .filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect();
                if names
                    .iter()
                    .any(|f| f.contains("placements.csv") || f.contains("heatmap"))
                {
                    return;
                }
            }
        }
        std::thread::sleep(POLL);
    }
}

fn signal(child: &Child, sig: &str) -> bool {
    Command::new("kill")
        .args([sig, &child.id().to_string()])
        .stderr(Stdio::null())
        .status()
        .unwrap()
        .success()
}

/// An old set written by another scan (a 150 mm grid) at `parent/out`: its files, to tell it
/// from the new set.
fn old_set(parent: &Path) -> (PathBuf, Vec<(PathBuf, Vec<u8>)>) {
    let out = parent.join("out");
    let o = run(&[
        bundled_urdf().to_str().unwrap(),
        "--grid",
        "150mm",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let before = contents(&out);
    (out, before)
}

/// After a signal (or two) in the last phase: exit 130 with the old set as it was, or exit 0
/// with the new set complete; nothing beside `out` either way.
fn check_outcome(parent: &Path, out: &Path, before: &[(PathBuf, Vec<u8>)], o: &std::process::Output, what: &str) {
    let err = stderr(o);
    assert!(!err.contains("panicked"), "{what}: {err}");
    match o.status.code() {
        Some(130) => assert!(contents(out) == before, "{what}: exit 130 but the old set changed"),
        Some(0) => {
            let files = names(out);
            for f in [
                "placements.csv",
                "heatmap.csv",
                "summary.json",
                "report.html",
                "best_trace_v500.csv",
                "worst_trace_v1000.csv",
                "rapid",
            ] {
                assert!(files.iter().any(|n| n == f), "{what}: exit 0 without {f}: {files:?}");
            }
            assert!(contents(out) != before, "{what}: exit 0 but the old set is still there");
        }
        other => panic!("{what}: exit {other:?}: {err}"),
    }
    assert_eq!(names(parent), ["out"], "{what}: left beside --out");
    assert!(
        names(out).iter().all(|n| !n.starts_with('.')),
        "{what}: left in --out: {:?}",
        names(out)
    );
}

/// A signal at a few moments of the last phase (right as the tables start, then later): the
/// folder holds the old set or the complete new one, matching the exit code, and no staging
/// folder or temporary file is left.
#[test]
fn a_signal_while_the_tables_are_written_leaves_the_old_set_or_the_new_one() {
    for (sig, delay_ms) in [("-INT", 0), ("-TERM", 20), ("-HUP", 60), ("-INT", 120)] {
        let t = tempfile::tempdir().unwrap();
        let (out, before) = old_set(t.path());
        let mut child = spawn_scan(&out, &[]);
        wait_for_the_last_phase(t.path(), &mut child);
        std::thread::sleep(Duration::from_millis(delay_ms));
        signal(&child, sig);
        let o = child.wait_with_output().unwrap();
        check_outcome(
            t.path(),
            &out,
            &before,
            &o,
            &format!("{sig} {delay_ms} ms into the last phase"),
        );
    }
}

/// README: "a second signal stops a scan at once too: temporary files are removed". Two
/// signals 2 ms apart in the last phase: the handler's removal of the staging folder races the
/// writer threads, which rename finished files into it; a plain `remove_dir_all` left the folder
/// (with a trace or a `.tmp`) until the next run into the same `--out`. Racy: up to 20 tries.
#[test]
fn a_second_signal_while_the_tables_are_written_leaves_no_staging_folder() {
    for attempt in 0..20 {
        let t = tempfile::tempdir().unwrap();
        let (out, before) = old_set(t.path());
        let mut child = spawn_scan(&out, &[]);
        wait_for_the_last_phase(t.path(), &mut child);
        std::thread::sleep(Duration::from_millis(5 * (attempt % 4)));
        if signal(&child, "-INT") {
            std::thread::sleep(Duration::from_millis(2));
            signal(&child, "-INT");
        }
        let o = child.wait_with_output().unwrap();
        check_outcome(t.path(), &out, &before, &o, &format!("attempt {attempt}"));
    }
}

/// The merged shards hold the single run's `rapid/best_<speed>.mod`, byte for byte (merge wrote
/// none: each shard now writes its best's, and merge keeps the winning shard's).
#[test]
fn merged_shards_have_the_single_runs_rapid_modules() {
    let t = tempfile::tempdir().unwrap();
    let single = t.path().join("single");
    let o = run(&scan_args(&single, &[]).iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let mut shards = Vec::new();
    for i in 0..2 {
        let dir = t.path().join(format!("shard-{i}"));
        let shard = format!("{i}/2");
        let o = run(&scan_args(&dir, &["--shard", &shard])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>());
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        shards.push(dir);
    }
    let merged = t.path().join("merged");
    let o = run(&[
        "merge",
        shards[0].to_str().unwrap(),
        shards[1].to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // The tables are the same (tests/shards.rs checks it too): only the modules are missing.
    assert_eq!(
        std::fs::read(single.join("placements.csv")).unwrap(),
        std::fs::read(merged.join("placements.csv")).unwrap()
    );
    for speed in ["v500", "v1000"] {
        let name = format!("rapid/best_{speed}.mod");
        let expected = std::fs::read_to_string(single.join(&name)).unwrap();
        let got = std::fs::read_to_string(merged.join(&name)).unwrap_or_else(|e| panic!("merged {name}: {e}"));
        assert_eq!(got, expected, "{name}");
    }
}

/// A small scan (a 40 cm box on the coarse grid) at the one yaw `yaw` (the CLI's text).
fn scan_at_yaw(out: &Path, yaw: &str) -> std::process::Output {
    run(&[
        bundled_urdf().to_str().unwrap(),
        "--grid",
        COARSE_GRID,
        "--bounds",
        "0.6,1.0,-0.2,0.2,0.4,0.8",
        "--yaw",
        yaw,
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ])
}

/// `--yaw -0` is the yaw 0 (the duplicate check knows it: `--yaw -0,0` is refused) in the rows,
/// the heat map and the module's comment too (they wrote std's text of -0.0, "-0").
#[test]
fn a_yaw_of_minus_zero_is_written_as_zero() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let o = scan_at_yaw(&out, "-0");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for table in ["placements.csv", "heatmap.csv"] {
        let text = std::fs::read_to_string(out.join(table)).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let yaw = header.iter().position(|h| *h == "yaw_deg").unwrap();
        for line in lines {
            assert_eq!(line.split(',').nth(yaw), Some("0"), "{table}: {line}");
        }
    }
    let module = std::fs::read_to_string(out.join("rapid/best_v1000.mod")).unwrap();
    assert!(!module.contains("yaw -0 deg"), "{module}");
}

/// A yaw of 1e300 degrees (or 1e17) is far past the precision of an f64 angle (its ulp there is
/// many turns): the rotation scanned would not be one the user can name. It is refused (exit 2)
/// as other absurd settings are (it was accepted and written as a 301-digit yaw_deg).
#[test]
fn a_yaw_beyond_any_precision_is_refused() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let o = scan_at_yaw(&out, "1e300");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--yaw"), "{}", stderr(&o));
}
