//! Atomic file writes: a temporary file in the same folder, flushed to disk, then renamed over
//! the target, so a reader sees either the old file or the whole new one, never half of one.
//!
//! Temporary files are named `.<file name>.kamae-tmp-<pid>-<n>` so that they are recognisable;
//! [`remove_stale_temp_files`] deletes those an interrupted run left behind.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// The marker in every temporary file name.
pub const TEMP_MARKER: &str = ".kamae-tmp-";

fn temp_path_for(path: &Path) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let temp = format!(".{name}{TEMP_MARKER}{}-{n}", std::process::id());
    path.with_file_name(temp)
}

/// Writes `bytes` to `path` atomically. On any error the target is untouched and the temporary
/// file is removed.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomically_with(path, |file| file.write_all(bytes))
}

/// Like [`write_atomically`], with the content produced by `write` into the temporary file.
pub fn write_atomically_with(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let temp = temp_path_for(path);
    let result = (|| {
        let mut file = std::fs::File::create(&temp)?;
        write(&mut file)?;
        file.flush()?;
        file.sync_all()?;
        drop(file);
        std::fs::rename(&temp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    result
}

/// Deletes temporary files that an interrupted atomic write of `path` left behind in its folder;
/// returns how many were removed. Files of processes that are still running are left alone on
/// Linux; elsewhere every stale-looking file is removed.
pub fn remove_stale_temp_files(path: &Path) -> std::io::Result<usize> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return Ok(0);
    };
    let prefix = format!(".{name}{TEMP_MARKER}");
    let mut removed = 0;
    for entry in std::fs::read_dir(&dir)? {
        let entry = entry?;
        let file_name = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = file_name.strip_prefix(&prefix) else {
            continue;
        };
        let pid = rest.split('-').next().and_then(|p| p.parse::<u32>().ok());
        let alive = pid.is_some_and(|pid| {
            pid == std::process::id() || Path::new(&format!("/proc/{pid}")).exists()
        });
        if !alive && std::fs::remove_file(entry.path()).is_ok() {
            removed += 1;
        }
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_replace_the_target_and_leave_no_temp_files() {
        let dir = std::env::temp_dir().join(format!("kamae-fsutil-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("out.bin");
        write_atomically(&target, b"one").unwrap();
        write_atomically(&target, b"two").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"two");
        // A failing writer leaves the old content and no temporary file.
        let err = write_atomically_with(&target, |_| Err(std::io::Error::other("boom")));
        assert!(err.is_err());
        assert_eq!(std::fs::read(&target).unwrap(), b"two");
        let leftovers: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(TEMP_MARKER))
            .collect();
        assert!(leftovers.is_empty());
        // A stale temp file of a dead process is cleaned up.
        let stale = dir.join(format!(".out.bin{TEMP_MARKER}4000000000-0"));
        std::fs::write(&stale, b"partial").unwrap();
        assert_eq!(remove_stale_temp_files(&target).unwrap(), 1);
        assert!(!stale.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
