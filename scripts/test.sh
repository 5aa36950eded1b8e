#!/usr/bin/env bash
# Set up, then run every test: the C++ core alone (ctest), the lint (ruff), the package (pytest), and each
# benchmark once with timing disabled (so every benchmark stays runnable; timings are taken with
# `pytest bench/`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# Chromium (headless) renders the HTML report in the tests
if ! command -v chromium >/dev/null 2>&1; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  echo "[test] installing Debian's chromium (headless browser for the report test)"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium >/dev/null
fi

ROBOTS=$(.venv/bin/python -c "import latentctl; print(latentctl.robot_data_dir())")
cmake -S . -B build/ctest -G Ninja -DLATENTCTL_BUILD_PYTHON=OFF -DLATENTCTL_BUILD_TESTS=ON \
      -DLATENTCTL_ROBOT_DATA_DIR="$ROBOTS" >/dev/null
cmake --build build/ctest
ctest --test-dir build/ctest --output-on-failure

.venv/bin/ruff check python tests bench tools
.venv/bin/python -m pytest tests bench --benchmark-disable -q "$@"
