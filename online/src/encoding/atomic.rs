//! Writing a file so that a reader sees either the old one or the whole
//! new one, with the fault-injection points the fault tests use.

use std::fs::File;
use std::io::{self, Write};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;

/// Write `bytes` to `path` so that a reader sees either the old file or the
/// whole new one: a temporary file in the same directory, written, fsynced,
/// renamed over `path`, then the directory fsynced so the rename is durable.
///
/// On any error the temporary file is removed and `path` is untouched (the
/// previous file, if any, stays whole and loadable). A process killed before
/// the rename leaves at most a `.NAME.tmpPID` file beside `path`, which no
/// reader opens and the next write of another process does not reuse.
///
/// With [`ABORT_AT_ENV`] set to `N:STAGE`, the N-th call of this process
/// aborts it before that stage.
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> io::Result<()> {
    static WRITES: AtomicUsize = AtomicUsize::new(0);
    let n = WRITES.fetch_add(1, Ordering::SeqCst) + 1;
    let abort_at = abort_point();
    write_atomic_with(path.as_ref(), bytes, &mut |stage| {
        if abort_at == Some((n, stage)) {
            // No unwinding, no cleanup: what a SIGKILL or a power cut leaves.
            std::process::abort();
        }
        Ok(())
    })
}

/// `DDRMPC_ABORT_AT=N:STAGE` (STAGE a [`WriteStage::name`]): the N-th
/// [`write_atomic`] of the process (1-based) aborts it before STAGE. The kill
/// tests (`tests/artifact_faults.rs`, `tests/retrain.rs`) stop a real
/// `ddrmpc-train` this way at every stage of every write it makes, instead
/// of at times guessed from a measured run. A value that does not parse is
/// ignored (those tests check that the process did abort).
pub const ABORT_AT_ENV: &str = "DDRMPC_ABORT_AT";

fn abort_point() -> Option<(usize, WriteStage)> {
    static POINT: OnceLock<Option<(usize, WriteStage)>> = OnceLock::new();
    *POINT.get_or_init(|| {
        let value = std::env::var(ABORT_AT_ENV).ok()?;
        let (n, stage) = value.split_once(':')?;
        let stage = WriteStage::ALL.into_iter().find(|s| s.name() == stage)?;
        Some((n.parse().ok()?, stage))
    })
}

/// The points of [`write_atomic`] where a write can fail or a process can
/// die; a fault-injection hook sees each one before it happens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriteStage {
    /// The temporary file is about to be created.
    Create,
    /// The temporary file exists, empty; the bytes are about to be written.
    Write,
    /// Half of the bytes are written; the rest are about to be.
    HalfWritten,
    /// All bytes are written; about to fsync the temporary file.
    Sync,
    /// The temporary file is durable; about to rename it over the target.
    Rename,
    /// Renamed; about to fsync the directory.
    SyncDir,
}

impl WriteStage {
    /// The stage's name in [`ABORT_AT_ENV`].
    pub fn name(self) -> &'static str {
        match self {
            WriteStage::Create => "create",
            WriteStage::Write => "write",
            WriteStage::HalfWritten => "half-written",
            WriteStage::Sync => "sync",
            WriteStage::Rename => "rename",
            WriteStage::SyncDir => "sync-dir",
        }
    }

    /// Every stage, in the order they happen.
    pub const ALL: [WriteStage; 6] = [
        WriteStage::Create,
        WriteStage::Write,
        WriteStage::HalfWritten,
        WriteStage::Sync,
        WriteStage::Rename,
        WriteStage::SyncDir,
    ];
}

/// [`write_atomic`] with `hook` called before each [`WriteStage`]; an error
/// from the hook is treated exactly as an I/O error at that point (used by
/// the fault tests to interrupt a write between write, fsync and rename).
pub fn write_atomic_with(
    path: &Path,
    bytes: &[u8],
    hook: &mut dyn FnMut(WriteStage) -> io::Result<()>,
) -> io::Result<()> {
    let name = path.file_name().ok_or_else(|| {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{} has no file name", path.display()),
        )
    })?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".tmp{}", std::process::id()));
    let tmp = dir.join(tmp_name);
    let mut created = false;
    let result = (|| {
        hook(WriteStage::Create)?;
        let create = || std::fs::OpenOptions::new().write(true).create_new(true).open(&tmp);
        let mut f = match create() {
            // Left by a killed process that had this process's id: process
            // ids are unique among living processes, so it is stale.
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {
                std::fs::remove_file(&tmp)?;
                create()?
            }
            other => other?,
        };
        created = true;
        hook(WriteStage::Write)?;
        let (first, second) = bytes.split_at(bytes.len() / 2);
        f.write_all(first)?;
        hook(WriteStage::HalfWritten)?;
        f.write_all(second)?;
        hook(WriteStage::Sync)?;
        f.sync_all()?;
        drop(f);
        hook(WriteStage::Rename)?;
        std::fs::rename(&tmp, path)?;
        created = false;
        hook(WriteStage::SyncDir)?;
        sync_dir(&dir)
    })();
    if result.is_err() && created {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(unix)]
fn sync_dir(dir: &Path) -> io::Result<()> {
    File::open(dir)?.sync_all()
}

#[cfg(not(unix))]
fn sync_dir(_dir: &Path) -> io::Result<()> {
    Ok(())
}
