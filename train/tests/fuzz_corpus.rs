//! The weather importers' fuzz checks (`ddrmpc_train::import::fuzz_checks`)
//! replayed without a fuzzer: over the committed regressions
//! (`fuzz/regressions/`), and over deterministic damage of real excerpts —
//! the first lines of the shipped Chicago ISD-Lite file and of the shipped
//! NYC LCD and NSRDB files (`data/noaa/`, `data/nyc/`) — cut at many points
//! and with bytes replaced by the characters these formats are made of.

use std::io::Read;
use std::path::{Path, PathBuf};

use ddrmpc_train::import::fuzz_checks::{isd_lite_bytes, lcd_bytes, nsrdb_bytes};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn head(text: &str, lines: usize) -> String {
    text.lines().take(lines).map(|l| format!("{l}\n")).collect()
}

/// The first 40 lines of a shipped gzip data file (path from the project root).
fn excerpt(rel: &str) -> String {
    let path = root().join(rel);
    let gz = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut text = String::new();
    flate2::read::MultiGzDecoder::new(&gz[..])
        .read_to_string(&mut text)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let head = head(&text, 40);
    assert_eq!(head.lines().count(), 40, "{}", path.display());
    head
}

fn replay_regressions(target: &str, check: fn(&[u8])) -> usize {
    let dir = root().join("fuzz/regressions").join(target);
    let Ok(entries) = std::fs::read_dir(&dir) else { return 0 };
    let mut n = 0;
    for e in entries {
        let p = e.unwrap().path();
        if p.is_file() && p.extension().is_none_or(|e| e != "md") {
            check(&std::fs::read(&p).unwrap());
            n += 1;
        }
    }
    n
}

/// The excerpt whole, cut at 60 points, and 300 single-byte replacements.
fn damage(excerpt: &[u8], prefix: &[u8], check: fn(&[u8])) -> usize {
    let with = |body: &[u8]| {
        let mut v = prefix.to_vec();
        v.extend_from_slice(body);
        v
    };
    let mut cases = 0;
    check(&with(excerpt));
    for k in 0..60 {
        check(&with(&excerpt[..excerpt.len() * k / 60]));
        cases += 1;
    }
    let alphabet = b"0123456789-+.,:;\"' \n\r\tTeE9*sM";
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    for _ in 0..300 {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let mut body = excerpt.to_vec();
        let pos = (state % body.len() as u64) as usize;
        body[pos] = alphabet[((state >> 40) % alphabet.len() as u64) as usize];
        check(&with(&body));
        cases += 1;
    }
    cases + 1
}

#[test]
fn isd_lite_checks_hold_on_damaged_real_lines() {
    replay_regressions("isd_lite", isd_lite_bytes);
    let excerpt = excerpt("data/noaa/725300-2016.gz");
    assert_eq!(damage(excerpt.as_bytes(), b"", isd_lite_bytes), 361);
}

#[test]
fn lcd_checks_hold_on_damaged_real_lines() {
    replay_regressions("lcd", lcd_bytes);
    let excerpt = excerpt("data/nyc/jfk-lcd-2017-2018-jan-jun.csv.gz");
    // Offset −5 h with each temperature-unit choice (first byte, see lcd_bytes).
    for b in [8u8, 35, 62] {
        assert_eq!(damage(excerpt.as_bytes(), &[b], lcd_bytes), 361);
    }
}

#[test]
fn nsrdb_checks_hold_on_damaged_real_lines() {
    replay_regressions("nsrdb", nsrdb_bytes);
    let excerpt = excerpt("data/nyc/nsrdb-1245973-2017.csv.gz");
    assert_eq!(damage(excerpt.as_bytes(), b"", nsrdb_bytes), 361);
}
