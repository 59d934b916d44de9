#!/usr/bin/env bash
# The CUDA path on a machine with a GPU, in under five minutes: the fuyu-8b-shaped MoRE (random
# weights, bf16) trains one step of each objective and decodes actions; prints one JSON object
# (ms per action, samples per second, peak GPU memory). Run from the repository root after
# `make install` (the CPU torch of setup.py has no CUDA: install a CUDA build of the same torch
# version into .venv first, e.g. from the PyTorch wheel index).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader || true
"$PY" -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 'torch has no CUDA here: install a CUDA build of torch ' + torch.__version__.split('+')[0])"
timeout 300 "$PY" -m more_ros.cli bench fuyu8b --json
