#!/usr/bin/env bash
# The main job on a small default: set up, then load ANYmal B and print its model facts.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/latentctl info --robot anymal_b
