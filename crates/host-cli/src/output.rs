//! Output files that appear whole or not at all: written under a temporary name in the same
//! directory, then renamed. `-` means standard output; a FIFO or device is written in place
//! and a symlink is followed, never replaced by a regular file.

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

/// Where an output path leads.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Destination {
    /// `-`: standard output.
    Stdout,
    /// A FIFO, a device or a socket (or a symlink to one): opened and written in place.
    Through(PathBuf),
    /// A regular file or a new name (a symlink resolved to its target): written under a
    /// temporary name beside it and renamed, so the symlink stays a symlink.
    Atomic(PathBuf),
}

/// Whether `path` is `-`, standard output.
pub fn is_stdout(path: &Path) -> bool {
    path.as_os_str() == "-"
}

fn destination(path: &Path) -> io::Result<Destination> {
    if is_stdout(path) {
        return Ok(Destination::Stdout);
    }
    let link = std::fs::symlink_metadata(path).ok();
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => Err(io::Error::new(
            io::ErrorKind::IsADirectory,
            "is a directory",
        )),
        Ok(m) if !m.is_file() => Ok(Destination::Through(path.to_owned())),
        Ok(_) if link.as_ref().is_some_and(|l| l.file_type().is_symlink()) => {
            Ok(Destination::Atomic(std::fs::canonicalize(path)?))
        }
        Ok(_) => Ok(Destination::Atomic(path.to_owned())),
        Err(_) if link.is_some() => Err(io::Error::new(
            io::ErrorKind::NotFound,
            "is a symbolic link to nothing (refused rather than replaced)",
        )),
        Err(_) => Ok(Destination::Atomic(path.to_owned())),
    }
}

/// Writes `bytes` to standard output; a closed pipe (`| head`) is not an error.
pub fn write_stdout(bytes: &[u8]) -> io::Result<()> {
    use std::io::Write;
    let mut out = io::stdout().lock();
    match out.write_all(bytes).and_then(|()| out.flush()) {
        Err(e) if e.kind() == io::ErrorKind::BrokenPipe => Ok(()),
        r => r,
    }
}

/// Runs `write` on a temporary path, then puts the file where `path` says: `-` copies it to
/// standard output; a FIFO or device (or a symlink to one) is opened and written in place; a
/// symlink to a regular file has its target replaced (the link stays); otherwise the
/// temporary file beside `path` is renamed to it. A failure to put it in place becomes
/// `rename_error`'s error. On any error the temporary file is removed and `path` is untouched.
pub fn write_atomic<E>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
    rename_error: impl Fn(io::Error) -> E,
) -> Result<(), E> {
    let ext = path.extension().map(|e| e.to_string_lossy().into_owned());
    write_atomic_as(path, ext.as_deref().unwrap_or(""), write, rename_error)
}

/// [`write_atomic`], with the temporary file's extension `ext` (for writers that pick their
/// format from it) wherever the file is first written in a scratch folder (standard output,
/// FIFOs and devices, whose names need not end in it).
pub fn write_atomic_as<E>(
    path: &Path,
    ext: &str,
    write: impl FnOnce(&Path) -> Result<(), E>,
    rename_error: impl Fn(io::Error) -> E,
) -> Result<(), E> {
    let dest = destination(path).map_err(&rename_error)?;
    let (tmp, target) = match &dest {
        Destination::Atomic(p) => (temp_path(p), p.clone()),
        Destination::Stdout | Destination::Through(_) => {
            let scratch =
                std::env::temp_dir().join(format!("zeroslack-{}-output.{ext}", std::process::id()));
            (temp_path(&scratch), scratch)
        }
    };
    let result = write(&tmp).and_then(|()| {
        match &dest {
            Destination::Atomic(_) => std::fs::rename(&tmp, &target),
            Destination::Stdout => std::fs::read(&tmp).and_then(|b| write_stdout(&b)),
            Destination::Through(p) => std::fs::read(&tmp).and_then(|b| {
                use std::io::Write;
                std::fs::OpenOptions::new()
                    .write(true)
                    .open(p)?
                    .write_all(&b)
            }),
        }
        .map_err(&rename_error)
    });
    if result.is_err() || !matches!(dest, Destination::Atomic(_)) {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes `bytes` to `path` as [`write_atomic`] does (`-` is standard output).
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    match destination(path)? {
        Destination::Stdout => write_stdout(bytes),
        Destination::Through(p) => {
            use std::io::Write;
            std::fs::OpenOptions::new()
                .write(true)
                .open(p)?
                .write_all(bytes)
        }
        Destination::Atomic(_) => write_atomic(path, |tmp| std::fs::write(tmp, bytes), |e| e),
    }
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

    #[test]
    fn symlinks_and_fifos_are_written_through_never_replaced() {
        use std::os::unix::fs::FileTypeExt;
        let dir = std::env::temp_dir().join(format!("zeroslack-out-links-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        // A symlink to a regular file: the target gets the bytes, the link stays a link.
        let target = dir.join("target.json");
        std::fs::write(&target, b"old").unwrap();
        let link = dir.join("link.json");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        write_bytes_atomic(&link, b"new").unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(std::fs::read(&target).unwrap(), b"new");
        // The same through the write-a-temporary-file path (as the PNG plot takes).
        write_atomic(&link, |tmp| std::fs::write(tmp, b"png"), |e| e).unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(std::fs::read(&target).unwrap(), b"png");
        // A dangling symlink is refused, and stays.
        let dangling = dir.join("dangling.json");
        std::os::unix::fs::symlink(dir.join("nothing"), &dangling).unwrap();
        let e = write_bytes_atomic(&dangling, b"x").unwrap_err();
        assert!(e.to_string().contains("symbolic link"), "{e}");
        assert!(
            std::fs::symlink_metadata(&dangling)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        // A FIFO: a reader gets the bytes, the FIFO stays a FIFO.
        let fifo = dir.join("fifo");
        nix::unistd::mkfifo(&fifo, nix::sys::stat::Mode::S_IRWXU).unwrap();
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || std::fs::read(fifo).unwrap())
        };
        write_atomic(&fifo, |tmp| std::fs::write(tmp, b"through"), |e| e).unwrap();
        assert_eq!(reader.join().unwrap(), b"through");
        assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
        // Nothing else was left in the folder.
        let mut names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        assert_eq!(names, ["dangling.json", "fifo", "link.json", "target.json"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
