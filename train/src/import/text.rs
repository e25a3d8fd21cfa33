//! Small text helpers shared by the format readers: RFC 4180 field
//! splitting and NOAA flag suffixes.

/// Split one CSV line into fields (double quotes group, `""` is a quote).
/// `None` when a quoted field is not closed.
pub(crate) fn split_csv_line(line: &str) -> Option<Vec<String>> {
    let mut fields = Vec::new();
    let mut field = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    while let Some(c) = chars.next() {
        if quoted {
            if c == '"' {
                if chars.peek() == Some(&'"') {
                    field.push('"');
                    chars.next();
                } else {
                    quoted = false;
                }
            } else {
                field.push(c);
            }
        } else if c == '"' {
            quoted = true;
        } else if c == ',' {
            fields.push(std::mem::take(&mut field));
        } else {
            field.push(c);
        }
    }
    if quoted {
        return None;
    }
    fields.push(field);
    Some(fields)
}

/// A value with NOAA's data-quality flag removed: LCD appends `s` (suspect)
/// or `*` (see LCD documentation, "Data flags") to an otherwise valid number.
pub(crate) struct Flagged<'a> {
    pub value: &'a str,
    pub had_flag: bool,
}

pub(crate) fn strip_flag(raw: &str) -> Flagged<'_> {
    let t = raw.trim();
    let value = t.trim_end_matches(['s', '*']);
    Flagged {
        value,
        had_flag: value.len() != t.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoted_commas_and_flags() {
        let f = split_csv_line(r#"A,"LINCOLN AIRPORT, NE US",,"say ""hi""""#).unwrap();
        assert_eq!(f, vec!["A", "LINCOLN AIRPORT, NE US", "", "say \"hi\""]);
        assert!(split_csv_line("a,\"open").is_none());
        let s = strip_flag("25.6s");
        assert_eq!((s.value, s.had_flag), ("25.6", true));
        let s = strip_flag("*");
        assert_eq!((s.value, s.had_flag), ("", true));
        let s = strip_flag(" -3.3 ");
        assert_eq!((s.value, s.had_flag), ("-3.3", false));
    }
}
