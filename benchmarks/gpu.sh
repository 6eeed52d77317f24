#!/usr/bin/env bash
# Issue 7, GPU path: the project's sweep on a CUDA device (no code changes) on an offline host.
#
# 1. On a machine with registry access and the GPU host's Python version and platform,
#    from the repository root, fetch every wheel the run needs:
#        pip download -d wheels "jax[cuda12]==$(python -c 'import jax; print(jax.__version__)')" ".[bench,test]" setuptools wheel
#    (setuptools and wheel: the project's build backend, installed from the same folder).
# 2. Copy the repository and wheels/ to the GPU host; there, from the repository root:
#        bash benchmarks/gpu.sh wheels gpu_results
#    It installs from the wheels only (no network), checks that jax sees the GPU, runs the
#    GPU-marked tests (GPU vs CPU results) and the throughput benchmark at 4,096 and
#    65,536 initial conditions, and writes everything under gpu_results/.
# 3. Copy gpu_results/sweep_throughput.md into benchmarks/README.md ("GPU").
set -euo pipefail
WHEELS=$(realpath "${1:?usage: benchmarks/gpu.sh WHEEL_DIR [OUT_DIR]}")
OUT=${2:-gpu_results}
mkdir -p "$OUT"
OUT=$(realpath "$OUT")
VENV=${VENV:-/tmp/ltsf-gpu-venv}

python -m venv "$VENV"
. "$VENV/bin/activate"
pip install -q --no-index --find-links "$WHEELS" "jax[cuda12]" ".[bench,test]"
python - <<'PY' 2>&1 | tee "$OUT/devices.txt"
import jax
print("jax", jax.__version__, jax.devices())
assert jax.default_backend() == "gpu", "jax sees no CUDA device"
PY
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv >>"$OUT/devices.txt" 2>&1 || true
python -m pytest -q -m gpu tests 2>&1 | tee "$OUT/gpu_tests.txt"
python benchmarks/sweep_throughput.py --sizes 4096,65536 --diffrax-max 4096 --repeats 1 \
    --json "$OUT/sweep_throughput.json" 2>&1 | tee "$OUT/sweep_throughput.md"
echo "results in $OUT"
