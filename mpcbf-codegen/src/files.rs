//! Files written by the compiler: generated modules and crates, and
//! certificates. Every write is atomic and happens only when the bytes
//! change, so unchanged specs do not trigger rebuilds and a failure never
//! leaves a partial file (prost-build's `write_file_if_changed`).

use std::path::Path;

/// Writes `text` to `path` only if it differs, through a temporary file
/// beside it renamed into place. Returns whether the file changed.
pub fn write_if_changed(path: &Path, text: &str) -> std::io::Result<bool> {
    if std::fs::read_to_string(path).is_ok_and(|old| old == text) {
        return Ok(false);
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)?;
    Ok(true)
}
