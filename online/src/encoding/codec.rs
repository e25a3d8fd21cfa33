//! The byte format: the 52-byte header and the bincode payload, written by
//! [`encode`] and read by [`decode`] and [`load`]: every refusal of
//! [the module documentation](super) but the last two, which are
//! [`validate`]'s. The only file that knows bincode.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use sha2::{Digest, Sha256};

use super::digest::{hex, sha256};
use super::error::ArtifactError;
use super::validate::{validate, ValidArtifact};
use crate::artifact::{Artifact, FORMAT_VERSION};

/// The first eight bytes of every artifact.
pub const MAGIC: [u8; 8] = *b"\x89DDRMPC\n";
/// Bytes before the payload: magic, version, length, SHA-256.
pub const HEADER_BYTES: usize = 8 + 4 + 8 + 32;
/// Largest payload this build accepts [bytes]. A 4-state model with H = 24 and
/// 1000 support vectors per set needs about 0.5 MiB, so 64 MiB is far above
/// any real artifact and still small enough to allocate without a second thought.
pub const MAX_PAYLOAD_BYTES: u64 = 64 * 1024 * 1024;

const BINCODE_LIMIT: usize = MAX_PAYLOAD_BYTES as usize;

fn bincode_config() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<BINCODE_LIMIT>()
}

/// The whole file: header and payload. Does not validate (see [`validate`]).
pub fn encode(artifact: &Artifact) -> Vec<u8> {
    // Serialising these plain structs (no maps, no unsized sequences) into a
    // Vec cannot fail; the limit only bites on absurd sizes, and `decode` would
    // refuse such a file anyway.
    let payload = bincode::serde::encode_to_vec(artifact, bincode::config::standard())
        .expect("bincode serialisation of an Artifact into memory");
    let mut out = Vec::with_capacity(HEADER_BYTES + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&sha256(&payload));
    out.extend_from_slice(&payload);
    out
}

/// Decode and validate a whole file held in memory.
pub fn decode(bytes: &[u8]) -> Result<ValidArtifact, ArtifactError> {
    let header = parse_header(&bytes[..bytes.len().min(HEADER_BYTES)])?;
    let payload = &bytes[HEADER_BYTES..];
    check_payload_length(&header, payload.len() as u64)?;
    decode_payload(&header, payload)
}

/// Read, check and decode the artifact at `path`. The payload is read only
/// after the header has been checked, so a damaged length field never
/// allocates more than [`MAX_PAYLOAD_BYTES`].
pub fn load(path: impl AsRef<Path>) -> Result<ValidArtifact, ArtifactError> {
    load_identified(path).map(|l| l.artifact)
}

/// An artifact as loaded from a file, with the SHA-256 of the file's bytes
/// (header and payload), which names it in the controller's answers.
#[derive(Debug, Clone, PartialEq)]
pub struct Loaded {
    pub artifact: ValidArtifact,
    pub file_sha256: [u8; 32],
}

/// [`load`], also hashing the file's bytes as they are read.
pub fn load_identified(path: impl AsRef<Path>) -> Result<Loaded, ArtifactError> {
    let path = path.as_ref();
    let mut file = File::open(path).map_err(|source| ArtifactError::Io {
        path: path.display().to_string(),
        source,
    })?;
    read_identified(&mut file, path)
}

/// [`load_identified`] on a file already open at its start (`path` only
/// names it in messages), so a caller can take the metadata of exactly the
/// file it loads.
pub fn read_identified(file: &mut File, path: &Path) -> Result<Loaded, ArtifactError> {
    let shown = path.display().to_string();
    let io_err = |source| ArtifactError::Io {
        path: shown.clone(),
        source,
    };
    let in_file = |inner| ArtifactError::InFile {
        path: shown.clone(),
        inner: Box::new(inner),
    };
    let mut head = Vec::with_capacity(HEADER_BYTES);
    (&mut *file)
        .take(HEADER_BYTES as u64)
        .read_to_end(&mut head)
        .map_err(io_err)?;
    let header = parse_header(&head).map_err(in_file)?;
    let mut payload = Vec::with_capacity(header.payload_len as usize);
    (&mut *file)
        .take(header.payload_len + 1)
        .read_to_end(&mut payload)
        .map_err(io_err)?;
    let mut available = payload.len() as u64;
    if available > header.payload_len {
        // Say how many bytes are too many, not just that there is one.
        let file_len = file.metadata().map(|m| m.len()).unwrap_or(0);
        available = file_len.saturating_sub(HEADER_BYTES as u64).max(available);
    }
    check_payload_length(&header, available).map_err(in_file)?;
    let artifact = decode_payload(&header, &payload).map_err(in_file)?;
    // The length check above leaves exactly header + payload in the file.
    let mut hasher = Sha256::new();
    hasher.update(&head);
    hasher.update(&payload);
    let mut file_sha256 = [0u8; 32];
    file_sha256.copy_from_slice(&hasher.finalize());
    Ok(Loaded { artifact, file_sha256 })
}

struct Header {
    payload_len: u64,
    sha256: [u8; 32],
}

/// `head` is the file's first `min(len, HEADER_BYTES)` bytes.
fn parse_header(head: &[u8]) -> Result<Header, ArtifactError> {
    if head.is_empty() {
        return Err(ArtifactError::Empty);
    }
    let truncated = || ArtifactError::Truncated {
        part: "header",
        expected: HEADER_BYTES as u64,
        actual: head.len() as u64,
    };
    let magic_len = head.len().min(MAGIC.len());
    if head[..magic_len] != MAGIC[..magic_len] {
        return Err(ArtifactError::BadMagic {
            found: escape(&head[..magic_len]),
            expected: escape(&MAGIC),
        });
    }
    if head.len() < 12 {
        return Err(truncated());
    }
    let version = u32::from_le_bytes(head[8..12].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(ArtifactError::UnsupportedVersion {
            found: version,
            supported: FORMAT_VERSION,
        });
    }
    if head.len() < HEADER_BYTES {
        return Err(truncated());
    }
    let payload_len = u64::from_le_bytes(head[12..20].try_into().expect("8 bytes"));
    if payload_len > MAX_PAYLOAD_BYTES {
        return Err(ArtifactError::Oversized {
            declared: payload_len,
            limit: MAX_PAYLOAD_BYTES,
        });
    }
    let sha256 = head[20..52].try_into().expect("32 bytes");
    Ok(Header { payload_len, sha256 })
}

fn check_payload_length(header: &Header, available: u64) -> Result<(), ArtifactError> {
    if available < header.payload_len {
        return Err(ArtifactError::Truncated {
            part: "payload",
            expected: header.payload_len,
            actual: available,
        });
    }
    if available > header.payload_len {
        return Err(ArtifactError::TrailingBytes {
            part: "payload",
            extra: available - header.payload_len,
        });
    }
    Ok(())
}

/// `payload` has exactly the declared length.
fn decode_payload(header: &Header, payload: &[u8]) -> Result<ValidArtifact, ArtifactError> {
    let actual = sha256(payload);
    if actual != header.sha256 {
        return Err(ArtifactError::Checksum {
            expected: hex(&header.sha256),
            actual: hex(&actual),
        });
    }
    let (artifact, used): (Artifact, usize) =
        bincode::serde::decode_from_slice(payload, bincode_config()).map_err(|e| ArtifactError::Decode {
            limit: MAX_PAYLOAD_BYTES,
            message: e.to_string(),
        })?;
    if used != payload.len() {
        return Err(ArtifactError::TrailingBytes {
            part: "encoded artifact inside the payload",
            extra: (payload.len() - used) as u64,
        });
    }
    validate(artifact)
}

/// Bytes as a Rust-style escaped string, e.g. `b"\x89DDRMPC\n"`.
fn escape(bytes: &[u8]) -> String {
    let body: String = bytes
        .iter()
        .flat_map(|&b| std::ascii::escape_default(b))
        .map(char::from)
        .collect();
    format!("b\"{body}\"")
}
