//! Serving a stream: every line of the input answered on the output,
//! flushed, until end of input or until the reader of the output goes away;
//! lines above the limit are refused without being held in memory.

use std::io::{self, BufRead, Write};

use super::server::Server;

/// How serving ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ServeEnd {
    /// End of input.
    Eof,
    /// The reader of the output went away (broken pipe).
    OutputClosed,
}

/// Counts of one serving session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ServeStats {
    pub answered: u64,
    pub errors: u64,
}

/// Serve every line of `reader`, answering on `writer` (flushed per line),
/// until end of input or until the output is closed.
pub fn serve<R: BufRead, W: Write>(server: &mut Server, reader: R, writer: W) -> io::Result<(ServeEnd, ServeStats)> {
    serve_with(server, reader, writer, |_| {})
}

/// [`serve`], calling `before_each` with the server after each line that
/// will be answered has been read and before it is answered (not for blank
/// lines): the place to swap in a new artifact ([`crate::reload`]) between
/// requests without losing one.
pub fn serve_with<R: BufRead, W: Write>(
    server: &mut Server,
    mut reader: R,
    mut writer: W,
    mut before_each: impl FnMut(&mut Server),
) -> io::Result<(ServeEnd, ServeStats)> {
    let mut stats = ServeStats::default();
    let mut buf = Vec::new();
    let mut line_no = 0u64;
    loop {
        let max_line_bytes = server.options.max_line_bytes;
        let line = match read_line_limited(&mut reader, &mut buf, max_line_bytes)? {
            Line::Eof => return Ok((ServeEnd::Eof, stats)),
            Line::TooLong(len) => {
                line_no += 1;
                before_each(server);
                Err(format!(
                    "line {line_no} is {len} bytes long, above the limit of {max_line_bytes} bytes; skipped"
                ))
            }
            Line::Complete => {
                line_no += 1;
                match std::str::from_utf8(&buf) {
                    Ok(text) if text.trim().is_empty() => continue,
                    Ok(text) => {
                        before_each(server);
                        Ok(server.reply(text))
                    }
                    Err(e) => {
                        before_each(server);
                        Err(format!("line {line_no} is not UTF-8: {e}"))
                    }
                }
            }
        };
        let (text, is_error) = line.unwrap_or_else(|msg| (server.error_line(None, &msg), true));
        if is_error {
            stats.errors += 1;
        } else {
            stats.answered += 1;
        }
        let written = writer
            .write_all(text.as_bytes())
            .and_then(|()| writer.write_all(b"\n"))
            .and_then(|()| writer.flush());
        match written {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::BrokenPipe => return Ok((ServeEnd::OutputClosed, stats)),
            Err(e) => return Err(e),
        }
    }
}

enum Line {
    Eof,
    /// `buf` holds the line without its terminator.
    Complete,
    /// The line had this many bytes (terminator excluded); nothing kept.
    TooLong(u64),
}

/// Read one `\n`-terminated line into `buf` (without `\n` or `\r\n`), keeping
/// at most `limit` bytes: a longer line is consumed and dropped as it streams.
fn read_line_limited<R: BufRead>(reader: &mut R, buf: &mut Vec<u8>, limit: usize) -> io::Result<Line> {
    buf.clear();
    let mut total: u64 = 0;
    let mut seen_any = false;
    loop {
        let chunk = match reader.fill_buf() {
            Ok(c) => c,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        if chunk.is_empty() {
            if !seen_any {
                return Ok(Line::Eof);
            }
            break;
        }
        seen_any = true;
        let (part, done) = match chunk.iter().position(|&b| b == b'\n') {
            Some(i) => (&chunk[..i], Some(i + 1)),
            None => (chunk, None),
        };
        total += part.len() as u64;
        // One byte over the limit is kept: it may be the `\r` of a CRLF ending.
        if total as usize <= limit + 1 {
            buf.extend_from_slice(part);
        } else {
            buf.clear();
        }
        let used = done.unwrap_or(chunk.len());
        reader.consume(used);
        if done.is_some() {
            break;
        }
    }
    if buf.last() == Some(&b'\r') && total as usize <= limit + 1 {
        buf.pop();
        total -= 1;
    }
    if total as usize > limit {
        return Ok(Line::TooLong(total));
    }
    Ok(Line::Complete)
}
