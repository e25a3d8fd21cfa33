//! Artifact byte format (in progress): magic, version, checksum, bincode payload.

/// Why an artifact could not be used; each kind has its own exit code.
#[derive(Debug, thiserror::Error)]
pub enum ArtifactError {
    #[error("cannot read artifact {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

impl ArtifactError {
    pub fn exit_code(&self) -> u8 {
        match self {
            ArtifactError::Io { .. } => 10,
        }
    }
}
