//! `zeroslack recover X.mcap.partial`: a killed run's log (no summary, maybe a chunk cut off
//! at the end) rewritten as a complete, indexed MCAP file of every message up to the last
//! flush, with the same channels, schemas, sequence numbers and times, and the metadata
//! records. Readers that need the summary (the Python `mcap` package's `make_reader`, seeking
//! readers, Foxglove's index) then read it.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use crate::error::CliError;
use crate::log::read::{ReadError, bounded_bytes, messages};

/// What a recovery wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recovered {
    /// The complete file.
    pub path: PathBuf,
    /// Messages kept.
    pub messages: u64,
    /// Metadata records kept.
    pub metadata: u64,
    /// Whether the input ended inside a record (a chunk cut off by the kill).
    pub cut_off: bool,
    /// Size of the complete file (bytes).
    pub bytes: u64,
}

/// Rewrites the log at `partial` as a complete file at `out` (written whole or not at all).
pub fn recover(partial: &Path, out: &Path) -> Result<Recovered, ReadError> {
    let bytes = bounded_bytes(partial)?;
    let mcap_err = |source| ReadError::Mcap {
        path: partial.to_path_buf(),
        source,
    };
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .library(concat!("zeroslack recover ", env!("CARGO_PKG_VERSION")))
        .create(Cursor::new(Vec::new()))
        .map_err(mcap_err)?;
    let mut cut_off = false;
    let mut count = 0u64;
    let complete = bytes.ends_with(mcap::MAGIC);
    for m in messages(&bytes, complete) {
        match m {
            Ok(m) => {
                writer.write(&m).map_err(mcap_err)?;
                count += 1;
            }
            Err(_) => {
                cut_off = true;
                break;
            }
        }
    }
    // Metadata records (the calibration, the command line) sit between chunks; the linear
    // reader bounds every record by the file's length.
    let mut metadata = 0u64;
    for record in mcap::read::LinearReader::new_with_options(&bytes, options).map_err(mcap_err)? {
        match record {
            Ok(mcap::records::Record::Metadata(m)) => {
                writer.write_metadata(&m).map_err(mcap_err)?;
                metadata += 1;
            }
            Ok(_) => {}
            Err(_) => break,
        }
    }
    writer.finish().map_err(mcap_err)?;
    let data = writer.into_inner().into_inner();
    crate::output::write_bytes_atomic(out, &data).map_err(|source| ReadError::Open {
        path: out.to_path_buf(),
        source,
    })?;
    Ok(Recovered {
        path: out.to_path_buf(),
        messages: count,
        metadata,
        cut_off,
        bytes: data.len() as u64,
    })
}

/// `zeroslack recover`: what to print, or the error (exit code 2: the input is not a log).
pub fn run(partial: &Path, out: &Path) -> Result<String, CliError> {
    if out == partial {
        return Err(CliError::input(format!(
            "--out {}: the same file as the input",
            out.display()
        )));
    }
    crate::cli::check_output("--out", out)?;
    let r = recover(partial, out).map_err(|e| CliError::input(e.to_string()))?;
    Ok(format!(
        "{}: {} messages and {} metadata records recovered{} to {} ({} bytes, indexed)\n",
        partial.display(),
        r.messages,
        r.metadata,
        if r.cut_off {
            " (the last chunk was cut off by the kill and is lost)"
        } else {
            ""
        },
        r.path.display(),
        r.bytes
    ))
}
