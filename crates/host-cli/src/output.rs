//! Output files that appear whole or not at all: written under a temporary name in the same
//! directory, then renamed.

use std::io;
use std::path::{Path, PathBuf};

/// The temporary name for `path`: `dir/.NAME.partial.EXT` (the extension is kept last, so
/// writers that pick a format from it, such as the PNG encoder, still do).
pub fn temp_path(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!(".{stem}.partial.{}", ext.to_string_lossy()),
        None => format!(".{stem}.partial"),
    };
    path.with_file_name(name)
}

/// Runs `write` on a temporary path beside `path`, then renames it to `path` (a failed
/// rename becomes `rename_error`'s error). On any error the temporary file is removed and
/// `path` is untouched.
pub fn write_atomic<E>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
    rename_error: impl FnOnce(io::Error) -> E,
) -> Result<(), E> {
    let tmp = temp_path(path);
    let result = write(&tmp).and_then(|()| std::fs::rename(&tmp, path).map_err(rename_error));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes `bytes` to `path` atomically.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_atomic(path, |tmp| std::fs::write(tmp, bytes), |e| e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temp_path_keeps_the_extension() {
        assert_eq!(
            temp_path(Path::new("out/fig.png")),
            PathBuf::from("out/.fig.partial.png")
        );
        assert_eq!(temp_path(Path::new("t")), PathBuf::from(".t.partial"));
    }

    #[test]
    fn failure_leaves_nothing() {
        let dir = std::env::temp_dir().join(format!("zeroslack-out-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("x.json");
        let r: io::Result<()> = write_atomic(
            &p,
            |tmp| {
                std::fs::write(tmp, b"half")?;
                Err(io::Error::other("boom"))
            },
            |e| e,
        );
        assert!(r.is_err());
        assert!(std::fs::read_dir(&dir).unwrap().next().is_none());
        write_bytes_atomic(&p, b"{}").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"{}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
