#!/bin/sh
# Bounded fuzzing of the control protocol with clang's libFuzzer, ASan and UBSan: protocol_fuzz (parser,
# dispatch, reply; fast) and control_server_fuzz (the same inputs through a running ControlServer over
# its Unix and TCP sockets: token, subscribe, worker pools, replies; ~300 inputs/s). Run by
# deploy/run-tests.sh after the tests; a crash fails the run and leaves the input in
# <build-dir>/fuzz-artifacts/.
# Usage: deploy/run-fuzz.sh [build-dir] [seconds]      (built in <build-dir>/sanitize, the tree
#        deploy/run-sanitizers.sh uses next, with ASan + UBSan throughout; each target gets the
#        seconds, protocol_fuzz half of them)
set -eu
cd "$(dirname "$0")/.."
BUILD="${1:-build}"
SECONDS_BUDGET="${2:-60}"
FUZZ="$(deploy/configure-sanitize.sh "$BUILD")"
ninja -C "$FUZZ" protocol_fuzz control_server_fuzz
mkdir -p "$BUILD/fuzz-artifacts"
for target in protocol_fuzz control_server_fuzz; do
  budget="$SECONDS_BUDGET"
  [ "$target" = protocol_fuzz ] && budget=$(( (SECONDS_BUDGET + 1) / 2 ))
  # The checked-in corpus seeds a working copy per target in the build tree (libFuzzer adds to it).
  mkdir -p "$FUZZ/corpus-$target"
  cp rigd/control/fuzz_corpus/* "$FUZZ/corpus-$target/"
  "$FUZZ/rigd/control/$target" -max_total_time="$budget" -print_final_stats=1 \
    -artifact_prefix="$BUILD/fuzz-artifacts/$target-" "$FUZZ/corpus-$target" 2>"$BUILD/$target.log" || {
    tail -n 40 "$BUILD/$target.log" >&2
    echo "$target found a crash: input in $BUILD/fuzz-artifacts/" >&2
    exit 1
  }
  echo "$target: $(grep -h 'stat::number_of_executed_units' "$BUILD/$target.log" | awk '{print $2}') inputs in ${budget} s, no crash"
done
