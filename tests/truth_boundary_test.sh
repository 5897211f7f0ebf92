#!/bin/sh
# The truth boundary (DEVELOPERS.md): recon links no hw_sim library, and nothing in recon opens a path
# under a capture's truth/ except recon/eval, landmark-model training (recon/detect/landmark_trainer.cc)
# and the ablations that name it (--scans-from-sim-truth, --calibration-from-sim-truth,
# --oracle-landmarks; in recon/session typed: ScanSource::kSimTruth, CameraSource::kSimTruth,
# LandmarkOrigin::kOracle). Tests, benchmarks and recon/testing may read the truth.
#   tests/truth_boundary_test.sh SOURCE_DIR BUILD_DIR
# Exits 1 with the offending library, symbol or line. The source scan checks itself first on a planted
# violation, so a scan that matches nothing cannot pass silently.
set -eu
SRC=$1
BUILD=$2
fail=0

# Lines of C++ under DIR that build a path into truth/ (a literal holding "truth/" joined with `/` or
# made into a path; help texts that mention truth/ are not paths) outside the places allowed to, and
# not tied to a named ablation flag on the same line.
truth_reads() {
  grep -rnE --include='*.cc' --include='*.h' '((/|path[[:space:]]*[({])[[:space:]]*"[^"]*truth/|TruthDir\()' "$1" |
    grep -vE '_test\.cc:|_bench\.cc:|/eval/|/testing/|/detect/landmark_trainer\.cc:' |
    grep -vE '^[^:]+:[0-9]+:[[:space:]]*//' |
    grep -vE 'scans_from_sim_truth|calibration_from_sim_truth|oracle_landmarks|ScanSource::kSimTruth|CameraSource::kSimTruth|LandmarkOrigin::kOracle' || true
}

# Self-check of the scan on a planted violation (and a permitted ablation line beside it).
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$tmp/recon/app"
cat > "$tmp/recon/app/planted.cc" <<'CC'
fs::path calib = folder / "truth/params.json";
fs::path scan = a.scans_from_sim_truth ? folder / "truth/mesh_dense.ply" : a.scans;
fs::path cams = session::Layout::TruthDir(folder) / "params.json";
fs::path lm = o.landmarks == LandmarkOrigin::kOracle ? session::Layout::TruthDir(folder) / "landmarks3d.json" : f;
fs::path dense = o.scans == ScanSource::kMvs ? session::Layout::TruthDir(folder) / "mesh_dense.ply" : f;
CC
planted=$(truth_reads "$tmp/recon")
if [ "$(printf '%s\n' "$planted" | grep -cE 'planted.cc:(1|3|5):')" != 3 ] || printf '%s\n' "$planted" | grep -qE 'planted.cc:(2|4):'; then
  echo "FAIL: the truth/ scan does not tell a planted read from an ablation: $planted"
  fail=1
fi

# 1. Nothing in recon's sources reads truth/ outside the allowed places.
reads=$(truth_reads "$SRC/recon")
if [ -n "$reads" ]; then
  echo "FAIL: recon reads the simulator's truth/ outside recon/eval and the named ablations:"
  printf '%s\n' "$reads"
  fail=1
fi

# 2. The recon binary links no hw_sim library (its link line is the transitive closure of its
#    libraries) and defines no symbol of hw_sim's namespace.
for bin in recon/app/recon; do
  line=$(awk -v t="build $bin:" 'index($0, t) == 1 { f = 1 } f && /LINK_LIBRARIES/ { print; exit }' "$BUILD/build.ninja")
  if [ -z "$line" ]; then
    echo "FAIL: no link line for $bin in $BUILD/build.ninja"
    fail=1
  elif printf '%s\n' "$line" | tr ' ' '\n' | grep -q 'hw_sim'; then
    echo "FAIL: $bin links $(printf '%s\n' "$line" | tr ' ' '\n' | grep hw_sim | tr '\n' ' ')"
    fail=1
  fi
  n=$(nm -C --defined-only "$BUILD/$bin" | grep -c 'facerig::sim::' || true)
  if [ "$n" != 0 ]; then
    echo "FAIL: $bin defines $n symbols of facerig::sim, e.g. $(nm -C --defined-only "$BUILD/$bin" | grep 'facerig::sim::' | head -n 1)"
    fail=1
  fi
done

# 3. No recon source includes an hw_sim header outside tests, benchmarks and recon/testing.
inc=$(grep -rn --include='*.cc' --include='*.h' '#include "hw_sim/' "$SRC/recon" | grep -vE '_test\.cc:|_bench\.cc:|/testing/' || true)
if [ -n "$inc" ]; then
  echo "FAIL: recon includes hw_sim headers:"
  printf '%s\n' "$inc"
  fail=1
fi

# 4. rigd's core (everything but its sim plug-in, rigd/sim) includes no hw_sim or sim-backend header, so
#    it builds with FACERIG_SIM_BACKEND=OFF (its link closure is checked when CMake configures).
inc=$(grep -rnE --include='*.cc' --include='*.h' '#include "(hw_sim|rigd/sim)/' "$SRC/rigd" |
  grep -vE '^[^:]*/rigd/sim/|_bench\.cc:|/rigd/daemon/rigd_main\.cc:' || true)
if [ -n "$inc" ]; then
  echo "FAIL: rigd's core includes simulator headers (move that code to rigd/sim):"
  printf '%s\n' "$inc"
  fail=1
fi

# 5. The session tree's paths are decided only in common/session/layout.h: no rigd or recon source
#    (tests and benchmarks aside) spells one of its folder or file names into a path.
paths=$(grep -rnE --include='*.cc' --include='*.h' \
    '/ *"(subjects|calibration|geometry|truth)"|"truth/|"take\{\}"|"\{:02d\}_\{\}"|"\{\}_\{\}\.jpg"|"target_\{\}"' \
    "$SRC/rigd" "$SRC/recon" |
  grep -vE '_test\.cc:|_bench\.cc:|/testing/|/detect/landmark_trainer\.cc:' |
  grep -vE '^[^:]+:[0-9]+:[[:space:]]*//' || true)
if [ -n "$paths" ]; then
  echo "FAIL: session paths built outside common/session/layout.h:"
  printf '%s\n' "$paths"
  fail=1
fi

if [ "$fail" = 0 ]; then
  echo "truth boundary: recon links no hw_sim library, includes no hw_sim header, reads truth/ only in recon/eval, training and the named ablations; rigd's core includes no simulator header; session paths come from common/session"
fi
exit "$fail"
