#!/usr/bin/env bash
# Set up latentctl on a fresh Debian 12 machine: Debian packages, a virtual environment in .venv, the
# package built from this checkout. Idempotent: a second run only rebuilds what changed.
set -euo pipefail
cd "$(dirname "$0")/.."

# libegl1, libegl-mesa0, libgl1-mesa-dri: offscreen EGL rendering of the simulated walk (Mesa's llvmpipe)
DEBS=(build-essential cmake ninja-build pkg-config libeigen3-dev coinor-libipopt-dev liburdfdom-dev
      libtinyxml-dev liblapack-dev libblas-dev python3-venv python3-dev libegl1 libegl-mesa0 libgl1-mesa-dri doctest-dev)
missing=()
for p in "${DEBS[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  echo "[setup] installing Debian packages: ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
# Build requirements in the venv so the package builds without isolation (faster, offline-friendly rebuilds).
.venv/bin/python -m pip install -q "scikit-build-core>=0.10" "pybind11>=2.12"
echo "[setup] building and installing latentctl"
.venv/bin/python -m pip install -q --no-build-isolation ".[test,learn,cluster,sim,peers,solvers]"
echo "[setup] done: $(.venv/bin/python -c 'import latentctl; print("latentctl", latentctl.__version__)')"
