"""XLA CPU setting applied when jcbp is imported (before JAX starts its CPU backend).

On the CPU, XLA's fusion emitters (the default in the jaxlib this project pins) compile MJX's
tree recursions into code that runs ~10³× slower than the classic emitters: batched MJX
kinematics of 1000 iiwa configurations took 2.7 s with them and 1.6 ms without (2-core x86_64,
jax 0.10.2; measured by benchmarks/kin_fk_jacobian.py). jcbp's own kinematics also runs faster
without them. So `--xla_cpu_use_fusion_emitters=false` is appended to XLA_FLAGS unless the user
set that flag or JCBP_KEEP_XLA_FLAGS=1, and only for jaxlib ≤ 0.10 (jaxlib 0.11 aborts on it). It
only takes effect if no JAX computation has run before `import jcbp`; otherwise a warning says so.

(`--xla_cpu_multi_thread_eigen=false`, which other JAX projects use against CPU hangs, is not set:
here it made the hang it is meant to cure — a vmapped Opt-eSNS solve of 2000 problems — happen
every time; `esns.solve` chunks large CPU batches instead, see jcbp/esns/solver.py.)
"""

import os
import warnings

FLAG = "--xla_cpu_use_fusion_emitters=false"


def _flag_known() -> bool:
    """jaxlib ≤ 0.10 knows the flag; 0.11 (met on the GPU machine) no longer does and aborts the
    process on an unknown XLA flag, so the flag is only set for the versions that take it."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        major, minor = (int(x) for x in version("jaxlib").split(".")[:2])
    except (PackageNotFoundError, ValueError):
        return False
    return (major, minor) <= (0, 10)


def configure():
    current = os.environ.get("XLA_FLAGS", "")
    if os.environ.get("JCBP_KEEP_XLA_FLAGS") or "xla_cpu_use_fusion_emitters" in current or not _flag_known():
        return
    try:
        from jax._src import xla_bridge

        started = bool(getattr(xla_bridge, "_backends", {}))
    except Exception:  # private API moved: assume not started
        started = False
    if started:
        warnings.warn(
            "jcbp was imported after JAX started its backend, so XLA_FLAGS could not get "
            f"{FLAG}; MJX dynamics on the CPU will be very slow. Import jcbp first, or set it yourself.",
            stacklevel=3,
        )
        return
    os.environ["XLA_FLAGS"] = f"{current} {FLAG}".strip()


def configure_gl():
    """MuJoCo offscreen rendering needs an OpenGL backend chosen before `import mujoco`: with no
    display (a server, CI) and no MUJOCO_GL set, use EGL (Mesa's software EGL works without a GPU).
    A user's MUJOCO_GL, or a display, is left alone."""
    import ctypes.util
    import sys

    if (
        sys.platform.startswith("linux")
        and not os.environ.get("MUJOCO_GL")
        and not os.environ.get("DISPLAY")
        and "mujoco" not in sys.modules
        and ctypes.util.find_library("EGL")
    ):
        # without libEGL, MUJOCO_GL=egl would make `import mujoco` fail (PyOpenGL finds no EGL)
        os.environ["MUJOCO_GL"] = "egl"
