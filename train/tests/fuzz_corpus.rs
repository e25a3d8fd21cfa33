//! The weather importers' fuzz checks (`ddrmpc_train::import::fuzz_checks`)
//! replayed without a fuzzer: over the committed seeds (`fuzz/seeds/`,
//! slices of the shipped data, each checked here to be that slice and to
//! parse into the readings its lines hold), the committed regressions
//! (`fuzz/regressions/`, none found so far), and over deterministic damage
//! of real excerpts — the first lines of the shipped Chicago ISD-Lite file
//! and of the shipped NYC LCD and NSRDB files (`data/noaa/`, `data/nyc/`) —
//! cut at many points and with bytes replaced by the characters these
//! formats are made of.
//!
//! `DDRMPC_WRITE_FUZZ_SEEDS=1 cargo test -p ddrmpc-train --test fuzz_corpus`
//! writes the seeds and then fails, so that a run that rewrote them is never
//! taken for a run that checked them.

use std::io::Read;
use std::path::{Path, PathBuf};

use ddrmpc_train::import::fuzz_checks::{isd_lite_bytes, lcd_bytes, nsrdb_bytes, Outcome};

const WRITE_SEEDS_ENV: &str = "DDRMPC_WRITE_FUZZ_SEEDS";
/// Lines of each excerpt the damage starts from, and of each seed.
const EXCERPT_LINES: usize = 40;
/// lcd_bytes' first byte: UTC−5 with no unit, °C and °F (see `lcd_bytes`).
const LCD_SELECTORS: [u8; 3] = [8, 35, 62];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The text of a shipped gzip data file (path from the project root).
fn shipped(rel: &str) -> String {
    let path = root().join(rel);
    let gz = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut text = String::new();
    flate2::read::MultiGzDecoder::new(&gz[..])
        .read_to_string(&mut text)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text
}

fn lines_of(text: &str, range: std::ops::Range<usize>) -> String {
    text.lines()
        .skip(range.start)
        .take(range.len())
        .map(|l| format!("{l}\n"))
        .collect()
}

/// The first lines of a shipped file.
fn excerpt(rel: &str) -> String {
    let head = lines_of(&shipped(rel), 0..EXCERPT_LINES);
    assert_eq!(head.lines().count(), EXCERPT_LINES, "{rel}");
    head
}

/// LCD lines that are routine hourly reports (`FM-15` in the report-type
/// column), counted from the text: the readings a parse must give.
fn lcd_routine_reports(text: &str) -> usize {
    let mut lines = text.lines();
    let Some(header) = lines.next() else { return 0 };
    let col = header
        .split(',')
        .position(|c| c == "REPORTTPYE")
        .expect("legacy LCD header");
    lines.filter(|l| l.split(',').nth(col) == Some("FM-15")).count()
}

struct Seed {
    target: &'static str,
    name: String,
    bytes: Vec<u8>,
    /// Readings (NSRDB: records) the seed's lines hold.
    readings: usize,
}

/// The seeds: real lines of the shipped files, which every target must parse.
fn seeds() -> Vec<Seed> {
    let mut out = Vec::new();
    let isd16 = shipped("data/noaa/725300-2016.gz");
    let isd17 = shipped("data/noaa/725300-2017.gz");
    let n17 = isd17.lines().count();
    for (name, text) in [
        ("chicago-2016-head.txt", lines_of(&isd16, 0..EXCERPT_LINES)),
        ("chicago-2017-tail.txt", lines_of(&isd17, n17 - EXCERPT_LINES..n17)),
    ] {
        out.push(Seed {
            target: "isd_lite",
            name: name.into(),
            readings: text.lines().count(),
            bytes: text.into_bytes(),
        });
    }
    let lcd = excerpt("data/nyc/jfk-lcd-2017-2018-jan-jun.csv.gz");
    for b in LCD_SELECTORS {
        let mut bytes = vec![b];
        bytes.extend_from_slice(lcd.as_bytes());
        out.push(Seed {
            target: "lcd",
            name: format!("jfk-2017-head-{b}.bin"),
            readings: lcd_routine_reports(&lcd),
            bytes,
        });
    }
    let nsrdb = excerpt("data/nyc/nsrdb-1245973-2017.csv.gz");
    let header = lines_of(&shipped("data/nyc/nsrdb-1245973-2018.csv.gz"), 0..3);
    // Two metadata lines and a header, then one record per line.
    for (name, text) in [("nsrdb-2017-head.csv", nsrdb), ("nsrdb-2018-header.csv", header)] {
        out.push(Seed {
            target: "nsrdb",
            name: name.into(),
            readings: text.lines().count() - 3,
            bytes: text.into_bytes(),
        });
    }
    out
}

fn check_of(target: &str) -> fn(&[u8]) -> Outcome {
    match target {
        "isd_lite" => isd_lite_bytes,
        "lcd" => lcd_bytes,
        "nsrdb" => nsrdb_bytes,
        _ => unreachable!("{target}"),
    }
}

#[test]
fn committed_seeds_are_slices_of_the_shipped_data_and_parse() {
    let seeds = seeds();
    if std::env::var_os(WRITE_SEEDS_ENV).is_some() {
        for s in &seeds {
            let dir = root().join("fuzz/seeds").join(s.target);
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(dir.join(&s.name), &s.bytes).unwrap();
        }
        panic!(
            "{} seeds written under fuzz/seeds/: commit them and run again without {WRITE_SEEDS_ENV}",
            seeds.len()
        );
    }
    for target in ["isd_lite", "lcd", "nsrdb"] {
        let dir = root().join("fuzz/seeds").join(target);
        let mut committed: Vec<String> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e} (write the seeds with {WRITE_SEEDS_ENV}=1)", dir.display()))
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        committed.sort();
        let mut expected: Vec<String> = seeds
            .iter()
            .filter(|s| s.target == target)
            .map(|s| s.name.clone())
            .collect();
        expected.sort();
        assert_eq!(committed, expected, "{}", dir.display());
    }
    for s in &seeds {
        let path = root().join("fuzz/seeds").join(s.target).join(&s.name);
        let bytes = std::fs::read(&path).unwrap();
        assert!(
            bytes == s.bytes,
            "{} is not its slice of the shipped data (rewrite with {WRITE_SEEDS_ENV}=1)",
            path.display()
        );
        assert_eq!(
            check_of(s.target)(&bytes),
            Outcome::Parsed(s.readings),
            "{}",
            path.display()
        );
    }
}

/// Every committed regression of `target` (a missing folder is none yet:
/// fuzz/README.md, "Last results").
fn replay_regressions(target: &str) {
    let dir = root().join("fuzz/regressions").join(target);
    let Ok(entries) = std::fs::read_dir(&dir) else { return };
    for e in entries {
        let p = e.unwrap().path();
        if p.is_file() && p.extension().is_none_or(|e| e != "md") {
            eprintln!("{target}: {}", p.display());
            check_of(target)(&std::fs::read(&p).unwrap());
        }
    }
}

/// What a parse of whole lines must give: the readings counted from the
/// text, or a refusal (`None`).
type Expected = fn(&str) -> Option<usize>;

fn expected(n: Option<usize>) -> Outcome {
    n.map_or(Outcome::Refused, Outcome::Parsed)
}

/// The outcomes of the excerpt cut at 60 points and of 300 single-byte
/// replacements; every cut at a line end is checked to give exactly what
/// the lines before it hold (`readings_of`, counted from the text).
fn damage(excerpt: &str, prefix: &[u8], target: &str, readings_of: Expected) -> Vec<Outcome> {
    let check = check_of(target);
    let with = |body: &[u8]| {
        let mut v = prefix.to_vec();
        v.extend_from_slice(body);
        v
    };
    let bytes = excerpt.as_bytes();
    let mut outcomes = Vec::new();
    for k in 0..60 {
        let cut = bytes.len() * k / 60;
        let got = check(&with(&bytes[..cut]));
        if cut > 0 && bytes[cut - 1] == b'\n' {
            let head = &excerpt[..cut];
            assert_eq!(
                got,
                expected(readings_of(head)),
                "cut after {} lines",
                head.lines().count()
            );
        }
        outcomes.push(got);
    }
    for lines in 1..=EXCERPT_LINES {
        let head = lines_of(excerpt, 0..lines);
        assert_eq!(
            check(&with(head.as_bytes())),
            expected(readings_of(&head)),
            "the first {lines} lines"
        );
    }
    let alphabet = b"0123456789-+.,:;\"' \n\r\tTeE9*sM";
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    for _ in 0..300 {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let mut body = bytes.to_vec();
        let pos = (state % body.len() as u64) as usize;
        body[pos] = alphabet[((state >> 40) % alphabet.len() as u64) as usize];
        outcomes.push(check(&with(&body)));
    }
    outcomes
}

/// The damage reaches both sides of the parser: some inputs are refused,
/// some still parse.
fn assert_both_outcomes(outcomes: &[Outcome], what: &str) {
    let refused = outcomes.iter().filter(|o| **o == Outcome::Refused).count();
    let parsed = outcomes.iter().filter(|o| matches!(o, Outcome::Parsed(_))).count();
    assert!(
        refused > 0 && parsed > 0,
        "{what}: {refused} refused and {parsed} parsed of {} damaged inputs",
        outcomes.len()
    );
}

#[test]
fn isd_lite_checks_hold_on_damaged_real_lines() {
    replay_regressions("isd_lite");
    let excerpt = excerpt("data/noaa/725300-2016.gz");
    // One reading per line (a missing value is a reading without it).
    let outcomes = damage(&excerpt, b"", "isd_lite", |t| Some(t.lines().count()));
    assert_both_outcomes(&outcomes, "isd_lite");
}

#[test]
fn lcd_checks_hold_on_damaged_real_lines() {
    replay_regressions("lcd");
    let excerpt = excerpt("data/nyc/jfk-lcd-2017-2018-jan-jun.csv.gz");
    for b in LCD_SELECTORS {
        let outcomes = damage(&excerpt, &[b], "lcd", |t| Some(lcd_routine_reports(t)));
        assert_both_outcomes(&outcomes, &format!("lcd, first byte {b}"));
    }
}

#[test]
fn nsrdb_checks_hold_on_damaged_real_lines() {
    replay_regressions("nsrdb");
    let excerpt = excerpt("data/nyc/nsrdb-1245973-2017.csv.gz");
    // Records after the two metadata lines and the header; without the
    // header the file is refused.
    let outcomes = damage(&excerpt, b"", "nsrdb", |t| t.lines().count().checked_sub(3));
    assert_both_outcomes(&outcomes, "nsrdb");
}
