//! `placement-scan merge SHARD_DIR... --out DIR`: joins the output folders of the N shards of one
//! scan ([`crate::shard`]) into exactly the outputs of that scan run on one machine.
//!
//! Checks first: every folder has a readable manifest of the same scan (program, inputs and
//! settings), all N shards are there and none twice. Then streams: `placements.csv` is a k-way
//! merge of the shards' files (their feasible rows by energy, ties by candidate index; then their
//! rejected rows by candidate index), holding one row per shard in memory; `heatmap.csv` is
//! derived from the merged feasible rows; the best and worst traces, and the best's RAPID module
//! (`rapid/best_<speed>.mod`), are copied from the shard that holds each; `summary.json` is a
//! shard's with the counts summed, best and worst chosen across shards, and the timings combined.
//! Everything but the timings (and the thread count) equals the single-machine summary; `shards`
//! lists each shard's wall and CPU time.
//!
//! The uncertainty study needs the ranking of the whole scan: shards refuse `--uncertainty`
//! (see [`crate::config::ScanConfig::validate`]); run the study on one machine.

use crate::error::ScanError;
use crate::export::write_record;
use crate::output::OutputDir;
use crate::shard::{Manifest, MANIFEST, MANIFEST_FORMAT};
use ps_model::InputError;
use serde_json::Value;
use std::cmp::{Ordering as CmpOrdering, Reverse};
use std::collections::{BTreeMap, BinaryHeap};
use std::fs::File;
use std::io::{BufReader, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// Columns of `placements.csv` the merge reads (see [`crate::export::placements_header`]).
const COL_INDEX: usize = 0;
const COL_SPEED: usize = 5;
const COL_STATUS: usize = 6;
const COL_ENERGY: usize = 9;
/// Rows merged between two looks at the cancel flag.
const CANCEL_CHECK_ROWS: u64 = 1 << 16;
/// Order of the pipeline stages in `summary.json`'s rejection list.
const STAGES: [&str; 4] = ["capsule", "quick", "full", "energy"];

/// What a merge wrote.
#[derive(Clone, Debug)]
pub struct MergeReport {
    pub shards: u32,
    pub feasible_rows: u64,
    pub rejected_rows: u64,
    /// The merged `summary.json`.
    pub summary: Value,
}

/// One shard folder, checked.
struct ShardDir {
    dir: PathBuf,
    manifest: Manifest,
    summary: Value,
}

fn bad(file: &Path, problem: impl Into<String>, fix: impl Into<String>) -> ScanError {
    ScanError::Input(InputError::new(file, "", problem, fix))
}

const FIX_RERUN: &str = "rerun this shard (same command; add --resume if it was interrupted), then merge again";

fn read_manifest(dir: &Path) -> Result<Manifest, ScanError> {
    let path = dir.join(MANIFEST);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(bad(
                &path,
                format!(
                    "is missing: {} is not the output folder of a finished `--shard I/N` run",
                    dir.display()
                ),
                "give the --out folders of the shard runs, after all of them have finished",
            ))
        }
        Err(e) => return Err(bad(&path, format!("cannot be read: {e}"), FIX_RERUN)),
    };
    let m: Manifest = serde_json::from_str(&text)
        .map_err(|e| bad(&path, format!("is not a valid shard manifest: {e}"), FIX_RERUN))?;
    if m.format != MANIFEST_FORMAT {
        return Err(bad(
            &path,
            format!("has the layout `{}`, this program reads `{MANIFEST_FORMAT}`", m.format),
            "merge with the program version that ran the shards",
        ));
    }
    Ok(m)
}

/// The first key path at which two JSON values differ (for the error message).
fn first_difference(a: &Value, b: &Value, at: String) -> Option<String> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => x
            .iter()
            .find_map(|(k, v)| match y.get(k) {
                Some(w) => first_difference(v, w, format!("{at}.{k}")),
                None => Some(format!("{at}.{k}")),
            })
            .or_else(|| y.keys().find(|k| !x.contains_key(*k)).map(|k| format!("{at}.{k}"))),
        _ if a == b => None,
        _ => Some(at),
    }
}

/// Reads and checks the manifests: one scan, shards 0..N each exactly once. Sorted by index.
fn check_shards(dirs: &[PathBuf]) -> Result<Vec<ShardDir>, ScanError> {
    let Some(first) = dirs.first() else {
        return Err(ScanError::settings(
            "SHARD_DIR",
            "no shard folder given",
            "give the --out folder of every shard",
        ));
    };
    let reference = read_manifest(first)?;
    let mut by_index: BTreeMap<u32, ShardDir> = BTreeMap::new();
    for dir in dirs {
        let m = read_manifest(dir)?;
        let path = dir.join(MANIFEST);
        if m.scan_id != reference.scan_id {
            let what = first_difference(&reference.scan, &m.scan, "scan".into()).unwrap_or_else(|| "scan".into());
            return Err(bad(
                &path,
                format!(
                    "belongs to another scan than {}: `{what}` differs (program version, input files or settings)",
                    first.display()
                ),
                "merge only the shards of one scan: the same command and input files, with --shard 0/N .. N-1/N",
            ));
        }
        if m.shard.count != reference.shard.count {
            return Err(bad(
                &path,
                format!(
                    "is shard {} but {} is shard {}: the scan was split into different numbers of shards",
                    m.shard,
                    first.display(),
                    reference.shard
                ),
                "merge only the shards of one split (all --shard I/N with the same N)",
            ));
        }
        if m.rejected != reference.rejected {
            return Err(bad(
                &path,
                format!(
                    "was run with --rejected {}, {} with --rejected {}",
                    m.rejected.name(),
                    first.display(),
                    reference.rejected.name()
                ),
                "run every shard with the same --rejected",
            ));
        }
        if let Some(other) = by_index.get(&m.shard.index) {
            return Err(bad(
                &path,
                format!("is shard {} again: {} is that shard too", m.shard, other.dir.display()),
                "give each shard's folder once",
            ));
        }
        let summary_path = dir.join("summary.json");
        let summary: Value = std::fs::read_to_string(&summary_path)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .ok_or_else(|| bad(&summary_path, "is missing or not valid JSON", FIX_RERUN))?;
        // Before the long merge: the module of each speed's best, which merge copies from the
        // shard that holds the best of the whole scan.
        for speed in summary["per_speed"].as_array().into_iter().flatten() {
            if let (true, Some(label)) = (speed["best"].is_object(), speed["speed"].as_str()) {
                let module = dir
                    .join(crate::rapid::RAPID_DIR)
                    .join(crate::rapid::best_module_file(label));
                if !module.is_file() {
                    return Err(bad(
                        &module,
                        "is missing (a shard written before merge kept the modules, 2026-12-13, has none)",
                        FIX_RERUN,
                    ));
                }
            }
        }
        by_index.insert(
            m.shard.index,
            ShardDir {
                dir: dir.clone(),
                manifest: m,
                summary,
            },
        );
    }
    let n = reference.shard.count;
    let missing: Vec<String> = (0..n)
        .filter(|i| !by_index.contains_key(i))
        .map(|i| format!("{i}/{n}"))
        .collect();
    if !missing.is_empty() {
        return Err(ScanError::settings(
            "SHARD_DIR",
            format!(
                "{} of {n} shards given; missing: {}{}",
                by_index.len(),
                missing.iter().take(10).cloned().collect::<Vec<_>>().join(", "),
                if missing.len() > 10 { ", ..." } else { "" }
            ),
            "give the --out folder of every shard (run the missing ones first)",
        ));
    }
    Ok(by_index.into_values().collect())
}

/// A shard's `placements.csv`, read row by row.
struct Cursor {
    rows: csv::Reader<BufReader<File>>,
    record: csv::ByteRecord,
    path: PathBuf,
    feasible_left: u64,
    rejected_left: u64,
}

impl Cursor {
    fn open(shard: &ShardDir) -> Result<(Cursor, csv::ByteRecord), ScanError> {
        let path = shard.dir.join("placements.csv");
        let file = File::open(&path).map_err(|e| bad(&path, format!("cannot be read: {e}"), FIX_RERUN))?;
        let mut rows = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .from_reader(BufReader::new(file));
        let mut header = csv::ByteRecord::new();
        if !rows.read_byte_record(&mut header).unwrap_or(false) {
            return Err(bad(&path, "is empty", FIX_RERUN));
        }
        Ok((
            Cursor {
                rows,
                record: csv::ByteRecord::new(),
                path,
                feasible_left: shard.manifest.feasible_rows,
                rejected_left: shard.manifest.rejected_rows,
            },
            header,
        ))
    }

    fn field(&self, k: usize) -> Result<&str, ScanError> {
        let line = self.record.position().map_or(0, |p| p.line());
        self.record
            .get(k)
            .and_then(|f| std::str::from_utf8(f).ok())
            .ok_or_else(|| bad(&self.path, format!("line {line} lacks column {}", k + 1), FIX_RERUN))
    }

    /// The next row of the section (`feasible` first, then rejected), checked against the
    /// manifest's counts; `None` at the end of the section.
    fn advance(&mut self, feasible: bool) -> Result<Option<(f64, u64)>, ScanError> {
        let left = if feasible {
            &mut self.feasible_left
        } else {
            &mut self.rejected_left
        };
        if *left == 0 {
            return Ok(None);
        }
        *left -= 1;
        let more = self
            .rows
            .read_byte_record(&mut self.record)
            .map_err(|e| bad(&self.path, format!("a row cannot be read: {e}"), FIX_RERUN))?;
        if !more {
            return Err(bad(&self.path, "has fewer rows than its shard.json says", FIX_RERUN));
        }
        let line = self.record.position().map_or(0, |p| p.line());
        if (self.field(COL_STATUS)? == "feasible") != feasible {
            return Err(bad(
                &self.path,
                format!(
                    "line {line}: a {} row where shard.json says the other kind",
                    self.field(COL_STATUS)?
                ),
                FIX_RERUN,
            ));
        }
        let index: u64 = self
            .field(COL_INDEX)?
            .parse()
            .map_err(|_| bad(&self.path, format!("line {line}: the index is not a number"), FIX_RERUN))?;
        let energy = if feasible {
            self.field(COL_ENERGY)?.parse().map_err(|_| {
                bad(
                    &self.path,
                    format!("line {line}: the energy is not a number"),
                    FIX_RERUN,
                )
            })?
        } else {
            0.0
        };
        Ok(Some((energy, index)))
    }

    fn at_end(&mut self) -> Result<(), ScanError> {
        if self.rows.read_byte_record(&mut self.record).unwrap_or(true) {
            return Err(bad(&self.path, "has more rows than its shard.json says", FIX_RERUN));
        }
        Ok(())
    }
}

/// Heap entry: the order of `placements.csv` (energy, then index; only index among rejections).
#[derive(PartialEq)]
struct Key {
    energy_j: f64,
    index: u64,
    shard: usize,
}

impl Eq for Key {}

impl Ord for Key {
    fn cmp(&self, other: &Self) -> CmpOrdering {
        self.energy_j
            .total_cmp(&other.energy_j)
            .then(self.index.cmp(&other.index))
    }
}

impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<CmpOrdering> {
        Some(self.cmp(other))
    }
}

/// Merges the shard folders `dirs` into `out` (all-or-nothing, like a scan's outputs).
pub fn merge_shards(
    dirs: &[PathBuf],
    out: &Path,
    format: crate::parquet::OutputFormat,
    cancel: &AtomicBool,
) -> Result<MergeReport, ScanError> {
    let shards = check_shards(dirs)?;
    let start = std::time::Instant::now();
    let base = &shards[0].summary;
    let speeds: Vec<String> = base["settings"]["speeds"]
        .as_array()
        .map(|a| a.iter().filter_map(|s| s.as_str().map(String::from)).collect())
        .unwrap_or_default();
    let dir = OutputDir::open(out)?;
    let io_err = |path: PathBuf| move |e: std::io::Error| ScanError::io(path.clone(), e);

    // placements.csv, and each speed's least energy (its first row in the merged order).
    let mut best_energy: Vec<Option<f64>> = vec![None; speeds.len()];
    let (mut feasible_rows, mut rejected_rows) = (0u64, 0u64);
    {
        let mut cursors = Vec::with_capacity(shards.len());
        let mut header = None;
        for s in &shards {
            let (c, h) = Cursor::open(s)?;
            match &header {
                None => header = Some(h),
                Some(first) if *first != h => {
                    return Err(bad(&c.path, "has another header than shard 0's", FIX_RERUN));
                }
                Some(_) => {}
            }
            cursors.push(c);
        }
        let header = header.unwrap_or_default();
        let path = dir.file("placements.csv");
        let mut w = csv::Writer::from_writer(std::io::BufWriter::new(
            File::create(&path).map_err(io_err(path.clone()))?,
        ));
        let csv_err = |e: csv::Error| ScanError::io(path.clone(), std::io::Error::other(e));
        w.write_byte_record(&header).map_err(csv_err)?;
        for section in [true, false] {
            let mut heap = BinaryHeap::new();
            for (k, c) in cursors.iter_mut().enumerate() {
                if let Some((energy_j, index)) = c.advance(section)? {
                    heap.push(Reverse(Key {
                        energy_j,
                        index,
                        shard: k,
                    }));
                }
            }
            while let Some(Reverse(key)) = heap.pop() {
                let c = &mut cursors[key.shard];
                if section {
                    let speed = c.field(COL_SPEED)?;
                    if let Some(s) = speeds.iter().position(|l| l == speed) {
                        best_energy[s].get_or_insert(key.energy_j);
                    }
                    feasible_rows += 1;
                } else {
                    rejected_rows += 1;
                }
                if (feasible_rows + rejected_rows).is_multiple_of(CANCEL_CHECK_ROWS) && cancel.load(Ordering::Relaxed) {
                    return Err(ScanError::Cancelled);
                }
                w.write_byte_record(&c.record).map_err(csv_err)?;
                if let Some((energy_j, index)) = c.advance(section)? {
                    // Within a shard the order must already hold, or the merge would be wrong.
                    let in_order = if section {
                        (Key {
                            energy_j,
                            index,
                            shard: 0,
                        })
                        .cmp(&key)
                            == CmpOrdering::Greater
                    } else {
                        index > key.index
                    };
                    if !in_order {
                        return Err(bad(&c.path, "is not in the order a scan writes", FIX_RERUN));
                    }
                    heap.push(Reverse(Key {
                        energy_j,
                        index,
                        shard: key.shard,
                    }));
                }
            }
        }
        for c in &mut cursors {
            c.at_end()?;
        }
        let file = w
            .into_inner()
            .map_err(|e| ScanError::io(path.clone(), std::io::Error::other(e.to_string())))?;
        file.into_inner()
            .map_err(|e| ScanError::io(path.clone(), std::io::Error::other(e.to_string())))?
            .sync_all()
            .map_err(io_err(path.clone()))?;
    }

    if shards[0].manifest.rejected == crate::rejected::RejectedRows::Counts {
        let tables: Vec<PathBuf> = shards
            .iter()
            .map(|s| s.dir.join(crate::rejected::REJECTIONS_CSV))
            .collect();
        crate::rejected::merge_tables(&tables, &speeds, &dir.file(crate::rejected::REJECTIONS_CSV))?;
    }
    // heatmap.csv from the merged feasible rows, as the scan writes it.
    write_heatmap(&shards[0].dir, &dir, feasible_rows, &speeds, &best_energy)?;
    // Traces and summary.json.
    let mut summary = base.clone();
    merge_summary(&shards, &mut summary, &dir)?;
    if let Some(m) = summary.as_object_mut() {
        m.insert(
            "shards".into(),
            Value::Array(
                shards
                    .iter()
                    .map(|s| {
                        serde_json::json!({
                            "shard": s.manifest.shard.to_string(),
                            "dir": s.dir.display().to_string(),
                            "threads": s.manifest.threads,
                            "wall_s": s.manifest.wall_s,
                            "cpu_s": s.manifest.cpu_s,
                        })
                    })
                    .collect(),
            ),
        );
        m.insert("merge_wall_s".into(), serde_json::json!(start.elapsed().as_secs_f64()));
    }
    let text = serde_json::to_string_pretty(&summary)
        .map_err(|e| ScanError::Internal(format!("the merged summary does not serialise: {e}")))?;
    ps_model::io::write_atomically(&dir.file("summary.json"), |w| w.write_all(text.as_bytes()))?;
    // The report of the whole scan, from the merged files as `placement-scan report` builds it,
    // with the robot's wireframe when the shards' URDF is still there unchanged.
    let (robot, _why_not) = crate::html::recorded_robot_sketch(&dir.staging, &summary, None, &[]);
    let page = crate::html::build_report(&dir.staging, &summary, robot.as_ref())?;
    ps_model::io::write_atomically(&dir.file(crate::html::REPORT_FILE), |w| w.write_all(page.as_bytes()))?;
    if format == crate::parquet::OutputFormat::Parquet {
        crate::parquet::convert_tables(&dir.staging, &["placements", "heatmap"])?;
    }
    if cancel.load(Ordering::Relaxed) {
        return Err(ScanError::Cancelled);
    }
    dir.commit()?;
    Ok(MergeReport {
        shards: shards.len() as u32,
        feasible_rows,
        rejected_rows,
        summary,
    })
}

/// `heatmap.csv`: the header of a shard's, then one row per merged feasible placement in order.
fn write_heatmap(
    shard0: &Path,
    dir: &OutputDir,
    feasible_rows: u64,
    speeds: &[String],
    best_energy: &[Option<f64>],
) -> Result<(), ScanError> {
    let shard_heatmap = shard0.join("heatmap.csv");
    let header_line = std::fs::read_to_string(&shard_heatmap)
        .ok()
        .and_then(|t| t.lines().next().map(String::from))
        .ok_or_else(|| bad(&shard_heatmap, "is missing or empty", FIX_RERUN))?;
    let placements = dir.file("placements.csv");
    let file = File::open(&placements).map_err(|e| ScanError::io(placements.clone(), e))?;
    let mut rows = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .from_reader(BufReader::new(file));
    ps_model::io::write_atomically(&dir.file("heatmap.csv"), |w| {
        writeln!(w, "{header_line}")?;
        let mut record = csv::StringRecord::new();
        let mut fields = Vec::with_capacity(7);
        for _ in 0..feasible_rows {
            if !rows.read_record(&mut record).map_err(std::io::Error::other)? {
                return Err(std::io::Error::other("the merged placements.csv ended early"));
            }
            let f = |k: usize| record.get(k).unwrap_or_default().to_string();
            let energy: f64 = record
                .get(COL_ENERGY)
                .and_then(|e| e.parse().ok())
                .ok_or_else(|| std::io::Error::other("an energy is not a number"))?;
            let s = speeds.iter().position(|l| l == &f(COL_SPEED)).unwrap_or(0);
            let best = best_energy.get(s).copied().flatten().unwrap_or(f64::NAN);
            fields.clear();
            // x, y, z, yaw_deg, speed as placements.csv writes them (the same numbers, same text).
            fields.extend((1..=COL_SPEED).map(f));
            fields.push(f(COL_ENERGY));
            fields.push(format!("{}", energy / best));
            write_record(w, &fields)?;
        }
        Ok(())
    })?;
    Ok(())
}

/// Counts summed, rejections summed per (stage, reason), best and worst across shards with their
/// traces, timings combined.
fn merge_summary(shards: &[ShardDir], summary: &mut Value, dir: &OutputDir) -> Result<(), ScanError> {
    fn sum_numbers(into: &mut Value, add: &Value) {
        match (into, add) {
            (Value::Object(a), Value::Object(b)) => {
                for (k, v) in a.iter_mut() {
                    if let Some(w) = b.get(k) {
                        sum_numbers(v, w);
                    }
                }
            }
            (a @ Value::Number(_), Value::Number(b)) => {
                if let (Some(x), Some(y)) = (a.as_u64(), b.as_u64()) {
                    *a = Value::from(x + y);
                }
            }
            _ => {}
        }
    }
    for s in &shards[1..] {
        sum_numbers(&mut summary["counts"], &s.summary["counts"]);
    }

    let mut rejections: BTreeMap<(usize, String), u64> = BTreeMap::new();
    for s in shards {
        for r in s.summary["rejections"].as_array().into_iter().flatten() {
            let stage = r["stage"].as_str().unwrap_or_default();
            let rank = STAGES.iter().position(|&x| x == stage).unwrap_or(STAGES.len());
            let reason = r["reason"].as_str().unwrap_or_default().to_string();
            *rejections.entry((rank, reason)).or_insert(0) += r["count"].as_u64().unwrap_or(0);
        }
    }
    summary["rejections"] = Value::Array(
        rejections
            .into_iter()
            .filter(|(_, n)| *n > 0)
            .map(|((rank, reason), count)| {
                serde_json::json!({ "stage": STAGES.get(rank).copied().unwrap_or("?"), "reason": reason, "count": count })
            })
            .collect(),
    );

    // Timings: CPU seconds add up; the wall time of shards running side by side is the longest.
    let f = |v: &Value| v.as_f64().unwrap_or(0.0);
    let wall = shards.iter().map(|s| f(&s.summary["wall_time_s"])).fold(0.0, f64::max);
    for key in ["capsule_cpu", "quick_cpu", "full_cpu", "energy_cpu"] {
        summary["time_s"][key] = serde_json::json!(shards.iter().map(|s| f(&s.summary["time_s"][key])).sum::<f64>());
    }
    summary["time_s"]["wall"] = serde_json::json!(wall);
    let pipeline_cpu: f64 = ["capsule_cpu", "quick_cpu", "full_cpu", "energy_cpu"]
        .iter()
        .map(|k| f(&summary["time_s"][*k]))
        .sum();
    summary["time_s"]["cpu_per_sample_us"] = serde_json::json!(crate::run::per_sample_us(
        pipeline_cpu,
        summary["counts"]["samples_simulated"].as_u64().unwrap_or(0)
    ));
    summary["wall_time_s"] = serde_json::json!(wall);
    // Throughput per stage: candidates entering it over the summed CPU-per-thread seconds.
    let entered = |s: &Value, stage: &str| match stage {
        "capsule" | "quick" | "full" => f(&s["counts"][stage]["entered"]),
        _ => f(&s["counts"]["full"]["passed"]),
    };
    for stage in ["capsule", "quick", "full", "energy", "feasible_fully_simulated"] {
        let (mut n, mut seconds) = (0.0, 0.0);
        for s in shards {
            let rate = f(&s.summary["throughput_per_s"][stage]);
            if rate > 0.0 {
                n += entered(&s.summary, stage);
                seconds += entered(&s.summary, stage) / rate;
            }
        }
        summary["throughput_per_s"][stage] = serde_json::json!(if seconds > 0.0 { n / seconds } else { 0.0 });
    }
    summary["throughput_per_s"]["overall_candidates"] = serde_json::json!(if wall > 0.0 {
        f(&summary["counts"]["candidates"]) / wall
    } else {
        0.0
    });

    // A single run makes `rapid/` also when no speed has a module.
    let folder = dir.file(crate::rapid::RAPID_DIR);
    std::fs::create_dir_all(&folder).map_err(|e| ScanError::io(&folder, e))?;
    // Per speed: best = least (energy, index), worst = most (energy, index), as one scan ranks.
    let n_speeds = summary["per_speed"].as_array().map_or(0, |a| a.len());
    for si in 0..n_speeds {
        let key = |p: &Value| (f(&p["energy_j"]), p["index"].as_u64().unwrap_or(0));
        let order = |a: &Value, b: &Value| key(a).0.total_cmp(&key(b).0).then(key(a).1.cmp(&key(b).1));
        let mut feasible = 0;
        let mut best: Option<(&ShardDir, &Value)> = None;
        let mut worst: Option<(&ShardDir, &Value)> = None;
        for s in shards {
            let ps = &s.summary["per_speed"][si];
            feasible += ps["feasible"].as_u64().unwrap_or(0);
            if ps["best"].is_object() && ps["worst"].is_object() {
                if best.is_none_or(|(_, x)| order(&ps["best"], &x["best"]).is_lt()) {
                    best = Some((s, ps));
                }
                if worst.is_none_or(|(_, x)| order(&ps["worst"], &x["worst"]).is_gt()) {
                    worst = Some((s, ps));
                }
            }
        }
        let target = &mut summary["per_speed"][si];
        target["feasible"] = Value::from(feasible);
        let (Some((bs, bp)), Some((ws, wp))) = (best, worst) else {
            continue;
        };
        target["best"] = bp["best"].clone();
        target["worst"] = wp["worst"].clone();
        let (b, w) = (f(&bp["best"]["energy_j"]), f(&wp["worst"]["energy_j"]));
        target["spread_percent"] = serde_json::json!((w - b) / b * 100.0);
        target["traces"] = serde_json::json!({
            "best": bp["traces"]["best"].clone(),
            "worst": wp["traces"]["worst"].clone(),
        });
        for (s, which) in [(bs, &bp["traces"]["best"]), (ws, &wp["traces"]["worst"])] {
            let Some(name) = which["file"].as_str() else { continue };
            copy_from_shard(s, name, dir)?;
        }
        // The module of a speed's best, which the shard wrote from the same re-simulation as a
        // single run's.
        if let Some(speed) = bp["speed"].as_str() {
            let module = format!("{}/{}", crate::rapid::RAPID_DIR, crate::rapid::best_module_file(speed));
            copy_from_shard(bs, &module, dir)?;
        }
    }
    Ok(())
}

/// Copies the file `name` (a path relative to the folder) of shard `s` into the merged folder.
fn copy_from_shard(s: &ShardDir, name: &str, dir: &OutputDir) -> Result<(), ScanError> {
    let from = s.dir.join(name);
    // A FIFO or device in a shard's folder would block the copy or never end it.
    if !from.is_file() {
        return Err(bad(&from, "is not a regular file", FIX_RERUN));
    }
    std::fs::copy(&from, dir.file(name))
        .map(|_| ())
        .map_err(|e| bad(&from, format!("cannot be copied: {e}"), FIX_RERUN))
}
