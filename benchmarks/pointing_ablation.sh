#!/usr/bin/env bash
# The pointing lab's ablation table (docs/results.md): each variant of the motor model or press rule is
# trained from nothing on the lab (`vkbd train --lab`, mid-air, 128x128 networks, two variants at a time,
# one core each), then tapped by benchmarks/fitts.py; prints one summary line per variant at the end.
# Usage: bash benchmarks/pointing_ablation.sh [OUT_DIR] [STEPS] [VARIANT ...]
# STEPS per stage, N or N1,N2 as `vkbd train --steps` takes it (default 250000; about 10 minutes a variant). TRAIN_FLAGS adds options to every
# variant's training, e.g. TRAIN_FLAGS="--algorithm crossq --learning-rate 1e-3". Variants (default: all):
#   vr-20ms   fingertip presses on the drawn target, noise drawn once per 20 ms control step
#   vr-2ms    the same, noise drawn every 2 ms physics step (as the shipped surface policy trains)
#   vr-40ms   the same, noise held 40 ms (sim-mpc's control step)
#   paper-2ms the paper's press rule (any arm body), noise every 2 ms: the shipped model
#   vr-20ms-delay  vr-20ms sensing the joints 60 ms and the fingertip 100 ms late, with the last 5 commands
#   vr-20ms-noise2x  vr-20ms with both noise sds doubled (0.206 signal-dependent, 0.370 constant)
#   vr-20ms-noise0  vr-20ms without motor noise
#   vr-20ms-phrase  vr-20ms with a whole sequence of taps as one episode (`--episode-end phrase`, as the typing policy)
#   vr-20ms-phrase-spread  the same with half the stage-1 starts spread over the joint ranges (as the typing policy)
#   vr-2ms-phrase-spread, vr-40ms-phrase-spread  the same with the noise drawn every 2 ms, or held 40 ms
#   vr-20ms-phrase-spread-effort  vr-20ms-phrase-spread with User-in-the-Box's neural effort cost (1e-4 x the sum of squared commands)
#   vr-20ms-phrase-spread-effort100x  the same with a 100 times heavier effort cost (1e-2): where effort weighs as time does
#   vr-20ms-phrase-spread2  vr-20ms-phrase-spread with spread starts in both stages
#   vr-20ms-phrase-spread2-delay  the same sensing the joints 60 ms and the fingertip 100 ms late, with the last 5 commands
#   vr-20ms-phrase-spread2-sdn, vr-20ms-phrase-spread2-delay-sdn  those two with the signal-dependent noise
#             only (no constant noise), as in Harris & Wolpert's (1998) account of the speed-accuracy trade-off
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/lab}
STEPS=${2:-250000}
shift $(( $# > 2 ? 2 : $# ))
VARIANTS=("$@")
[ ${#VARIANTS[@]} -eq 0 ] && VARIANTS=(vr-20ms vr-2ms vr-40ms paper-2ms)
mkdir -p "$OUT"
export MUJOCO_GL=${MUJOCO_GL:-egl}
python - "$OUT" <<'EOF2'
import json, sys
from vkbd.layout import default_layout
lay = default_layout().model_dump(mode="json", exclude={"rows"})
for name, press in (("vr", {"bodies": "fingertip"}), ("paper", {"bodies": "arm", "zone": "key"})):
    json.dump(dict(lay, press=press), open(f"{sys.argv[1]}/{name}-press.json", "w"), indent=1)
EOF2
layout_of() { echo "$OUT/${1%%-*}-press.json"; }
flags() {
  local common="--hidden 128,128 --reset-spread 0 --layout $(layout_of "$1") ${TRAIN_FLAGS:-}"
  case "$1" in
    vr-20ms) echo "$common --noise-interval 0.02" ;;
    vr-2ms|paper-2ms) echo "$common --noise-interval 0.002" ;;
    vr-40ms) echo "$common --noise-interval 0.04" ;;
    vr-20ms-delay) echo "$common --noise-interval 0.02 --sensory-delay 0.06,0.1 --efference-copies 5" ;;
    vr-20ms-noise2x) echo "$common --noise-interval 0.02 --noise-signal 0.206 --noise-constant 0.37" ;;
    vr-20ms-noise0) echo "$common --noise-interval 0.02 --noise-signal 0 --noise-constant 0" ;;
    vr-20ms-phrase) echo "$common --noise-interval 0.02 --episode-end phrase" ;;
    vr-20ms-phrase-spread) echo "$common --noise-interval 0.02 --episode-end phrase --reset-spread 0.5 --reset-spread-stages 1" ;;
    vr-2ms-phrase-spread) echo "$common --noise-interval 0.002 --episode-end phrase --reset-spread 0.5 --reset-spread-stages 1" ;;
    vr-40ms-phrase-spread) echo "$common --noise-interval 0.04 --episode-end phrase --reset-spread 0.5 --reset-spread-stages 1" ;;
    vr-20ms-phrase-spread-effort) echo "$(flags vr-20ms-phrase-spread) --effort-weight 1e-4" ;;
    vr-20ms-phrase-spread-effort100x) echo "$(flags vr-20ms-phrase-spread) --effort-weight 1e-2" ;;
    vr-20ms-phrase-spread2) echo "$common --noise-interval 0.02 --episode-end phrase --reset-spread 0.5 --reset-spread-stages 1,2" ;;
    vr-20ms-phrase-spread2-delay) echo "$(flags vr-20ms-phrase-spread2) --sensory-delay 0.06,0.1 --efference-copies 5" ;;
    vr-20ms-phrase-spread2-sdn) echo "$(flags vr-20ms-phrase-spread2) --noise-constant 0" ;;
    vr-20ms-phrase-spread2-delay-sdn) echo "$(flags vr-20ms-phrase-spread2-delay) --noise-constant 0" ;;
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
  python benchmarks/fitts.py --condition mid-air --policy "$OUT/$v/policy" --layout "$(layout_of "$v")" > "$OUT/$v.fitts.txt"
done
for v in "${VARIANTS[@]}"; do
  printf '%-32s %s | %s | %s\n' "$v" "$(tail -n 1 "$OUT/$v.fitts.txt")" \
    "$(grep '^errors by W' "$OUT/$v.fitts.txt")" "$(grep '^peak speed' "$OUT/$v.fitts.txt")"
done
