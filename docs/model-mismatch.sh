#!/usr/bin/env bash
# The model-mismatch study of docs/guides/identify.md "Closed loops on greenhouses
# that are not the model": for each plant design, a 90-day winter log (Chicago O'Hare,
# 9 January - 8 April 2016, the thermostat of `log`), `identify` on its first
# 18 days, and three artifacts on the site's training season: the spec model,
# the identified model, the identified model with the log's residual bound
# (`fit --model-log`). Each drives the plant over the evaluation season
# (January-May 2017), the controllers seeing the air temperature only.
#
#   docs/model-mismatch.sh [OUT_DIR]      (default: target/model-mismatch)
#
# Needs a release build (`cargo build --release -p ddrmpc-train`); about
# 20-30 minutes on 2 cores. Writes OUT_DIR/<plant>/<controller>/tables.md and
# OUT_DIR/summary.tsv.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-target/model-mismatch}
BIN=${DDRMPC_TRAIN:-target/release/ddrmpc-train}
SITE=data/sites/chicago-ohare.toml
PLANTS=${PLANTS:-"params finer sky crop mixed"}
STRATEGIES=${STRATEGIES:-"PB,RBC,CEMPC,RMPC_3,DDRMPC_lcs"}
mkdir -p "$OUT"
WORK="$OUT/work"

if [ ! -f "$OUT/spec.ddrmpc" ]; then
    "$BIN" fit --site "$SITE" --work "$WORK" -o "$OUT/spec.ddrmpc" >/dev/null
fi
printf 'plant\tcontroller\tstrategy\tviolation_pct\tenergy_mwh\n' >"$OUT/summary.tsv"
for P in $PLANTS; do
    D="$OUT/$P"
    mkdir -p "$D"
    "$BIN" log --plant "$P" --site "$SITE" --start 2016-01-09 --days 90 --seed 2 \
        -o "$D/log.csv" --truth "$D/truth.toml" 2>/dev/null
    "$BIN" identify --log "$D/log.csv" --holdout-fraction 0.8 -o "$D/identified.toml" >"$D/identify.txt" 2>&1
    "$BIN" fit --site "$SITE" --work "$WORK" --spec "$D/identified.toml" -o "$D/identified.ddrmpc" >/dev/null
    "$BIN" fit --site "$SITE" --work "$WORK" --spec "$D/identified.toml" --model-log "$D/log.csv" \
        -o "$D/identified-residual.ddrmpc" >"$D/residual.txt"
    for C in spec identified identified-residual; do
        A="$OUT/spec.ddrmpc"
        S=data/greenhouse.toml
        if [ "$C" != spec ]; then
            A="$D/$C.ddrmpc"
            S="$D/identified.toml"
        fi
        "$BIN" simulate --site "$SITE" --work "$WORK" --artifact "$A" --spec "$S" \
            --plant-design "$P" --strategies "$STRATEGIES" --out "$D/$C" >/dev/null 2>&1
        python3 - "$D/$C/summary.json" "$P" "$C" >>"$OUT/summary.tsv" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
for name, m in s["strategies"].items():
    print(f'{sys.argv[2]}\t{sys.argv[3]}\t{name}\t{m["violation_pct"]:.3f}\t{m["energy_mwh"]:.2f}')
EOF
    done
done
column -t "$OUT/summary.tsv"
