//! Writing output files so that an interrupted run never leaves a half-written file, and never
//! replaces anything but a regular file.
//!
//! A file is written to a temporary beside it (created exclusively by `tempfile`, named
//! `.<name>.<pid>.<random>.tmp`) and renamed into place only when complete. Temporaries being
//! written are registered, so a signal handler can remove them ([`remove_in_flight_temporaries`]);
//! temporaries left by a run that was killed outright (kill -9) are removed by the next write of
//! the same file.

use crate::error::InputError;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Temporary files and staging folders being written now (removed by a signal handler before
/// the process exits).
static IN_FLIGHT: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Removes every temporary file and staging folder this process is writing (for a SIGINT/SIGTERM
/// handler that is about to exit).
pub fn remove_in_flight_temporaries() {
    if let Ok(list) = IN_FLIGHT.lock() {
        for p in list.iter() {
            if std::fs::remove_file(p).is_err() {
                remove_dir_while_written(p);
            }
        }
    }
}

/// Attempts of [`remove_dir_while_written`], and the pause between two.
const REMOVE_DIR_ATTEMPTS: usize = 50;
const REMOVE_DIR_PAUSE: std::time::Duration = std::time::Duration::from_millis(2);

/// Removes the folder `dir` that other threads of this process may still be writing into (the
/// scan writes placements.csv on one thread and the other tables on another): a file renamed
/// into it while `remove_dir_all` runs makes that fail with the folder left. Nothing creates the
/// folder itself again, so a few attempts remove it.
fn remove_dir_while_written(dir: &Path) {
    for _ in 0..REMOVE_DIR_ATTEMPTS {
        if std::fs::remove_dir_all(dir).is_ok() || std::fs::symlink_metadata(dir).is_err() {
            return;
        }
        std::thread::sleep(REMOVE_DIR_PAUSE);
    }
}

/// Registers (`add`) or forgets a temporary file or staging folder of this process, for
/// [`remove_in_flight_temporaries`].
pub fn track_in_flight(p: &Path, add: bool) {
    if let Ok(mut list) = IN_FLIGHT.lock() {
        if add {
            list.push(p.to_path_buf());
        } else {
            list.retain(|q| q != p);
        }
    }
}

/// Whether process `pid` exists (signal 0 delivers nothing; EPERM means it exists).
pub fn pid_is_alive(pid: u32) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return false;
    };
    // SAFETY: kill with signal 0 only checks for the process.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// Refuses to replace anything at `path` that is not a regular file: a symlink, a folder, a device
/// node (`/dev/null`), a FIFO or a socket.
pub fn check_output_target(path: &Path) -> Result<(), InputError> {
    match std::fs::symlink_metadata(path) {
        Err(_) => Ok(()),
        Ok(m) if m.is_file() => Ok(()),
        Ok(m) => {
            let kind = if m.file_type().is_symlink() {
                "a symbolic link"
            } else if m.is_dir() {
                "a folder"
            } else {
                "a special file (device, FIFO or socket)"
            };
            Err(InputError::new(
                path,
                "",
                format!("is {kind}; an output replaces only regular files"),
                "give the path of a new or regular file",
            ))
        }
    }
}

/// Refuses an output that is one of the command's own input files (the same file, by device and
/// inode, whatever the path says): writing it would destroy the input.
pub fn check_not_an_input(output: &Path, inputs: &[&Path]) -> Result<(), InputError> {
    use std::os::unix::fs::MetadataExt;
    let Ok(out) = std::fs::metadata(output) else {
        return Ok(());
    };
    for input in inputs {
        if let Ok(m) = std::fs::metadata(input) {
            if m.dev() == out.dev() && m.ino() == out.ino() {
                return Err(InputError::new(
                    output,
                    "",
                    format!(
                        "is the input file {}; writing the output there would destroy it",
                        input.display()
                    ),
                    "give the output another file name",
                ));
            }
        }
    }
    Ok(())
}

/// Write buffer of [`write_atomically`]: a scan's tables are written a row at a time, and with
/// the default 8 KiB the kernel gets a system call, and partly written pages, every few rows.
const ATOMIC_WRITE_BUFFER_BYTES: usize = 1 << 20;

/// Writes `path` through a temporary file in the same folder, renamed into place only when
/// `write` succeeded: readers see the old file or the whole new one, never a part. Refuses a
/// target that is not a regular file ([`check_output_target`]).
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<(), InputError> {
    check_output_target(path)?;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let fail = |e: std::io::Error, what: &str| {
        InputError::new(
            path,
            "",
            format!("cannot {what}: {e}"),
            "check that the folder exists and is writable, and that the disk has space",
        )
    };
    remove_stale_temporaries(dir, &name);
    let prefix = format!(".{name}.{}.", std::process::id());
    let tmp = tempfile::Builder::new()
        .prefix(&prefix)
        .suffix(".tmp")
        .permissions(output_permissions())
        .tempfile_in(dir)
        .map_err(|e| fail(e, "create the output file"))?;
    track_in_flight(tmp.path(), true);
    let tmp_path = tmp.path().to_path_buf();
    let result = (|| {
        let file = tmp
            .as_file()
            .try_clone()
            .map_err(|e| fail(e, "write the output file"))?;
        let mut w = BufWriter::with_capacity(ATOMIC_WRITE_BUFFER_BYTES, file);
        write(&mut w).map_err(|e| fail(e, "write the output file"))?;
        w.flush().map_err(|e| fail(e, "write the output file"))?;
        drop(w);
        tmp.as_file().sync_all().map_err(|e| fail(e, "write the output file"))?;
        // The target may have become something else while we wrote.
        check_output_target(path)?;
        tmp.persist(path)
            .map_err(|e| fail(e.error, "move the output file into place"))?;
        Ok(())
    })();
    track_in_flight(&tmp_path, false);
    result
}

/// The mode of a new output file: what `File::create` gives (0o666 less the umask), not the
/// private 0o600 of a temporary file.
fn output_permissions() -> std::fs::Permissions {
    use std::os::unix::fs::PermissionsExt;
    std::fs::Permissions::from_mode(0o666)
}

/// Removes `.<name>.<pid>.*.tmp` temporaries in `dir` of processes that no longer run.
fn remove_stale_temporaries(dir: &Path, name: &str) {
    let prefix = format!(".{name}.");
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.filter_map(|e| e.ok()) {
        let n = e.file_name().to_string_lossy().into_owned();
        let Some(rest) = n.strip_prefix(&prefix).filter(|_| n.ends_with(".tmp")) else {
            continue;
        };
        let pid = rest.split('.').next().and_then(|p| p.parse::<u32>().ok());
        if let Some(pid) = pid {
            if pid != std::process::id() && !pid_is_alive(pid) && e.file_type().is_ok_and(|t| t.is_file()) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}
