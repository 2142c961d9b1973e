"""`print_trace(fn, calls)`: record a `jax.profiler` trace of `calls` calls of fn and print, per
process (device streams, host threads), its span and the 15 events with the most time per call."""

from __future__ import annotations

import collections
import gzip
import json
import tempfile
from pathlib import Path

import jax
import numpy as np


def print_trace(fn, calls: int, n: int = 15):
    with tempfile.TemporaryDirectory() as d:
        with jax.profiler.trace(d, create_perfetto_trace=True):
            for _ in range(calls):
                fn()
        files = sorted(Path(d).rglob("perfetto_trace.json.gz"))
        if not files:
            print("  (no perfetto trace written)")
            return
        data = json.loads(gzip.open(files[-1]).read())
    events = data["traceEvents"] if isinstance(data, dict) else data
    procs = {e["pid"]: e["args"]["name"] for e in events if e.get("ph") == "M" and e.get("name") == "process_name"}
    tot = collections.defaultdict(lambda: [0.0, 0])
    span = collections.defaultdict(lambda: [np.inf, -np.inf])
    for e in events:
        if e.get("ph") != "X" or "dur" not in e:
            continue
        p = procs.get(e["pid"], str(e["pid"]))
        k = (p, e["name"][:90])
        tot[k][0] += e["dur"]
        tot[k][1] += 1
        s = span[p]
        s[0], s[1] = min(s[0], e["ts"]), max(s[1], e["ts"] + e["dur"])
    by_proc = collections.defaultdict(list)
    for (p, name), (d, c) in tot.items():
        by_proc[p].append((d, c, name))
    for p, rows in by_proc.items():
        busy, count = sum(d for d, _, _ in rows), sum(c for _, c, _ in rows)
        lo, hi = span[p]
        print(
            f"  process {p}: span {(hi - lo) / 1e3 / calls:.3f} ms per call, summed event time "
            f"{busy / 1e3 / calls:.3f} ms, {count / calls:.0f} events per call"
        )
        for d, c, name in sorted(rows, reverse=True)[:n]:
            print(f"    {d / 1e3 / calls:9.3f} ms/call  {c / calls:7.1f}×/call  {name}")
