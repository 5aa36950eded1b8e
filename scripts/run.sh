#!/usr/bin/env bash
# The main job on a small default: set up, print ANYmal B's model facts and its stability at standing, then
# generate a small labelled dataset (8,000 states, resumable) and validate it.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/latentctl info --robot anymal_b
.venv/bin/latentctl generate --robot anymal_b --n 8000 --seed 0 --out runs/quick/data
.venv/bin/latentctl inspect runs/quick/data
