#!/bin/sh
# Installs every Debian (bookworm) package that facerig's build, tests and
# tools need. Idempotent and non-interactive; uses only the package manager.
# Usage: sudo deploy/install-deps.sh    (or as root)
set -eu

PACKAGES="
  build-essential cmake ninja-build pkg-config clang libclang-rt-14-dev llvm
  libgphoto2-dev libusb-1.0-0-dev libexif-dev
  libgpiod-dev gpiod
  libboost-dev libboost-system-dev
  libsqlite3-dev sqlite3
  libspdlog-dev libfmt-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  nlohmann-json3-dev libcli11-dev
  libturbojpeg0-dev libjpeg-dev libpng-dev zlib1g-dev
  libeigen3-dev libtbb-dev libssl-dev
  libopenmesh-dev libembree-dev libopenexr-dev libsuitesparse-dev libopenblas-dev
  libdlib-dev libdlib-data libceres-dev python3-numpy
  libopencv-core-dev libopencv-imgproc-dev libopencv-calib3d-dev colmap
  util-linux procps
"

missing=""
for p in $PACKAGES; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing="$missing $p"
  fi
done

if [ -z "$missing" ]; then
  echo "install-deps: all packages present"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "install-deps: installing:$missing"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
# shellcheck disable=SC2086
$SUDO apt-get install -y -q --no-install-recommends $missing
