//! The one-line text of an error chain, as every command and the nightly
//! report print it.

/// The error and its causes joined by `: `, each message once. Many error
/// types print their source in their own message and also return it as
/// `source()` (e.g. `{path}: {source}`); a cause whose text the message
/// before it already contains is not printed again.
pub fn error_report(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = String::new();
    let mut previous = String::new();
    for cause in std::iter::successors(Some(e), |c| c.source()) {
        let message = cause.to_string();
        if previous.contains(&message) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&message);
        previous = message;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("{path}: {source}")]
    struct Embeds {
        path: &'static str,
        source: std::io::Error,
    }

    #[test]
    fn error_report_prints_each_message_once() {
        let io = || std::io::Error::new(std::io::ErrorKind::NotFound, "gone");
        // A source embedded in its error's message and returned as its source.
        let e = anyhow::Error::new(Embeds {
            path: "a.toml",
            source: io(),
        })
        .context("loading");
        assert_eq!(format!("{e:#}"), "loading: a.toml: gone: gone");
        assert_eq!(error_report(e.as_ref()), "loading: a.toml: gone");
        // A source that is not embedded is still printed.
        let e = anyhow::Error::new(io()).context("reading a.toml");
        assert_eq!(error_report(e.as_ref()), "reading a.toml: gone");
    }
}
