#!/bin/sh
# Configures the clang build tree shared by deploy/run-fuzz.sh and deploy/run-sanitizers.sh:
# <build-dir>/sanitize, -O1 -g1 with ASan + UBSan on everything and the libFuzzer targets
# (FACERIG_FUZZ). One tree, so rigd's and common's objects are compiled once for both.
# Usage: deploy/configure-sanitize.sh [build-dir]     (prints the tree's path)
set -eu
cd "$(dirname "$0")/.."
BUILD="${1:-build}"
SAN="$BUILD/sanitize"
CC=clang CXX=clang++ cmake -S . -B "$SAN" -G Ninja -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g1" \
  -DFACERIG_SANITIZE=ON -DFACERIG_FUZZ=ON -DFACERIG_WERROR=ON -DFACERIG_BUILD_BENCHMARKS=OFF >/dev/null
echo "$SAN"
