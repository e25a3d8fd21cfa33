//! The artifact file: a 52-byte header, then a bincode payload (ARCHITECTURE §6).
//!
//! ```text
//! offset  size  field
//!      0     8  magic  b"\x89DDRMPC\n"  (a non-ASCII first byte and a newline,
//!                      as in PNG: 7-bit or text-mode transfers break it visibly)
//!      8     4  format version, u32 little endian (this build reads FORMAT_VERSION)
//!     12     8  payload length in bytes, u64 little endian (at most MAX_PAYLOAD_BYTES)
//!     20    32  SHA-256 of the payload
//!     52     n  payload: `Artifact` in bincode 2 serde mode, standard config
//!               (varint integers, little endian), decoded with a byte limit
//! ```
//!
//! This module (its `codec.rs`) is the only one that knows bincode, so the
//! byte format can move without touching the artifact types' users. The loader refuses a file it
//! cannot trust, each reason with its own message and process exit code 10–20 (the table:
//! docs/guides/reliability.md, "Exit codes").
//!
//! One idea a file: `error.rs` (the refusals and their codes), `digest.rs`
//! (SHA-256 and hex), `validate/` (every check of an artifact, decoded or
//! built in memory, and [`ValidArtifact`], the type it makes), `codec.rs`
//! (the byte format), `atomic.rs` (the atomic writer), `save.rs` (validate →
//! encode → write, the one way an artifact is written) and, with the
//! `test-support` feature only, `fixture.rs` (an example artifact for tests).

mod atomic;
mod codec;
mod digest;
mod error;
#[cfg(any(test, feature = "test-support"))]
pub mod fixture;
mod save;
mod validate;

pub use atomic::{write_atomic, write_atomic_with, WriteStage, ABORT_AT_ENV};
pub use codec::{
    decode, encode, load, load_identified, read_identified, Loaded, HEADER_BYTES, MAGIC, MAX_PAYLOAD_BYTES,
};
pub use digest::{hex, sha256};
pub use error::ArtifactError;
pub use save::{save, SaveError};
pub use validate::{validate, ValidArtifact};
