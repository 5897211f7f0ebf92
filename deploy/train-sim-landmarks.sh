#!/bin/sh
# Trains facerig's 2D landmark model on simulated-rig renders (subjects the tests and the demo never
# reconstruct): hwsim-render draws the 30 frontal views of seeds 101..112, each in two takes of neutral
# and one of another expression (every take has its own head pose and performance), at 1/16 scale; `recon train-landmarks` fits a dlib shape predictor to them and
# reports its error on held-out subjects in <out>/model.json. Each face is also trained mirrored
# left-right (its default), with 5 initial shapes per face: as many training instances as 10 without
# the mirror, so the same training time.
# Usage: deploy/train-sim-landmarks.sh BUILD_DIR OUT_DIR     (writes OUT_DIR/model.dat; ~11 min on 2 cores)
# Renders already in OUT_DIR/renders and an existing model are reused (delete OUT_DIR to retrain).
set -eu
BUILD=${1:?usage: $0 BUILD_DIR OUT_DIR}
OUT=${2:?usage: $0 BUILD_DIR OUT_DIR}
HERE=$(cd "$(dirname "$0")/.." && pwd)
RENDER="$BUILD/hw_sim/render/hwsim-render"
RECON="$BUILD/recon/app/recon"
for b in "$RENDER" "$RECON"; do
  [ -x "$b" ] || { echo "train-sim-landmarks: $b is not built" >&2; exit 2; }
done
if [ -s "$OUT/model.dat" ] && [ -s "$OUT/model.json" ]; then
  echo "train-sim-landmarks: $OUT/model.dat exists (delete $OUT to retrain)"
  exit 0
fi
mkdir -p "$OUT/renders"
# One non-neutral expression per subject, spread over the protocol.
set -- smile mouth_stretch jaw_left lip_funneler brow_raiser mouth_left lip_roll cheek_blowing chin_raiser anger \
  eye_closed lip_puckerer
dirs=""
seed=101
for expr in "$@"; do
  for et in neutral:0 neutral:1 "$expr:0"; do
    e=${et%:*}
    take=${et#*:}
    d="$OUT/renders/s${seed}_${e}_t$take"
    if [ ! -s "$d/truth/truth.json" ]; then
      echo "train-sim-landmarks: rendering seed $seed $e take $take"
      "$RENDER" --out "$d" --seed "$seed" --expression "$e" --take "$take" --scale 0.0625 --levels 1 --views F --texture 256 \
        --rig "$HERE/config/rig.json" --expressions "$HERE/config/expressions.json" >"$OUT/render.log" 2>&1 ||
        { cat "$OUT/render.log" >&2; exit 1; }
    fi
    dirs="$dirs $d"
  done
  seed=$((seed + 1))
done
# shellcheck disable=SC2086
"$RECON" train-landmarks --renders $dirs --trees 200 --oversampling 5 --out "$OUT/model.dat"
