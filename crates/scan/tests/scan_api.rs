//! The scan library's API: determinism across thread counts, cancellation, every error kind, and
//! the regressions of the capsule test and of per-move speeds.

use nalgebra::Vector3;
use ps_motion::{PathSpec, Speed, Zone};
use ps_scan::{run, scan_to_dir, ScanConfig, ScanError, ScanJob, ScanRow, Scene, SceneConfig, Verdict};
use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn urdf() -> PathBuf {
    repo().join("robots/irb1600/irb1600_10_12.urdf")
}

/// A coarse scan of the bundled robot.
fn coarse() -> ScanConfig {
    let mut c = ScanConfig::new(urdf());
    c.grid_step_m = 0.15;
    c
}

fn no_cancel() -> AtomicBool {
    AtomicBool::new(false)
}

/// The bundled ISO cube as a `[[target]]` file whose targets are all shifted by `offset_m` from
/// the work-object origin, with the speed of the move into target `k` given by `speed(k)`.
fn iso_cube_as_targets(dir: &Path, offset_m: Vector3<f64>, speed: impl Fn(usize) -> &'static str) -> PathBuf {
    let iso = PathSpec::bundled_iso_cube();
    let mut text = String::from("name = \"ISO cube as targets\"\nspeed = \"v1000\"\nzone = \"fine\"\n");
    for (k, t) in iso.targets.iter().enumerate() {
        assert_eq!(t.zone, Zone::Fine);
        let p = t.tcp_in_wobj.translation + offset_m;
        let q = t.tcp_in_wobj.quaternion_wxyz();
        text += &format!(
            "\n[[target]]\nname = \"T{k}\"\nxyz_m = [{:?}, {:?}, {:?}]\nquat_wxyz = [{:?}, {:?}, {:?}, {:?}]\nspeed = \"{}\"\n",
            p.x,
            p.y,
            p.z,
            q[0],
            q[1],
            q[2],
            q[3],
            speed(k)
        );
    }
    let file = dir.join("path.toml");
    std::fs::write(&file, text).unwrap();
    file
}

/// Energy of one placement through the single-placement path (what `check` does).
fn check_energy(scene: &Scene, at: Vector3<f64>) -> Result<f64, ps_scan::Rejection> {
    let sc = &scene.scenarios[0];
    let planner = sc.planner(ps_kinematics::Config::DEFAULT).unwrap();
    let mut ws = sc.workspace();
    let wobj = ps_motion::work_object_pose([at.x, at.y, at.z], 0.0);
    sc.check(&planner, &wobj, &mut ws)?;
    Ok(sc.energy(&mut ws, |_, _, _| {}).unwrap().energy_j)
}

fn rows_of(job: &ScanJob) -> (ps_scan::ScanReport, Vec<ScanRow>) {
    let mut rows = Vec::new();
    let report = run(job, &mut rows, &|_| {}, &no_cancel()).unwrap();
    (report, rows)
}

#[test]
fn rows_and_report_are_identical_for_one_and_two_threads() {
    let mut c = coarse();
    c.yaws_rad = vec![0.0, 90f64.to_radians()];
    c.scene.speeds = vec![Speed::Tcp(0.5), Speed::Tcp(1.0)];
    c.threads = Some(1);
    let (r1, rows1) = rows_of(&ScanJob::load(&c).unwrap());
    c.threads = Some(2);
    let (r2, rows2) = rows_of(&ScanJob::load(&c).unwrap());
    assert!(rows1 == rows2, "rows differ between 1 and 2 threads");
    assert!(r1.counts.simulated > 50, "{}", r1.counts.simulated);
    assert_eq!(r1.counts, r2.counts);
    assert_eq!(r1.per_speed, r2.per_speed);
    assert_eq!(r1.rejections, r2.rejections);
    assert_eq!((r1.settings.threads, r2.settings.threads), (1, 2));
    // Rows come in candidate order, and the report's best is the least energy of its speed.
    assert!(rows1.windows(2).all(|w| w[0].candidate.index < w[1].candidate.index));
    for (si, speed) in r1.per_speed.iter().enumerate() {
        let min = rows1
            .iter()
            .filter(|r| r.candidate.speed_index == si)
            .filter_map(|r| match &r.verdict {
                Verdict::Feasible(f) => Some(f.energy_j),
                _ => None,
            })
            .fold(f64::INFINITY, f64::min);
        assert_eq!(speed.best.as_ref().unwrap().energy_j, min);
    }
}

/// Chunks are evaluated ahead while the sink takes the previous chunk's rows. With chunks of a
/// few candidates (so that several are in flight at every moment) the rows and the report are
/// those of the default chunking, for one and two threads; a sink that fails stops the scan with
/// its own error, after exactly the rows before the failing one.
#[test]
fn many_small_chunks_in_flight_give_the_same_rows_and_a_failing_sink_stops_the_scan() {
    struct FailAfter {
        left: usize,
        rows: Vec<ScanRow>,
    }
    impl ps_scan::RowSink for FailAfter {
        fn row(&mut self, row: &ScanRow) -> Result<(), ScanError> {
            if self.left == 0 {
                return Err(ScanError::Internal("the sink is full".into()));
            }
            self.left -= 1;
            self.rows.push(row.clone());
            Ok(())
        }
    }
    let mut c = coarse();
    c.yaws_rad = vec![0.0, 90f64.to_radians()];
    c.threads = Some(2);
    let job = ScanJob::load(&c).unwrap();
    let (report, rows) = rows_of(&job);
    assert!(rows.len() > 100, "{} rows", rows.len());
    for threads in [1, 2] {
        c.threads = Some(threads);
        let mut small = ScanJob::load(&c).unwrap();
        small.chunk = 5;
        let (r, rows_small) = rows_of(&small);
        assert!(rows_small == rows, "rows differ with chunks of 5 on {threads} threads");
        assert_eq!(
            (r.counts, r.per_speed, r.rejections),
            (
                report.counts.clone(),
                report.per_speed.clone(),
                report.rejections.clone()
            )
        );
        let mut sink = FailAfter {
            left: 23,
            rows: Vec::new(),
        };
        let e = run(&small, &mut sink, &|_| {}, &no_cancel()).unwrap_err();
        assert!(matches!(&e, ScanError::Internal(m) if m == "the sink is full"), "{e}");
        assert!(sink.rows[..] == rows[..23]);
    }
}

#[test]
fn a_set_cancel_flag_stops_the_scan_and_writes_nothing() {
    let job = ScanJob::load(&coarse()).unwrap();
    // Set before the start: stops during the capsule count.
    let cancel = AtomicBool::new(true);
    let e = run(&job, &mut Vec::new(), &|_| {}, &cancel).unwrap_err();
    assert!(matches!(e, ScanError::Cancelled), "{e}");
    // Set by the progress callback after the first chunk: stops before the second.
    let cancel = AtomicBool::new(false);
    let mut rows = Vec::new();
    let e = run(&job, &mut rows, &|_| cancel.store(true, Ordering::Relaxed), &cancel).unwrap_err();
    assert!(matches!(e, ScanError::Cancelled));
    assert!(!rows.is_empty() && (rows.len() as u64) < job.candidates());
    // Into an output folder that holds an earlier scan: the old set stays exactly as it was.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    scan_to_dir(&job, &out, &|_| {}, &no_cancel()).unwrap();
    let before = std::fs::read(out.join("placements.csv")).unwrap();
    let cancel = AtomicBool::new(false);
    let e = scan_to_dir(&job, &out, &|_| cancel.store(true, Ordering::Relaxed), &cancel).unwrap_err();
    assert!(matches!(e, ScanError::Cancelled));
    assert_eq!(std::fs::read(out.join("placements.csv")).unwrap(), before);
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["out"], "staging folder left behind");
}

#[test]
fn each_error_kind_names_the_cause() {
    let settings = |f: &dyn Fn(&mut ScanConfig), needle: &str| {
        let mut c = coarse();
        f(&mut c);
        match ScanJob::load(&c) {
            Err(e @ ScanError::Settings { .. }) => assert!(e.to_string().contains(needle), "{needle}: {e}"),
            Err(e) => panic!("{needle}: not a settings error: {e}"),
            Ok(_) => panic!("{needle}: accepted"),
        }
    };
    settings(&|c| c.grid_step_m = 0.0, "positive");
    settings(&|c| c.grid_step_m = f64::NAN, "positive");
    settings(
        &|c| c.scene.speeds = vec![Speed::Tcp(0.5), Speed::Tcp(0.5)],
        "same speed",
    );
    settings(&|c| c.yaws_rad = vec![0.0, std::f64::consts::TAU], "the same way");
    settings(&|c| c.yaws_rad = vec![], "no yaw");
    settings(&|c| c.configs = vec![], "no arm configuration");
    settings(&|c| c.threads = Some(0), "--threads");
    settings(&|c| c.scene.motion.dt = 1e-9, "--dt");
    settings(&|c| c.scene.motion.tcp_acceleration_m_s2 = f64::NAN, "--tcp-acc");
    settings(&|c| c.scene.clearance_m = f64::NAN, "--clearance");
    settings(
        &|c| c.scene.gravity_in_base = Vector3::new(0.0, 0.0, -9810.0),
        "--gravity",
    );
    settings(
        &|c| c.bounds = Some((Vector3::repeat(1.0), Vector3::repeat(0.0))),
        "empty",
    );
    settings(&|c| c.limits.max_candidates = 10, "--max-candidates");
    // Motion: a TCP acceleration so small that one cycle would take millions of samples.
    let mut c = coarse();
    c.scene.motion.tcp_acceleration_m_s2 = 1e-9;
    let e = ScanJob::load(&c).unwrap_err();
    assert!(
        matches!(e, ScanError::Motion(_)) && e.to_string().contains("samples"),
        "{e}"
    );
    // A job changed after loading is refused, not a panic.
    let mut job = ScanJob::load(&coarse()).unwrap();
    job.configs.clear();
    let e = run(&job, &mut Vec::new(), &|_| {}, &no_cancel()).unwrap_err();
    assert!(
        matches!(e, ScanError::Settings { .. }) && e.to_string().contains("no arm configuration"),
        "{e}"
    );
    // Input: a missing file names the file.
    let mut c = coarse();
    c.scene.urdf = repo().join("robots/nope.urdf");
    let e = ScanJob::load(&c).unwrap_err();
    assert!(
        matches!(e, ScanError::Input(_)) && e.to_string().contains("nope.urdf"),
        "{e}"
    );
    // Output: a regular file, a special file, a symlink, a folder with someone else's files, and
    // a folder another scan has locked.
    let job = ScanJob::load(&coarse()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("file");
    std::fs::write(&file, "keep me").unwrap();
    let link = dir.path().join("link");
    std::os::unix::fs::symlink(dir.path(), &link).unwrap();
    let foreign = dir.path().join("mine");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("notes.txt"), "keep me").unwrap();
    for (out, needle) in [
        (file.as_path(), "regular file"),
        (Path::new("/dev/null"), "special file"),
        (link.as_path(), "symbolic link"),
        (foreign.as_path(), "notes.txt"),
        (Path::new("/"), "folder name"),
    ] {
        let e = scan_to_dir(&job, out, &|_| {}, &no_cancel()).unwrap_err();
        assert!(
            matches!(e, ScanError::Output { .. }) && e.to_string().contains(needle),
            "{}: {e}",
            out.display()
        );
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep me");
    assert_eq!(std::fs::read_to_string(foreign.join("notes.txt")).unwrap(), "keep me");
    assert!(std::fs::symlink_metadata("/dev/null")
        .unwrap()
        .file_type()
        .is_char_device());
    let out = dir.path().join("locked");
    let held = ps_scan::output::OutputDir::open(&out).unwrap();
    let e = scan_to_dir(&job, &out, &|_| {}, &no_cancel()).unwrap_err();
    assert!(e.to_string().contains("another placement-scan"), "{e}");
    drop(held);
    scan_to_dir(&job, &out, &|_| {}, &no_cancel()).unwrap();
}

/// Regression: the capsule tested the work-object origin, so a path whose targets lie away from
/// its origin was rejected as `outside_capsule` where it is feasible.
#[test]
fn a_path_offset_from_its_origin_is_tested_where_its_targets_are() {
    let dir = tempfile::tempdir().unwrap();
    let offset = Vector3::new(2.5, 0.0, 0.0);
    let file = iso_cube_as_targets(dir.path(), offset, |_| "v1000");
    let mut c = ScanConfig::new(urdf());
    c.scene.trajectory = Some(file);
    let scene = Scene::load(&c.scene).unwrap();
    // The bundled cube's best 50 mm placement, reached through an origin 2.5 m away from it,
    // outside the reach capsule (radius 1.49 m).
    let iso_at = Vector3::new(0.7, -0.2, 0.4);
    let origin = iso_at - offset;
    assert!(!scene.capsule().contains(&origin));
    let shifted = check_energy(&scene, origin).expect("feasible");
    let iso = check_energy(&Scene::load(&SceneConfig::new(urdf())).unwrap(), iso_at).unwrap();
    assert!((shifted - iso).abs() < 1e-6 * iso, "{shifted} vs {iso}");
    // The default bounds follow the targets: a scan finds feasible placements with origins far
    // outside the capsule.
    c.grid_step_m = 0.1;
    let job = ScanJob::load(&c).unwrap();
    assert!(job.grid.min.x < -1.49 - 0.9, "{:?}", job.grid.min);
    let (report, rows) = rows_of(&job);
    assert!(report.counts.simulated > 100, "{}", report.counts.simulated);
    assert!(rows
        .iter()
        .any(|r| matches!(r.verdict, Verdict::Feasible(_)) && r.candidate.position.norm() > 1.49));
}

/// Regression: the scan applied one speed to every move even without `--speed`, so per-move
/// speeds were flattened and `scan` and `check` disagreed on the same placement.
#[test]
fn without_speeds_the_scan_keeps_the_paths_own_speeds() {
    let dir = tempfile::tempdir().unwrap();
    let file = iso_cube_as_targets(dir.path(), Vector3::zeros(), |k| if k == 2 { "v200" } else { "v1000" });
    let mut c = ScanConfig::new(urdf());
    c.scene.trajectory = Some(file);
    let at = Vector3::new(0.7, -0.2, 0.4);
    c.bounds = Some((at, at));
    c.grid_step_m = 0.05;
    let job = ScanJob::load(&c).unwrap();
    assert_eq!(job.scene.speed_labels, ["as-programmed"]);
    let (report, _) = rows_of(&job);
    let scanned = report.per_speed[0].best.as_ref().expect("feasible").energy_j;
    assert_eq!(scanned, check_energy(&job.scene, at).unwrap(), "scan and check agree");
    let uniform = check_energy(&Scene::load(&SceneConfig::new(urdf())).unwrap(), at).unwrap();
    assert!(
        (scanned - uniform).abs() > 1e-3 * uniform,
        "the slow move changes the energy: {scanned} vs {uniform}"
    );
}

#[test]
fn no_drives_file_is_said_everywhere() {
    let dir = tempfile::tempdir().unwrap();
    let alone = dir.path().join("robot.urdf");
    std::fs::copy(urdf(), &alone).unwrap();
    std::fs::copy(
        repo().join("robots/irb1600/irb1600_10_12.collision.toml"),
        dir.path().join("robot.collision.toml"),
    )
    .unwrap();
    // The URDF's meshes are found relative to it.
    std::fs::create_dir(dir.path().join("meshes")).unwrap();
    for e in std::fs::read_dir(repo().join("robots/irb1600/meshes")).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, dir.path().join("meshes").join(p.file_name().unwrap())).unwrap();
    }
    let mut c = ScanConfig::new(&alone);
    c.grid_step_m = 0.2;
    let job = ScanJob::load(&c).unwrap();
    assert!(
        job.scene.warnings.iter().any(|w| w.contains("rigid-body")),
        "{:?}",
        job.scene.warnings
    );
    let out = dir.path().join("out");
    let report = scan_to_dir(&job, &out, &|_| {}, &no_cancel()).unwrap();
    assert!(report.energy_model.contains("rigid-body"));
    assert!(report.to_json().contains("rigid-body mechanical work only"));
    let header = |f: &str| {
        std::fs::read_to_string(out.join(f))
            .unwrap()
            .lines()
            .next()
            .unwrap()
            .to_string()
    };
    assert!(
        header("placements.csv").contains("energy_mech_j"),
        "{}",
        header("placements.csv")
    );
    assert!(header("heatmap.csv").contains("energy_mech_j"));
    let trace = header("best_trace.csv");
    assert!(
        trace.ends_with("p_mech_total,energy_mech") && trace.contains("p_mech1"),
        "{trace}"
    );
}
