//! Sharded scans, merge, resume after kill -9, and the Slurm scripts, through the real binary: the
//! merged or resumed outputs must equal an uninterrupted single-machine run byte for byte
//! (placements.csv, heatmap.csv, traces) and in every summary field but the timings.

mod common;

use common::{bundled_urdf, page_data, repo, stderr};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// A coarse two-speed scan (two speeds: per-speed traces and rankings interleave in the files).
const FLAGS: [&str; 4] = ["--grid", "100mm", "--speed", "v500,v1000"];
/// Compared byte for byte.
const FILES: [&str; 6] = [
    "placements.csv",
    "heatmap.csv",
    "best_trace_v500.csv",
    "worst_trace_v500.csv",
    "best_trace_v1000.csv",
    "worst_trace_v1000.csv",
];

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_placement-scan")
}

fn scan(out: &Path, extra: &[&str], env: &[(&str, &str)]) -> Output {
    let urdf = bundled_urdf();
    let mut c = Command::new(bin());
    c.arg("scan")
        .arg(&urdf)
        .args(FLAGS)
        .args(extra)
        .arg("--quiet")
        .arg("--out")
        .arg(out);
    for (k, v) in env {
        c.env(k, v);
    }
    c.env_remove("SLURM_ARRAY_TASK_ID").env_remove("JOB_COMPLETION_INDEX");
    c.output().expect("binary runs")
}

fn merge(out: &Path, shards: &[PathBuf]) -> Output {
    Command::new(bin())
        .arg("merge")
        .args(shards)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .output()
        .expect("binary runs")
}

fn ok(o: &Output) {
    assert!(o.status.success(), "exit {:?}: {}", o.status, stderr(o));
}

/// The uninterrupted single-machine run, shared by the tests.
fn single() -> PathBuf {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        ok(&scan(&d.path().join("single"), &[], &[]));
        d
    })
    .path()
    .join("single")
}

/// summary.json without what legitimately differs between runs: the timings, and the thread
/// count and shard list of a merge.
fn summary_without_timings(dir: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let m = v.as_object_mut().unwrap();
    for k in ["time_s", "throughput_per_s", "wall_time_s", "shards", "merge_wall_s"] {
        m.remove(k);
    }
    m["settings"].as_object_mut().unwrap().remove("threads");
    v
}

/// Asserts that `dir` holds exactly the single run's outputs.
fn assert_same_as_single(dir: &Path) {
    let reference = single();
    for f in FILES {
        let a = std::fs::read(reference.join(f)).unwrap();
        let b = std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{f} in {}: {e}", dir.display()));
        assert!(
            a == b,
            "{f} differs from the single run's ({} vs {} bytes)",
            a.len(),
            b.len()
        );
    }
    assert_eq!(summary_without_timings(&reference), summary_without_timings(dir));
}

fn feasible_rows(dir: &Path) -> u64 {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    v["counts"]["simulated"].as_u64().unwrap()
}

#[test]
fn four_shards_merged_equal_the_single_run_byte_for_byte() {
    let t = tempfile::tempdir().unwrap();
    let shards: Vec<PathBuf> = (0..4).map(|i| t.path().join(format!("s{i}"))).collect();
    // Different thread counts per shard: results do not depend on them.
    for (i, dir) in shards.iter().enumerate() {
        ok(&scan(
            dir,
            &["--shard", &format!("{i}/4"), "--threads", &format!("{}", 1 + i % 2)],
            &[],
        ));
    }
    // The partition balances: every shard has feasible placements, none more than twice another's.
    let per_shard: Vec<u64> = shards.iter().map(|d| feasible_rows(d)).collect();
    assert!(per_shard.iter().all(|&n| n > 0), "{per_shard:?}");
    assert!(
        per_shard.iter().max().unwrap() <= &(2 * per_shard.iter().min().unwrap()),
        "{per_shard:?}"
    );
    assert_eq!(per_shard.iter().sum::<u64>(), feasible_rows(&single()));
    // Any order of the folders.
    let mut given = shards.clone();
    given.reverse();
    let out = t.path().join("merged");
    ok(&merge(&out, &given));
    assert_same_as_single(&out);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    // The same merge as Parquet: every row and field of the CSV tables, in order.
    let pq = t.path().join("merged-parquet");
    let o = Command::new(bin())
        .arg("merge")
        .args(&shards)
        .args(["--format", "parquet", "--quiet", "--out"])
        .arg(&pq)
        .output()
        .unwrap();
    ok(&o);
    assert!(!pq.join("placements.csv").exists() && !pq.join("heatmap.csv").exists());
    for table in ["placements", "heatmap"] {
        assert_parquet_holds_csv(
            &pq.join(format!("{table}.parquet")),
            &single().join(format!("{table}.csv")),
        );
    }
    // The merged report draws the robot as the single run's does (the shards' URDF is unchanged).
    assert_eq!(
        page_data(&out.join("report.html"))["robot"],
        page_data(&single().join("report.html"))["robot"]
    );
    assert!(page_data(&out.join("report.html"))["robot"]["points"]
        .as_array()
        .is_some_and(|p| p.len() == 8));
    let listed = s["shards"].as_array().unwrap();
    assert_eq!(listed.len(), 4);
    assert!(listed
        .iter()
        .all(|x| x["cpu_s"].as_f64().unwrap() > 0.0 && x["wall_s"].as_f64().unwrap() > 0.0));
}

#[test]
fn merge_refuses_missing_duplicate_foreign_and_corrupt_shards() {
    let t = tempfile::tempdir().unwrap();
    let shards: Vec<PathBuf> = (0..3).map(|i| t.path().join(format!("s{i}"))).collect();
    for (i, dir) in shards.iter().enumerate() {
        ok(&scan(dir, &["--shard", &format!("{i}/3")], &[]));
    }
    let out = t.path().join("merged");
    let refused = |o: &Output, needles: &[&str]| {
        let err = stderr(o);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(!err.contains("panicked"), "{err}");
        for n in needles {
            assert!(err.contains(n), "missing `{n}` in: {err}");
        }
        assert!(!out.exists(), "a refused merge wrote {}", out.display());
    };
    refused(&merge(&out, &shards[..2]), &["2 of 3 shards", "missing: 2/3"]);
    refused(
        &merge(&out, &[shards[0].clone(), shards[1].clone(), shards[1].clone()]),
        &["s1/shard.json", "is shard 1/3 again"],
    );
    // A shard of another scan (another yaw).
    let foreign = t.path().join("foreign");
    ok(&scan(&foreign, &["--shard", "2/3", "--yaw", "90"], &[]));
    refused(
        &merge(&out, &[shards[0].clone(), shards[1].clone(), foreign.clone()]),
        &["foreign/shard.json", "another scan", "`scan.settings."],
    );
    // Not a shard folder at all: the single run's.
    refused(&merge(&out, &[single().to_path_buf()]), &["shard.json", "is missing"]);
    // A corrupt manifest.
    let manifest = shards[2].join("shard.json");
    let text = std::fs::read_to_string(&manifest).unwrap();
    std::fs::write(&manifest, &text[..text.len() / 2]).unwrap();
    refused(&merge(&out, &shards), &["s2/shard.json", "not a valid shard manifest"]);
    // Rows missing from a shard's table.
    std::fs::write(&manifest, &text).unwrap();
    let table = shards[1].join("placements.csv");
    let rows = std::fs::read_to_string(&table).unwrap();
    let last_row = rows.trim_end_matches('\n').rfind('\n').unwrap() + 1;
    std::fs::write(&table, &rows[..last_row]).unwrap();
    refused(&merge(&out, &shards), &["s1/placements.csv", "fewer rows"]);
    // A FIFO where a shard's best trace was: refused, not a copy that waits for a writer.
    std::fs::write(&table, &rows).unwrap();
    let trace = |dir: &PathBuf| dir.join("best_trace_v500.csv");
    // (A shard without a feasible placement at v500 has no trace.)
    let traces: Vec<(&PathBuf, Vec<u8>)> = shards
        .iter()
        .filter_map(|d| std::fs::read(trace(d)).ok().map(|bytes| (d, bytes)))
        .collect();
    assert!(!traces.is_empty());
    for (dir, _) in &traces {
        std::fs::remove_file(trace(dir)).unwrap();
        let made = std::process::Command::new("mkfifo").arg(trace(dir)).status().unwrap();
        assert!(made.success());
    }
    refused(&merge(&out, &shards), &["best_trace_v500.csv", "is not a regular file"]);
    for (dir, bytes) in &traces {
        std::fs::remove_file(trace(dir)).unwrap();
        std::fs::write(trace(dir), bytes).unwrap();
    }
    // The bests' RAPID modules gone from every shard (a shard of an older version wrote none):
    // refused before the merge, not after it.
    std::fs::write(&table, &rows).unwrap();
    for dir in &shards {
        std::fs::remove_dir_all(dir.join("rapid")).unwrap();
    }
    refused(
        &merge(&out, &shards),
        &["rapid/best_", ".mod", "is missing", "rerun this shard"],
    );
}

#[test]
fn a_shard_refuses_the_uncertainty_study_and_bad_shard_numbers() {
    let t = tempfile::tempdir().unwrap();
    let o = scan(&t.path().join("u"), &["--shard", "0/2", "--uncertainty", "8"], &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--uncertainty: cannot run in a shard"),
        "{}",
        stderr(&o)
    );
    let o = scan(&t.path().join("p"), &["--shard", "0/2", "--format", "parquet"], &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--format parquet to `placement-scan merge`"),
        "{}",
        stderr(&o)
    );
    let o = scan(&t.path().join("b"), &["--shard", "2/2"], &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("numbered 0 to 1"), "{}", stderr(&o));
    let o = scan(
        &t.path().join("k"),
        &["--shard-count", "2"],
        &[("JOB_COMPLETION_INDEX", "")],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("JOB_COMPLETION_INDEX"), "{}", stderr(&o));
}

/// Runs `scan` with the kill hook after chunk `k`: the process must die by SIGKILL.
fn killed_after_chunk(out: &Path, extra: &[&str], k: u32) {
    use std::os::unix::process::ExitStatusExt;
    let o = scan(out, extra, &[(ps_scan::resume::KILL_AFTER_CHUNK_ENV, &k.to_string())]);
    assert_eq!(
        o.status.signal(),
        Some(libc::SIGKILL),
        "not killed: {:?} {}",
        o.status,
        stderr(&o)
    );
}

#[test]
fn a_scan_killed_mid_way_resumes_to_the_same_outputs() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("resumed");
    killed_after_chunk(&out, &[], 1);
    // The staging folder with its checkpoint survives; nothing is in --out yet.
    let staging: Vec<_> = std::fs::read_dir(t.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(".resumed.staging."))
        .collect();
    assert_eq!(staging.len(), 1);
    let cp: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(staging[0].path().join("checkpoint.json")).unwrap()).unwrap();
    assert_eq!(cp["state"]["chunks_done"], 1);
    assert!(!out.join("placements.csv").exists());
    // Another scan's flags: the checkpoint is refused, and kept.
    let o = scan(&out, &["--resume", "--yaw", "90"], &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("checkpoint.json: belongs to another scan"),
        "{}",
        stderr(&o)
    );
    assert!(staging[0].path().join("checkpoint.json").exists());
    // Resumed with the kill hook still at chunk 1: a run that started afresh would die again at
    // its first checkpoint; a resumed one continues from chunk 1 and finishes.
    let o = scan(&out, &["--resume"], &[(ps_scan::resume::KILL_AFTER_CHUNK_ENV, "1")]);
    ok(&o);
    assert_same_as_single(&out);
    assert!(!staging[0].path().exists());
}

#[test]
fn a_killed_shard_rerun_gives_the_same_merge() {
    let t = tempfile::tempdir().unwrap();
    let shards: Vec<PathBuf> = (0..2).map(|i| t.path().join(format!("s{i}"))).collect();
    killed_after_chunk(&shards[0], &["--shard", "0/2"], 1);
    // The batch system reruns the task with the same command (which has --resume).
    ok(&scan(&shards[0], &["--shard", "0/2", "--resume"], &[]));
    ok(&scan(&shards[1], &["--shard", "1/2", "--resume"], &[]));
    let out = t.path().join("merged");
    ok(&merge(&out, &shards));
    assert_same_as_single(&out);
}

/// The shard count of the Slurm array (`#SBATCH --array=0-(N-1)`).
fn array_size(script: &str) -> u32 {
    let line = script
        .lines()
        .find_map(|l| l.strip_prefix("#SBATCH --array=0-"))
        .expect("scan.sbatch has #SBATCH --array=0-M");
    line.trim().parse::<u32>().unwrap() + 1
}

#[test]
fn the_slurm_scripts_run_locally_to_the_single_machine_outputs() {
    let dir = repo().join("deploy/slurm");
    let scan_script = dir.join("scan.sbatch");
    let n = array_size(&std::fs::read_to_string(&scan_script).unwrap());
    let t = tempfile::tempdir().unwrap();
    let work = t.path().join("work");
    let flags = FLAGS.join(" ");
    let urdf = bundled_urdf();
    let env = |c: &mut Command| {
        c.env("PS_BIN", bin())
            .env("ROBOT", &urdf)
            .env("SCAN_FLAGS", &flags)
            .env("WORK", &work)
            .env("SLURM_CPUS_PER_TASK", "1")
            .current_dir(t.path());
    };
    // Each array task as Slurm runs it: the script with SLURM_ARRAY_TASK_ID and _COUNT set.
    for i in 0..n {
        let mut c = Command::new("bash");
        c.arg(&scan_script)
            .env("SLURM_ARRAY_TASK_ID", i.to_string())
            .env("SLURM_ARRAY_TASK_COUNT", n.to_string());
        env(&mut c);
        ok(&c.output().unwrap());
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(work.join(format!("shard-{i}/shard.json"))).unwrap())
                .unwrap();
        assert_eq!(m["shard"]["index"], i);
        assert_eq!(m["shard"]["count"], n);
    }
    // A requeued task (same command, --resume) gives the same files.
    let before = std::fs::read(work.join("shard-0/placements.csv")).unwrap();
    let mut c = Command::new("bash");
    c.arg(&scan_script)
        .env("SLURM_ARRAY_TASK_ID", "0")
        .env("SLURM_ARRAY_TASK_COUNT", n.to_string());
    env(&mut c);
    ok(&c.output().unwrap());
    assert_eq!(before, std::fs::read(work.join("shard-0/placements.csv")).unwrap());
    let mut c = Command::new("bash");
    c.arg(dir.join("merge.sbatch"));
    env(&mut c);
    ok(&c.output().unwrap());
    assert_same_as_single(&work.join("merged"));

    // submit.sh: the array first, then the merge with --dependency=afterok on the array's id
    // (sbatch replaced by a stand-in that logs its arguments).
    let fake = t.path().join("bin");
    std::fs::create_dir(&fake).unwrap();
    let log = t.path().join("sbatch.log");
    std::fs::write(
        fake.join("sbatch"),
        format!("#!/bin/sh\necho \"$@\" >> {}\necho 4242\n", log.display()),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(fake.join("sbatch"), std::fs::Permissions::from_mode(0o755)).unwrap();
    let path = format!("{}:{}", fake.display(), std::env::var("PATH").unwrap_or_default());
    let o = Command::new("bash")
        .arg(dir.join("submit.sh"))
        .arg("--account=test")
        .env("PATH", path)
        .output()
        .unwrap();
    ok(&o);
    let calls = std::fs::read_to_string(&log).unwrap();
    let calls: Vec<&str> = calls.lines().collect();
    assert_eq!(calls.len(), 2, "{calls:?}");
    assert!(
        calls[0].contains("--account=test") && calls[0].ends_with("scan.sbatch"),
        "{calls:?}"
    );
    assert!(
        calls[1].contains("--dependency=afterok:4242") && calls[1].ends_with("merge.sbatch"),
        "{calls:?}"
    );
}

/// Every row of `csv_file` is the same row of `parquet_file`: integers and strings equal, each
/// double printed in its shortest round-trip form equal to the CSV text, null where it is empty.
fn assert_parquet_holds_csv(parquet_file: &Path, csv_file: &Path) {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::Field;
    let reader = SerializedFileReader::new(std::fs::File::open(parquet_file).unwrap()).unwrap();
    let mut csv_rows = csv::Reader::from_path(csv_file).unwrap();
    let header: Vec<String> = csv_rows.headers().unwrap().iter().map(String::from).collect();
    let names: Vec<String> = reader
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .iter()
        .map(|c| c.name().to_string())
        .collect();
    assert_eq!(names, header, "{}", parquet_file.display());
    let mut rows = reader.get_row_iter(None).unwrap();
    let mut n = 0;
    for record in csv_rows.records() {
        let record = record.unwrap();
        let row = rows.next().expect("as many Parquet rows as CSV rows").unwrap();
        for ((_, field), text) in row.get_column_iter().zip(record.iter()) {
            let got = match field {
                Field::Long(v) => v.to_string(),
                Field::Str(s) => s.clone(),
                Field::Double(v) => format!("{v}"),
                Field::Null => String::new(),
                other => panic!("unexpected field {other:?}"),
            };
            assert_eq!(got, text, "row {n} of {}", parquet_file.display());
        }
        n += 1;
    }
    assert!(rows.next().is_none(), "more Parquet rows than CSV rows");
    assert!(n > 0);
}

#[test]
fn rejected_counts_shards_merge_to_the_single_runs_tables() {
    let t = tempfile::tempdir().unwrap();
    let counts = ["--rejected", "counts"];
    let one = t.path().join("single-counts");
    ok(&scan(&one, &counts, &[]));
    let shards: Vec<PathBuf> = (0..2).map(|i| t.path().join(format!("s{i}"))).collect();
    for (i, dir) in shards.iter().enumerate() {
        ok(&scan(dir, &["--rejected", "counts", "--shard", &format!("{i}/2")], &[]));
    }
    let out = t.path().join("merged");
    ok(&merge(&out, &shards));
    for f in ["placements.csv", "heatmap.csv", "rejections.csv"] {
        assert_eq!(
            std::fs::read(one.join(f)).unwrap(),
            std::fs::read(out.join(f)).unwrap(),
            "{f}"
        );
    }
    // placements.csv holds exactly the feasible rows of the full table; the counts add up to
    // its rejected rows, per reason.
    let full = std::fs::read_to_string(single().join("placements.csv")).unwrap();
    let feasible_part: String = full
        .lines()
        .take(1 + feasible_rows(&single()) as usize)
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(
        std::fs::read_to_string(one.join("placements.csv")).unwrap(),
        feasible_part
    );
    let mut from_rows = std::collections::BTreeMap::new();
    for r in csv::Reader::from_path(single().join("placements.csv"))
        .unwrap()
        .records()
    {
        let r = r.unwrap();
        if &r[6] != "feasible" {
            *from_rows.entry((r[5].to_string(), r[6].to_string())).or_insert(0u64) += 1;
        }
    }
    let mut from_counts = std::collections::BTreeMap::new();
    for r in csv::Reader::from_path(one.join("rejections.csv")).unwrap().records() {
        let r = r.unwrap();
        *from_counts.entry((r[9].to_string(), r[11].to_string())).or_insert(0u64) += r[12].parse::<u64>().unwrap();
    }
    assert_eq!(from_rows, from_counts);
    assert_eq!(summary_without_timings(&one), summary_without_timings(&single()));
}

#[test]
fn a_scan_too_large_for_every_row_asks_for_rejected_counts() {
    let t = tempfile::tempdir().unwrap();
    let urdf = bundled_urdf();
    let o = Command::new(bin())
        .arg(&urdf)
        .args([
            "--grid",
            "5mm",
            "--speed",
            "v500",
            "--max-candidates",
            "1000000000",
            "--quiet",
            "--out",
        ])
        .arg(t.path().join("big"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("give --rejected counts"), "{}", stderr(&o));
    assert!(!t.path().join("big").exists());
}
