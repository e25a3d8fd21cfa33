//! Faults while an artifact is written: an I/O error or a killed process at
//! every stage of `write_atomic` (create, write, half written, fsync, rename,
//! directory fsync), and a full disk (a small tmpfs). In every case the
//! previous artifact stays whole and loadable, and a later write succeeds.

use std::ffi::OsString;
use std::io;
use std::path::{Path, PathBuf};
use std::process::Command;

use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::encoding::fixture::example_artifact;
use ddrmpc_online::encoding::{encode, load, write_atomic, write_atomic_with, WriteStage};

/// Set in the child process of `killed_at_every_stage_*`: the stage at which
/// it aborts, and the artifact path it writes.
const CHILD_STAGE_ENV: &str = "DDRMPC_FAULT_CHILD_STAGE";
const CHILD_PATH_ENV: &str = "DDRMPC_FAULT_CHILD_PATH";

fn old_and_new() -> (Artifact, Artifact) {
    let old = example_artifact(6);
    let new = example_artifact(3);
    assert_ne!(encode(&old), encode(&new));
    (old, new)
}

fn names(dir: &Path) -> Vec<OsString> {
    let mut out: Vec<OsString> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    out.sort();
    out
}

fn stage_name(stage: WriteStage) -> String {
    format!("{stage:?}")
}

fn parse_stage(name: &str) -> WriteStage {
    *WriteStage::ALL
        .iter()
        .find(|s| stage_name(**s) == name)
        .unwrap_or_else(|| panic!("unknown stage {name}"))
}

/// Whether the rename (the commit point) has happened before `stage`.
fn committed_before(stage: WriteStage) -> bool {
    stage == WriteStage::SyncDir
}

#[test]
fn io_error_at_every_stage_keeps_the_previous_artifact() {
    let (old, new) = old_and_new();
    for stage in WriteStage::ALL {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("site.ddrmpc");
        write_atomic(&path, &encode(&old)).unwrap();
        let mut seen = Vec::new();
        let err = write_atomic_with(&path, &encode(&new), &mut |s| {
            seen.push(s);
            if s == stage {
                Err(io::Error::other(format!("injected at {s:?}")))
            } else {
                Ok(())
            }
        })
        .expect_err("the injected error is returned");
        assert!(err.to_string().contains("injected"), "{stage:?}: {err}");
        // Every stage up to the failing one was reached, in order.
        let expected: Vec<WriteStage> = WriteStage::ALL.iter().copied().take_while(|s| *s != stage).collect();
        assert_eq!(&seen[..seen.len() - 1], &expected[..], "{stage:?}");
        let want = if committed_before(stage) { &new } else { &old };
        assert_eq!(&load(&path).unwrap(), want, "{stage:?}");
        // No temporary file is left behind.
        assert_eq!(names(dir.path()), vec![OsString::from("site.ddrmpc")], "{stage:?}");
        // And the next write goes through.
        write_atomic(&path, &encode(&new)).unwrap();
        assert_eq!(load(&path).unwrap(), new);
    }
}

/// The child half of `killed_at_every_stage_keeps_the_previous_artifact`:
/// does nothing unless started by it.
#[test]
fn fault_child_aborts_mid_write() {
    let (Ok(stage), Ok(path)) = (std::env::var(CHILD_STAGE_ENV), std::env::var(CHILD_PATH_ENV)) else {
        return;
    };
    let stage = parse_stage(&stage);
    let (_, new) = old_and_new();
    let _ = write_atomic_with(Path::new(&path), &encode(&new), &mut |s| {
        if s == stage {
            // No unwinding, no destructors, no cleanup: as a SIGKILL or a
            // power cut leaves the file system.
            std::process::abort();
        }
        Ok(())
    });
    unreachable!("the child was to abort at {stage:?}");
}

#[test]
fn killed_at_every_stage_keeps_the_previous_artifact() {
    let (old, new) = old_and_new();
    let exe = std::env::current_exe().unwrap();
    for stage in WriteStage::ALL {
        let dir = tempfile::tempdir().unwrap();
        let path: PathBuf = dir.path().join("site.ddrmpc");
        write_atomic(&path, &encode(&old)).unwrap();
        let out = Command::new(&exe)
            .args([
                "--exact",
                "fault_child_aborts_mid_write",
                "--nocapture",
                "--test-threads",
                "1",
            ])
            .env(CHILD_STAGE_ENV, stage_name(stage))
            .env(CHILD_PATH_ENV, &path)
            .output()
            .unwrap();
        assert!(
            !out.status.success(),
            "{stage:?}: the child was to die, it exited {:?}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        let want = if committed_before(stage) { &new } else { &old };
        assert_eq!(&load(&path).unwrap(), want, "{stage:?}: the artifact after the kill");
        // A killed writer may leave its temporary file (nobody is left to
        // remove it); it is hidden, named for the dead process, never read.
        let left: Vec<OsString> = names(dir.path()).into_iter().filter(|n| n != "site.ddrmpc").collect();
        let tmp_exists = !matches!(stage, WriteStage::Create) && !committed_before(stage);
        assert_eq!(left.len(), usize::from(tmp_exists), "{stage:?}: {left:?}");
        for n in &left {
            let n = n.to_string_lossy();
            assert!(n.starts_with(".site.ddrmpc.tmp"), "{stage:?}: {n}");
        }
        // The next retrain replaces the artifact as usual.
        write_atomic(&path, &encode(&new)).unwrap();
        assert_eq!(load(&path).unwrap(), new, "{stage:?}: the write after the kill");
    }
}

/// A tmpfs of `kib` KiB mounted on a fresh directory, unmounted on drop.
struct SmallDisk {
    dir: tempfile::TempDir,
}

impl SmallDisk {
    fn mount(kib: u64) -> Result<SmallDisk, String> {
        let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={kib}k"), "tmpfs"])
            .arg(dir.path())
            .output()
            .map_err(|e| format!("cannot run mount: {e}"))?;
        if !out.status.success() {
            return Err(String::from_utf8_lossy(&out.stderr).trim().to_string());
        }
        Ok(SmallDisk { dir })
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.dir.path()).status();
    }
}

#[test]
fn full_disk_keeps_the_previous_artifact() {
    let disk = match SmallDisk::mount(256) {
        Ok(d) => d,
        Err(why) => {
            // Mounting needs root (CI and this project's machines run as
            // root): in CI a machine that cannot is a failure, not a pass.
            // Elsewhere the injected-error test covers the same code path.
            assert!(
                std::env::var_os("CI").is_none(),
                "cannot mount a tmpfs ({why}): CI must run this test as root"
            );
            eprintln!("full_disk_keeps_the_previous_artifact: cannot mount a tmpfs ({why}); NOT RUN (outside CI)");
            return;
        }
    };
    let path = disk.dir.path().join("site.ddrmpc");
    let old = example_artifact(6);
    let old_bytes = encode(&old);
    assert!(old_bytes.len() < 64 * 1024, "{} bytes", old_bytes.len());
    write_atomic(&path, &old_bytes).unwrap();
    // 400 KiB cannot fit in what is left of 256 KiB.
    let big = vec![0x5a_u8; 400 * 1024];
    let err = write_atomic(&path, &big).expect_err("a full disk is an error");
    assert_eq!(err.raw_os_error(), Some(28), "ENOSPC expected, got {err}");
    assert_eq!(load(&path).unwrap(), old, "the previous artifact after ENOSPC");
    assert_eq!(names(disk.dir.path()), vec![OsString::from("site.ddrmpc")]);
    // The space of the failed write was given back: a normal write fits.
    let new = example_artifact(3);
    write_atomic(&path, &encode(&new)).unwrap();
    assert_eq!(load(&path).unwrap(), new);
}
