"""jcbp/_xla.py: the CPU flag only for jaxlib versions that know it (0.11 aborts on it)."""

import importlib.metadata

from jcbp import _xla


def test_fusion_emitter_flag_is_only_set_for_jaxlib_that_knows_it(monkeypatch):
    for version, known in (("0.10.2", True), ("0.6.0", True), ("0.11.2", False), ("1.0.0", False), ("dev", False)):
        monkeypatch.setattr(importlib.metadata, "version", lambda name, v=version: v)
        assert _xla._flag_known() is known, version
    monkeypatch.setattr(importlib.metadata, "version", lambda name: "0.11.2")
    monkeypatch.setenv("XLA_FLAGS", "--foo")
    monkeypatch.delenv("JCBP_KEEP_XLA_FLAGS", raising=False)
    _xla.configure()
    import os

    assert os.environ["XLA_FLAGS"] == "--foo"


def test_flag_is_appended_once_and_a_user_setting_wins(monkeypatch):
    import os

    from jax._src import xla_bridge

    monkeypatch.setattr(importlib.metadata, "version", lambda name: "0.10.2")
    monkeypatch.delenv("JCBP_KEEP_XLA_FLAGS", raising=False)
    monkeypatch.setattr(xla_bridge, "_backends", {})  # as before JAX starts
    monkeypatch.setenv("XLA_FLAGS", "--foo")
    _xla.configure()
    assert os.environ["XLA_FLAGS"].split() == ["--foo", _xla.FLAG]
    _xla.configure()
    assert os.environ["XLA_FLAGS"].split() == ["--foo", _xla.FLAG]  # nothing appended twice
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true")
    _xla.configure()
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=true"  # the user's setting wins
