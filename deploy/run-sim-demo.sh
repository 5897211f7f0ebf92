#!/bin/sh
# The main job on the simulated rig, end to end, on a fresh Debian bookworm machine: installs the
# dependencies, builds, starts rigd on config/rigd-sim.json, pre-flights the 68 sim bodies, calibrates
# their shutter lag, photographs the intrinsics board before each body and the calibration target,
# adds a synthetic subject, runs the 20-expression protocol, then calibrates each body's intrinsics
# from the board photos (recon calibrate-intrinsics, OpenCV) and the rig's cameras from the target
# photos with them (recon calibrate, COLMAP) and reconstructs the session with recon (TU meshes,
# displacement and texture maps, quality reports, the subject's rig and the bilinear model) and prints
# a summary.
# Landmarks are automatic: a 2D landmark model trained on renders of other synthetic subjects
# (deploy/train-sim-landmarks.sh, cached in <build-dir>/landmark_model) runs on each capture's photos
# and is triangulated. Nothing reads the simulator's truth of this session but `recon eval` (the
# landmark model is trained on renders of other subjects with theirs): each capture's scan is recon's
# multi-view stereo of its photos (about 1.2 minutes a capture on 2 cores, 24 for the 20; the demo
# about 32 minutes in all) through the cameras of `recon calibrate`, which does not yet meet its
# accuracy bars at the sim's 1/16 scale (issue #15, README "Rig calibration"): the cameras agree with
# each other (0.18 px reprojection), so the scans hold, in the calibration's frame; recon eval
# compares in the truth's frame. Each raw scan is recorded in the database (raw_scans).
# Usage: deploy/run-sim-demo.sh [build-dir]    (state goes to <build-dir>/sim-demo)
set -eu
cd "$(dirname "$0")/.."
BUILD="${1:-build}"
deploy/install-deps.sh
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
ninja -C "$BUILD" rigd rigctl recon hwsim-render
STATE="$BUILD/sim-demo"
rm -rf "$STATE"
mkdir -p "$STATE"
"$BUILD/rigd/daemon/rigd" --config config/rigd-sim.json --state-dir "$STATE" 2>"$STATE/rigd.log" &
RIGD_PID=$!
trap 'kill -TERM $RIGD_PID 2>/dev/null; wait $RIGD_PID 2>/dev/null || true' EXIT
export RIGD_SOCKET="$STATE/rigd.sock"
RIGCTL="$BUILD/rigd/rigctl/rigctl"
i=0
until "$RIGCTL" status >/dev/null 2>&1; do
  i=$((i + 1))
  if [ $i -gt 100 ]; then echo "rigd did not start; see $STATE/rigd.log" >&2; exit 1; fi
  sleep 0.1
done
"$RIGCTL" preflight
"$RIGCTL" calibrate-lag --shots 5 | head -n 1
"$RIGCTL" calibrate-intrinsics --shots 8
"$RIGCTL" calibrate-rig
"$RIGCTL" subject add SIM0001 --consent research
"$RIGCTL" protocol run --subject SIM0001 --yes
"$RIGCTL" status
kill -TERM $RIGD_PID 2>/dev/null; wait $RIGD_PID 2>/dev/null || true
trap - EXIT
deploy/train-sim-landmarks.sh "$BUILD" "$BUILD/landmark_model"
# Each body's intrinsics from its board photos, then the cameras from the target photos with those
# intrinsics held (COLMAP; both recorded in the database, where `recon session` finds them by default).
"$BUILD/recon/app/recon" calibrate-intrinsics --db "$STATE/rigd.sqlite"
"$BUILD/recon/app/recon" calibrate --db "$STATE/rigd.sqlite" --intrinsics board
# Scans by multi-view stereo of each capture's photos, cameras from the calibration above, landmarks
# from the photos.
"$BUILD/recon/app/recon" session --db "$STATE/rigd.sqlite" \
  --landmark-model "$BUILD/landmark_model/model.dat" \
  --dpmap-size 1024 --texture-size 1024 --model-dir "$STATE/model" --out "$STATE/recon"
# Accuracy against the simulator's truth: a table per expression, and $STATE/recon/eval.json (the
# only step that reads truth/).
"$BUILD/recon/app/recon" eval --session-out "$STATE/recon" --db "$STATE/rigd.sqlite"
# The session's last stage rigged the subject (52 blendshapes) and added it to the bilinear model in
# $STATE/model; export that model, the TU meshes and (asked for: they are photos of a face) the
# multi-view photos with their cameras in FaceScape's layout (.npz for its toolkit).
"$BUILD/recon/app/recon" model info --model-dir "$STATE/model" | head -n 12
"$BUILD/recon/app/recon" export --model-dir "$STATE/model" --session-out "$STATE/recon" --with-photos \
  --db "$STATE/rigd.sqlite" --out "$STATE/facescape"
echo
echo "images (and the simulator's truth/ per capture): $STATE/sessions/subjects/SIM0001/"
echo "reconstruction (per expression: tu.obj, reference.obj, dpmap.*, texture.png, report.json; eval.json): $STATE/recon/"
echo "rig (52 blendshapes: rig.frrig, rig.json, shapes/*.obj): $STATE/recon/rig/"
echo "bilinear model versions: $STATE/model/   FaceScape-format export: $STATE/facescape/"
echo "database: $STATE/rigd.sqlite   daemon log: $STATE/rigd.log"
