"""Strict test setup: float64 on, warnings are errors (pyproject), derandomised hypothesis."""

import contextlib
import os

# Before jax is imported anywhere: float64 everywhere in tests, CPU only, quiet.
os.environ.setdefault("JAX_ENABLE_X64", "1")
os.environ.setdefault("JAX_PLATFORMS", "cpu")
# in-process CLI tests must not turn on the persistent compilation cache for the whole worker
os.environ["UAVLAND_COMPILE_CACHE"] = "off"
# Test-only code generation: XLA's CPU backend with its legacy (LLVM IR) fusion emitters instead of
# the newer MLIR fusion emitters. Most of the suite's time is XLA compiling distinct programs; the
# legacy emitters compile them in about half the CPU time (test_rollout.py: 89-97 s -> 54 s of CPU on a
# 2-core x86 CPU, jax 0.10.2) and run them no slower. Both emitters generate IEEE float64 code with
# fast-math off (XLA's CPU default, not changed here); they may differ in the order of a fused
# reduction and in the polynomial of an elementwise function (exp, tanh, ...), i.e. in the last bits
# (measured: at most 3e-12 relative on 20 s paper rollouts of all three controllers); the suite's
# tolerances are set above rounding, and its checks of bit-equality compare two programs compiled the
# same way.
# Set UAVLAND_TEST_CODEGEN=default to run the suite with XLA's default code generation.
TEST_XLA_FLAG = "--xla_cpu_use_fusion_emitters=false"
if os.environ.get("UAVLAND_TEST_CODEGEN", "").strip().lower() != "default":
    _flags = os.environ.get("XLA_FLAGS", "")
    if TEST_XLA_FLAG.split("=")[0] not in _flags:
        os.environ["XLA_FLAGS"] = f"{_flags} {TEST_XLA_FLAG}".strip()

import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

import uavland_jax  # noqa: E402

# float64 and the XLA CPU flag (uavland_jax/runtime.py; the flag counts before any backend
# starts), whatever the import did
uavland_jax.configure()

# Test-only: JAX's persistent compilation cache in a fresh folder of this process (removed at exit),
# every program kept. Many tests trace the same program again through a new jit (a design, a sweep
# chunk at the same sizes); jit's in-memory cache is keyed by the function object and misses those,
# the persistent cache is keyed by the program and serves them without compiling: the executable is
# the one compiled before, so results are bit-identical (test_sweep_summary.py: 141 s -> 78 s of
# CPU). One folder per process: two pytest-xdist workers never share a folder (JAX writes its
# entries unlocked). UAVLAND_TEST_CACHE=off compiles everything afresh.
if os.environ.get("UAVLAND_TEST_CACHE", "").strip().lower() not in ("0", "off", "false", "no"):
    import atexit
    import shutil
    import tempfile

    import jax

    _cache = tempfile.mkdtemp(prefix="uavland-tests-xla-")
    atexit.register(shutil.rmtree, _cache, ignore_errors=True)
    jax.config.update("jax_compilation_cache_dir", _cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)

# Test-only: XLA with most of its optimisations off (`jax_disable_most_optimizations`: LLVM at -O0,
# no expensive passes) in the modules and tests whose time is compiling programs that then run
# briefly (MJX programs of a few thousand ticks, gradients of short rollouts, Pallas kernels):
# `pytestmark = pytest.mark.usefixtures("quick_compiles")` for a module,
# `usefixtures("quick_compiles_test")` for one test. The same float64 operations in less optimised
# machine code, so the same results to rounding (those tests compare against MuJoCo C, finite
# differences or another program at tolerances far above it), in less compile time. Measured in CPU
# seconds of the pytest process on a 2-core x86 CPU, jax 0.10.2: test_arm_mjx.py 113 s -> 95 s,
# test_experiment.py 69 s -> 59 s, test_cli_paper.py 134 s -> 114 s, test_tuning_objective.py 134 s
# -> 105 s, test_placement_kernel.py (Pallas' interpreter) 201 s -> 144 s. Not for a test of
# bit-equality between two programs (they may round differently at -O0), nor where the programs run
# long (test_sweep_mjx.py, 4 s MJX rollouts: 160 s -> 157 s; test_environment_mjx.py: 117 s -> 113
# s) nor for the whole suite, whose hinge-level rollouts run ~3.7x slower so. jit's in-memory caches
# do not key on the flag (the persistent cache does: its key holds the compile options), so they are
# cleared when the flag goes off again: no program compiled under it is reused by a later test, whose
# bit-equality checks may compare it with one compiled optimised.
@contextlib.contextmanager
def _most_optimizations_off(off: bool = True):
    import jax

    before = jax.config.read("jax_disable_most_optimizations")
    jax.config.update("jax_disable_most_optimizations", off)
    try:
        yield
    finally:
        jax.clear_caches()
        jax.config.update("jax_disable_most_optimizations", before)


@pytest.fixture
def optimized():
    """XLA's optimisations on for one test of a `quick_compiles` module (a bit-equality check)."""
    with _most_optimizations_off(False):
        yield


@pytest.fixture(scope="module")
def quick_compiles():
    with _most_optimizations_off():
        yield


@pytest.fixture
def quick_compiles_test():
    with _most_optimizations_off():
        yield


# Compile time trips hypothesis deadlines; CI must be reproducible.
settings.register_profile(
    "ci", derandomize=True, deadline=None, max_examples=40,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", deadline=None, max_examples=200)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
