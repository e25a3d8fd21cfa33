//! Why an artifact was refused, each reason with its process exit code.

/// Why an artifact could not be used; each kind has its own exit code
/// (see the module documentation).
#[derive(Debug, thiserror::Error)]
pub enum ArtifactError {
    #[error("cannot read artifact {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("the artifact is empty (0 bytes)")]
    Empty,
    #[error("the artifact is truncated: the {part} needs {expected} bytes, the file has {actual}")]
    Truncated {
        part: &'static str,
        expected: u64,
        actual: u64,
    },
    #[error("not a DDRMPC artifact: the file starts with {found}, expected the magic {expected}")]
    BadMagic { found: String, expected: String },
    #[error(
        "artifact format version {found} is not readable by this build, which reads version {supported}{}",
        version_hint(*found, *supported)
    )]
    UnsupportedVersion { found: u32, supported: u32 },
    #[error("the artifact header declares a payload of {declared} bytes, above the limit of {limit} bytes")]
    Oversized { declared: u64, limit: u64 },
    #[error("artifact checksum mismatch: the header says SHA-256 {expected}, the payload hashes to {actual}")]
    Checksum { expected: String, actual: String },
    #[error("cannot decode the artifact payload (bincode, limit {limit} bytes): {message}")]
    Decode { limit: u64, message: String },
    #[error("the artifact has {extra} trailing bytes after the {part}")]
    TrailingBytes { part: &'static str, extra: u64 },
    #[error("inconsistent artifact: {0}")]
    Inconsistent(String),
    #[error("artifact field {field} is not a finite number ({value})")]
    NonFinite { field: String, value: f64 },
    /// Any of the above, for the file at `path`.
    #[error("artifact {path}: {inner}")]
    InFile { path: String, inner: Box<ArtifactError> },
}

impl ArtifactError {
    pub fn exit_code(&self) -> u8 {
        match self {
            ArtifactError::Io { .. } => 10,
            ArtifactError::Empty => 11,
            ArtifactError::Truncated { .. } => 12,
            ArtifactError::BadMagic { .. } => 13,
            ArtifactError::UnsupportedVersion { .. } => 14,
            ArtifactError::Oversized { .. } => 15,
            ArtifactError::Checksum { .. } => 16,
            ArtifactError::Decode { .. } => 17,
            ArtifactError::TrailingBytes { .. } => 18,
            ArtifactError::Inconsistent(_) => 19,
            ArtifactError::NonFinite { .. } => 20,
            ArtifactError::InFile { inner, .. } => inner.exit_code(),
        }
    }

    /// The refusal itself, without the file it came from.
    pub fn kind(&self) -> &ArtifactError {
        match self {
            ArtifactError::InFile { inner, .. } => inner.kind(),
            other => other,
        }
    }
}

/// What to do about a file of another format version.
fn version_hint(found: u32, supported: u32) -> &'static str {
    if found < supported {
        ": an older artifact, refit it with this version's `ddrmpc-train fit`"
    } else {
        ": a newer artifact, deploy the ddrmpc-online that came with the ddrmpc-train that wrote it"
    }
}
