"""jcbp.phrc — Q-LMPVIC (Roveda et al. 2022) and its MBRLC baseline on a simulated pHRC testbed.

Modules: `human` (simulated users, population), `testbed` (1-DoF impedance at 1 kHz, eq. 1-7),
`models` (ensemble, actor, critic as plain pytrees), `sontag` (split (11)-(13), V_L (32), Sontag (31),
bounds (87)), `cem` (Alg. 2), `qlmpvic` (Alg. 3: jitted act/train), `mbrlc` (baseline), `session`
(closed-loop sessions, vmap over users), `metrics`, `experiments` (CLI `jcbp phrc ...`).
"""

from . import cem, human, mbrlc, metrics, models, qlmpvic, session, sontag, testbed

__all__ = ["cem", "human", "mbrlc", "metrics", "models", "qlmpvic", "session", "sontag", "testbed"]
