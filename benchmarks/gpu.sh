#!/usr/bin/env bash
# The GPU path, on a GPU host as such hosts come: JAX 0.11 with its CUDA plugin and the
# scientific stack (diffrax, equinox, optax, optimistix, xarray, scipy, numba, pytest)
# already installed, no network.
#
#     bash benchmarks/gpu.sh OUT_DIR [SMALL_WHEELS_DIR]
#
# from the repository root. It installs nothing large: the project runs from the source
# tree on PYTHONPATH, and SMALL_WHEELS_DIR (optional: a few tens of MiB, e.g. zarr and its
# codecs, fetched elsewhere with `pip download --no-deps zarr numcodecs ...`) is installed
# with --no-index --no-deps. It checks that JAX sees a GPU, runs the GPU-marked tests (GPU
# against CPU results) and benchmarks/device_throughput.py at N = 4,096 to 1,048,576
# (Tsit5 and the splitting, float64 and float32; ms per trajectory-orbit, device peak
# memory, ratio to the 2-core CPU's float64 figure; rows written as they finish), each step under its own time limit (about 9 minutes in
# all), and writes everything into OUT_DIR. LTSF_ALLOW_CPU=1 runs it without a GPU (a dry
# run of the script itself, at SIZES=${SIZES:-...}).
set -uo pipefail
OUT=$(mkdir -p "${1:?usage: benchmarks/gpu.sh OUT_DIR [SMALL_WHEELS_DIR]}" && realpath "$1")
WHEELS=${2:-}
SIZES=${SIZES:-4096,65536,262144,1048576}
cd "$(dirname "$0")/.."
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
export JAX_ENABLE_X64=1
if [ -n "$WHEELS" ]; then
    python -m pip install --quiet --no-index --no-deps --find-links "$WHEELS" "$WHEELS"/*.whl 2>&1 | tee "$OUT/pip.txt"
fi
python - <<'PY' 2>&1 | tee "$OUT/devices.txt"
import os, jax, ltsf_jax
print("jax", jax.__version__, "ltsf_jax", ltsf_jax.__version__, "from", os.path.dirname(ltsf_jax.__file__))
print(jax.devices())
assert jax.default_backend() == "gpu" or os.environ.get("LTSF_ALLOW_CPU") == "1", "jax sees no CUDA device"
PY
[ "${PIPESTATUS[0]}" -eq 0 ] || { echo "no GPU: stopping (results in $OUT)"; exit 1; }
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv >>"$OUT/devices.txt" 2>&1 || true
timeout 150 python -m pytest -q -p no:cacheprovider -m gpu tests/test_gpu.py 2>&1 | tee "$OUT/gpu_tests.txt"
timeout 390 python benchmarks/device_throughput.py --sizes "$SIZES" --json "$OUT/device_throughput.json" \
    2>&1 | tee "$OUT/device_throughput.md"
echo "results in $OUT"
