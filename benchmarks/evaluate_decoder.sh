#!/usr/bin/env bash
# Tune the decoder on model traces and evaluate on other model traces (the paper's Fig. 5 scheme with
# the model standing in for users, who are not available here), with the 400-set random baseline.
# Usage: bash benchmarks/evaluate_decoder.sh [OUT_DIR]   (about 6 minutes on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/eval}
PHRASES=../shared/phrases/mackenzie-soukoreff-500.txt
mkdir -p "$OUT"
python - "$PHRASES" "$OUT" <<'PY'
import random, sys
lines = [l.strip() for l in open(sys.argv[1]) if l.strip()]
random.Random(2021).shuffle(lines)
open(f"{sys.argv[2]}/phrases-160a.txt", "w").write("\n".join(lines[:160]) + "\n")
open(f"{sys.argv[2]}/phrases-160b.txt", "w").write("\n".join(lines[160:320]) + "\n")
PY
vkbd simulate layouts/dudley2019-hex.json "$OUT/phrases-160a.txt" --lowercase --seed 1 -o "$OUT/tune-a.csv"
vkbd simulate layouts/dudley2019-hex.json "$OUT/phrases-160b.txt" --lowercase --seed 2 -o "$OUT/tune-b.csv"
vkbd tune decoder "$OUT/tune-a.csv" --eval "$OUT/tune-b.csv" --iterations 96 --parallel 8 --baseline-random 400 \
  --seed 0 -o "$OUT/tune"
