"""Tests run in float64 (DESIGN.md: numerics are proven in double precision)."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

# JAX's persistent compilation cache is opt-in (JAX_COMPILATION_CACHE_DIR=.jax_cache make test): a
# rerun then loads what an earlier run compiled (tests/ksmg welding example: 156 s cold, 42 s
# warm), but from a clean clone, as in CI, it saved nothing (2-core VM, 2026-12-20, `make test`:
# 2115 s with it, the pip install included, 2028 s without; esns 1149 s against 952 s, docs 46 s
# against 79 s: writing the executables costs about what the hits inside one run save). When it
# is on, entries of ≥ 0.3 s are kept and the size cap makes JAX lock the folder (filelock), so the
# two test processes that `make test` runs at a time never read a half-written entry.
# The suite compiles with LLVM at -O0 (XLA's `--xla_backend_optimization_level=0`): XLA's own HLO
# passes are unchanged, only LLVM's machine-code optimisation is skipped, which is about half the
# CPU time of a compile-bound test (tests/esns/test_opt_levels.py: 96 s of CPU at the default
# level, 44 s at 0, 2-core VM, 2026-12-25) and the suite is compile-bound. Answers change by
# rounding only (LLVM contracts multiply-adds at the default level; no fast-math either way):
# tests/esns/test_compile_level.py compares, with a child process at the default level, eSNS
# answers of every method, kinematics and MJX dynamics — every discrete field equal, floats within
# a few hundred ulps, far inside every tolerance here. JCBP_TEST_XLA_DEFAULT=1 (`make test-all`
# sets it) runs the suite at the level users get. Child processes (notebooks, CLIs) inherit it.
TEST_OPT_FLAG = "--xla_backend_optimization_level=0"
if not os.environ.get("JCBP_TEST_XLA_DEFAULT") and "xla_backend_optimization_level" not in os.environ.get(
    "XLA_FLAGS", ""
):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {TEST_OPT_FLAG}".strip()

if os.environ.get("JAX_COMPILATION_CACHE_DIR"):  # absolute: notebook kernels run in other folders
    os.environ["JAX_COMPILATION_CACHE_DIR"] = os.path.abspath(os.environ["JAX_COMPILATION_CACHE_DIR"])
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.3")
    os.environ.setdefault("JAX_COMPILATION_CACHE_MAX_SIZE", str(4 << 30))

import jcbp  # noqa: E402,F401,I001  (first: it sets the XLA CPU flags, jcbp/_xla.py, before JAX starts)
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
