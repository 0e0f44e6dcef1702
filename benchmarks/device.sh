#!/usr/bin/env bash
# The GPU benchmark batch, as run on the lent device (one call per group, see reports/benchmarks.md).
#
#   bash benchmarks/device.sh OUT_DIR STAGE...      STAGE in: design profile hinge peers sweep mjx tune
#                                                   design-big profile-1e6 mjx-big kernel sweep-pallas
#                                                   sweep-pallas-coupled sweep-model-free tune-rest ptx
#                                                   kernel-1e6 sweep-mf-pallas kernel-dec
#                                                   tune-rest-fast (no equal-wall-time search) io
#                                                   ptx-split kernel-dec-split io-d2h
#                                                   sweep-maps sweep-maps-rows sweep-mf-copy sweep-parts
#                                                   summary-micro sweep-maps-big sweep-mf-writers
#                                                   sweep-maps-million sweep-mf-shm
#
# Run from the repository root on a machine whose Python lacks mujoco / pydantic / control: the
# wheels in .whl/ and .whl_extra/ (cp312; how to fetch them: reports/benchmarks.md) are installed
# into /tmp/site first. Every stage has its own time limit and log, so one slow stage cannot take
# the others' results with it.
set -u
OUT=${1:?usage: device.sh OUT_DIR STAGE...}
shift
mkdir -p "$OUT"
if ! python3 -c "import mujoco, pydantic, control" 2>/dev/null; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site \
    .whl/*.whl .whl_extra/*.whl || exit 1
  export PYTHONPATH=/tmp/site:$PWD
else
  export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
fi
{ nvidia-smi --query-gpu=name,memory.total,clocks.max.sm,driver_version --format=csv; nproc;
  python3 -c "import jax; print(jax.__version__, jax.devices())"; } > "$OUT/machine.txt" 2>&1
cat "$OUT/machine.txt"
for stage in "$@"; do
  t0=$(date +%s)
  case $stage in
    design) timeout 200 python3 benchmarks/bench_design.py --sizes 1000 1000000 10000000 --repeats 3 \
              --cap-python-control 1000 --cap-numpy 100000 --out "$OUT/design.json" ;;
    profile) timeout 150 python3 benchmarks/bench_profile.py --size 1000000 10000000 --repeats 3 \
              --out "$OUT/profile.json" ;;
    hinge) timeout 150 python3 benchmarks/bench_hinge.py --batch 1000 10000 100000 1000000 --steps 1000 \
              --repeats 2 --json "$OUT/hinge.json" ;;
    peers) timeout 150 python3 benchmarks/bench_peers.py --sizes 1000000 --hinge-sizes 100000 --steps 500 \
              --cap 100000 --hinge-cap 1000 --repeats 2 --json "$OUT/peers.json" ;;
    sweep) timeout 100 python3 benchmarks/bench_sweep.py --repeat 2 ;;
    sweep-pallas) timeout 240 python3 benchmarks/bench_sweep.py --repeat 2 --backend pallas ;;
    sweep-pallas-coupled) timeout 120 python3 benchmarks/bench_sweep.py --repeat 2 --backend pallas \
              --controllers coupled ;;
    sweep-model-free) timeout 90 python3 benchmarks/bench_sweep.py --repeat 2 --controllers model_free \
              --designs 4194304 --chunk-size 1048576 ;;
    kernel) timeout 220 python3 benchmarks/bench_kernel.py --sizes 1000000 10000000 --repeats 3 \
              --controllers decoupling model_free coupled --out "$OUT/kernel.json" ;;
    mjx) timeout 320 python3 benchmarks/bench_mjx.py --out "$OUT" --batches 1024 4096 16384 65536 \
              --batches64 1024 4096 16384 65536 --ticks 1000 --c-procs "$(nproc)" --c-ticks 2000 ;;
    design-big) timeout 140 python3 benchmarks/bench_design.py --sizes 1000000 10000000 --repeats 3 \
              --cap-python-control 300 --cap-numpy 30000 --out "$OUT/design.json" ;;
    profile-1e6) timeout 90 python3 benchmarks/bench_profile.py --size 1000000 --repeats 3 \
              --out "$OUT/profile.json" ;;
    mjx-big) timeout 140 python3 benchmarks/bench_mjx.py --out "$OUT" --batches 16384 65536 --batches64 16384 \
              --c-procs "$(nproc)" --c-ticks 2000 --ticks 1000 ;;
    tune) timeout 190 python3 benchmarks/bench_tune.py --starts 6 --iters 60 --lr 0.3 --patience 30 \
              --out "$OUT/bench_tune_gpu.md" ;;
    sweep-mf-pallas) timeout 90 python3 benchmarks/bench_sweep.py --repeat 2 --controllers model_free \
              --designs 4194304 --chunk-size 1048576 --backend pallas ;;
    kernel-dec) timeout 150 python3 benchmarks/bench_kernel.py --sizes 1000000 --repeats 5 \
              --controllers decoupling --out "$OUT/kernel_dec.json" ;;
    kernel-1e6) timeout 200 python3 benchmarks/bench_kernel.py --sizes 1000000 --repeats 5 \
              --controllers decoupling coupled model_free --out "$OUT/kernel.json" ;;
    tune-rest-fast) timeout 290 python3 benchmarks/bench_tune.py --starts 6 --iters 60 --lr 0.3 --patience 30 \
              --max-random 1 --cases coupled_exact decoupling coupled_paper --out "$OUT/bench_tune_gpu2.md" ;;
    ptx) timeout 240 python3 benchmarks/kernel_ptx.py --size 1000000 --variants --out "$OUT/kernel_ptx.json" ;;
    tune-rest) timeout 380 python3 benchmarks/bench_tune.py --starts 6 --iters 60 --lr 0.3 --patience 30 \
              --cases coupled_exact decoupling coupled_paper --out "$OUT/bench_tune_gpu2.md" ;;
    kernel-dec-split) timeout 170 python3 benchmarks/bench_kernel.py --sizes 1000000 --repeats 5 \
              --controllers decoupling --split --out "$OUT/kernel_dec_split.json" ;;
    ptx-split) timeout 330 python3 benchmarks/kernel_ptx.py --size 1000000 --split --only placement_n6_p2_K \
              --out "$OUT/kernel_ptx_split.json" ;;
    io-d2h) timeout 60 python3 benchmarks/bench_io.py --rows 1048576 --columns 28 --no-disk --repeat 3 \
              --out "$OUT/io_d2h.json" ;;
    # eighth session: the decoupling sweep kept as on-device maps (run.rows = false), then the same
    # sweep with rows (JAX's persistent cache in /tmp/jaxcache: the second compiles nothing new)
    sweep-maps) JAX_COMPILATION_CACHE_DIR=/tmp/jaxcache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0 \
              timeout 300 python3 benchmarks/bench_sweep.py --config sweeps/million_maps.toml --backend pallas \
              --designs 33554432 --chunk-size 2097152 --parts --repeat 3 ;;
    sweep-maps-rows) JAX_COMPILATION_CACHE_DIR=/tmp/jaxcache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0 \
              timeout 200 python3 benchmarks/bench_sweep.py --config sweeps/million_maps.toml --backend pallas \
              --designs 8388608 --chunk-size 2097152 --rows true --repeat 2 ;;
    # model-free rows, 16 chunks of 2^20: the default copy, pinned host memory, pinned + float32
    sweep-mf-copy) set -f; for mode in columns pinned pinned-f32; do
              f32=; [ "$mode" = pinned-f32 ] && f32="--float32 w0_* zeta_* alpha* pole_error_* ctrb_*"
              UAVLAND_SWEEP_COPY=${mode%-f32} timeout 100 python3 benchmarks/bench_sweep.py --repeat 2 \
                --controllers model_free --designs 16777216 --chunk-size 1048576 $f32; done; set +f ;;
    # model-free rows into RAM (/dev/shm) instead of the disk, 4 and 8 writers, then onto the disk
    sweep-mf-shm) df -h /dev/shm /tmp; free -g | head -2
              for w in 4 8; do TMPDIR=/dev/shm UAVLAND_SWEEP_WRITERS=$w timeout 100 python3 benchmarks/bench_sweep.py \
              --repeat 2 --controllers model_free --designs 16777216 --chunk-size 1048576; done
              UAVLAND_SWEEP_WRITERS=4 timeout 100 python3 benchmarks/bench_sweep.py --repeat 2 --controllers model_free \
              --designs 16777216 --chunk-size 1048576 ;;
    sweep-maps-million) timeout 200 python3 benchmarks/bench_sweep.py --config sweeps/million_maps.toml \
              --backend pallas --repeat 3 ;;
    summary-micro) timeout 100 python3 benchmarks/bench_summary.py --designs 2097152 --repeat 5 ;;
    sweep-maps-big) JAX_COMPILATION_CACHE_DIR=/tmp/jaxcache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0 \
              timeout 240 python3 benchmarks/bench_sweep.py --config sweeps/million_maps.toml --backend pallas \
              --designs 134217728 --chunk-size 4194304 --repeat 3 ;;
    # model-free rows, 16 chunks of 2^20, the default copy (pinned on a GPU): 4, 8 and 16 writers
    sweep-mf-writers) for w in 4 8 16; do UAVLAND_SWEEP_WRITERS=$w timeout 100 python3 benchmarks/bench_sweep.py \
              --repeat 2 --controllers model_free --designs 16777216 --chunk-size 1048576; done ;;
    sweep-parts) timeout 200 python3 benchmarks/bench_sweep.py --repeat 3 --backend pallas --parts ;;
    io) timeout 150 python3 benchmarks/bench_io.py --rows 1048576 --columns 28 --threads 1 4 8 16 \
              --compressions none snappy --disk-MB 4096 --repeat 2 --out "$OUT/io.json" ;;
    *) echo "unknown stage $stage"; continue ;;
  esac > "$OUT/$stage.log" 2>&1
  echo "== $stage: exit $? in $(( $(date +%s) - t0 )) s"
  tail -n 25 "$OUT/$stage.log"
done
