//! Hot reload of the served artifact (ARCHITECTURE §7): the controller picks
//! up a new artifact without a restart and without losing a request.
//!
//! Before each request line is answered, [`Reloader::check`] compares the
//! artifact path's metadata (length, modification time and, on unix, device
//! and inode) with the file that is serving, one `stat` per request. The
//! serving file is held open, so its inode cannot be reused while it serves:
//! a file renamed over the path (how `ddrmpc-train` writes,
//! `encoding::write_atomic`) always has another inode, and an in-place
//! rewrite changes the length or the modification time. A SIGHUP (the
//! binary registers it; [`Reloader::hup_flag`]) forces the check on the next
//! request whatever the metadata says.
//!
//! A changed file is loaded and validated completely (`encoding::read_identified`:
//! header, checksum, bincode, every consistency check), then
//! [`Server::replacement`] builds the new server and its controllers and
//! checks that it can take over (same horizon, states and time step); only
//! then is it swapped in. The estimator restarts (as at start-up) and the
//! latest accepted time carries over. A file that is missing, unreadable,
//! truncated, damaged or incompatible is refused: the old artifact keeps
//! answering, and the refusal is said once per distinct file version (its
//! metadata), naming the file and the reason; a SIGHUP says it again. A new
//! file with the very bytes that are serving is adopted without a swap.

use std::fs::{File, Metadata};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::SystemTime;

use crate::encoding::{read_identified, ArtifactError, Loaded};
use crate::protocol::Server;

/// What tells two versions of the artifact file apart without reading it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileStamp {
    pub len: u64,
    pub modified: Option<SystemTime>,
    /// (device, inode) on unix; (0, 0) elsewhere.
    pub file_id: (u64, u64),
}

impl FileStamp {
    pub fn of(meta: &Metadata) -> FileStamp {
        #[cfg(unix)]
        let file_id = {
            use std::os::unix::fs::MetadataExt;
            (meta.dev(), meta.ino())
        };
        #[cfg(not(unix))]
        let file_id = (0, 0);
        FileStamp {
            len: meta.len(),
            modified: meta.modified().ok(),
            file_id,
        }
    }

    /// The stamp of the file now at `path`; `None` when it cannot be
    /// `stat`ed (missing, no permission).
    pub fn at(path: &Path) -> Option<FileStamp> {
        std::fs::metadata(path).ok().map(|m| FileStamp::of(&m))
    }
}

/// Open and load the artifact at `path`: the stamp of the file actually read
/// (taken from the open file, so a rename racing the read cannot mix two
/// versions) and the open file, held by whoever serves it.
fn open_and_load(path: &Path) -> (Option<FileStamp>, Result<(Loaded, File), ArtifactError>) {
    let mut file = match File::open(path) {
        Ok(f) => f,
        Err(source) => {
            let err = ArtifactError::Io {
                path: path.display().to_string(),
                source,
            };
            return (FileStamp::at(path), Err(err));
        }
    };
    let stamp = file.metadata().ok().map(|m| FileStamp::of(&m));
    let loaded = read_identified(&mut file, path);
    (stamp, loaded.map(|l| (l, file)))
}

/// Watches the served artifact's path and swaps a new artifact into a
/// [`Server`] between requests.
pub struct Reloader {
    path: PathBuf,
    /// Whether file changes are looked for (`false`: `--no-reload`).
    watch: bool,
    /// The serving file, held open (never read) so its inode is not reused.
    #[allow(dead_code)]
    serving_file: File,
    serving: Option<FileStamp>,
    /// The latest version refused (`Some(None)`: the path could not be
    /// `stat`ed), so a refusal is said once per version.
    refused: Option<Option<FileStamp>>,
    hup: Arc<AtomicBool>,
}

impl Reloader {
    /// Load the artifact at `path` for start-up; the reloader then watches
    /// that path (with `watch`; without it only SIGHUP is noticed, and
    /// answered with a note that reloading is off).
    pub fn start(path: &Path, watch: bool) -> Result<(Loaded, Reloader), ArtifactError> {
        let (stamp, loaded) = open_and_load(path);
        let (loaded, file) = loaded?;
        let reloader = Reloader {
            path: path.to_path_buf(),
            watch,
            serving_file: file,
            serving: stamp,
            refused: None,
            hup: Arc::new(AtomicBool::new(false)),
        };
        Ok((loaded, reloader))
    }

    /// Set to force a reload check on the next request (the SIGHUP handler's
    /// flag, `signal_hook::flag::register`).
    pub fn hup_flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.hup)
    }

    /// Before a request: if the artifact file changed (or a SIGHUP came),
    /// load the new one and swap it into `server`, or refuse it. Returns what
    /// to log on stderr, `None` when there is nothing to say.
    pub fn check(&mut self, server: &mut Server) -> Option<String> {
        let hup = self.hup.swap(false, Ordering::SeqCst);
        let why = if hup { "SIGHUP: " } else { "" };
        if !self.watch {
            return hup.then(|| {
                format!(
                    "SIGHUP: reloading is off (--no-reload); {} still serving {}",
                    self.path.display(),
                    server.artifact_id()
                )
            });
        }
        if !hup {
            let now = FileStamp::at(&self.path);
            if now.is_some() && now == self.serving {
                return None;
            }
            if self.refused == Some(now) {
                return None;
            }
        }
        let path = self.path.display();
        let (stamp, result) = open_and_load(&self.path);
        let (loaded, file) = match result {
            Ok(l) => l,
            Err(e) => {
                self.refused = Some(stamp);
                return Some(format!(
                    "{why}refusing the new version of {path}: {e} (refusal code {}); still serving {}",
                    e.exit_code(),
                    server.artifact_id()
                ));
            }
        };
        if loaded.file_sha256 == *server.file_sha256() {
            self.serving = stamp;
            self.serving_file = file;
            self.refused = None;
            return Some(format!(
                "{why}{path} holds the same bytes as the serving {}; nothing to reload",
                server.artifact_id()
            ));
        }
        let new_id = crate::protocol::ArtifactId::new(&loaded.file_sha256, &loaded.artifact);
        match server.replacement(loaded) {
            Ok(next) => {
                let old_id = server.artifact_id().clone();
                *server = next;
                self.serving = stamp;
                self.serving_file = file;
                self.refused = None;
                let a = server.artifact();
                Some(format!(
                    "{why}reloaded {path}: now serving {new_id} (site {}, H = {}) in place of {old_id}",
                    a.site.name, a.horizon
                ))
            }
            Err(reason) => {
                self.refused = Some(stamp);
                Some(format!(
                    "{why}refusing the new version of {path} ({new_id}): {reason}; still serving {}",
                    server.artifact_id()
                ))
            }
        }
    }
}
