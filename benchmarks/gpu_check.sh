#!/usr/bin/env bash
# MVT-Flow paper preset on a GPU: training time, inference ms/cycle at batch 1 and 32, AUROC.
#   benchmarks/gpu_check.sh [extra arguments of benchmarks/gpu_check.py]
# Needs a torch build with CUDA (the Makefile's venv has the CPU wheel: set PYTHON to another
# interpreter, e.g. PYTHON=python3 with `pip install -e .` and a CUDA torch).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-.venv/bin/python}"
if ! "$PYTHON" -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)"; then
    echo "error: $PYTHON has no CUDA GPU (torch.cuda.is_available() is False); run this where a GPU is at hand" >&2
    exit 2
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
PYTHONPATH=src exec "$PYTHON" benchmarks/gpu_check.py --device cuda "$@"
