//! A hostile or careless user against the scan, `trace` and the output targets, through the real
//! binary: each case gets exit code 2 (or 130 for a signal), one clear message, no panic, and no
//! partial, mixed or replaced output.

mod common;
use common::*;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_placement-scan"));
    c.current_dir(repo());
    c
}

/// Exit 2, exactly one `error:` message containing every needle, no panic.
fn assert_one_error(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked") && !err.contains("RUST_BACKTRACE"), "{err}");
    assert_eq!(err.matches("error:").count(), 1, "{err}");
    for n in needles {
        assert!(err.contains(n), "missing '{n}' in: {err}");
    }
}

/// Every file of an output folder with its bytes, the files of its subfolders (rapid/) included.
fn contents(dir: &Path) -> Vec<(String, Vec<u8>)> {
    names(dir)
        .into_iter()
        .flat_map(|n| {
            let path = dir.join(&n);
            if path.is_dir() {
                contents(&path)
                    .into_iter()
                    .map(|(m, b)| (format!("{n}/{m}"), b))
                    .collect()
            } else {
                vec![(n, std::fs::read(path).unwrap())]
            }
        })
        .collect()
}

fn scan_into(out: &Path, extra: &[&str]) -> Output {
    let urdf = bundled_urdf();
    let mut args = vec![
        urdf.to_str().unwrap(),
        "--grid",
        "150mm",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    run(&args)
}

#[test]
fn cli_values_name_the_flag_and_the_fix() {
    let urdf = bundled_urdf();
    let u = urdf.to_str().unwrap();
    for (args, needles) in [
        (vec![u, "--grid", "-20mm"], vec!["--grid", "positive"]),
        (vec![u, "--grid", "1mm"], vec!["--max-candidates", "candidates"]),
        (vec![u, "--speed", "v500,500mm/s"], vec!["--speed", "same speed"]),
        (vec![u, "--speed", "v700,0.7m/s"], vec!["--speed", "same speed"]),
        (vec![u, "--yaw", "0,360"], vec!["--yaw", "same way"]),
        (vec![u, "--yaw", "102,462"], vec!["--yaw", "same way"]),
        (vec![u, "--clearance", "-1"], vec!["--clearance"]),
        (vec![u, "--tcp-jerk", "-inf"], vec!["--tcp-jerk"]),
        (vec![u, "--dt", "1us"], vec!["--dt"]),
        (vec![u, "--tcp-acc", "NaN"], vec!["--tcp-acc"]),
        (vec![u, "--clearance", "NaN"], vec!["--clearance"]),
        (vec![u, "--gravity", "0,0,-9810"], vec!["--gravity"]),
        (vec![u, "--threads", "100000"], vec!["--threads"]),
    ] {
        let o = run(&args);
        assert_one_error(&o, &needles);
    }
}

#[test]
fn a_floor_above_the_reach_is_blamed_on_the_cell() {
    let dir = tempfile::tempdir().unwrap();
    let cell = dir.path().join("cell.toml");
    std::fs::write(&cell, "name = \"high floor\"\nfloor = true\nfloor_z_m = 5.0\n").unwrap();
    let o = scan_into(&dir.path().join("out"), &["--cell", cell.to_str().unwrap()]);
    assert_one_error(
        &o,
        &[
            "floor",
            "no placement keeps the whole path above the floor",
            "floor_z_m",
        ],
    );
    // A floor below the top of the reach but above what the path needs.
    std::fs::write(&cell, "name = \"high floor\"\nfloor = true\nfloor_z_m = 1.9\n").unwrap();
    let o = scan_into(&dir.path().join("out"), &["--cell", cell.to_str().unwrap()]);
    assert_one_error(&o, &["floor", "floor_z_m"]);
}

#[test]
fn output_targets_that_are_not_plain_files_or_folders_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let fifo = d.join("fifo");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let file = d.join("file.txt");
    std::fs::write(&file, "keep").unwrap();
    let link = d.join("link");
    std::os::unix::fs::symlink(&file, &link).unwrap();
    let urdf = bundled_urdf();
    let u = urdf.to_str().unwrap();
    // The scan's --out.
    for (out, needle) in [
        (Path::new("/dev/null"), "special file"),
        (fifo.as_path(), "special file"),
        (file.as_path(), "regular file"),
        (link.as_path(), "symbolic link"),
    ] {
        assert_one_error(&scan_into(out, &[]), &[needle, "--out"]);
    }
    // trace --out and energy --out: only a regular file is replaced.
    for out in [Path::new("/dev/null"), fifo.as_path(), link.as_path(), d] {
        let o = run(&["trace", u, "--at", "0.7,-0.2,0.5", "--out", out.to_str().unwrap()]);
        assert_one_error(&o, &["an output replaces only regular files"]);
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep");
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::metadata("/dev/null").unwrap().file_type().is_char_device());
    assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
    // A folder with the user's own files is not a scan's to replace.
    let mine = d.join("mine");
    std::fs::create_dir(&mine).unwrap();
    std::fs::write(mine.join("notes.txt"), "keep").unwrap();
    assert_one_error(&scan_into(&mine, &[]), &["notes.txt", "--out"]);
    assert_eq!(names(&mine), ["notes.txt"]);
}

#[test]
fn a_failed_or_second_scan_leaves_the_first_scans_outputs_whole() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = scan_into(&out, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let first = contents(&out);
    assert!(first.len() >= 5);
    // A second scan into the same folder that is refused changes nothing (one stopped by a
    // signal is tested in the library: crates/scan/tests/scan_api.rs).
    let o = scan_into(&out, &["--speed", "v500,v500"]);
    assert_eq!(o.status.code(), Some(2));
    let again = contents(&out);
    assert!(first == again, "outputs changed");
    // A scan with other settings replaces the whole set: no trace of the old speed remains.
    let o = scan_into(&out, &["--speed", "v500,v1000"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let n = names(&out);
    assert!(
        n.contains(&"best_trace_v500.csv".to_string()) && !n.contains(&"best_trace.csv".to_string()),
        "{n:?}"
    );
    assert_eq!(names(&out.join("rapid")), ["best_v1000.mod", "best_v500.mod"]);
    assert_eq!(names(dir.path()), ["out"], "staging left behind");
}

#[test]
fn two_scans_into_one_folder_never_mix() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let urdf = bundled_urdf();
    let start = |speed: &str| {
        bin()
            .args([
                urdf.to_str().unwrap(),
                "--grid",
                "60mm",
                "--quiet",
                "--speed",
                speed,
                "--out",
                out.to_str().unwrap(),
            ])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let a = start("v500");
    std::thread::sleep(Duration::from_millis(300));
    let b = start("v1000");
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    // One of them ran (and wrote every file of its own set); the other was refused, or, if the
    // first had already finished, replaced the whole set.
    let codes = (a.status.code(), b.status.code());
    assert!(
        matches!(codes, (Some(0), Some(0)) | (Some(0), Some(2)) | (Some(2), Some(0))),
        "{codes:?}: {} / {}",
        stderr(&a),
        stderr(&b)
    );
    for o in [&a, &b] {
        if o.status.code() == Some(2) {
            assert!(stderr(o).contains("another placement-scan"), "{}", stderr(o));
        }
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let speed = summary["settings"]["speeds"][0].as_str().unwrap().to_string();
    let heat = std::fs::read_to_string(out.join("heatmap.csv")).unwrap();
    let rows: Vec<&str> = heat.lines().skip(1).collect();
    assert!(
        !rows.is_empty() && rows.iter().all(|l| l.contains(&format!(",{speed},"))),
        "mixed outputs"
    );
    let placements = std::fs::read_to_string(out.join("placements.csv")).unwrap();
    assert!(
        placements.lines().skip(1).all(|l| l.contains(&format!(",{speed},"))),
        "mixed outputs"
    );
}

/// Sends `signal` to a scan after `after` and checks it stops with 130 and leaves nothing.
fn signal_mid_scan(signal: &str, grid: &str, after: Duration) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let urdf = bundled_urdf();
    let child = bin()
        .args([
            urdf.to_str().unwrap(),
            "--grid",
            grid,
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(after);
    assert!(Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    let t = Instant::now();
    let o = child.wait_with_output().unwrap();
    assert!(t.elapsed() < Duration::from_secs(20), "slow to stop");
    assert_eq!(o.status.code(), Some(130), "{signal}: {}", stderr(&o));
    assert!(stderr(&o).contains("interrupted"), "{}", stderr(&o));
    // The run made `out` and wrote nothing into it: neither it nor a staging folder remains.
    assert!(
        names(dir.path()).is_empty(),
        "{signal}: left behind: {:?}",
        names(dir.path())
    );
}

#[test]
fn sigterm_and_sigint_stop_a_scan_the_same_way() {
    signal_mid_scan("-TERM", "10mm", Duration::from_millis(1500));
    signal_mid_scan("-INT", "10mm", Duration::from_millis(1500));
}

#[test]
fn sigint_is_seen_during_the_capsule_count() {
    // 5 mm: 1.5e8 grid points, about a second of capsule counting before the first chunk.
    signal_mid_scan("-INT", "5mm", Duration::from_millis(400));
}

#[test]
fn a_killed_runs_staging_folder_is_removed_by_the_next_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let urdf = bundled_urdf();
    let mut child = bin()
        .args([
            urdf.to_str().unwrap(),
            "--grid",
            "10mm",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ])
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    child.kill().unwrap(); // SIGKILL: no handler runs
    child.wait().unwrap();
    let stale: Vec<String> = names(dir.path())
        .into_iter()
        .filter(|n| n.contains("staging"))
        .collect();
    assert_eq!(stale.len(), 1, "{:?}", names(dir.path()));
    let o = scan_into(&out, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(names(dir.path()), ["out"]);
}

#[test]
fn a_closed_stdout_ends_quietly() {
    let urdf = bundled_urdf();
    let u = urdf.to_str().unwrap();
    for args in [
        vec!["fk", u, "--joints", "0,0,0,0,0,0", "--json"],
        vec!["ik", u, "--pose", "0.8,0.1,0.6,0,0,1,0"],
        vec!["check", u, "--at", "0.7,-0.2,0.5"],
    ] {
        let mut child = bin()
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take()); // the reader is gone, as with `| true`
        let o = child.wait_with_output().unwrap();
        let err = stderr(&o);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert_ne!(o.status.code(), Some(101), "{args:?}: {err}");
    }
}

#[test]
fn outputs_never_overwrite_an_input() {
    let dir = tempfile::tempdir().unwrap();
    copy_dir(&repo().join("robots/irb1600"), dir.path());
    let urdf = dir.path().join("irb1600_10_12.urdf");
    let before = std::fs::read(&urdf).unwrap();
    let u = urdf.to_str().unwrap();
    let o = run(&["trace", u, "--at", "0.7,-0.2,0.5", "--out", u]);
    assert_one_error(&o, &["is the input file", "another file name"]);
    let log = dir.path().join("log.csv");
    let mut text = String::from("t,q1,q2,q3,q4,q5,q6\n");
    for k in 0..50 {
        text += &format!("{},{},0,0,0,0,0\n", k as f64 * 0.004, k as f64 * 0.001);
    }
    std::fs::write(&log, &text).unwrap();
    let l = log.to_str().unwrap();
    let o = run(&["energy", u, "--joints-csv", l, "--out", l]);
    assert_one_error(&o, &["is the input file"]);
    assert_eq!(std::fs::read(&urdf).unwrap(), before);
    assert_eq!(std::fs::read_to_string(&log).unwrap(), text);
}

#[test]
fn a_full_stdout_is_one_error_not_a_panic() {
    let urdf = bundled_urdf();
    let o = bin()
        .args(["fk", urdf.to_str().unwrap(), "--joints", "0,0,0,0,0,0", "--json"])
        .stdout(std::fs::File::create("/dev/full").unwrap())
        .output()
        .unwrap();
    assert_one_error(&o, &["cannot write to standard output"]);
}

#[test]
fn out_through_a_trailing_slash_or_dot_is_the_folder_itself() {
    let dir = tempfile::tempdir().unwrap();
    let real = dir.path().join("real");
    std::fs::create_dir(&real).unwrap();
    let link = dir.path().join("link");
    std::os::unix::fs::symlink(&real, &link).unwrap();
    // `link/` follows the link in a metadata call; the scan must still see a symlink.
    let o = scan_into(Path::new(&format!("{}/", link.display())), &[]);
    assert_one_error(&o, &["symbolic link"]);
    // `out/.` is `out`: a second scan replaces the first's set.
    let out = dir.path().join("out");
    assert_eq!(scan_into(&out, &[]).status.code(), Some(0));
    let o = scan_into(Path::new(&format!("{}/.", out.display())), &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(names(&out).contains(&"summary.json".to_string()));
    assert_eq!(names(dir.path()), ["link", "out", "real"]);
}

#[test]
fn the_folder_keeps_its_mode() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o750)).unwrap();
    assert_eq!(scan_into(&out, &[]).status.code(), Some(0));
    assert_eq!(std::fs::metadata(&out).unwrap().permissions().mode() & 0o777, 0o750);
    // (A scan stopped by a signal into a folder it created leaves no empty folder: see
    // sigterm_and_sigint_stop_a_scan_the_same_way.)
}

#[test]
fn dc_link_regeneration_needs_the_links_data() {
    let dir = tempfile::tempdir().unwrap();
    let drives = dir.path().join("no_link.drives.toml");
    let text = std::fs::read_to_string(repo().join("robots/irb1600/irb1600_10_12.drives.toml")).unwrap();
    let start = text.find("[dc_link]").unwrap();
    let end = start + text[start..].find("\n\n").unwrap();
    std::fs::write(&drives, format!("{}{}", &text[..start], &text[end..])).unwrap();
    let urdf = bundled_urdf();
    let u = urdf.to_str().unwrap();
    let o = run(&[
        "check",
        u,
        "--at",
        "0.7,-0.2,0.5",
        "--regen",
        "dc-link",
        "--drives",
        drives.to_str().unwrap(),
    ]);
    assert_one_error(&o, &["dc-link", "[dc_link]"]);
    // With the bundled link, braking energy is reused: between full return (to rounding: in the
    // cyclic steady state its 121 J can hold every braking phase, so it may equal full) and
    // instant clipping.
    let e = |regen: &str| {
        let o = run(&["check", u, "--at", "-0.26,-0.82,0.54", "--regen", regen, "--json"]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        serde_json::from_str::<serde_json::Value>(&stdout(&o)).unwrap()["energy_j"]
            .as_f64()
            .unwrap()
    };
    let (bus, link, full) = (e("dc-bus"), e("dc-link"), e("full"));
    assert!(
        full <= link + 1e-9 * full && link < bus,
        "full {full}, dc-link {link}, dc-bus {bus}"
    );
}

/// A mount point (a container volume, here a bind mount) cannot be exchanged with its staging
/// folder: the set is staged inside it and switched file by file. Needs `mount` (root, as in CI);
/// where mounting is not permitted the test says so and checks nothing.
#[test]
fn a_mount_point_as_out_is_switched_file_by_file() {
    let dir = tempfile::tempdir().unwrap();
    let (src, dst) = (dir.path().join("src"), dir.path().join("dst"));
    std::fs::create_dir(&src).unwrap();
    std::fs::create_dir(&dst).unwrap();
    let mounted = Command::new("mount")
        .arg("--bind")
        .arg(&src)
        .arg(&dst)
        .stderr(Stdio::null())
        .status();
    if !mounted.is_ok_and(|s| s.success()) {
        eprintln!("skipped: cannot bind-mount here");
        return;
    }
    struct Unmount<'a>(&'a Path);
    impl Drop for Unmount<'_> {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(self.0).status();
        }
    }
    let _guard = Unmount(&dst);
    let o = scan_into(&dst, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(names(&dst).contains(&"best_trace.csv".to_string()), "{:?}", names(&dst));
    let o = scan_into(&dst, &["--speed", "v500,v1000"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let n = names(&dst);
    assert!(
        n.contains(&"best_trace_v500.csv".to_string()) && !n.contains(&"best_trace.csv".to_string()),
        "{n:?}"
    );
    assert!(n.iter().all(|f| !f.starts_with('.')), "staging left: {n:?}");
    // The rapid/ folder is replaced whole (a rename cannot land on a non-empty folder).
    assert_eq!(names(&dst.join("rapid")), ["best_v1000.mod", "best_v500.mod"]);
}
