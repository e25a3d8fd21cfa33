//! UTC timestamps as Unix seconds, and the one text form the project speaks:
//! `YYYY-MM-DDTHH:MM:SSZ`. The same parser reads the dates (`YYYY-MM-DD`)
//! and zone-less local times of the site files and raw weather files.
//!
//! Civil-date conversion follows H. Hinnant's `days_from_civil` algorithm
//! (proleptic Gregorian calendar), so no date crate is needed on the
//! controller side.

use thiserror::Error;

/// Seconds in one hour.
pub const HOUR_S: i64 = 3600;

/// A timestamp that could not be read.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error("invalid {} {text:?}: {reason} (expected {})", .form.what(), .form.expected())]
pub struct TimeError {
    pub text: String,
    pub reason: &'static str,
    /// The form that was being read.
    pub form: TimeForm,
}

/// The text forms of a date or time the parsers read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeForm {
    /// `YYYY-MM-DDTHH:MM:SSZ` ([`parse_utc`]).
    Utc,
    /// `YYYY-MM-DD` ([`parse_date`]).
    Date,
    /// `YYYY-MM-DDTHH:MM:SS` without a zone ([`parse_local`]).
    Local,
}

impl TimeForm {
    /// What the form is called in an error.
    pub fn what(self) -> &'static str {
        match self {
            TimeForm::Utc => "UTC time",
            TimeForm::Date => "date",
            TimeForm::Local => "local time",
        }
    }

    /// The form as an error shows it.
    pub fn expected(self) -> &'static str {
        match self {
            TimeForm::Utc => "YYYY-MM-DDTHH:MM:SSZ",
            TimeForm::Date => "YYYY-MM-DD",
            TimeForm::Local => "YYYY-MM-DDTHH:MM:SS or YYYY-MM-DD HH:MM",
        }
    }
}

/// Days since 1970-01-01 of a civil date.
pub fn days_from_civil(year: i64, month: u32, day: u32) -> i64 {
    let y = if month <= 2 { year - 1 } else { year };
    let era = if y >= 0 { y } else { y - 399 } / 400;
    let yoe = y - era * 400;
    let m = month as i64;
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + day as i64 - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Civil date (year, month, day) of a day count since 1970-01-01.
pub fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = if z >= 0 { z } else { z - 146_096 } / 146_097;
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (if m <= 2 { y + 1 } else { y }, m, d)
}

/// Number of days in a month of a year.
pub fn days_in_month(year: i64, month: u32) -> u32 {
    match month {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        2 if (year % 4 == 0 && year % 100 != 0) || year % 400 == 0 => 29,
        2 => 28,
        _ => 0,
    }
}

/// Unix seconds of a civil UTC date and time. Fields are not range-checked.
pub fn unix_from_civil(year: i64, month: u32, day: u32, hour: u32, minute: u32, second: u32) -> i64 {
    days_from_civil(year, month, day) * 86_400 + hour as i64 * 3600 + minute as i64 * 60 + second as i64
}

/// Broken-down UTC time of Unix seconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Civil {
    pub year: i64,
    pub month: u32,
    pub day: u32,
    pub hour: u32,
    pub minute: u32,
    pub second: u32,
}

/// Broken-down time of Unix seconds (interpreted in whatever zone they were shifted to).
pub fn civil_from_unix(t: i64) -> Civil {
    let days = t.div_euclid(86_400);
    let secs = t.rem_euclid(86_400);
    let (year, month, day) = civil_from_days(days);
    Civil {
        year,
        month,
        day,
        hour: (secs / 3600) as u32,
        minute: ((secs % 3600) / 60) as u32,
        second: (secs % 60) as u32,
    }
}

/// `YYYY-MM-DDTHH:MM:SSZ` of Unix seconds.
pub fn format_utc(t: i64) -> String {
    let c = civil_from_unix(t);
    format!(
        "{:04}-{:02}-{:02}T{:02}:{:02}:{:02}Z",
        c.year, c.month, c.day, c.hour, c.minute, c.second
    )
}

/// Parse `YYYY-MM-DDTHH:MM:SSZ` (also accepts `HH:MM` without seconds,
/// a space instead of `T`, and `+00:00` instead of `Z`) into Unix seconds.
pub fn parse_utc(text: &str) -> Result<i64, TimeError> {
    let s = text.trim();
    let s = s
        .strip_suffix('Z')
        .or_else(|| s.strip_suffix("+00:00"))
        .ok_or_else(|| time_error(text, TimeForm::Utc, "missing the UTC designator 'Z'"))?;
    parse_civil(text, s, TimeForm::Utc)
}

/// Parse a civil time without a zone, `YYYY-MM-DDTHH:MM:SS` (also accepts
/// `HH:MM` without seconds and a space instead of `T`), into the Unix
/// seconds it would be in UTC (shift by the zone's offset for the instant).
/// The text is read as it is: surrounding whitespace is refused.
pub fn parse_local(text: &str) -> Result<i64, TimeError> {
    parse_civil(text, text, TimeForm::Local)
}

/// Parse a `YYYY-MM-DD` date into days since 1970-01-01. The text is read
/// as it is: surrounding whitespace is refused.
pub fn parse_date(text: &str) -> Result<i64, TimeError> {
    Ok(parse_civil(text, text, TimeForm::Date)?.div_euclid(86_400))
}

fn time_error(text: &str, form: TimeForm, reason: &'static str) -> TimeError {
    TimeError {
        text: text.to_string(),
        reason,
        form,
    }
}

/// Unix seconds of `s`, the civil date (and for every form but
/// [`TimeForm::Date`] the time of day) of `text`, its fields range-checked.
fn parse_civil(text: &str, s: &str, form: TimeForm) -> Result<i64, TimeError> {
    let err = |reason| time_error(text, form, reason);
    let b = s.as_bytes();
    let length_ok = match form {
        TimeForm::Date => b.len() == 10,
        TimeForm::Utc | TimeForm::Local => b.len() == 16 || b.len() == 19,
    };
    if !length_ok {
        return Err(err("wrong length"));
    }
    let date_sep_ok = b[4] == b'-' && b[7] == b'-';
    let time_sep_ok =
        b.len() == 10 || ((b[10] == b'T' || b[10] == b' ') && b[13] == b':' && (b.len() == 16 || b[16] == b':'));
    if !date_sep_ok || !time_sep_ok {
        return Err(err("wrong separators"));
    }
    let num = |from: usize, to: usize| -> Result<u32, TimeError> {
        let part = &s[from..to];
        if !part.bytes().all(|c| c.is_ascii_digit()) {
            return Err(err("non-digit in a date or time field"));
        }
        part.parse::<u32>().map_err(|_| err("bad number"))
    };
    let year = num(0, 4)? as i64;
    let month = num(5, 7)?;
    let day = num(8, 10)?;
    let (hour, minute) = if b.len() == 10 {
        (0, 0)
    } else {
        (num(11, 13)?, num(14, 16)?)
    };
    let second = if b.len() == 19 { num(17, 19)? } else { 0 };
    if !(1..=12).contains(&month) {
        return Err(err("month out of range"));
    }
    if day == 0 || day > days_in_month(year, month) {
        return Err(err("day out of range"));
    }
    if hour > 23 || minute > 59 || second > 59 {
        return Err(err("time of day out of range"));
    }
    Ok(unix_from_civil(year, month, day, hour, minute, second))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_epochs() {
        assert_eq!(parse_utc("1970-01-01T00:00:00Z").unwrap(), 0);
        // 2017-01-01T00:00:00Z, from `date -u -d 2017-01-01 +%s`.
        assert_eq!(parse_utc("2017-01-01T00:00:00Z").unwrap(), 1_483_228_800);
        assert_eq!(parse_utc("2016-02-29T12:30:00Z").unwrap(), 1_456_749_000);
        assert_eq!(format_utc(1_483_228_800), "2017-01-01T00:00:00Z");
    }

    #[test]
    fn round_trip_over_years() {
        let mut t = parse_utc("1999-12-31T23:00:00Z").unwrap();
        while t < parse_utc("2030-01-01T00:00:00Z").unwrap() {
            assert_eq!(parse_utc(&format_utc(t)).unwrap(), t);
            t += 7 * 3600 + 13;
        }
    }

    #[test]
    fn refusals_say_why() {
        assert!(parse_utc("2017-01-01T00:00:00").unwrap_err().reason.contains("UTC"));
        assert!(parse_utc("2017-02-29T00:00:00Z").unwrap_err().reason.contains("day"));
        assert!(parse_utc("2017-13-01T00:00:00Z").is_err());
        assert!(parse_utc("2017-01-01T24:00:00Z").is_err());
        assert!(parse_utc("2017-01-0xT00:00:00Z").is_err());
        assert!(parse_utc("").is_err());
    }

    #[test]
    fn utc_refusal_wording() {
        assert_eq!(
            parse_utc("2017-13-01T00:00:00Z").unwrap_err().to_string(),
            "invalid UTC time \"2017-13-01T00:00:00Z\": month out of range (expected YYYY-MM-DDTHH:MM:SSZ)"
        );
    }

    #[test]
    fn dates_are_days_since_the_epoch() {
        assert_eq!(parse_date("1970-01-01").unwrap(), 0);
        assert_eq!(parse_date("1969-12-31").unwrap(), -1);
        // 2016-01-01T00:00:00Z = 1451606400 = 16801 days.
        assert_eq!(parse_date("2016-01-01").unwrap(), 16_801);
        assert_eq!(parse_date("2016-02-29").unwrap(), 16_860);
        let e = parse_date("2016-06-31").unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid date \"2016-06-31\": day out of range (expected YYYY-MM-DD)"
        );
        assert_eq!(parse_date("2016-13-01").unwrap_err().reason, "month out of range");
        assert_eq!(parse_date("2016-6-30").unwrap_err().reason, "wrong length");
        assert_eq!(parse_date(" 2016-06-30").unwrap_err().reason, "wrong length");
        assert_eq!(parse_date("2016/06/30").unwrap_err().reason, "wrong separators");
        assert_eq!(
            parse_date("2016-0x-30").unwrap_err().reason,
            "non-digit in a date or time field"
        );
        assert!(parse_date("2016-06-30T00:00:00Z").is_err());
        assert!(parse_date("").is_err());
    }

    #[test]
    fn local_times_read_as_utc_without_the_designator() {
        // 2017-01-01 00:51 as if UTC = 1483231860.
        assert_eq!(parse_local("2017-01-01 00:51").unwrap(), 1_483_231_860);
        assert_eq!(parse_local("2017-01-01T00:51:00").unwrap(), 1_483_231_860);
        assert_eq!(parse_local("2017-01-01T00:51:07").unwrap(), 1_483_231_867);
        let mut t = parse_utc("1999-12-31T23:00:00Z").unwrap();
        while t < parse_utc("2030-01-01T00:00:00Z").unwrap() {
            let text = format_utc(t);
            assert_eq!(parse_local(text.trim_end_matches('Z')).unwrap(), t);
            t += 5 * 3600 + 7 * 60 + 11;
        }
        let e = parse_local("2017-02-30 00:51").unwrap_err();
        assert_eq!(e.form, TimeForm::Local);
        assert!(e.to_string().contains("day out of range"), "{e}");
        assert!(parse_local("01/02/2017 00:51").is_err());
        assert!(parse_local("2017-01-01T00:51:00Z").is_err());
        assert!(parse_local("2017-01-01 00:51 ").is_err());
        assert!(parse_local("2017-01-01 24:00").is_err());
        assert!(parse_local("2017-01-01").is_err());
    }
}
