"""Tests run in float64 (DESIGN.md: numerics are proven in double precision)."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import jcbp  # noqa: E402,F401  (first: it sets the XLA CPU flags, jcbp/_xla.py, before JAX starts)
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
