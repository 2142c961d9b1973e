# examples/docs/closed_loop.py
import jax

jax.config.update("jax_enable_x64", True)
import jcbp
from jcbp import cases, kin, sim
from jcbp.cases import iiwa_star

sys_ = iiwa_star.system()
levels, gains = iiwa_star.task_levels(sys_, kin.home(sys_.robots[0]))
q, qd, t = iiwa_star.state(sys_, 0.0)
ro = sim.Rollout(sys_, levels, T=0.001, control="acceleration", method="fast", overrides=gains,
                 metric="mass", u_ref=sim.damping_reference(20.0, "acceleration"))   # integrator="rk4" too
log, (q_end, qd_end, t_end) = ro(q, steps=500)    # one jitted lax.scan; log.q, log.e, log.scales, log.status …
rep = cases.report(cases.run(cases.get("3.4.1-A").build(short=True), repeats=1))   # `jcbp reproduce 3.4.1-A --short`
assert log.q.shape == (500, 7) and float(log.scales.min()) >= 0.0 and "max_abs_e_final" in rep
