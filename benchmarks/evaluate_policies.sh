#!/usr/bin/env bash
# The figures in docs/results.md: quality bar (right arm alone), bimanual acceptance runs, scores against
# the paper's references, figures and a video. Needs ../shared (the MacKenzie & Soukoreff phrase set).
# Usage: bash benchmarks/evaluate_policies.sh [OUT_DIR]   (about 10 minutes on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/eval}
PHRASES=../shared/phrases/mackenzie-soukoreff-500.txt
LAYOUT=layouts/dudley2019-hex.json
mkdir -p "$OUT"
export MUJOCO_GL=${MUJOCO_GL:-egl}
for cond in mid-air surface; do
  echo "== $cond, right arm types every key (quality bar)"
  vkbd simulate $LAYOUT $PHRASES --lowercase --hands 1 --condition $cond -o "$OUT/$cond-1hand.csv"
  echo "== $cond, bimanual composite (acceptance)"
  vkbd simulate $LAYOUT $PHRASES --lowercase --condition $cond -o "$OUT/$cond-2hands.csv"
  vkbd score "$OUT/$cond-2hands.csv" --reference dudley2019-$cond -o "$OUT/score-$cond" --report "$OUT/score-$cond.html"
done
