#!/usr/bin/env bash
# Fill fuzz/corpus/<target>/ with starting inputs: the committed seeds
# (fuzz/seeds/), the regressions, and excerpts of the real weather files
# (read in place: the shipped Chicago ISD-Lite file, the NYC LCD and NSRDB
# files in ../shared/data/nyc). The corpus itself is not committed.
set -euo pipefail
cd "$(dirname "$0")"
for t in artifact protocol isd_lite lcd nsrdb; do
    mkdir -p "corpus/$t"
    [ -d "seeds/$t" ] && cp -n seeds/"$t"/* "corpus/$t/" 2>/dev/null || true
    [ -d "regressions/$t" ] && cp -n regressions/"$t"/* "corpus/$t/" 2>/dev/null || true
done
{ gzip -dc ../data/noaa/725300-2016.gz || true; } | head -n 200 > corpus/isd_lite/chicago-2016-head
{ gzip -dc ../data/noaa/725300-2017.gz || true; } | tail -n 200 > corpus/isd_lite/chicago-2017-tail
nyc=../../shared/data/nyc
if [ -d "$nyc" ]; then
    # lcd_bytes: the first byte picks offset and unit (8: UTC−5, none;
    # 35: UTC−5, celsius; 62: UTC−5, fahrenheit).
    for b in 8 35 62; do
        { printf "\\$(printf %03o "$b")"; head -n 120 "$nyc/jfk-lcd-2017-2018-jan-jun.csv" || true; } > "corpus/lcd/jfk-head-$b"
    done
    head -n 120 "$nyc/nsrdb-1245973-2017.csv" > corpus/nsrdb/nsrdb-2017-head
    head -n 3 "$nyc/nsrdb-1245973-2018.csv" > corpus/nsrdb/nsrdb-2018-header
fi
# A real fitted artifact, if one has been written by `ddrmpc-train run`.
for a in ../artifacts/*/artifact.ddrmpc; do
    [ -f "$a" ] || continue
    { printf '\001'; cat "$a"; } > "corpus/artifact/$(basename "$(dirname "$a")").file"
done
ls corpus/* | head -50
