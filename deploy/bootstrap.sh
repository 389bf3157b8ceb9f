#!/usr/bin/env bash
# Installs every Debian 12 package demservice needs to build, test and run. Idempotent.
# Usage: sudo deploy/bootstrap.sh        (as root, no sudo needed)
set -euo pipefail

PACKAGES=(
  # toolchain
  build-essential cmake pkg-config git
  # DEM core (OpenMP comes with GCC)
  libeigen3-dev
  # service (gRPC/Protobuf wire contract, SQLite queue)
  libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc libsqlite3-dev sqlite3
  # tests and benchmarks (openssl: the CLI makes the certificates of the TLS tests)
  libgtest-dev libgmock-dev libbenchmark-dev openssl
  # command-line parsing (demctl, dem-bench)
  libcli11-dev
  # JSON (demctl's result.json, and reading it back in test_demctl)
  nlohmann-json3-dev
  # fuzzing (tests/fuzz, deploy/test.sh): clang 14, its libFuzzer/ASan/UBSan runtimes
  # (libclang_rt.fuzzer-x86_64.a is in libclang-rt-14-dev) and its OpenMP runtime
  clang libclang-rt-14-dev libomp-14-dev
  # plots of q-eps1 and eps_v-eps1 (deploy/quickstart.sh, bench/validation) and reading result.json
  gnuplot-nox python3
  # deploy/check.sh: shell scripts, systemd units, Kubernetes manifests (Debian's python3 + yaml)
  shellcheck systemd python3-yaml
  # dem-server --http: the dashboard and /metrics (cpp-httplib)
  libcpp-httplib-dev
  # the dashboard's browser test (headless Chromium driven over the DevTools protocol) and
  # demctl plot --out FIG.png (rsvg-convert), with a font for their text
  chromium python3-websocket librsvg2-bin fonts-dejavu-core
  # tests/test_vtk_snapshot: VTK's own XML reader checks the ParaView snapshot files (/usr/bin/python3);
  # its arrays are read with vtkmodules.util.numpy_support, which needs numpy (python3-vtk9 only
  # suggests it)
  python3-vtk9 python3-numpy
  # tests/slurm_cluster_test.py: a one-node Slurm cluster (slurmctld, slurmd, sbatch, ...) running
  # deploy/slurm/dem-workers.sbatch, authenticated by munge (munged, mungekey)
  slurm-wlm munge
)

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "bootstrap: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi

echo "bootstrap: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "bootstrap: done"
