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
//! This module is the only one that knows bincode, so the byte format can move
//! without touching the artifact types' users. The loader refuses a file it
//! cannot trust, each reason with its own message and process exit code:
//!
//! | code | refusal |
//! |---|---|
//! | 10 | I/O: the file is missing or unreadable |
//! | 11 | empty file |
//! | 12 | truncated: header or payload shorter than declared |
//! | 13 | wrong magic (not an artifact) |
//! | 14 | format version this build does not read |
//! | 15 | declared payload length above `MAX_PAYLOAD_BYTES` (checked before allocating) |
//! | 16 | checksum mismatch (the payload was changed or damaged) |
//! | 17 | bincode cannot decode the payload |
//! | 18 | trailing bytes after the payload |
//! | 19 | inconsistent contents (dimensions, ranges, versions) |
//! | 20 | a non-finite number (the field is named) |

use std::fs::File;
use std::io::{self, Read, Write};
use std::path::Path;

use sha2::{Digest, Sha256};

use crate::artifact::{Artifact, SvcSet, FORMAT_VERSION};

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
    #[error("artifact format version {found} is not readable by this build, which reads version {supported}")]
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
pub fn decode(bytes: &[u8]) -> Result<Artifact, ArtifactError> {
    let header = parse_header(&bytes[..bytes.len().min(HEADER_BYTES)])?;
    let payload = &bytes[HEADER_BYTES..];
    check_payload_length(&header, payload.len() as u64)?;
    decode_payload(&header, payload)
}

/// Read, check and decode the artifact at `path`. The payload is read only
/// after the header has been checked, so a damaged length field never
/// allocates more than [`MAX_PAYLOAD_BYTES`].
pub fn load(path: impl AsRef<Path>) -> Result<Artifact, ArtifactError> {
    load_identified(path).map(|l| l.artifact)
}

/// An artifact as loaded from a file, with the SHA-256 of the file's bytes
/// (header and payload), which names it in the controller's answers.
#[derive(Debug, Clone, PartialEq)]
pub struct Loaded {
    pub artifact: Artifact,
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

/// Write `bytes` to `path` so that a reader sees either the old file or the
/// whole new one: a temporary file in the same directory, written, fsynced,
/// renamed over `path`, then the directory fsynced so the rename is durable.
///
/// On any error the temporary file is removed and `path` is untouched (the
/// previous file, if any, stays whole and loadable). A process killed before
/// the rename leaves at most a `.NAME.tmpPID` file beside `path`, which no
/// reader opens and the next write of another process does not reuse.
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> io::Result<()> {
    write_atomic_with(path.as_ref(), bytes, &mut |_| Ok(()))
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

/// SHA-256 of `bytes`.
pub fn sha256(bytes: &[u8]) -> [u8; 32] {
    let digest = Sha256::digest(bytes);
    let mut out = [0u8; 32];
    out.copy_from_slice(&digest);
    out
}

/// Lower-case hex of bytes.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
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
fn decode_payload(header: &Header, payload: &[u8]) -> Result<Artifact, ArtifactError> {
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
    validate(&artifact)?;
    Ok(artifact)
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

/// Everything a controller relies on: finite numbers everywhere (checked
/// first, so the error names the field), then dimensions and ranges that tie
/// the model, horizon, sets, σ and estimator together.
pub fn validate(a: &Artifact) -> Result<(), ArtifactError> {
    check_finite(a)?;
    let bad = |msg: String| Err(ArtifactError::Inconsistent(msg));
    if a.format_version != FORMAT_VERSION {
        return bad(format!(
            "payload format_version = {} but the header says {FORMAT_VERSION}",
            a.format_version
        ));
    }
    let h = a.horizon;
    if h == 0 || h > 24 * 14 {
        return bad(format!("horizon = {h} is outside [1, 336]"));
    }
    if a.dt_s <= 0.0 {
        return bad(format!("dt_s = {} is not positive", a.dt_s));
    }
    if a.dt_s != a.model.dt_s {
        return bad(format!("dt_s = {} differs from model.dt_s = {}", a.dt_s, a.model.dt_s));
    }
    if a.u_max_w <= 0.0 {
        return bad(format!("u_max_w = {} is not positive", a.u_max_w));
    }
    a.model.check().map_err(ArtifactError::Inconsistent)?;
    a.schedule.check().map_err(ArtifactError::Inconsistent)?;
    if !(-90.0..=90.0).contains(&a.site.latitude_deg) {
        return bad(format!(
            "site.latitude_deg = {} is outside [-90, 90]",
            a.site.latitude_deg
        ));
    }
    if !(-180.0..=180.0).contains(&a.site.longitude_deg) {
        return bad(format!(
            "site.longitude_deg = {} is outside [-180, 180]",
            a.site.longitude_deg
        ));
    }
    if a.cost.penalty_kwh_per_k <= 0.0 {
        return bad(format!(
            "cost.penalty_kwh_per_k = {} is not positive",
            a.cost.penalty_kwh_per_k
        ));
    }
    check_set("sets.ambient", &a.sets.ambient, h)?;
    check_set("sets.solar", &a.sets.solar, h)?;
    if let Some(cs) = &a.sets.solar_clear_sky {
        check_clear_sky("sets.solar_clear_sky", cs, h)?;
    }
    if let Some(r) = &a.sets.solar_regimes {
        let name = "sets.solar_regimes";
        if a.sets.solar_clear_sky.is_none() {
            return bad(format!(
                "{name} is present but sets.solar_clear_sky, the fallback of its regimes, is not"
            ));
        }
        if r.sun_min_w_m2 <= 0.0 {
            return bad(format!("{name}.sun_min_w_m2 = {} is not positive", r.sun_min_w_m2));
        }
        if !(r.clear_index_min > 0.0 && r.clear_index_min <= 1.0) {
            return bad(format!(
                "{name}.clear_index_min = {} is outside (0, 1]",
                r.clear_index_min
            ));
        }
        let expected = crate::solar::SolarRegime::ALL;
        if r.regimes.len() != expected.len() {
            return bad(format!(
                "{name}.regimes has {} entries, expected {}",
                r.regimes.len(),
                expected.len()
            ));
        }
        for (i, (g, want)) in r.regimes.iter().zip(expected).enumerate() {
            if g.name != want.name() {
                return bad(format!(
                    "{name}.regimes[{i}].name = {:?}, expected {:?}",
                    g.name,
                    want.name()
                ));
            }
            match &g.set {
                Some(cs) => check_clear_sky(&format!("{name}.regimes[{i}].set"), cs, h)?,
                None if g.fallback_reason.is_empty() => {
                    return bad(format!("{name}.regimes[{i}] has neither a set nor a fallback reason"))
                }
                None => {}
            }
        }
    }
    if a.rmpc_sigma.len() != 2 * h {
        return bad(format!(
            "rmpc_sigma has {} entries, expected 2·horizon = {}",
            a.rmpc_sigma.len(),
            2 * h
        ));
    }
    if let Some(i) = a.rmpc_sigma.iter().position(|&s| s <= 0.0) {
        return bad(format!("rmpc_sigma[{i}] = {} is not positive", a.rmpc_sigma[i]));
    }
    let n = a.model.n_states();
    let est = &a.estimator;
    if est.gain.len() != n {
        return bad(format!(
            "estimator.gain has {} entries, the model has {n} states",
            est.gain.len()
        ));
    }
    if est.process_noise_k2.len() != n {
        return bad(format!(
            "estimator.process_noise_k2 has {} entries, the model has {n} states",
            est.process_noise_k2.len()
        ));
    }
    if let Some(i) = est.process_noise_k2.iter().position(|&q| q < 0.0) {
        return bad(format!("estimator.process_noise_k2[{i}] is negative"));
    }
    if est.measurement_noise_k2 < 0.0 {
        return bad("estimator.measurement_noise_k2 is negative".into());
    }
    // Last, so that a horizon mismatch is reported on the sets first.
    if let Some(pp) = &a.post_processing {
        pp.check(h)
            .map_err(|(field, why)| ArtifactError::Inconsistent(format!("{field}: {why}")))?;
    }
    Ok(())
}

fn check_set(name: &str, s: &SvcSet, h: usize) -> Result<(), ArtifactError> {
    let bad = |msg: String| Err(ArtifactError::Inconsistent(format!("{name}.{msg}")));
    crate::model::check_matrix(&format!("{name}.q"), &s.q, h, h).map_err(ArtifactError::Inconsistent)?;
    let n_sv = s.support_vectors.len();
    if n_sv == 0 {
        return bad("support_vectors is empty".into());
    }
    crate::model::check_matrix(&format!("{name}.support_vectors"), &s.support_vectors, n_sv, h)
        .map_err(ArtifactError::Inconsistent)?;
    if s.alpha.len() != n_sv {
        return bad(format!(
            "alpha has {} entries, there are {n_sv} support vectors",
            s.alpha.len()
        ));
    }
    if let Some(i) = s.alpha.iter().position(|&a| a <= 0.0) {
        return bad(format!("alpha[{i}] = {} is not positive", s.alpha[i]));
    }
    if s.l.len() != h {
        return bad(format!("l has {} entries, expected horizon = {h}", s.l.len()));
    }
    if !(s.nu > 0.0 && s.nu <= 1.0) {
        return bad(format!("nu = {} is outside (0, 1]", s.nu));
    }
    if !(s.epsilon > 0.0 && s.epsilon < 1.0) {
        return bad(format!("epsilon = {} is outside (0, 1)", s.epsilon));
    }
    if !(s.beta > 0.0 && s.beta < 1.0) {
        return bad(format!("beta = {} is outside (0, 1)", s.beta));
    }
    if s.n_bsv > n_sv {
        return bad(format!("n_bsv = {} exceeds the {n_sv} support vectors", s.n_bsv));
    }
    if n_sv > s.n_train {
        return bad(format!("{n_sv} support vectors but n_train = {}", s.n_train));
    }
    if s.train_hours_utc.len() != s.n_train {
        return bad(format!(
            "train_hours_utc has {} entries, n_train = {}",
            s.train_hours_utc.len(),
            s.n_train
        ));
    }
    if s.calibration_scores.len() != s.n_calib || s.calib_hours_utc.len() != s.n_calib {
        return bad(format!(
            "n_calib = {} but calibration_scores has {} and calib_hours_utc {} entries",
            s.n_calib,
            s.calibration_scores.len(),
            s.calib_hours_utc.len()
        ));
    }
    if let Some(i) = s.calibration_scores.windows(2).position(|w| w[0] > w[1]) {
        return bad(format!("calibration_scores are not ascending at index {}", i + 1));
    }
    if s.order_statistic_k == 0 || s.order_statistic_k > s.n_calib {
        return bad(format!(
            "order_statistic_k = {} is outside [1, n_calib = {}]",
            s.order_statistic_k, s.n_calib
        ));
    }
    let kth = s.calibration_scores[s.order_statistic_k - 1];
    if (s.theta - kth).abs() > 1e-9 * kth.abs().max(1.0) {
        return bad(format!(
            "theta = {} is not calibration_scores[order_statistic_k − 1] = {kth}",
            s.theta
        ));
    }
    if !s.prefixes.is_empty() && s.prefixes.len() != h {
        return bad(format!(
            "prefixes has {} entries, expected 0 or horizon = {h}",
            s.prefixes.len()
        ));
    }
    for (i, p) in s.prefixes.iter().enumerate() {
        let k = i + 1;
        let field = format!("{name}.prefixes[{i}]");
        crate::model::check_matrix(&format!("{field}.q"), &p.q, k, k).map_err(ArtifactError::Inconsistent)?;
        if p.calibration_scores.len() != s.n_calib {
            return Err(ArtifactError::Inconsistent(format!(
                "{field}.calibration_scores has {} entries, n_calib = {}",
                p.calibration_scores.len(),
                s.n_calib
            )));
        }
        if p.calibration_scores.windows(2).any(|w| w[0] > w[1]) {
            return Err(ArtifactError::Inconsistent(format!(
                "{field}.calibration_scores are not ascending"
            )));
        }
        if p.order_statistic_k == 0 || p.order_statistic_k > s.n_calib {
            return Err(ArtifactError::Inconsistent(format!(
                "{field}.order_statistic_k = {} is outside [1, n_calib = {}]",
                p.order_statistic_k, s.n_calib
            )));
        }
        let kth = p.calibration_scores[p.order_statistic_k - 1];
        if (p.theta - kth).abs() > 1e-9 * kth.abs().max(1.0) {
            return Err(ArtifactError::Inconsistent(format!(
                "{field}.theta = {} is not calibration_scores[order_statistic_k − 1] = {kth}",
                p.theta
            )));
        }
    }
    Ok(())
}

/// A clear-sky-unit solar set ([`crate::artifact::ClearSkySet`]) named `name`.
fn check_clear_sky(name: &str, cs: &crate::artifact::ClearSkySet, h: usize) -> Result<(), ArtifactError> {
    let bad = |msg: String| Err(ArtifactError::Inconsistent(msg));
    check_set(&format!("{name}.set"), &cs.set, h)?;
    if cs.floor_w_m2 <= 0.0 {
        return bad(format!("{name}.floor_w_m2 = {} is not positive", cs.floor_w_m2));
    }
    if cs.scale.len() != h {
        return bad(format!(
            "{name}.scale has {} entries, expected horizon = {h}",
            cs.scale.len()
        ));
    }
    if let Some(i) = cs.scale.iter().position(|&s| s <= 0.0) {
        return bad(format!("{name}.scale[{i}] = {} is not positive", cs.scale[i]));
    }
    if cs.set.prefixes.len() != h {
        return bad(format!(
            "{name}.set.prefixes has {} entries, expected horizon = {h}",
            cs.set.prefixes.len()
        ));
    }
    Ok(())
}

fn check_finite(a: &Artifact) -> Result<(), ArtifactError> {
    let mut walk = FiniteWalk(Ok(()));
    walk.scalar("dt_s", a.dt_s);
    walk.scalar("u_max_w", a.u_max_w);
    walk.scalar("model.dt_s", a.model.dt_s);
    walk.matrix("model.a", &a.model.a);
    walk.vector("model.b_u", &a.model.b_u);
    walk.matrix("model.b_v", &a.model.b_v);
    walk.matrix("model.b_w", &a.model.b_w);
    walk.scalar("schedule.day_floor_c", a.schedule.day_floor_c);
    walk.scalar("schedule.night_floor_c", a.schedule.night_floor_c);
    walk.scalar("site.latitude_deg", a.site.latitude_deg);
    walk.scalar("site.longitude_deg", a.site.longitude_deg);
    walk.scalar("site.ground_c", a.site.ground_c);
    walk.scalar("cost.penalty_kwh_per_k", a.cost.penalty_kwh_per_k);
    let mut sets = vec![
        ("sets.ambient".to_string(), &a.sets.ambient),
        ("sets.solar".to_string(), &a.sets.solar),
    ];
    let mut clear_sky: Vec<(String, &crate::artifact::ClearSkySet)> = Vec::new();
    if let Some(cs) = &a.sets.solar_clear_sky {
        clear_sky.push(("sets.solar_clear_sky".to_string(), cs));
    }
    if let Some(r) = &a.sets.solar_regimes {
        walk.scalar("sets.solar_regimes.sun_min_w_m2", r.sun_min_w_m2);
        walk.scalar("sets.solar_regimes.clear_index_min", r.clear_index_min);
        for (i, g) in r.regimes.iter().enumerate() {
            if let Some(cs) = &g.set {
                clear_sky.push((format!("sets.solar_regimes.regimes[{i}].set"), cs));
            }
        }
    }
    for (name, cs) in clear_sky {
        walk.scalar(&format!("{name}.floor_w_m2"), cs.floor_w_m2);
        walk.vector(&format!("{name}.scale"), &cs.scale);
        sets.push((format!("{name}.set"), &cs.set));
    }
    for (name, s) in sets {
        walk.matrix(&format!("{name}.q"), &s.q);
        walk.matrix(&format!("{name}.support_vectors"), &s.support_vectors);
        walk.vector(&format!("{name}.alpha"), &s.alpha);
        walk.scalar(&format!("{name}.theta"), s.theta);
        walk.scalar(&format!("{name}.nu"), s.nu);
        walk.vector(&format!("{name}.l"), &s.l);
        walk.scalar(&format!("{name}.epsilon"), s.epsilon);
        walk.scalar(&format!("{name}.beta"), s.beta);
        walk.vector(&format!("{name}.calibration_scores"), &s.calibration_scores);
        for (i, p) in s.prefixes.iter().enumerate() {
            walk.matrix(&format!("{name}.prefixes[{i}].q"), &p.q);
            walk.scalar(&format!("{name}.prefixes[{i}].theta"), p.theta);
            walk.vector(
                &format!("{name}.prefixes[{i}].calibration_scores"),
                &p.calibration_scores,
            );
        }
    }
    walk.vector("rmpc_sigma", &a.rmpc_sigma);
    walk.vector("estimator.gain", &a.estimator.gain);
    walk.vector("estimator.process_noise_k2", &a.estimator.process_noise_k2);
    walk.scalar("estimator.measurement_noise_k2", a.estimator.measurement_noise_k2);
    if let Some(pp) = &a.post_processing {
        for (field, v) in pp.numbers() {
            walk.scalar(&field, v);
        }
    }
    walk.0
}

/// Remembers the first non-finite number met.
struct FiniteWalk(Result<(), ArtifactError>);

impl FiniteWalk {
    fn scalar(&mut self, field: &str, v: f64) {
        if self.0.is_ok() && !v.is_finite() {
            self.0 = Err(ArtifactError::NonFinite {
                field: field.to_string(),
                value: v,
            });
        }
    }

    fn vector(&mut self, field: &str, v: &[f64]) {
        if self.0.is_ok() {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                self.scalar(&format!("{field}[{i}]"), v[i]);
            }
        }
    }

    fn matrix(&mut self, field: &str, m: &[Vec<f64>]) {
        for (i, row) in m.iter().enumerate() {
            self.vector(&format!("{field}[{i}]"), row);
        }
    }
}

/// A small, valid, self-consistent artifact for tests and examples: the
/// default greenhouse as a 4-node RC model (ARCHITECTURE §2 reference values),
/// SVC sets over Gaussian-looking errors, θ calibrated as in ARCHITECTURE §4.2, and
/// a steady-state Kalman gain. Not a trained controller: `ddrmpc-train fit`
/// makes those from real data.
pub mod fixture {
    use crate::artifact::{
        Artifact, ClearSkySet, Cost, Estimator, InputFile, PrefixSet, Provenance, RegimeSet, Sets, SiteInfo,
        SolarRegimes, SvcSet, FORMAT_VERSION,
    };
    use crate::model::DiscreteModel;
    use crate::schedule::Schedule;
    use crate::solar::SolarRegime;

    /// 2018-01-01T00:00:00Z, the first training hour of the example.
    const TRAIN_START_UTC: i64 = 1_514_764_800;

    /// The example artifact with prediction horizon `horizon` (≥ 1).
    pub fn example_artifact(horizon: usize) -> Artifact {
        assert!(horizon >= 1, "horizon must be at least 1");
        let model = greenhouse_model();
        let n_train = 200;
        let ambient_sigma: Vec<f64> = (0..horizon).map(|k| 0.8 + 0.15 * k as f64).collect();
        let solar_sigma: Vec<f64> = (0..horizon).map(|k| 40.0 + 5.0 * k as f64).collect();
        let mut rng = Lcg(0x5eed_0001);
        let ambient = svc_set(&ambient_sigma, n_train, &mut rng);
        let solar = svc_set(&solar_sigma, n_train, &mut rng);
        let clear_sky_sigma: Vec<f64> = (0..horizon).map(|k| 0.2 + 0.02 * k as f64).collect();
        let solar_clear_sky = ClearSkySet {
            floor_w_m2: 50.0,
            set: svc_set(&clear_sky_sigma, n_train, &mut rng),
            scale: clear_sky_sigma.clone(),
        };
        // Regimes: two with sets of their own, the clear one falling back.
        let regime_set = |rng: &mut Lcg| ClearSkySet {
            floor_w_m2: 50.0,
            set: svc_set(&clear_sky_sigma, n_train, rng),
            scale: clear_sky_sigma.clone(),
        };
        let solar_regimes = SolarRegimes {
            sun_min_w_m2: 50.0,
            clear_index_min: 0.9,
            regimes: vec![
                RegimeSet {
                    name: SolarRegime::Dark.name().into(),
                    season_hours: 900,
                    set: Some(regime_set(&mut rng)),
                    fallback_reason: String::new(),
                },
                RegimeSet {
                    name: SolarRegime::Clear.name().into(),
                    season_hours: 30,
                    set: None,
                    fallback_reason: "only 20 decision hours at least 24 h apart could be drawn from 30 samples, \
                                      45 wanted"
                        .into(),
                },
                RegimeSet {
                    name: SolarRegime::Cloudy.name().into(),
                    season_hours: 700,
                    set: Some(regime_set(&mut rng)),
                    fallback_reason: String::new(),
                },
            ],
        };
        let process_noise_k2 = vec![0.05, 0.01, 0.2, 0.2];
        let measurement_noise_k2 = 0.01;
        let gain = crate::estimator::steady_state_gain(&model, &process_noise_k2, measurement_noise_k2);
        Artifact {
            format_version: FORMAT_VERSION,
            horizon,
            dt_s: model.dt_s,
            u_max_w: 300_000.0,
            model,
            schedule: Schedule {
                utc_offset_h: -5,
                ..Schedule::default()
            },
            site: SiteInfo {
                name: "New York (example)".into(),
                latitude_deg: 40.73,
                longitude_deg: -73.98,
                ground_c: 18.0,
            },
            cost: Cost {
                // 1e3 · u_max · Δt per K, in kWh (ARCHITECTURE §5).
                penalty_kwh_per_k: 1e3 * 300.0,
            },
            sets: Sets {
                ambient,
                solar,
                solar_clear_sky: Some(solar_clear_sky),
                solar_regimes: Some(solar_regimes),
            },
            rmpc_sigma: ambient_sigma.iter().chain(&solar_sigma).copied().collect(),
            estimator: Estimator {
                gain,
                process_noise_k2,
                measurement_noise_k2,
            },
            provenance: Provenance {
                tool: "ddrmpc-online example fixture".into(),
                tool_version: env!("CARGO_PKG_VERSION").into(),
                created_at_utc: "2018-04-01T00:00:00Z".into(),
                site_file: "data/sites/nyc.toml".into(),
                inputs: vec![InputFile {
                    path: "none (synthetic example)".into(),
                    sha256: crate::encoding::hex(&crate::encoding::sha256(b"")),
                    bytes: 0,
                }],
                train_season: ["2018-01-01".into(), "2018-03-31".into()],
                seed: 1,
                settings: vec![("nu".into(), "0.05".into()), ("max_train".into(), n_train.to_string())],
            },
            post_processing: Some(example_post_processing(horizon)),
        }
    }

    /// A post-processing of the shape `ddrmpc-train` fits (coefficients
    /// made up, not fitted): temperature from the provider and the last
    /// reading, solar from the provider, the clear sky and smart persistence.
    pub fn example_post_processing(horizon: usize) -> crate::mos::PostProcessing {
        use crate::mos::{PostProcessing, SolarFeature, TempFeature};
        PostProcessing {
            temp_features: vec![TempFeature::Intercept, TempFeature::Provider, TempFeature::LastTemp],
            temp_coef: (0..horizon)
                .map(|k| {
                    let w = 0.5 / (k as f64 + 1.0);
                    vec![0.1, 1.0 - w, w]
                })
                .collect(),
            solar_features: vec![
                SolarFeature::ClearSky,
                SolarFeature::Provider,
                SolarFeature::SmartPersistence,
                SolarFeature::ClearSkyIfDarkBefore,
            ],
            solar_coef: (0..horizon)
                .map(|k| {
                    let w = 0.7 / (k as f64 + 1.0);
                    vec![0.05, 0.9 - w, w, 0.3]
                })
                .collect(),
            floor_w_m2: 50.0,
            provenance: vec![("kind".into(), "example fixture (not fitted)".into())],
            held_out_hours_utc: vec![TRAIN_START_UTC + 86_400, TRAIN_START_UTC + 3 * 86_400],
        }
    }

    /// Air, floor, roof, wall of the default 40 m × 13 m × 4 m greenhouse,
    /// zero-order hold at Δt = 3600 s by 4096 second-order Taylor substeps
    /// (the roof's time constant is about a minute, the substep under a second).
    pub fn greenhouse_model() -> DiscreteModel {
        let c_j_per_k = [
            1.2 * 1006.0 * 2080.0 * 3.0, // air with internal mass
            520.0 * 0.15 * 2300.0 * 880.0,
            520.0 * 1.7 * 1250.0,
            424.0 * 1.7 * 1250.0,
        ];
        // Conductances [W/K]: surface films h·A, infiltration 0.75 ach, slab to ground.
        let (g_air_floor, g_air_roof, g_air_wall) = (5.0 * 520.0, 7.7 * 520.0, 7.7 * 424.0);
        let (g_roof_amb, g_wall_amb) = (25.0 * 520.0, 25.0 * 424.0);
        let g_infiltration = 0.75 / 3600.0 * 2080.0 * 1.2 * 1006.0;
        let g_floor_ground = 520.0 / (0.5 + 0.15 / 1.4 / 2.0);
        let mut k = [[0.0; 4]; 4];
        let mut couple = |i: usize, j: usize, g: f64| {
            k[i][i] -= g;
            k[j][j] -= g;
            k[i][j] += g;
            k[j][i] += g;
        };
        couple(0, 1, g_air_floor);
        couple(0, 2, g_air_roof);
        couple(0, 3, g_air_wall);
        // Inputs [heating W; solar W/m²; ambient °C; ground °C].
        let mut e = [[0.0; 4]; 4];
        e[0][0] = 1.0;
        e[0][1] = 0.8 * 0.4 * 520.0;
        e[1][1] = 0.8 * 0.6 * 520.0;
        e[2][1] = 0.05 * 520.0;
        for (node, g) in [(0, g_infiltration), (2, g_roof_amb), (3, g_wall_amb)] {
            k[node][node] -= g;
            e[node][2] += g;
        }
        k[1][1] -= g_floor_ground;
        e[1][3] += g_floor_ground;
        let a_c: Vec<Vec<f64>> = (0..4)
            .map(|i| (0..4).map(|j| k[i][j] / c_j_per_k[i]).collect())
            .collect();
        let b_c: Vec<Vec<f64>> = (0..4)
            .map(|i| (0..4).map(|j| e[i][j] / c_j_per_k[i]).collect())
            .collect();
        let dt_s = 3600.0;
        let doublings = 12;
        let delta = dt_s / f64::from(1u32 << doublings);
        let a2 = matmul(&a_c, &a_c);
        let mut phi: Vec<Vec<f64>> = (0..4)
            .map(|i| {
                (0..4)
                    .map(|j| f64::from(u8::from(i == j)) + a_c[i][j] * delta + a2[i][j] * delta * delta / 2.0)
                    .collect()
            })
            .collect();
        let gamma_left: Vec<Vec<f64>> = (0..4)
            .map(|i| {
                (0..4)
                    .map(|j| f64::from(u8::from(i == j)) * delta + a_c[i][j] * delta * delta / 2.0)
                    .collect()
            })
            .collect();
        let mut gamma = matmul(&gamma_left, &b_c);
        for _ in 0..doublings {
            let phi_gamma = matmul(&phi, &gamma);
            for i in 0..4 {
                for j in 0..4 {
                    gamma[i][j] += phi_gamma[i][j];
                }
            }
            phi = matmul(&phi, &phi);
        }
        DiscreteModel {
            states: ["air", "floor", "roof", "wall"].map(String::from).to_vec(),
            disturbances: ["solar", "ambient", "ground"].map(String::from).to_vec(),
            dt_s,
            a: phi,
            b_u: gamma.iter().map(|row| row[0]).collect(),
            b_v: gamma.iter().map(|row| row[1..4].to_vec()).collect(),
            b_w: gamma.iter().map(|row| vec![row[2], row[1]]).collect(),
        }
    }

    fn matmul(x: &[Vec<f64>], y: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let inner = y.len();
        let cols = y[0].len();
        x.iter()
            .map(|row| (0..cols).map(|j| (0..inner).map(|l| row[l] * y[l][j]).sum()).collect())
            .collect()
    }

    /// 25 support vectors (all boundary: α = 1/25 < 1/(Nν) = 0.1) with equal weights drawn around 0 with scales
    /// `sigma`, Q = diag(1/σ), θ the largest score of 45 calibration draws
    /// (ε = 0.05, β = 0.10: k* = N_calib, ARCHITECTURE §4.2).
    fn svc_set(sigma: &[f64], n_train: usize, rng: &mut Lcg) -> SvcSet {
        let h = sigma.len();
        let n_sv = 25;
        let n_calib = 45;
        let q: Vec<Vec<f64>> = (0..h)
            .map(|i| (0..h).map(|j| if i == j { 1.0 / sigma[i] } else { 0.0 }).collect())
            .collect();
        let draw = |rng: &mut Lcg| -> Vec<f64> { sigma.iter().map(|s| s * rng.normal()).collect() };
        let support_vectors: Vec<Vec<f64>> = (0..n_sv).map(|_| draw(rng)).collect();
        let alpha = vec![1.0 / n_sv as f64; n_sv];
        let l: Vec<f64> = (0..h)
            .map(|k| {
                let (lo, hi) = support_vectors
                    .iter()
                    .map(|u| u[k] / sigma[k])
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)));
                1.01 * (hi - lo)
            })
            .collect();
        let mut set = SvcSet {
            q,
            support_vectors,
            alpha,
            theta: 0.0,
            nu: 0.05,
            l,
            n_train,
            n_bsv: n_sv,
            n_calib,
            epsilon: 0.05,
            beta: 0.10,
            calibration_scores: Vec::new(),
            order_statistic_k: n_calib,
            train_hours_utc: (0..n_train as i64).map(|i| TRAIN_START_UTC + 3600 * i).collect(),
            calib_hours_utc: (0..n_calib as i64)
                .map(|i| TRAIN_START_UTC + 86_400 * (10 + i))
                .collect(),
            prefixes: Vec::new(),
        };
        let calib: Vec<Vec<f64>> = (0..n_calib).map(|_| draw(rng)).collect();
        let mut scores: Vec<f64> = calib.iter().map(|w| set.score(w)).collect();
        scores.sort_by(f64::total_cmp);
        set.theta = scores[n_calib - 1];
        set.calibration_scores = scores;
        // Lead-aware prefixes: Q_k = diag(1/σ_0..k), θ_k the largest prefix score.
        for k in 1..=h {
            set.prefixes.push(PrefixSet {
                q: (0..k)
                    .map(|i| (0..k).map(|j| if i == j { 1.0 / sigma[i] } else { 0.0 }).collect())
                    .collect(),
                theta: 0.0,
                calibration_scores: Vec::new(),
                order_statistic_k: n_calib,
            });
            let view = set.prefix_set(k);
            let mut sc: Vec<f64> = calib.iter().map(|w| view.score(&w[..k])).collect();
            sc.sort_by(f64::total_cmp);
            let p = &mut set.prefixes[k - 1];
            p.theta = sc[n_calib - 1];
            p.calibration_scores = sc;
        }
        set
    }

    /// Knuth's MMIX linear congruential generator: enough for example data
    /// and free of dependencies.
    struct Lcg(u64);

    impl Lcg {
        fn uniform(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }

        /// Box–Muller.
        fn normal(&mut self) -> f64 {
            let (u1, u2) = (self.uniform(), self.uniform());
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        }
    }
}
