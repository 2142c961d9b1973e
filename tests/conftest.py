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
if os.environ.get("JAX_COMPILATION_CACHE_DIR"):  # absolute: notebook kernels run in other folders
    os.environ["JAX_COMPILATION_CACHE_DIR"] = os.path.abspath(os.environ["JAX_COMPILATION_CACHE_DIR"])
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.3")
    os.environ.setdefault("JAX_COMPILATION_CACHE_MAX_SIZE", str(4 << 30))

import jcbp  # noqa: E402,F401,I001  (first: it sets the XLA CPU flags, jcbp/_xla.py, before JAX starts)
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
