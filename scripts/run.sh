#!/usr/bin/env bash
# The main job on a small default (a few minutes on 2 cores): set up; print ANYmal B's model facts and its
# stability at standing; generate and validate a small labelled dataset (8,000 states); train the latent
# model and the input-space baseline on it; stabilise 200 unstable test states with each and print Table I
# (strict protocol and the paper's reading) with its figures. Everything lands in runs/quick/ and a rerun
# resumes (the dataset) or redoes the short steps.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
L=.venv/bin/latentctl
Q=runs/quick
$L info --robot anymal_b
$L generate --robot anymal_b --n 8000 --seed 0 --out $Q/data
$L inspect $Q/data
$L train --data $Q/data --model latent --out $Q/latent --epochs 30 --quiet
$L train --data $Q/data --model input --out $Q/input --epochs 30 --quiet
$L stabilise $Q/latent --data $Q/data --out $Q/stab-latent --episodes 200 > /dev/null
$L stabilise $Q/input --data $Q/data --out $Q/stab-input --episodes 200 --alpha 1e-3 > /dev/null
$L table $Q/stab-latent $Q/stab-input --figures $Q/figures
