//! Writing an artifact: the one sequence every writer uses (validate, encode,
//! write atomically), so that no command can write a file the loader would
//! refuse, and a failed write leaves the previous file whole.

use std::path::{Path, PathBuf};

use crate::artifact::Artifact;

use super::{encode, validate::check, write_atomic, ArtifactError};

/// Why an artifact was not written.
#[derive(Debug, thiserror::Error)]
pub enum SaveError {
    /// The artifact fails the loader's own checks; nothing was written.
    #[error("the artifact for {path} does not validate")]
    Invalid {
        path: PathBuf,
        #[source]
        source: ArtifactError,
    },
    /// The write failed; the file at `path`, if any, is the previous one.
    #[error("writing {path}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Validate `artifact` ([`super::validate`]'s checks), encode it and write it
/// to `path` atomically ([`write_atomic`]); the number of bytes written.
pub fn save(path: &Path, artifact: &Artifact) -> Result<usize, SaveError> {
    check(artifact).map_err(|source| SaveError::Invalid {
        path: path.to_path_buf(),
        source,
    })?;
    let bytes = encode(artifact);
    write_atomic(path, &bytes).map_err(|source| SaveError::Write {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(bytes.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encoding::{fixture::example_artifact, load};

    #[test]
    fn a_saved_artifact_loads_back_equal() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.ddrmpc");
        let a = example_artifact(5);
        let n = save(&path, &a).unwrap();
        assert_eq!(n as u64, std::fs::metadata(&path).unwrap().len());
        assert_eq!(load(&path).unwrap().artifact(), &a);
    }

    #[test]
    fn an_invalid_artifact_is_refused_and_the_previous_file_stays() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.ddrmpc");
        let good = example_artifact(5);
        save(&path, &good).unwrap();
        let mut bad = good.clone();
        bad.sets.ambient.theta = f64::NAN;
        let e = save(&path, &bad).unwrap_err();
        assert!(matches!(e, SaveError::Invalid { .. }), "{e}");
        assert!(e.to_string().contains("a.ddrmpc"), "{e}");
        assert_eq!(load(&path).unwrap().artifact(), &good);
    }
}
