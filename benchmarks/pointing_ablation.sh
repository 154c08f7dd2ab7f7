#!/usr/bin/env bash
# The pointing lab's ablation table (docs/results.md): each variant of the motor model or press rule is
# trained from nothing on the lab (`vkbd train --lab`, mid-air, two variants at a time, one core each),
# then tapped by benchmarks/fitts.py; prints one summary line per variant at the end.
# Usage: bash benchmarks/pointing_ablation.sh [OUT_DIR] [STEPS] [VARIANT ...]
# STEPS per stage (default 300000; about 10 minutes a variant). Variants (default: all):
#   noise-40ms (what ships), noise-20ms, noise-2ms, noise-half (sds x 0.5), press-arm (the paper's rule)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/lab}
STEPS=${2:-300000}
shift $(( $# > 2 ? 2 : $# ))
VARIANTS=("$@")
[ ${#VARIANTS[@]} -eq 0 ] && VARIANTS=(noise-40ms noise-20ms noise-2ms noise-half press-arm)
mkdir -p "$OUT"
export MUJOCO_GL=${MUJOCO_GL:-egl}
python - "$OUT/paper-press.json" <<'EOF'
import json, sys
from vkbd.layout import default_layout
lay = default_layout().model_dump(mode="json", exclude={"rows"})
lay["press"] = {"bodies": "arm", "zone": "key"}
json.dump(lay, open(sys.argv[1], "w"), indent=1)
EOF
flags() {
  case "$1" in
    noise-40ms) echo "" ;;
    noise-20ms) echo "--noise-interval 0.02" ;;
    noise-2ms) echo "--noise-interval 0.002" ;;
    noise-half) echo "--noise-signal 0.0515 --noise-constant 0.0925" ;;
    press-arm) echo "--layout $OUT/paper-press.json" ;;
    *) echo "unknown variant $1" >&2; exit 2 ;;
  esac
}
train() {
  local v=$1
  [ -f "$OUT/$v/policy/metadata.json" ] && return 0
  # shellcheck disable=SC2046
  vkbd train --lab --condition mid-air --steps "$STEPS" --out "$OUT/$v" $(flags "$v") > "$OUT/$v.train.log" 2>&1
}
i=0
while [ $i -lt ${#VARIANTS[@]} ]; do
  train "${VARIANTS[$i]}" &
  [ $((i + 1)) -lt ${#VARIANTS[@]} ] && train "${VARIANTS[$((i + 1))]}" &
  wait
  i=$((i + 2))
done
for v in "${VARIANTS[@]}"; do
  layout=()
  [ "$v" = press-arm ] && layout=(--layout "$OUT/paper-press.json")
  python benchmarks/fitts.py --condition mid-air --policy "$OUT/$v/policy" "${layout[@]}" > "$OUT/$v.fitts.txt"
done
for v in "${VARIANTS[@]}"; do
  printf '%-11s %s | %s | %s\n' "$v" "$(tail -n 1 "$OUT/$v.fitts.txt")" \
    "$(grep '^errors by W' "$OUT/$v.fitts.txt")" "$(grep '^peak speed' "$OUT/$v.fitts.txt")"
done
