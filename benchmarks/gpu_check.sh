#!/usr/bin/env bash
# Device check of the CUDA backend: at most about 8 minutes on one H100.
#
#   bash benchmarks/gpu_check.sh          # on a machine with an NVIDIA GPU
#   bash benchmarks/gpu_check.sh --tiny   # the same steps at tiny N under the CUDA simulator
#
# 1. the CUDA tests on the device (tests/test_cuda.py);
# 2. sphles bench --backend cuda at 64^3, 128^3, 256^3 (float64; 128^3 also float32) and
#    512^3 if it fits in the GPU's memory: s/step, pair evaluations/s, bytes per particle,
#    GPU memory in use, candidates per interacting pair; 2b. the roofline model of
#    benchmarks/performance_model.py printed beside the measured s/step;
# 3. 20 steps at 32^3 on GPU and CPU, compared field by field; 3b. 2 MPI ranks sharing the
#    GPU against one process (5 steps, where mpiexec and mpi4py are installed);
# 4. a 128^3 Taylor-Green run for the time left, its series compared with the CPU's at
#    equal steps.
# Everything is written to $OUT (default ./gpu_check_out); the summary is printed last.
set -u
cd "$(dirname "$0")/.."
OUT=${OUT:-$PWD/gpu_check_out}
mkdir -p "$OUT"
export PYTHONPATH="$PWD/src${PYTHONPATH:+:$PYTHONPATH}"
# the project venv where there is one (make test creates it), else the machine's python3
if [ -x .venv/bin/python ]; then PY=${PYTHON:-.venv/bin/python}; else PY=${PYTHON:-python3}; fi
T0=$(date +%s)
elapsed() { echo $(( $(date +%s) - T0 )); }

if [ "${1:-}" = "--tiny" ]; then
    export NUMBA_ENABLE_CUDASIM=1
    BENCH="8"; BENCH32="8"; CMP_N=8; CMP_STEPS=2; SERIES_N=8; SERIES_S=5; CPU_STEPS=2
    BIG=""; TEST_ARGS="-k three_steps"; T_TEST=600; T_BENCH=600; BSTEPS="--steps 1 --repeats 1"
else
    export NUMBA_ENABLE_CUDASIM=0
    BENCH="64 128 256"; BENCH32="128"; CMP_N=32; CMP_STEPS=20; SERIES_N=128; SERIES_S=90
    CPU_STEPS=8; BIG=512; TEST_ARGS=""; T_TEST=200; T_BENCH=180; BSTEPS="--steps 5 --repeats 3"
    nvidia-smi > "$OUT/nvidia-smi.txt" 2>&1 || echo "no nvidia-smi" > "$OUT/nvidia-smi.txt"
fi

echo "== 1. CUDA tests ($(elapsed) s)"
timeout "$T_TEST" $PY -m pytest -q -p no:cacheprovider tests/test_cuda.py ${TEST_ARGS:+-k "${TEST_ARGS#-k }"} \
    > "$OUT/tests.txt" 2>&1
echo "tests exit $?: $(tail -1 "$OUT/tests.txt")"

echo "== 2. bench ($(elapsed) s)"
timeout "$T_BENCH" $PY -m sphles.cli bench --backend cuda --n $BENCH $BSTEPS \
    --json "$OUT/bench_f64.json" > "$OUT/bench_f64.txt" 2>&1
echo "bench float64 exit $?"
timeout 90 $PY -m sphles.cli bench --backend cuda --n $BENCH32 --precision float32 $BSTEPS \
    --json "$OUT/bench_f32.json" > "$OUT/bench_f32.txt" 2>&1
echo "bench float32 exit $?"
if [ -n "$BIG" ] && [ "$(elapsed)" -lt 330 ]; then
    FITS=$($PY - <<'PY'
from numba import cuda
free, total = cuda.current_context().get_memory_info()
print(1 if 600 * 512**3 < 0.95 * free else 0)
PY
)
    if [ "$FITS" = "1" ]; then
        timeout 150 $PY -m sphles.cli bench --backend cuda --n 512 --steps 2 --repeats 1 \
            --json "$OUT/bench_512.json" > "$OUT/bench_512.txt" 2>&1
        echo "bench 512^3 exit $?"
    else
        echo "512^3 does not fit in the free GPU memory" | tee "$OUT/bench_512.txt"
    fi
fi

echo "== 2b. roofline model beside the measured step ($(elapsed) s)"
timeout 120 $PY benchmarks/performance_model.py --n $BENCH --bench "$OUT/bench_f64.json" \
    "$OUT/bench_f32.json" > "$OUT/model.txt" 2>&1
echo "model exit $?"; grep "H100" "$OUT/model.txt"

echo "== 3. $CMP_N^3, $CMP_STEPS steps, GPU vs CPU ($(elapsed) s)"
timeout 100 $PY benchmarks/gpu_check.py compare --n $CMP_N --steps $CMP_STEPS \
    --json "$OUT/compare.json" > "$OUT/compare.txt" 2>&1
echo "compare exit $?"

MPIEXEC=$(command -v mpiexec || true)
[ -x .venv/bin/mpiexec ] && MPIEXEC=.venv/bin/mpiexec
if [ -n "$MPIEXEC" ] && $PY -c "import mpi4py" 2>/dev/null && [ "$(elapsed)" -lt 360 ]; then
    echo "== 3b. 2 MPI ranks on the GPU vs one process, $CMP_N^3, 5 steps ($(elapsed) s)"
    OV="case.n=$CMP_N run.backend=cuda"
    timeout 60 $PY tests/helpers/mpi_steps.py "$OUT/mpi1.npz" 5 $OV > "$OUT/mpi.txt" 2>&1
    timeout 90 "$MPIEXEC" -n 2 $PY tests/helpers/mpi_steps.py "$OUT/mpi2.npz" 5 $OV \
        >> "$OUT/mpi.txt" 2>&1
    $PY - "$OUT/mpi1.npz" "$OUT/mpi2.npz" >> "$OUT/mpi.txt" 2>&1 <<'PY'
import sys, numpy as np
a, b = np.load(sys.argv[1]), np.load(sys.argv[2])
print("mpi 2 ranks vs 1 on cuda: max rel diff",
      {k: float(np.abs(a[k] - b[k]).max() / np.abs(a[k]).max()) for k in ("v", "rho", "acc")},
      "ghosts", b["ghosts"].tolist())
PY
    echo "mpi exit $?"
else
    echo "== 3b. skipped: no mpiexec/mpi4py or no time" | tee "$OUT/mpi.txt"
fi

LEFT=$(( 420 - $(elapsed) ))
if [ "$LEFT" -ge 30 ]; then
    [ "$LEFT" -lt "$SERIES_S" ] && SERIES_S=$(( LEFT - 20 ))
    echo "== 4. $SERIES_N^3 run, ${SERIES_S} s on the GPU ($(elapsed) s)"
    timeout $(( SERIES_S + 60 )) $PY benchmarks/gpu_check.py series --n $SERIES_N \
        --seconds "$SERIES_S" --cpu-steps $CPU_STEPS --json "$OUT/series.json" \
        > "$OUT/series.txt" 2>&1
    echo "series exit $?"
else
    echo "== 4. skipped: no time left" | tee "$OUT/series.txt"
fi

echo "== summary ($(elapsed) s)"
tail -3 "$OUT/tests.txt"
grep -hE "^[0-9]+\^3|seconds per step|pair evaluations|B per particle|GPU memory" \
    "$OUT"/bench_*.txt
cat "$OUT/compare.txt" | tail -3
tail -1 "$OUT/mpi.txt"
cat "$OUT/series.txt"
