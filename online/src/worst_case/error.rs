//! Why a worst case could not be computed.

#[derive(Debug, thiserror::Error)]
pub enum WorstCaseError {
    #[error("worst-case LP ({what}) could not be built: {reason}")]
    Build { what: &'static str, reason: String },
    #[error("worst-case LP ({what}) ended with status {status}")]
    Solve { what: &'static str, status: String },
}
