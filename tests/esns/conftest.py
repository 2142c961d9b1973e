"""Each test module's compiled executables are released when it ends (`jax.clear_caches()`).

With the suite's -O0 compile (tests/conftest.py) the eSNS folder's single process, after ~150 tests
of compiled solvers, crashed in XLA's CPU compiler (segfault in backend_compile_and_load, at
tests/esns/test_task_levels.py, twice in a row; the module alone passes). Releasing each module's
executables keeps the process's JIT code small; modules share few compiled functions, so little is
recompiled."""

import jax
import pytest


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_code():
    yield
    jax.clear_caches()
