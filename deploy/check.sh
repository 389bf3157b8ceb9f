#!/usr/bin/env bash
# Checks the deployment files that can be checked without a cluster (deploy/test.sh runs it after the
# tests): every shell script passes shellcheck; the systemd units pass `systemd-analyze verify`; the
# Kubernetes manifests parse and have what the README says (a server StatefulSet with a volume
# claim, a worker Deployment, a Secret for the tokens); every dem-server / dem-worker flag used in
# the units, manifests, Slurm script and Dockerfile is a flag the built binary has; the Dockerfile's
# runtime packages exist in Debian; the Grafana dashboard and its provisioning files parse and their
# PromQL is well formed (tests/grafana_dashboard_test.py --static-only). Not checked here: building
# the image (no container registry) and running on Kubernetes or Slurm.
# Usage: deploy/check.sh [BUILD_DIR]   (default build/)
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
fail=0
say() { echo "deploy/check: $*"; }

# 1. Shell scripts.
mapfile -t scripts < <(ls deploy/*.sh deploy/systemd/*.sh deploy/slurm/*.sbatch bench/*.sh bench/*/*.sh .ci/run 2>/dev/null)
if shellcheck -x "${scripts[@]}"; then say "shellcheck: ${#scripts[@]} scripts clean"; else fail=1; fi

# 2. systemd units, in a scratch root with the system's units and stand-ins for the binaries.
root=$(mktemp -d)
trap 'rm -rf "$root"' EXIT
mkdir -p "$root/usr/local/bin" "$root/etc/systemd/system" "$root/usr/lib/systemd"
cp -r /lib/systemd/system "$root/usr/lib/systemd/"
for b in dem-server dem-worker; do printf '#!/bin/sh\n' > "$root/usr/local/bin/$b"; chmod +x "$root/usr/local/bin/$b"; done
cp deploy/systemd/*.service "$root/etc/systemd/system/"
out=$(systemd-analyze verify --root="$root" dem-server.service dem-worker@1.service 2>&1) || fail=1
if [[ -n "$out" ]]; then echo "$out"; fail=1; else say "systemd-analyze verify: units clean"; fi

# 3. Manifests and flags (Debian's python3 with python3-yaml).
/usr/bin/python3 - "$build" <<'EOF' || fail=1
import glob, re, subprocess, sys, yaml
build = sys.argv[1]
errors = []
binaries = {"dem-server": f"{build}/server/dem-server", "dem-worker": f"{build}/worker/dem-worker",
            "demctl": f"{build}/client/demctl"}
flags = {}
for name, path in binaries.items():
    text = subprocess.run([path, "--help"], capture_output=True, text=True, check=True).stdout
    flags[name] = set(re.findall(r"(--[a-z][a-z0-9-]*)", text))

def check_command(where, words):
    if not words or words[0] not in ("dem-server", "dem-worker"):
        return
    for w in words[1:]:
        if w.startswith("--") and w.split("=")[0] not in flags[words[0]]:
            errors.append(f"{where}: {words[0]} has no flag {w}")

docs = {}
for f in ("deploy/kubernetes/server.yaml", "deploy/kubernetes/worker.yaml", "deploy/kubernetes/tokens-secret.example.yaml"):
    for d in yaml.safe_load_all(open(f)):
        for key in ("apiVersion", "kind", "metadata"):
            if key not in d:
                errors.append(f"{f}: a document without {key}")
        docs.setdefault(d["kind"], []).append((f, d))
        spec = d.get("spec", {}).get("template", {}).get("spec", {})
        for c in spec.get("containers", []):
            for key in ("name", "image", "command"):
                if key not in c:
                    errors.append(f"{f}: container without {key}")
            check_command(f"{f} ({c.get('name')})", c.get("command", []) + c.get("args", []))
            mounts = {m["name"] for m in c.get("volumeMounts", [])}
            volumes = {v["name"] for v in spec.get("volumes", [])}
            claims = {t["metadata"]["name"] for t in d["spec"].get("volumeClaimTemplates", [])}
            for m in mounts - volumes - claims:
                errors.append(f"{f}: volume mount {m} has no volume")
for kind in ("StatefulSet", "Deployment", "Secret", "Service"):
    if kind not in docs:
        errors.append(f"deploy/kubernetes: no {kind}")
for f, d in docs.get("StatefulSet", []):
    if d["spec"].get("replicas") != 1:
        errors.append(f"{f}: the server StatefulSet must have 1 replica (one SQLite writer)")
    if not d["spec"].get("volumeClaimTemplates"):
        errors.append(f"{f}: the server StatefulSet has no volume claim for its database")
for f, d in docs.get("Secret", []):
    if "tokens" not in d.get("stringData", {}):
        errors.append(f"{f}: the Secret has no tokens key")

for f in ("deploy/systemd/dem-server.service", "deploy/systemd/dem-worker@.service"):
    for line in open(f):
        if line.startswith("ExecStart="):
            check_command(f, line.split("=", 1)[1].split())
for line in open("deploy/slurm/dem-workers.sbatch"):
    for w in re.findall(r"(--[a-z][a-z0-9-]*) ", line) if "args" in line else []:
        if w not in flags["dem-worker"]:
            errors.append(f"deploy/slurm/dem-workers.sbatch: dem-worker has no flag {w}")
docker = open("deploy/Dockerfile").read()
for m in re.finditer(r'CMD \[(.*)\]', docker):
    check_command("deploy/Dockerfile CMD", [w.strip(' "') for w in m.group(1).split(",")])
pkgs = re.search(r"apt-get install -y --no-install-recommends ([^\\&]+)", docker).group(1).split()
if glob.glob("/var/lib/apt/lists/*Packages*"):
    for p in pkgs:
        if subprocess.run(["apt-cache", "show", p], capture_output=True).returncode != 0:
            errors.append(f"deploy/Dockerfile: no Debian package {p}")
else:
    print("deploy/check: no apt package lists (apt-get update never ran): the Dockerfile's packages not checked")
    pkgs = []
for e in errors:
    print("deploy/check:", e)
if errors:
    sys.exit(1)
print(f"deploy/check: manifests parse ({sum(len(v) for v in docs.values())} documents), flags known, "
      f"{len(pkgs)} runtime packages exist")
EOF

# 4. The Grafana dashboard and its provisioning (deploy/grafana/): the JSON and YAML parse, every panel
# has PromQL targets on the datasource variable, every PromQL word is classified. That its metrics
# are the ones /metrics exports needs a running server: CTest grafana_dashboard checks it.
if /usr/bin/python3 tests/grafana_dashboard_test.py --static-only --grafana-dir deploy/grafana; then
  say "grafana: dashboard and provisioning files parse"
else
  fail=1
fi

if [[ $fail != 0 ]]; then say "FAILED"; exit 1; fi
say "ok"
