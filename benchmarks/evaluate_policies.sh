#!/usr/bin/env bash
# The figures in docs/results.md for a pair of policies: bimanual typing on phrases outside the training
# corpus with scores against the paper's users, stalls and their causes, then what the model was not
# fitted to: whole-keyboard scale, key size at fixed pitch, Fitts' law, keystroke phases.
# Needs ../shared (the MacKenzie & Soukoreff phrase set).
# Usage: bash benchmarks/evaluate_policies.sh [OUT_DIR] [POLICIES_DIR] [N_PHRASES]
# POLICIES_DIR holds mid-air/ and surface/ (default: policies, the shipped ones); N_PHRASES (default 200)
# are the first lines of the set (about 15 minutes on 2 cores with 200). CONDITIONS="mid-air" (or
# "surface") evaluates one policy alone, e.g. while the other still trains (default: both); LAYOUT=FILE
# another keyboard (default: the default keyboard).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/eval}
POL=${2:-policies}
N=${3:-200}
LAYOUT=${LAYOUT:-layouts/dudley2019-hex-fingertip.json}  # the default keyboard
mkdir -p "$OUT"
head -n "$N" ../shared/phrases/mackenzie-soukoreff-500.txt > "$OUT/phrases.txt"
head -n 60 ../shared/phrases/mackenzie-soukoreff-500.txt > "$OUT/phrases-60.txt"
export MUJOCO_GL=${MUJOCO_GL:-egl}
CONDITIONS=${CONDITIONS:-mid-air surface}
both=$([ "$CONDITIONS" = "mid-air surface" ] && echo both || echo "$CONDITIONS")
for cond in $CONDITIONS; do
  echo "== $cond, bimanual, $N phrases, seed 13"
  vkbd simulate $LAYOUT "$OUT/phrases.txt" --lowercase --condition $cond --policy "$POL/$cond" --seed 13 -o "$OUT/$cond.csv"
  vkbd score "$OUT/$cond.csv" --reference dudley2019-$cond -o "$OUT/score-$cond" --report "$OUT/score-$cond.html"
done
echo "== stalls (60 phrases, bimanual, seed 13)"
python benchmarks/stalls.py --layout $LAYOUT --policies "$POL" --limit 60 --condition "$both"
if [[ " $CONDITIONS " == *" mid-air "* ]]; then
  echo "== whole-keyboard scale (60 phrases, right arm, mid-air)"
  vkbd sweep $LAYOUT "$OUT/phrases-60.txt" --lowercase --hands 1 --param key_scale=0.7,1.0,1.3 --policy "$POL/mid-air" -o "$OUT/sweep-key-scale"
  echo "== key size at fixed pitch (60 phrases, right arm, mid-air)"
  vkbd sweep $LAYOUT "$OUT/phrases-60.txt" --lowercase --hands 1 --param key_size=0.6,0.8,1.0 --policy "$POL/mid-air" -o "$OUT/sweep-key-size"
  echo "== Fitts' law (mid-air)"
  python benchmarks/fitts.py --layout $LAYOUT --condition mid-air --policy "$POL/mid-air"
fi
echo "== keystroke phases and movement shape (60 phrases, right arm)"
python benchmarks/keystroke_phases.py --limit 60 --policies "$POL" --condition "$both"
