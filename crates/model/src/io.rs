//! Writing output files so that an interrupted run never leaves a half-written file.

use crate::error::InputError;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Writes `path` through a temporary file in the same folder, renamed into place only when
/// `write` succeeded: readers see the old file or the whole new one, never a part.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<(), InputError> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp: PathBuf = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let fail = |e: std::io::Error, what: &str| {
        let _ = std::fs::remove_file(&tmp);
        InputError::new(
            path,
            "",
            format!("cannot {what}: {e}"),
            "check that the folder exists and is writable",
        )
    };
    let file = File::create(&tmp).map_err(|e| fail(e, "create the output file"))?;
    let mut w = BufWriter::new(file);
    write(&mut w).map_err(|e| fail(e, "write the output file"))?;
    w.flush().map_err(|e| fail(e, "write the output file"))?;
    w.get_ref().sync_all().map_err(|e| fail(e, "write the output file"))?;
    drop(w);
    std::fs::rename(&tmp, path).map_err(|e| fail(e, "move the output file into place"))
}

/// Creates an output folder (and parents), with an error that names it.
pub fn ensure_dir(dir: &Path) -> Result<(), InputError> {
    std::fs::create_dir_all(dir).map_err(|e| {
        InputError::new(
            dir,
            "",
            format!("cannot create the output folder: {e}"),
            "choose a writable --out folder",
        )
    })?;
    // Probe writability now, before any long computation.
    let probe = dir.join(format!(".write-test.{}", std::process::id()));
    File::create(&probe).map_err(|e| {
        InputError::new(
            dir,
            "",
            format!("the output folder is not writable: {e}"),
            "choose a writable --out folder",
        )
    })?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}
