#!/bin/sh
# Sets up a fresh Debian bookworm machine and runs every test (unit + integration against the
# simulated rig). Usage: deploy/run-tests.sh [build-dir]     (default: build)
#   FACERIG_SANITIZE=ON deploy/run-tests.sh build-asan      everything under ASan/UBSan
set -eu
cd "$(dirname "$0")/.."
BUILD="${1:-build}"
deploy/install-deps.sh
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DFACERIG_SANITIZE="${FACERIG_SANITIZE:-OFF}" -DFACERIG_WERROR="${FACERIG_WERROR:-ON}"
ninja -C "$BUILD"
# Timing-sensitive tests are RUN_SERIAL; the rest share the cores.
ctest --test-dir "$BUILD" --output-on-failure -j "$(nproc)"
# The control protocol's fuzz target, for a bounded time (clang + libFuzzer).
deploy/run-fuzz.sh "$BUILD" "${FACERIG_FUZZ_SECONDS:-60}"
# rigd's and common's tests again under ASan + LSan + UBSan (clang, <build-dir>/sanitize).
deploy/run-sanitizers.sh "$BUILD"
