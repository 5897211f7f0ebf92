#!/bin/sh
# rigd's and common's tests under AddressSanitizer (with LeakSanitizer) and UndefinedBehaviorSanitizer:
# their unit tests, recon's NCC kernel test, and the integration tests that drive rigd's control server, downloader and recovery
# (daemon_test runs the sanitized rigd binary as a process, faults_test the capture path in-process).
# Run by deploy/run-tests.sh after the tests; any memory error, leak or UB fails the run.
# Usage: deploy/run-sanitizers.sh [build-dir]     (the sanitizer build goes to <build-dir>/sanitize)
#
# clang at -O1 -g1: about 5 minutes on 2 cores, under half of gcc's RelWithDebInfo build with ASan,
# still file:line in every report. Leaks are suppressed only where deploy/lsan.supp shows them to be
# upstream's (each entry says why).
set -eu
cd "$(dirname "$0")/.."
BUILD="${1:-build}"
SAN="$(deploy/configure-sanitize.sh "$BUILD")"  # the tree deploy/run-fuzz.sh built its targets in
ninja -C "$SAN" rigd/all common/all daemon_test faults_test ncc_kernel_test
# fast_unwind_on_malloc=0: the leaks suppressed in lsan.supp are allocated in modules libgphoto2 has
# unloaded, which the frame-pointer unwinder cannot walk past, so the frames naming them would be lost.
# The symbolizer (Debian's llvm) names the frames the suppressions match.
export ASAN_SYMBOLIZER_PATH="$(command -v llvm-symbolizer || command -v llvm-symbolizer-14)"
export ASAN_OPTIONS="detect_leaks=1:fast_unwind_on_malloc=0:malloc_context_size=40"
export LSAN_OPTIONS="suppressions=$(pwd)/deploy/lsan.supp:print_suppressions=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
status=0
for dir in common rigd; do
  ctest --test-dir "$SAN/$dir" --output-on-failure -j "$(nproc)" || status=1
done
# PatchMatch's NCC kernel reads source images without per-sample bounds checks (recon/mvs/ncc_kernel.h).
ctest --test-dir "$SAN/recon/mvs" -R '^ncc_kernel_test$' --output-on-failure || status=1
# The reload stress test for the issue's full minute (#16): reloads while clients read every command.
FACERIG_RELOAD_STRESS_S=60 ctest --test-dir "$SAN/tests" -R '^(daemon_test|faults_test)$' --output-on-failure \
  -j "$(nproc)" || status=1
[ "$status" = 0 ] || { echo "sanitizer run failed: see the reports above" >&2; exit 1; }
echo "sanitizers: rigd's and common's tests, ncc_kernel_test, daemon_test and faults_test clean under ASan, LSan and UBSan"
