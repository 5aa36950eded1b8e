#!/usr/bin/env bash
# The main job on a small default (about three minutes on 2 cores once set up): set up, print ANYmal B's model
# facts and its stability at standing, then reproduce the paper's pipeline on the quick preset (24,000
# states: generate, train the latent model and the input-space baseline, evaluate, stabilise 200 unstable
# test states with each, benchmark the learned oracle against the analytical one) into runs/quick, ending in
# runs/quick/report.md with its figures. A rerun resumes finished stages.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/latentctl info --robot anymal_b
.venv/bin/latentctl reproduce --out runs/quick --quick
