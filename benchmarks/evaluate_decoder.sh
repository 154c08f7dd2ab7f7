#!/usr/bin/env bash
# The decoder's figures in docs/results.md, on traces of the shipped policies:
#  1. tuning traces: the first 160 MacKenzie & Soukoreff phrases (shuffled with seed 2021) simulated
#     with seed 1 in both conditions; N_TUNE/2 of them from surface and N_TUNE/2 others from mid-air;
#     `vkbd tune decoder` on them (ITER evaluations in rounds of 8, the paper's domains);
#  2. evaluation traces: benchmarks/data/everyday-phrases.txt (everyday sentences with contractions,
#     possessives and names, outside the policies' training corpus and the tuning phrases), both
#     conditions, seed 2; decoded with the tuned set and with the built-in defaults; acceptance figures;
#  3. with RANDOM > 0, the paper's Sect. 4.2.1 comparison: RANDOM random sets scored on the evaluation
#     traces, and the share of the best quarter the tuned set beats;
#  4. each condition's own set: `vkbd tune decoder --domain wide` on that condition's 160 tuning
#     traces alone (the built-in defaults hold one such set per condition, used for its traces).
# Needs ../shared (the MacKenzie & Soukoreff phrase set) for the tuning phrases only.
# Usage: bash benchmarks/evaluate_decoder.sh [OUT_DIR] [N_TUNE] [ITER] [RANDOM]   (defaults: runs/evaldec 160 96 0)
# WORKERS=N sets the tuning's worker processes (default 2, one per core).
# The built-in defaults (vkbd/decode/defaults.json) are OUT_DIR/tune/best.json of this script:
#   UPDATE_DEFAULTS=1 bash benchmarks/evaluate_decoder.sh ...   copies the tuned sets there, with the
#   out-of-lexicon log-probability calibrated to the default language model (vkbd/decode/defaults.py; written by vkbd/decode/update_defaults.py).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/evaldec}
N_TUNE=${2:-160}
ITER=${3:-96}
RANDOM_SETS=${4:-0}
PHRASES=../shared/phrases/mackenzie-soukoreff-500.txt
EVERYDAY=benchmarks/data/everyday-phrases.txt
LAYOUT=${LAYOUT:-layouts/dudley2019-hex-fingertip.json}  # the default keyboard
VKBD="python -m vkbd"
mkdir -p "$OUT"
python - "$PHRASES" "$OUT" <<'PY'
import random, sys
lines = [l.strip() for l in open(sys.argv[1]) if l.strip()]
random.Random(2021).shuffle(lines)
open(f"{sys.argv[2]}/tune-phrases.txt", "w").write("\n".join(lines[:160]) + "\n")
PY
# A traces file that exists is reused (delete OUT_DIR to simulate afresh): the simulation is deterministic.
simulate() {  # PHRASES CONDITION SEED OUTPUT
  [ -s "$4" ] || $VKBD simulate $LAYOUT "$1" --condition "$2" --lowercase --seed "$3" --workers 1 -o "$4"
}
for cond in surface mid-air; do
  simulate "$OUT/tune-phrases.txt" $cond 1 "$OUT/tune-$cond.csv"
  simulate $EVERYDAY $cond 2 "$OUT/everyday-$cond.csv"
done
# Tuning traces: N_TUNE/2 phrases typed on surface (ids 0..) and N_TUNE/2 others on mid-air (ids 80..).
python - "$OUT" "$N_TUNE" <<'PY'
import sys
import pandas as pd
out, half = sys.argv[1], int(sys.argv[2]) // 2
read = lambda name: pd.read_csv(f"{out}/{name}.csv", dtype=str, keep_default_na=False)
s, m = read("tune-surface"), read("tune-mid-air")
s, m = s[s.phrase_id.astype(int) < half], m[(m.phrase_id.astype(int) >= 80) & (m.phrase_id.astype(int) < 80 + half)]
pd.concat([s, m]).to_csv(f"{out}/tune-both.csv", index=False)
pd.concat([read("everyday-surface"), read("everyday-mid-air")]).to_csv(f"{out}/everyday-both.csv", index=False)
PY
$VKBD tune decoder "$OUT/tune-both.csv" --eval "$OUT/everyday-both.csv" --iterations "$ITER" --parallel 8 --workers "${WORKERS:-2}" \
  --baseline-random "$RANDOM_SETS" --seed 0 -o "$OUT/tune"
if [ "${UPDATE_DEFAULTS:-0}" = 1 ]; then
  python -m vkbd.decode.update_defaults "$OUT/tune/best.json"
fi
for cond in surface mid-air; do
  $VKBD tune decoder "$OUT/tune-$cond.csv" --eval "$OUT/everyday-$cond.csv" --domain wide --iterations "$ITER" \
    --parallel 8 --workers "${WORKERS:-2}" --seed 0 -o "$OUT/tune-$cond-wide"
  if [ "${UPDATE_DEFAULTS:-0}" = 1 ]; then
    python -m vkbd.decode.update_defaults "$OUT/tune-$cond-wide/best.json" --condition $cond
  fi
done
for cond in surface mid-air; do
  $VKBD decode "$OUT/everyday-$cond.csv" --params "$OUT/tune/best.json" -o "$OUT/decoded-tuned-$cond.csv"
  $VKBD decode "$OUT/everyday-$cond.csv" -o "$OUT/decoded-default-$cond.csv"
done
for cond in surface mid-air; do
  for which in tuned default; do
    python -m vkbd.decode.report "$OUT/decoded-$which-$cond.csv" "$OUT/everyday-$cond-phrases.csv"
  done
done
