//! The scan's output folder, written all-or-nothing: [`scan_to_dir`] runs a scan and writes
//! `placements.csv`, `heatmap.csv`, the best/worst traces, `summary.json`, `report.html` (and
//! `robustness.csv`).
//!
//! Safety: the whole set is written into a staging folder beside `--out` and switched in with one
//! atomic exchange of the two folders (Linux `renameat2(RENAME_EXCHANGE)`; elsewhere two renames),
//! so readers see the old set or the new one, never a mix; the new folder keeps the old one's mode
//! and group. When `--out` is a mount point (a container volume), which cannot be exchanged, the
//! set is staged inside it and moved in file by file (each file atomically). The output folder is
//! locked (`flock`) for the run, so a second scan into it is refused. `--out` must be a folder of
//! its own: a symlink, a device, a FIFO, a regular file and the current directory are refused, and
//! so is a folder holding files the scan did not write. Staging folders of runs that died (kill
//! -9) are removed by the next run into the same folder.

use crate::error::ScanError;
use crate::export::{
    heatmap_fields, heatmap_header, placement_fields_into, placements_header, write_record, write_trace,
    HeatmapRobustness, TraceError,
};
use crate::job::ScanJob;
use crate::report::{ScanReport, TracePair, TraceRecord};
use crate::run::{Candidate, Progress, RowSink, ScanRow};
use crate::scenario::Verdict;
use ps_kinematics::Config;
use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// Average bytes of a `placements.csv` row of a 6-axis robot (measured on the 20 mm scan: 136),
/// with a margin, for the disk-space check before a scan.
const BYTES_PER_ROW_ESTIMATE: u64 = 200;
/// Disk space for the trace files of one speed (two traces of ~0.7 MB at 4 ms, with a margin).
const BYTES_PER_SPEED_TRACES: u64 = 8 << 20;
/// Rows copied between two looks at the cancel flag while the tables are written.
const CANCEL_CHECK_ROWS: usize = 1 << 16;

/// The feasible rows' staging file is read whole, then copied row by row in energy order, when
/// it is at most this large (a 20 mm scan's is about 20 MB); a larger one is read row by row (two
/// system calls per row, memory bounded).
const MAX_FEASIBLE_BYTES_IN_MEMORY: u64 = 256 << 20;
/// Name of the staging folder inside a mount-point `--out` (followed by `.PID`).
const INNER_STAGING: &str = ".placement-scan-staging";

/// A byte count for people: `12.3 MB`, `4.5 GB`.
fn human_bytes(b: u64) -> String {
    let b = b as f64;
    match b {
        b if b >= 1e9 => format!("{:.1} GB", b / 1e9),
        b if b >= 1e6 => format!("{:.1} MB", b / 1e6),
        b => format!("{:.0} kB", b / 1e3),
    }
}

/// Whether `name` is a file a scan writes into its output folder (or a temporary of one).
fn is_scan_output(name: &str) -> bool {
    const TABLES: [&str; 9] = [
        crate::rejected::REJECTIONS_CSV,
        "placements.parquet",
        "heatmap.parquet",
        "placements.csv",
        "heatmap.csv",
        "summary.json",
        "robustness.csv",
        crate::html::REPORT_FILE,
        crate::shard::MANIFEST,
    ];
    let trace = |n: &str| {
        ["best_trace", "worst_trace"].iter().any(|t| {
            n.strip_prefix(t)
                .and_then(|r| r.strip_suffix(".csv"))
                .is_some_and(|label| {
                    label.is_empty()
                        || label.strip_prefix('_').is_some_and(|l| {
                            l == "vmax"
                                || l == "as-programmed"
                                || l.strip_prefix('v').is_some_and(|v| v.parse::<f64>().is_ok())
                        })
                })
        })
    };
    let pid_part = |r: &str| {
        r.split('.')
            .next()
            .is_some_and(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()))
    };
    TABLES.contains(&name)
        || name == crate::rapid::RAPID_DIR
        || trace(name)
        || crate::figures::is_figure(name)
        // Temporaries: `.<output>.<pid>.*.tmp` of an atomic write, and earlier versions' row files.
        || name.strip_prefix('.').and_then(|n| n.strip_suffix(".tmp")).is_some_and(|n| {
            TABLES.iter().any(|t| n.strip_prefix(t).and_then(|r| r.strip_prefix('.')).is_some_and(pid_part))
                || trace(n.split(".csv.").next().map(|x| format!("{x}.csv")).as_deref().unwrap_or(""))
                || n.split_once(".svg.").is_some_and(|(f, _)| crate::figures::is_figure(&format!("{f}.svg")))
                || ["placements.rejected.", "placements.feasible."]
                    .iter()
                    .any(|p| n.strip_prefix(p).is_some_and(pid_part))
        })
        || name.strip_prefix(".write-test.").is_some_and(pid_part)
        || name.strip_prefix(INNER_STAGING).and_then(|r| r.strip_prefix('.')).is_some_and(pid_part)
}

/// Whether `name` is a temporary or staging entry that a run writing the files `outputs` into an
/// [`OutputDir`] leaves while it works: `.<output>.<pid>.*.tmp` of an atomic write, the write
/// test, the staging folder inside a mount point. For other kinds of run (the search) to accept
/// their own leftovers as the scan does.
pub fn is_run_temporary(name: &str, outputs: &[&str]) -> bool {
    let pid_part = |r: &str| {
        r.split('.')
            .next()
            .is_some_and(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()))
    };
    name.strip_prefix('.')
        .and_then(|n| n.strip_suffix(".tmp"))
        .is_some_and(|n| {
            outputs.iter().any(|t| {
                n.strip_prefix(t)
                    .and_then(|r| r.strip_prefix('.'))
                    .is_some_and(pid_part)
            })
        })
        || name.strip_prefix(".write-test.").is_some_and(pid_part)
        || name
            .strip_prefix(INNER_STAGING)
            .and_then(|r| r.strip_prefix('.'))
            .is_some_and(pid_part)
}

/// How the staged set replaces the old one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Switch {
    /// Exchange the staging folder (beside `--out`) with `--out` in one step.
    Exchange,
    /// `--out` is a mount point: stage inside it, then move the files in one by one.
    FileByFile,
}

/// An output folder locked for one scan, with its staging folder.
pub struct OutputDir {
    /// The folder the user named.
    pub path: PathBuf,
    /// Where the new set is written until [`OutputDir::commit`].
    pub staging: PathBuf,
    /// Held open with an exclusive lock for the life of the run.
    _lock: File,
    switch: Switch,
    /// This run created `path` (an empty folder is removed again if the run fails).
    created: bool,
    committed: bool,
    /// Whether a file name is one of this kind of run's outputs (scan or search).
    owns: fn(&str) -> bool,
}

impl OutputDir {
    /// Checks that `path` can safely be (re)placed by a scan's outputs, locks it, removes stale
    /// staging folders of dead runs and creates this run's staging folder.
    pub fn open(path: &Path) -> Result<OutputDir, ScanError> {
        Ok(OutputDir::open_adopting(path, &|_| Ok(false))?.0)
    }

    /// [`OutputDir::open`], but a stale staging folder of a dead run for which `adopt` says yes
    /// becomes this run's staging folder, with its contents (`--resume`); returns whether one was.
    pub fn open_adopting(
        path: &Path,
        adopt: &dyn Fn(&Path) -> Result<bool, ScanError>,
    ) -> Result<(OutputDir, bool), ScanError> {
        OutputDir::open_owning(path, adopt, is_scan_output)
    }

    /// [`OutputDir::open_adopting`] for another kind of run (e.g. `placement-scan search`) whose
    /// own output file names `owns` accepts: the same rules for the folder.
    pub fn open_owning(
        path: &Path,
        adopt: &dyn Fn(&Path) -> Result<bool, ScanError>,
        owns: fn(&str) -> bool,
    ) -> Result<(OutputDir, bool), ScanError> {
        let refuse = |problem: String| {
            ScanError::output(
                path,
                problem,
                "give --out a new or empty folder, or one an earlier scan wrote",
            )
        };
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .ok_or_else(|| refuse("is not a folder name the scan can replace (e.g. `/`, `.` or `..`)".into()))?
            .to_string();
        let parent = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        // `out/.` and `link/` name the same folder as `out` and `link`: look at the plain name, so
        // that a symlink is seen as one and the exchange renames what it should.
        let path = parent.join(&name);
        let path = path.as_path();
        let mut created = false;
        match std::fs::symlink_metadata(path) {
            Ok(m) if m.file_type().is_symlink() => {
                return Err(refuse(
                    "is a symbolic link; the scan replaces the folder and will not follow links".into(),
                ))
            }
            Ok(m) if !m.is_dir() => {
                let kind = if m.is_file() {
                    "a regular file"
                } else {
                    "a special file (device, FIFO or socket)"
                };
                return Err(refuse(format!("is {kind}, not a folder")));
            }
            Ok(_) => {
                let here = std::env::current_dir().and_then(|d| d.canonicalize()).ok();
                if here.is_some() && path.canonicalize().ok() == here {
                    return Err(refuse(
                        "is the current directory, which a scan would replace under your shell".into(),
                    ));
                }
                let entries = std::fs::read_dir(path).map_err(|e| refuse(format!("cannot be read: {e}")))?;
                let foreign: Vec<String> = entries
                    .filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| !owns(n))
                    .collect();
                if !foreign.is_empty() {
                    let shown: Vec<&str> = foreign.iter().take(3).map(String::as_str).collect();
                    return Err(refuse(format!(
                        "holds {} file(s) a scan did not write ({}{}); a scan replaces the whole folder",
                        foreign.len(),
                        shown.join(", "),
                        if foreign.len() > 3 { ", ..." } else { "" }
                    )));
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                std::fs::create_dir_all(path).map_err(|e| {
                    ScanError::output(
                        path,
                        format!("cannot create the output folder: {e}"),
                        "choose a writable --out folder",
                    )
                })?;
                created = true;
            }
            Err(e) => return Err(refuse(format!("cannot be inspected: {e}"))),
        }
        let lock = File::open(path).map_err(|e| refuse(format!("cannot be opened: {e}")))?;
        match lock.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(ScanError::output(
                    path,
                    "another placement-scan is writing to this folder",
                    "wait for it to finish, or give this scan another --out",
                ))
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(refuse(format!("cannot be locked: {e}"))),
        }
        // A mount point cannot be renamed: stage inside it instead.
        let (switch, staging_parent, prefix) = if is_mount_point(path, &parent) {
            (Switch::FileByFile, path.to_path_buf(), format!("{INNER_STAGING}."))
        } else {
            (Switch::Exchange, parent.clone(), format!(".{name}.staging."))
        };
        // Staging folders of runs that died without cleaning up.
        let mut adopted = None;
        if let Ok(entries) = std::fs::read_dir(&staging_parent) {
            for e in entries.filter_map(|e| e.ok()) {
                let n = e.file_name().to_string_lossy().into_owned();
                if let Some(pid) = n.strip_prefix(&prefix).and_then(|p| p.parse::<u32>().ok()) {
                    if !ps_model::io::pid_is_alive(pid) {
                        if adopted.is_none() && adopt(&e.path())? {
                            adopted = Some(e.path());
                        } else {
                            let _ = std::fs::remove_dir_all(e.path());
                        }
                    }
                }
            }
        }
        let staging = staging_parent.join(format!("{prefix}{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&staging);
        let dir = OutputDir {
            path: path.to_path_buf(),
            staging,
            _lock: lock,
            switch,
            created,
            committed: false,
            owns,
        };
        let made = match &adopted {
            Some(old) => std::fs::rename(old, &dir.staging),
            None => std::fs::create_dir(&dir.staging),
        };
        made.map_err(|e| {
            ScanError::output(
                &dir.path,
                format!("cannot create the staging folder {}: {e}", dir.staging.display()),
                "the folder that holds --out must be writable, and its name short enough to take a suffix",
            )
        })?;
        ps_model::io::track_in_flight(&dir.staging, true);
        if switch == Switch::Exchange {
            // The new folder takes the old one's place: give it the old one's mode and group.
            if let Ok(m) = std::fs::metadata(&dir.path) {
                let _ = std::fs::set_permissions(&dir.staging, m.permissions());
                let _ = std::os::unix::fs::chown(&dir.staging, None, Some(m.gid()));
            }
        }
        Ok((dir, adopted.is_some()))
    }

    /// A file of the new set (in the staging folder).
    pub fn file(&self, name: &str) -> PathBuf {
        self.staging.join(name)
    }

    /// Bytes free on the output's file system.
    pub fn free_bytes(&self) -> Option<u64> {
        let c = std::ffi::CString::new(self.staging.as_os_str().as_encoded_bytes()).ok()?;
        // SAFETY: statvfs fills the zeroed struct; the path is a valid C string.
        let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
        (unsafe { libc::statvfs(c.as_ptr(), &mut s) } == 0).then(|| s.f_bavail as u64 * s.f_frsize as u64)
    }

    /// Switches the staged set in place of the folder's old contents: in one step, or file by
    /// file on a mount point.
    pub fn commit(mut self) -> Result<(), ScanError> {
        let path = self.path.clone();
        let fail = |e: std::io::Error| {
            ScanError::output(
                &path,
                format!("cannot move the new outputs into place: {e}"),
                "check that the folder and the one holding it are writable",
            )
        };
        sync_dir(&self.staging);
        match self.switch {
            Switch::FileByFile => {
                let new: Vec<std::ffi::OsString> = std::fs::read_dir(&self.staging)
                    .map_err(fail)?
                    .filter_map(|e| e.ok())
                    .map(|e| e.file_name())
                    .collect();
                // Old outputs that the new set does not have (e.g. traces of another speed).
                for e in std::fs::read_dir(&self.path).map_err(fail)?.filter_map(|e| e.ok()) {
                    let n = e.file_name();
                    let s = n.to_string_lossy();
                    if (self.owns)(&s) && !s.starts_with(INNER_STAGING) && !new.contains(&n) {
                        let _ = std::fs::remove_file(e.path());
                    }
                }
                for n in &new {
                    // A folder of the set (rapid/) replaces the old one whole: a rename cannot
                    // land on a non-empty folder.
                    if self.staging.join(n).is_dir() && self.path.join(n).is_dir() {
                        std::fs::remove_dir_all(self.path.join(n)).map_err(fail)?;
                    }
                    std::fs::rename(self.staging.join(n), self.path.join(n)).map_err(fail)?;
                }
                self.committed = true;
                let _ = std::fs::remove_dir_all(&self.staging);
            }
            Switch::Exchange => match exchange(&self.staging, &self.path) {
                // The old set now sits in the staging folder.
                Ok(()) => {
                    self.committed = true;
                    let _ = std::fs::remove_dir_all(&self.staging);
                }
                Err(_) => {
                    // No atomic exchange on this file system: move the old folder aside, the new in.
                    let aside = self.staging.with_extension("old");
                    std::fs::rename(&self.path, &aside).map_err(fail)?;
                    if let Err(e) = std::fs::rename(&self.staging, &self.path) {
                        let _ = std::fs::rename(&aside, &self.path);
                        return Err(fail(e));
                    }
                    self.committed = true;
                    let _ = std::fs::remove_dir_all(&aside);
                }
            },
        }
        ps_model::io::track_in_flight(&self.staging, false);
        if let Some(parent) = self.path.parent() {
            sync_dir(parent);
        }
        Ok(())
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
            ps_model::io::track_in_flight(&self.staging, false);
            if self.created {
                // Only succeeds when empty: a folder this run made and filled with nothing.
                let _ = std::fs::remove_dir(&self.path);
            }
        }
    }
}

/// Whether `path` is a mount point (its own file system, or a bind mount of one): on another
/// device than its parent, or listed in `/proc/self/mountinfo`.
fn is_mount_point(path: &Path, parent: &Path) -> bool {
    if let (Ok(a), Ok(b)) = (std::fs::metadata(path), std::fs::metadata(parent)) {
        if a.dev() != b.dev() {
            return true;
        }
    }
    let (Ok(canonical), Ok(info)) = (path.canonicalize(), std::fs::read_to_string("/proc/self/mountinfo")) else {
        return false;
    };
    // Field 5 is the mount point, with space, tab, newline and backslash written in octal.
    let unescape = |f: &str| {
        f.replace("\\040", " ")
            .replace("\\011", "\t")
            .replace("\\012", "\n")
            .replace("\\134", "\\")
    };
    info.lines()
        .filter_map(|l| l.split(' ').nth(4))
        .any(|m| Path::new(&unescape(m)) == canonical)
}

fn sync_dir(dir: &Path) {
    if let Ok(f) = File::open(dir) {
        let _ = f.sync_all();
    }
}

#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let ca = std::ffi::CString::new(a.as_os_str().as_bytes())?;
    let cb = std::ffi::CString::new(b.as_os_str().as_bytes())?;
    // SAFETY: two valid C strings; renameat2 only reads them.
    let r = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            ca.as_ptr(),
            libc::AT_FDCWD,
            cb.as_ptr(),
            libc::RENAME_EXCHANGE,
        )
    };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(not(target_os = "linux"))]
fn exchange(_a: &Path, _b: &Path) -> std::io::Result<()> {
    Err(std::io::Error::from(std::io::ErrorKind::Unsupported))
}

/// A feasible placement reduced to what ranking needs; its full row lives in the staging file of
/// feasible rows at `row_offset`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Ranked {
    pub(crate) energy_j: f64,
    pub(crate) index: u64,
    pub(crate) row_offset: u64,
    pub(crate) row_len: u32,
    pub(crate) speed_index: u32,
    /// Work-object origin and yaw, for the heat map.
    pub(crate) position: [f64; 3],
    pub(crate) yaw_rad: f64,
    pub(crate) config: Config,
}

/// The CSV sink of a scan: rejected rows stream to one file in candidate order, feasible rows to
/// another with a compact [`Ranked`] entry each (72 bytes, all that memory holds per placement).
struct CsvSink<'a> {
    job: &'a ScanJob,
    out: &'a OutputDir,
    rejected: BufWriter<File>,
    feasible: BufWriter<File>,
    feasible_bytes: u64,
    ranked: Vec<Ranked>,
    line: Vec<u8>,
    rejected_mode: crate::rejected::RejectedRows,
    /// The row being written, reused ([`placement_fields_into`]).
    fields: Vec<String>,
    /// The page's region map, filled from every row written (the rows of this run only: `None`
    /// on a resumed run).
    region: Option<crate::html::RegionCells>,
}

/// Write buffer of each staging file of rows: writes of whole megabytes rather than the default
/// 8 KiB, fewer system calls and partly written pages in the page cache.
const ROW_FILE_BUFFER_BYTES: usize = 1 << 20;

const REJECTED_TMP: &str = ".placements.rejected.tmp";
const FEASIBLE_TMP: &str = ".placements.feasible.tmp";

impl CsvSink<'_> {
    /// Writes `row` (its CSV record in `record`) to its staging file.
    fn write_row(&mut self, row: &ScanRow, record: &[u8]) -> Result<(), ScanError> {
        let c = &row.candidate;
        match &row.verdict {
            Verdict::Rejected(_) => self
                .rejected
                .write_all(record)
                .map_err(|e| ScanError::io(self.out.file(REJECTED_TMP), e)),
            Verdict::Feasible(f) => {
                self.feasible
                    .write_all(record)
                    .map_err(|e| ScanError::io(self.out.file(FEASIBLE_TMP), e))?;
                self.ranked.push(Ranked {
                    energy_j: f.energy_j,
                    index: c.index,
                    row_offset: self.feasible_bytes,
                    row_len: record.len() as u32,
                    speed_index: c.speed_index as u32,
                    position: [c.position.x, c.position.y, c.position.z],
                    yaw_rad: c.yaw_rad,
                    config: f.config,
                });
                self.feasible_bytes += record.len() as u64;
                Ok(())
            }
        }
    }
}

/// The CSV record of each row of `placements.csv` ([`placement_fields_into`], [`write_record`]),
/// made on the worker threads; nothing for a rejected row that goes to the counts instead
/// (`--rejected counts`).
struct CsvRowEncoder {
    speed_labels: Vec<String>,
    dof: usize,
    rejected_counts: bool,
}

impl crate::run::RowEncoder for CsvRowEncoder {
    fn encode(&self, rows: &mut dyn Iterator<Item = Option<&ScanRow>>, out: &mut Vec<u8>, ends: &mut Vec<usize>) {
        let mut fields = Vec::new();
        for row in rows {
            if let Some(row) = row {
                // The rows `compact_fields` takes for the counts (the rejected ones) need none.
                if !(self.rejected_counts && matches!(row.verdict, Verdict::Rejected(_))) {
                    placement_fields_into(
                        &mut fields,
                        row,
                        &self.speed_labels[row.candidate.speed_index],
                        self.dof,
                    );
                    // Writing into memory cannot fail.
                    let _ = write_record(out, &fields);
                }
            }
            ends.push(out.len());
        }
    }
}

impl RowSink for CsvSink<'_> {
    fn begin(&mut self, rows_to_come: u64) -> Result<(), ScanError> {
        let need = rows_to_come
            .saturating_mul(BYTES_PER_ROW_ESTIMATE)
            .saturating_mul(2)
            .saturating_add(BYTES_PER_SPEED_TRACES * self.job.scene.scenarios.len() as u64);
        self.rejected_mode = crate::rejected::resolve(self.job, rows_to_come, BYTES_PER_ROW_ESTIMATE)?;
        if let Some(free) = self.out.free_bytes() {
            if need > free {
                return Err(ScanError::output(
                    &self.out.path,
                    format!(
                        "{rows_to_come} placements to write need about {} (rows, their sorted copy and the traces), {} are free",
                        human_bytes(need),
                        human_bytes(free)
                    ),
                    "free disk space, give --out on a larger disk, or scan a coarser --grid / smaller --bounds",
                ));
            }
        }
        Ok(())
    }

    /// The scan hands rows over with their records ([`RowSink::encoded_row`]): this formats the
    /// record here, for a caller without the encoder.
    fn row(&mut self, row: &ScanRow) -> Result<(), ScanError> {
        let mut fields = std::mem::take(&mut self.fields);
        placement_fields_into(
            &mut fields,
            row,
            &self.job.scene.speed_labels[row.candidate.speed_index],
            self.job.scene.setup().robot.dof(),
        );
        let mut line = std::mem::take(&mut self.line);
        line.clear();
        // Writing into memory cannot fail.
        let _ = write_record(&mut line, &fields);
        self.fields = fields;
        let written = self.encoded_row(row, &line);
        self.line = line;
        written
    }

    fn row_encoder(&self) -> Option<std::sync::Arc<dyn crate::run::RowEncoder>> {
        Some(std::sync::Arc::new(CsvRowEncoder {
            speed_labels: self.job.scene.speed_labels.clone(),
            dof: self.job.scene.setup().robot.dof(),
            rejected_counts: self.rejected_mode == crate::rejected::RejectedRows::Counts,
        }))
    }

    /// `encoded` is the row's CSV record, from [`CsvRowEncoder`] or [`RowSink::row`].
    fn encoded_row(&mut self, row: &ScanRow, encoded: &[u8]) -> Result<(), ScanError> {
        if self.rejected_mode == crate::rejected::RejectedRows::Counts {
            if let Some(compact) = crate::rejected::compact_fields(row) {
                return crate::rejected::write_compact(&mut self.rejected, &compact)
                    .map_err(|e| ScanError::io(self.out.file(REJECTED_TMP), e));
            }
        }
        let c = &row.candidate;
        if let Some(region) = self.region.as_mut() {
            let status = match &row.verdict {
                Verdict::Feasible(_) => "feasible",
                Verdict::Rejected(r) => r.code,
            };
            // More reasons than the page codes: the page reads the file instead, as `report` would.
            if region
                .add([c.position.x, c.position.y, c.position.z], c.speed_index, status)
                .is_err()
            {
                self.region = None;
            }
        }
        self.write_row(row, encoded)
    }

    fn checkpoints(&self) -> bool {
        true
    }

    /// Both row files flushed and fsynced, then the checkpoint that says how much of them is valid.
    fn checkpoint(&mut self, state: &crate::run::RunState) -> Result<(), ScanError> {
        let mut lengths = [0u64; 2];
        for (k, (w, name)) in [(&mut self.rejected, REJECTED_TMP), (&mut self.feasible, FEASIBLE_TMP)]
            .into_iter()
            .enumerate()
        {
            let io = |e| ScanError::io(self.out.file(name), e);
            w.flush().map_err(io)?;
            w.get_ref().sync_data().map_err(io)?;
            lengths[k] = w.get_ref().metadata().map_err(io)?.len();
        }
        crate::resume::Checkpoint::new(self.job, self.rejected_mode, lengths[0], lengths[1], state)
            .save(&self.out.staging)
    }
}

/// What an output folder holds beyond the tables, traces, summary and report.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OutputOptions {
    /// SVG figures for papers (`figure_map_<speed>.svg`, `figure_curves_<speed>.svg`).
    pub figures: bool,
}

/// Runs the scan and writes its whole output set into `out` (see the module doc): the caller's
/// folder holds either its old contents or every new file. Returns the report (`summary.json`),
/// also when no placement is feasible (then the outputs hold only rejections).
pub fn scan_to_dir(
    job: &ScanJob,
    out: &Path,
    progress: &dyn Fn(Progress),
    cancel: &AtomicBool,
) -> Result<ScanReport, ScanError> {
    scan_to_dir_with(job, out, OutputOptions::default(), progress, cancel)
}

/// [`scan_to_dir`] with the optional outputs of `options`, in the same atomic set.
pub fn scan_to_dir_with(
    job: &ScanJob,
    out: &Path,
    options: OutputOptions,
    progress: &dyn Fn(Progress),
    cancel: &AtomicBool,
) -> Result<ScanReport, ScanError> {
    job.check()?;
    // `--resume`: a dead run's staging folder with a checkpoint of this scan is taken over.
    let (dir, resumed) = if job.resume {
        let found = std::cell::RefCell::new(None);
        let opened = OutputDir::open_adopting(out, &|staging| {
            let cp = crate::resume::Checkpoint::load_for(job, staging)?;
            let yes = cp.is_some();
            *found.borrow_mut() = cp;
            Ok(yes)
        })?;
        (opened.0, found.into_inner())
    } else {
        (OutputDir::open(out)?, None)
    };
    let open_rows = |name: &str, valid_bytes: Option<u64>| {
        let path = dir.file(name);
        let file = match valid_bytes {
            None => File::create(&path),
            // Rows after the checkpoint belong to a chunk that is evaluated again.
            Some(n) => std::fs::OpenOptions::new()
                .write(true)
                .open(&path)
                .and_then(|mut f| f.set_len(n).and_then(|()| f.seek(SeekFrom::End(0))).map(|_| f)),
        };
        file.map(|f| BufWriter::with_capacity(ROW_FILE_BUFFER_BYTES, f))
            .map_err(|e| ScanError::io(path, e))
    };
    let mut sink = CsvSink {
        job,
        out: &dir,
        rejected: open_rows(REJECTED_TMP, resumed.as_ref().map(|c| c.rejected_bytes))?,
        feasible: open_rows(FEASIBLE_TMP, resumed.as_ref().map(|c| c.feasible_bytes))?,
        feasible_bytes: resumed.as_ref().map_or(0, |c| c.feasible_bytes),
        ranked: match &resumed {
            None => Vec::new(),
            Some(c) => crate::resume::ranked_from_rows(job, &dir.file(FEASIBLE_TMP), c.feasible_bytes)?,
        },
        line: Vec::new(),
        rejected_mode: job.rejected.unwrap_or_default(),
        fields: Vec::new(),
        // Only a whole scan's page shows the map, and only from every row of this run.
        region: (resumed.is_none()
            && job.shard.is_whole()
            && job.rejected != Some(crate::rejected::RejectedRows::Counts))
        .then(|| crate::html::RegionCells::for_job(job)),
    };
    let mut report = crate::run::run_from(job, &mut sink, progress, cancel, resumed.map(|c| c.state))?;
    let CsvSink {
        mut rejected,
        mut feasible,
        mut ranked,
        rejected_mode,
        region,
        ..
    } = sink;
    // Without the rejected rows in placements.csv the page shows what the file holds.
    let region = region.filter(|_| rejected_mode == crate::rejected::RejectedRows::All);
    rejected.flush().map_err(|e| ScanError::io(dir.file(REJECTED_TMP), e))?;
    feasible.flush().map_err(|e| ScanError::io(dir.file(FEASIBLE_TMP), e))?;
    drop((rejected, feasible));
    ranked.sort_by(|a, b| a.energy_j.total_cmp(&b.energy_j).then(a.index.cmp(&b.index)));
    let robustness = match &job.uncertainty {
        None => None,
        Some(settings) => {
            let report_u = crate::uncertainty::evaluate(job, &nominal_lists(job, &ranked), settings, cancel)?;
            write_robustness(&dir, &report_u)?;
            let robustness = Robustness::new(job, &report_u);
            report.uncertainty = Some(report_u);
            Some(robustness)
        }
    };
    // placements.csv (the copy of every row and its fsync, most of the time after the scan) on a
    // thread of its own while this one writes the heat map, the traces (two simulations), the
    // summary and the modules: the files are independent, and the page after them reads them all.
    let (placements, others) = std::thread::scope(|scope| {
        let placements = scope.spawn(|| write_placements_table(job, &dir, &ranked, rejected_mode, cancel));
        let others = (|| {
            write_heatmap_table(job, &dir, &ranked, robustness.as_ref(), cancel)?;
            write_traces(job, &dir, &mut report, cancel)?;
            let text = report.to_json();
            ps_model::io::write_atomically(&dir.file("summary.json"), |w| w.write_all(text.as_bytes()))?;
            // A shard's modules are those of its own best, as its traces are: `merge` keeps the
            // winning shard's, which are then the whole scan's byte for byte.
            crate::rapid::write_best_modules(&job.scene.scenarios, &report, &dir.staging)?;
            Ok::<(), ScanError>(())
        })();
        let placements = placements
            .join()
            .unwrap_or_else(|_| Err(ScanError::Internal("writing placements.csv panicked".into())));
        (placements, others)
    });
    if cancel.load(Ordering::Relaxed) {
        return Err(ScanError::Cancelled);
    }
    placements?;
    others?;
    if rejected_mode == crate::rejected::RejectedRows::Counts {
        crate::rejected::write_counts(job, &dir.file(REJECTED_TMP), &dir.file(crate::rejected::REJECTIONS_CSV))?;
    }
    // The checkpoint first: one without its row files would fail a --resume after a kill here.
    let _ = std::fs::remove_file(dir.file(crate::resume::CHECKPOINT));
    let _ = std::fs::remove_file(dir.file(REJECTED_TMP));
    let _ = std::fs::remove_file(dir.file(FEASIBLE_TMP));
    if job.shard.is_whole() {
        // The page reads the staged files, as `placement-scan report` reads a finished folder
        // (before the tables become Parquet). A shard's page would show a part of the scan:
        // `merge` writes the page for the whole.
        let summary = crate::html::read_summary(&dir.staging)?;
        let robot = crate::html::RobotSketch::at_best_start(&job.scene.setup().robot, &dir.staging, &summary);
        let page = crate::html::build_report_with(&dir.staging, &summary, robot.as_ref(), region)?;
        ps_model::io::write_atomically(&dir.file(crate::html::REPORT_FILE), |w| w.write_all(page.as_bytes()))?;
        if options.figures {
            crate::figures::write_figures(&dir.staging, &dir.staging)?;
        }
    } else {
        crate::shard::write_manifest(job, &dir.staging, &report, rejected_mode)?;
    }
    if job.format == crate::parquet::OutputFormat::Parquet {
        crate::parquet::convert_tables(&dir.staging, &["placements", "heatmap"])?;
    }
    // The last moment to stop: after this the new set is in place.
    if cancel.load(Ordering::Relaxed) {
        return Err(ScanError::Cancelled);
    }
    dir.commit()?;
    Ok(report)
}

/// Each speed's feasible placements in nominal order, for the uncertainty study.
fn nominal_lists(job: &ScanJob, ranked: &[Ranked]) -> Vec<Vec<crate::uncertainty::NominalPlacement>> {
    let mut lists = vec![Vec::new(); job.scene.scenarios.len()];
    for r in ranked {
        lists[r.speed_index as usize].push(crate::uncertainty::NominalPlacement {
            candidate: Candidate {
                index: r.index,
                position: nalgebra::Vector3::new(r.position[0], r.position[1], r.position[2]),
                yaw_rad: r.yaw_rad,
                speed_index: r.speed_index as usize,
            },
            config: r.config,
            energy_j: r.energy_j,
        });
    }
    lists
}

/// The uncertainty study's per-placement results for the heat map.
pub struct Robustness {
    /// Candidate index -> (mean energy, probability of being near the best).
    by_index: std::collections::HashMap<u64, (f64, f64)>,
    /// Per speed: the stopping rule held, so the left-out placements count as probability 0 of
    /// being near the best.
    certified: Vec<bool>,
}

impl Robustness {
    pub fn new(job: &ScanJob, u: &crate::uncertainty::UncertaintyReport) -> Robustness {
        let by_index = u
            .per_speed
            .iter()
            .flat_map(|s| {
                s.placements
                    .iter()
                    .map(|p| (p.at.index, (p.energy_mean_j, p.p_near_best)))
            })
            .collect();
        let certified = (0..job.scene.scenarios.len())
            .map(|si| {
                u.per_speed
                    .iter()
                    .find(|s| s.speed == job.scene.speed_labels[si])
                    .is_some_and(|s| s.certificate.holds)
            })
            .collect();
        Robustness { by_index, certified }
    }

    /// The heat-map cells of candidate `index` of speed `speed_index`.
    pub fn cell(&self, index: u64, speed_index: usize) -> HeatmapRobustness {
        match self.by_index.get(&index) {
            Some(&(energy_mean_j, p_near_best)) => HeatmapRobustness::Evaluated {
                energy_mean_j,
                p_near_best,
            },
            // Not re-evaluated: never near the best when the stopping rule held.
            None if self.certified[speed_index] => HeatmapRobustness::CertifiedFar,
            None => HeatmapRobustness::Unknown,
        }
    }
}

/// `robustness.csv`: every re-evaluated placement, per speed in nominal order.
fn write_robustness(dir: &OutputDir, u: &crate::uncertainty::UncertaintyReport) -> Result<(), ScanError> {
    ps_model::io::write_atomically(&dir.file("robustness.csv"), |w| {
        write_record(w, &crate::uncertainty::ROBUSTNESS_COLUMNS.map(String::from))?;
        for s in &u.per_speed {
            for p in &s.placements {
                write_record(w, &crate::uncertainty::robustness_fields(p, &s.speed))?;
            }
        }
        Ok(())
    })?;
    Ok(())
}

/// `Ok` until the row `k` of a long copy at which a signal has come: then an error that ends the
/// write (nothing is kept).
fn stop_on_signal(cancel: &AtomicBool, k: usize) -> std::io::Result<()> {
    if k.is_multiple_of(CANCEL_CHECK_ROWS) && cancel.load(Ordering::Relaxed) {
        Err(std::io::Error::new(std::io::ErrorKind::Interrupted, "interrupted"))
    } else {
        Ok(())
    }
}

/// `placements.csv`: the header, the feasible rows by energy (from their staging file), then the
/// rejected rows in candidate order when they are kept.
fn write_placements_table(
    job: &ScanJob,
    dir: &OutputDir,
    ranked: &[Ranked],
    rejected_mode: crate::rejected::RejectedRows,
    cancel: &AtomicBool,
) -> Result<(), ScanError> {
    let dof = job.scene.setup().robot.dof();
    let has_drives = job.scene.has_drives();
    let placements = dir.file("placements.csv");
    ps_model::io::write_atomically(&placements, |w| {
        write_record(w, &placements_header(dof, has_drives))?;
        let mut f = File::open(dir.file(FEASIBLE_TMP))?;
        copy_rows_in_order(&mut f, ranked, w, MAX_FEASIBLE_BYTES_IN_MEMORY, &|k| {
            stop_on_signal(cancel, k)
        })?;
        if rejected_mode == crate::rejected::RejectedRows::All {
            std::io::copy(&mut File::open(dir.file(REJECTED_TMP))?, w)?;
        }
        Ok(())
    })?;
    Ok(())
}

/// `heatmap.csv`: one row per feasible placement by energy, with its share above the best of
/// its speed (and the uncertainty study's columns when there is one).
fn write_heatmap_table(
    job: &ScanJob,
    dir: &OutputDir,
    ranked: &[Ranked],
    robustness: Option<&Robustness>,
    cancel: &AtomicBool,
) -> Result<(), ScanError> {
    let has_drives = job.scene.has_drives();
    let stopped = |k: usize| stop_on_signal(cancel, k);
    let labels = &job.scene.speed_labels;
    let mut best_energy = vec![f64::NAN; labels.len()];
    for r in ranked.iter().rev() {
        best_energy[r.speed_index as usize] = r.energy_j;
    }
    ps_model::io::write_atomically(&dir.file("heatmap.csv"), |w| {
        let mut header = heatmap_header(has_drives);
        if robustness.is_some() {
            header.extend(["energy_mean_j".to_string(), "p_near_best".to_string()]);
        }
        write_record(w, &header)?;
        let mut fields = Vec::new();
        for (k, r) in ranked.iter().enumerate() {
            stopped(k)?;
            let s = r.speed_index as usize;
            let robust = robustness.map_or(HeatmapRobustness::NoStudy, |rb| rb.cell(r.index, s));
            heatmap_fields(
                &mut fields,
                r.position,
                r.yaw_rad,
                &labels[s],
                r.energy_j,
                best_energy[s],
                robust,
            );
            write_record(w, &fields)?;
        }
        Ok(())
    })?;
    Ok(())
}

/// The rows of `ranked` from `rows` (their staging file) to `w` in the order of `ranked`: the file
/// read whole when it is at most `max_in_memory` bytes, else row by row. `stopped(k)` before row
/// `k` may end the copy with an error.
fn copy_rows_in_order(
    rows: &mut File,
    ranked: &[Ranked],
    w: &mut impl Write,
    max_in_memory: u64,
    stopped: &dyn Fn(usize) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let size = rows.metadata()?.len();
    if size <= max_in_memory {
        let mut all = Vec::with_capacity(size as usize);
        rows.read_to_end(&mut all)?;
        for (k, r) in ranked.iter().enumerate() {
            stopped(k)?;
            let row = usize::try_from(r.row_offset)
                .ok()
                .and_then(|start| all.get(start..start + r.row_len as usize))
                .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::UnexpectedEof, "the rows' file is short"))?;
            w.write_all(row)?;
        }
    } else {
        let mut buf = Vec::new();
        for (k, r) in ranked.iter().enumerate() {
            stopped(k)?;
            buf.resize(r.row_len as usize, 0);
            rows.seek(SeekFrom::Start(r.row_offset))?;
            rows.read_exact(&mut buf)?;
            w.write_all(&buf)?;
        }
    }
    Ok(())
}

/// The best and worst trace of every speed (`best_trace.csv`, or `best_trace_v1000.csv` per
/// speed when several are scanned); each must reproduce the energy the scan found.
fn write_traces(job: &ScanJob, dir: &OutputDir, report: &mut ScanReport, cancel: &AtomicBool) -> Result<(), ScanError> {
    let several = job.scene.scenarios.len() > 1;
    for (si, result) in report.per_speed.iter_mut().enumerate() {
        let (Some(best), Some(worst)) = (&result.best, &result.worst) else {
            continue;
        };
        let suffix = if several {
            format!("_{}", result.speed)
        } else {
            String::new()
        };
        let record = |name: &str, c: &Candidate, config: Config, energy_j: f64| -> Result<TraceRecord, ScanError> {
            if cancel.load(Ordering::Relaxed) {
                return Err(ScanError::Cancelled);
            }
            let file = format!("{name}_trace{suffix}.csv");
            let wobj = ps_motion::work_object_pose([c.position.x, c.position.y, c.position.z], c.yaw_rad);
            let summary =
                write_trace(&job.scene.scenarios[si], config, &wobj, &dir.file(&file)).map_err(|e| match e {
                    TraceError::Infeasible(r) => {
                        ScanError::Internal(format!("the {name} placement failed on re-simulation: {}", r.detail))
                    }
                    TraceError::Output(e) => ScanError::output(e.file.clone(), e.problem, e.fix),
                    TraceError::Motion(e) => ScanError::Motion(e),
                })?;
            if summary.energy_j != energy_j {
                return Err(ScanError::Internal(format!(
                    "the {name} placement's trace gives {} J, the scan {energy_j} J",
                    summary.energy_j
                )));
            }
            Ok(TraceRecord {
                file,
                energy_j: summary.energy_j,
            })
        };
        let best_trace = record("best", &best.candidate, best.arm_config, best.energy_j)?;
        let worst_trace = record("worst", &worst.candidate, worst.arm_config, worst.energy_j)?;
        result.traces = Some(TracePair {
            best: best_trace,
            worst: worst_trace,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::is_scan_output;

    /// The records the workers make are `placement_fields` through `write_record`, row by row, a
    /// feasible row with quotes in its speed label and rejected rows with quotes and commas in
    /// their detail; nothing for rejected rows when they go to the counts.
    #[test]
    fn worker_records_are_the_placement_fields_written_as_csv() {
        use super::CsvRowEncoder;
        use crate::export::{placement_fields, write_record};
        use crate::run::{Candidate, RowEncoder, ScanRow};
        use crate::scenario::{Feasible, Rejection, Stage, Utilisation, Verdict};
        let candidate = |index: u64| Candidate {
            index,
            position: nalgebra::Vector3::new(0.1 * index as f64, -0.82, 0.54),
            yaw_rad: 0.5,
            speed_index: (index % 2) as usize,
        };
        let feasible = ScanRow {
            candidate: candidate(1),
            verdict: Verdict::Feasible(Feasible {
                config: ps_kinematics::Config::DEFAULT,
                energy_j: 513.4,
                energy_axis_j: vec![1.5, -2.25, 3.0],
                peak_power_w: 604.7,
                mean_power_w: 160.25,
                cycle_time_s: 3.2,
                standby_energy_j: 479.1,
                utilisation: Utilisation {
                    min_abs_q5_deg: Some(89.9),
                    joint_speed: 0.73,
                    torque: None,
                },
            }),
        };
        let rejected = |index: u64, detail: &str| ScanRow {
            candidate: candidate(index),
            verdict: Verdict::Rejected(Rejection {
                stage: Stage::Full,
                code: "collision",
                detail: detail.into(),
            }),
        };
        let rows = [
            rejected(0, "link 3 \"upper arm\" hits the table, 4.0 mm deep"),
            feasible,
            rejected(2, "plain"),
        ];
        let labels = vec!["v1000".to_string(), "say \"v500\"".to_string()];
        for rejected_counts in [false, true] {
            let encoder = CsvRowEncoder {
                speed_labels: labels.clone(),
                dof: 3,
                rejected_counts,
            };
            let (mut out, mut ends) = (Vec::new(), Vec::new());
            let mut given = [Some(&rows[0]), None, Some(&rows[1]), Some(&rows[2])].into_iter();
            encoder.encode(&mut given, &mut out, &mut ends);
            let record = |row: &ScanRow| {
                let mut bytes = Vec::new();
                write_record(
                    &mut bytes,
                    &placement_fields(row, &labels[row.candidate.speed_index], 3),
                )
                .unwrap();
                bytes
            };
            let expected: Vec<Vec<u8>> = [Some(&rows[0]), None, Some(&rows[1]), Some(&rows[2])]
                .iter()
                .map(|row| match row {
                    Some(row) if !(rejected_counts && matches!(row.verdict, Verdict::Rejected(_))) => record(row),
                    _ => Vec::new(),
                })
                .collect();
            let mut start = 0;
            let got: Vec<Vec<u8>> = ends
                .iter()
                .map(|&end| {
                    let bytes = out[start..end].to_vec();
                    start = end;
                    bytes
                })
                .collect();
            assert_eq!(got, expected, "rejected_counts {rejected_counts}");
            assert_eq!(start, out.len());
        }
    }

    /// Rows copied in ranked order are the same bytes whether the staging file is read whole or
    /// row by row, and a file shorter than its rows is an error either way.
    #[test]
    fn rows_copied_in_order_from_memory_or_row_by_row_alike() {
        use super::{copy_rows_in_order, Ranked};
        use std::io::Write;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rows");
        let lines = ["a,1\n", "bb,22\n", "ccc,333\n", "d,4\n"];
        std::fs::File::create(&path)
            .unwrap()
            .write_all(lines.concat().as_bytes())
            .unwrap();
        let mut offset = 0;
        let mut ranked: Vec<Ranked> = lines
            .iter()
            .enumerate()
            .map(|(k, l)| {
                let r = Ranked {
                    energy_j: [3.0, 1.0, 4.0, 2.0][k],
                    index: k as u64,
                    row_offset: offset,
                    row_len: l.len() as u32,
                    speed_index: 0,
                    position: [0.0; 3],
                    yaw_rad: 0.0,
                    config: ps_kinematics::Config::DEFAULT,
                };
                offset += l.len() as u64;
                r
            })
            .collect();
        ranked.sort_by(|a, b| a.energy_j.total_cmp(&b.energy_j));
        let go = |ranked: &[Ranked], limit: u64| {
            let mut out = Vec::new();
            let mut f = std::fs::File::open(&path).unwrap();
            copy_rows_in_order(&mut f, ranked, &mut out, limit, &|_| Ok(())).map(|()| out)
        };
        let expected = b"bb,22\nd,4\na,1\nccc,333\n".to_vec();
        assert_eq!(go(&ranked, u64::MAX).unwrap(), expected);
        assert_eq!(go(&ranked, 0).unwrap(), expected);
        ranked[0].row_offset = offset;
        assert!(go(&ranked, u64::MAX).is_err());
        assert!(go(&ranked, 0).is_err());
    }

    #[test]
    fn only_the_scans_own_files_count_as_its_outputs() {
        for name in [
            "placements.csv",
            "heatmap.csv",
            "summary.json",
            "robustness.csv",
            "report.html",
            ".report.html.77.Xy.tmp",
            "figure_map_v1000.svg",
            "figure_curves_as-programmed.svg",
            ".figure_map_v500.svg.12.ab.tmp",
            "best_trace.csv",
            "worst_trace_v1000.csv",
            "best_trace_vmax.csv",
            "best_trace_as-programmed.csv",
            ".placements.csv.4242.AbC123.tmp",
            ".best_trace_v500.csv.17.x.tmp",
            ".placements.rejected.977.tmp",
            ".write-test.12",
            ".placement-scan-staging.31",
        ] {
            assert!(is_scan_output(name), "{name}");
        }
        for name in [
            "notes.txt",
            ".mine.tmp",
            "best_trace_mynotes.csv",
            "best_trace_v.csv",
            ".placements.csv.x.tmp",
            ".write-test.",
            "summary.json.bak",
        ] {
            assert!(!is_scan_output(name), "{name}");
        }
    }
}
