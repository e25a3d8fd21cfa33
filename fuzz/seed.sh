#!/usr/bin/env bash
# Fill fuzz/corpus/<target>/ with starting inputs: the committed seeds
# (fuzz/seeds/), the regressions, and excerpts of the real weather files
# (read in place: the shipped Chicago ISD-Lite files in data/noaa/, the NYC
# LCD and NSRDB files in data/nyc/). The corpus itself is not committed.
set -euo pipefail
cd "$(dirname "$0")"
for t in artifact protocol isd_lite lcd nsrdb; do
    mkdir -p "corpus/$t"
    [ -d "seeds/$t" ] && cp -n seeds/"$t"/* "corpus/$t/" 2>/dev/null || true
    [ -d "regressions/$t" ] && cp -n regressions/"$t"/* "corpus/$t/" 2>/dev/null || true
done
{ gzip -dc ../data/noaa/725300-2016.gz || true; } | head -n 200 > corpus/isd_lite/chicago-2016-head
{ gzip -dc ../data/noaa/725300-2017.gz || true; } | tail -n 200 > corpus/isd_lite/chicago-2017-tail
nyc=../data/nyc
# lcd_bytes: the first byte picks offset and unit (8: UTC−5, none;
# 35: UTC−5, celsius; 62: UTC−5, fahrenheit).
for b in 8 35 62; do
    { printf "\\$(printf %03o "$b")"; { gzip -dc "$nyc/jfk-lcd-2017-2018-jan-jun.csv.gz" || true; } | head -n 120; } > "corpus/lcd/jfk-head-$b"
done
{ gzip -dc "$nyc/nsrdb-1245973-2017.csv.gz" || true; } | head -n 120 > corpus/nsrdb/nsrdb-2017-head
{ gzip -dc "$nyc/nsrdb-1245973-2018.csv.gz" || true; } | head -n 3 > corpus/nsrdb/nsrdb-2018-header
# A real fitted artifact, if one has been written by `ddrmpc-train run`.
for a in ../artifacts/*/artifact.ddrmpc; do
    [ -f "$a" ] || continue
    { printf '\001'; cat "$a"; } > "corpus/artifact/$(basename "$(dirname "$a")").file"
done
ls corpus/* | head -50
