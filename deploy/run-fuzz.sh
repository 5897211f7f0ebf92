#!/bin/sh
# Bounded fuzzing of the control protocol's whole request path (parse, dispatch, reply) with clang's
# libFuzzer, ASan and UBSan. Run by deploy/run-tests.sh after the tests; a crash fails the run and leaves
# the input in <build-dir>/fuzz-artifacts/.
# Usage: deploy/run-fuzz.sh [build-dir] [seconds]      (the fuzz build goes to <build-dir>/fuzz)
set -eu
cd "$(dirname "$0")/.."
BUILD="${1:-build}"
SECONDS_BUDGET="${2:-60}"
FUZZ="$BUILD/fuzz"
CC=clang CXX=clang++ cmake -S . -B "$FUZZ" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DFACERIG_FUZZ=ON >/dev/null
ninja -C "$FUZZ" protocol_fuzz
# The checked-in corpus seeds a working copy in the build tree (libFuzzer adds what it finds there).
mkdir -p "$FUZZ/corpus" "$BUILD/fuzz-artifacts"
cp rigd/control/fuzz_corpus/* "$FUZZ/corpus/"
"$FUZZ/rigd/control/protocol_fuzz" -max_total_time="$SECONDS_BUDGET" -print_final_stats=1 \
  -artifact_prefix="$BUILD/fuzz-artifacts/" "$FUZZ/corpus" 2>"$BUILD/fuzz.log" || {
  tail -n 40 "$BUILD/fuzz.log" >&2
  echo "protocol_fuzz found a crash: input in $BUILD/fuzz-artifacts/" >&2
  exit 1
}
tail -n 3 "$BUILD/fuzz.log"
