//! JSON text to checked numbers: the lenient parse of a line (numbers
//! beyond f64 quoted so the field check can name their field) and the range
//! checks every numeric field goes through.

use serde_json::Value;

/// Marks a number too large for f64 that [`quote_huge_numbers`] turned into
/// a string, so the field check can say it is out of range. It starts with
/// a control character no JSON text can put into a string unescaped.
const OUT_OF_RANGE_PREFIX: &str = "\u{1}out-of-range number ";

/// The line as JSON, or why it is not.
pub(super) fn parse_json(line: &str) -> Result<Value, String> {
    match serde_json::from_str(line) {
        Ok(v) => Ok(v),
        // serde_json refuses numbers beyond f64 (1e999) for the whole
        // line; quote them so the field check can name the field.
        Err(e) if e.to_string().starts_with("number out of range") => {
            serde_json::from_str(&quote_huge_numbers(line)).map_err(|_| format!("malformed JSON: {e}"))
        }
        Err(e) => Err(format!("malformed JSON: {e}")),
    }
}

/// `line` with every number token outside strings that overflows f64
/// replaced by a string naming it, e.g. `1e999` → `"out-of-range number 1e999"`.
fn quote_huge_numbers(line: &str) -> String {
    let bytes = line.as_bytes();
    let mut out: Vec<u8> = Vec::with_capacity(line.len() + 32);
    let (mut i, mut in_string, mut escaped) = (0, false, false);
    while i < bytes.len() {
        let b = bytes[i];
        if in_string {
            in_string = escaped || b != b'"';
            escaped = !escaped && b == b'\\';
        } else if b == b'"' {
            in_string = true;
        } else if b == b'-' || b.is_ascii_digit() {
            let end = i + bytes[i..]
                .iter()
                .position(|c| !(c.is_ascii_digit() || matches!(c, b'-' | b'+' | b'.' | b'e' | b'E')))
                .unwrap_or(bytes.len() - i);
            let token = &line[i..end];
            if token.parse::<f64>().is_ok_and(|v| v.is_infinite()) {
                // JSON text may not hold a raw control character: escape it.
                out.extend_from_slice(format!("\"\\u0001out-of-range number {token}\"").as_bytes());
            } else {
                out.extend_from_slice(token.as_bytes());
            }
            i = end;
            continue;
        }
        out.push(b);
        i += 1;
    }
    // Only ASCII tokens were replaced, so the bytes stay UTF-8.
    String::from_utf8(out).unwrap_or_else(|_| line.to_string())
}

pub(super) fn numbers(field: &str, v: &Value, len: usize, range: (f64, f64), unit: &str) -> Result<Vec<f64>, String> {
    let items = match v {
        Value::Array(items) => items,
        other => {
            return Err(format!(
                "{field} must be an array of {len} numbers, got {}",
                type_name(other)
            ))
        }
    };
    if items.len() != len {
        return Err(format!("{field} has {} values, expected {len}", items.len()));
    }
    items
        .iter()
        .enumerate()
        .map(|(i, x)| number(&format!("{field}[{i}]"), x, range, unit))
        .collect()
}

pub(super) fn number(field: &str, v: &Value, (lo, hi): (f64, f64), unit: &str) -> Result<f64, String> {
    let x = match v {
        Value::Number(n) => n
            .as_f64()
            .ok_or_else(|| format!("{field} = {n} is not representable as a number"))?,
        Value::String(s) if s.starts_with(OUT_OF_RANGE_PREFIX) => {
            let token = &s[OUT_OF_RANGE_PREFIX.len()..];
            let unit = if unit.is_empty() {
                String::new()
            } else {
                format!(" {unit}")
            };
            return Err(format!(
                "{field} = {token} is out of range: outside [{lo}, {hi}]{unit} (and beyond a 64-bit float)"
            ));
        }
        Value::String(s) if s.trim().parse::<f64>().is_ok_and(|x| !x.is_finite()) => {
            return Err(format!(
                "{field} is {s:?}: non-finite values are refused (JSON has no NaN or infinity)"
            ))
        }
        Value::Null => return Err(format!("{field} is null; expected a finite number")),
        other => return Err(format!("{field} must be a number, got {}", type_name(other))),
    };
    if !x.is_finite() {
        return Err(format!("{field} is not finite"));
    }
    if !(lo..=hi).contains(&x) {
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        return Err(format!("{field} = {x} is outside [{lo}, {hi}]{unit}"));
    }
    Ok(x)
}

pub(super) fn type_name(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}
