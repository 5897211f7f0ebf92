#!/bin/sh
# Installs rigd and rigctl on the rig's host: packages, build, binaries, config, the rigd user with the
# gpio and plugdev groups, the udev rule and the systemd unit. Run as root from the checkout.
set -eu
cd "$(dirname "$0")/.."
deploy/install-deps.sh
cmake -S . -B build-release -G Ninja -DCMAKE_BUILD_TYPE=Release -DFACERIG_BUILD_TESTS=OFF -DFACERIG_BUILD_BENCHMARKS=OFF
ninja -C build-release rigd rigctl
install -m 0755 build-release/rigd/daemon/rigd build-release/rigd/rigctl/rigctl /usr/local/bin/
getent group gpio >/dev/null || groupadd --system gpio
getent group plugdev >/dev/null || groupadd --system plugdev
getent passwd rigd >/dev/null || useradd --system --home-dir /var/lib/rigd --shell /usr/sbin/nologin rigd
usermod -a -G gpio,plugdev rigd
install -d -m 0755 /etc/facerig
for f in rig.json rigd.json; do
  [ -e "/etc/facerig/$f" ] || install -m 0644 "config/$f" "/etc/facerig/$f"
done
install -m 0644 deploy/udev/60-facerig.rules /etc/udev/rules.d/60-facerig.rules
udevadm control --reload-rules && udevadm trigger || true
install -m 0644 deploy/systemd/rigd.service /etc/systemd/system/rigd.service
systemctl daemon-reload
echo "installed. Operators join group rigd to use the socket: usermod -a -G rigd USER"
echo "start: systemctl enable --now rigd     console: rigctl status"
