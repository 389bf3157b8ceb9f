#!/usr/bin/env bash
# Installs dem-server, dem-worker and demctl from build/ with the systemd units, a demservice system
# user and /etc/demservice (tokens from deploy/tokens.example when none exist yet: edit them).
# Usage: sudo deploy/systemd/install.sh [BUILD_DIR]      then: systemctl enable --now dem-server dem-worker@1
set -euo pipefail
cd "$(dirname "$0")/../.."
build=${1:-build}
for b in server/dem-server worker/dem-worker client/demctl; do
  [[ -x "$build/$b" ]] || { echo "install: no $build/$b: build first (cmake --build $build)" >&2; exit 1; }
done
install -m 0755 "$build/server/dem-server" "$build/worker/dem-worker" "$build/client/demctl" /usr/local/bin/
install -d -m 0755 /usr/local/share/doc/demservice
install -m 0644 README.md /usr/local/share/doc/demservice/README.md
id -u demservice > /dev/null 2>&1 || useradd --system --home-dir /var/lib/demservice --shell /usr/sbin/nologin demservice
install -d -m 0750 -g demservice /etc/demservice
if [[ ! -e /etc/demservice/tokens ]]; then
  install -m 0640 -g demservice deploy/tokens.example /etc/demservice/tokens
  echo "install: /etc/demservice/tokens is the example file: replace its tokens before exposing the server"
fi
install -m 0644 deploy/systemd/dem-server.service deploy/systemd/dem-worker@.service /etc/systemd/system/
systemctl daemon-reload
echo "install: done; start with: systemctl enable --now dem-server dem-worker@1"
