# examples/docs/scene_search.py
import jax

jax.config.update("jax_enable_x64", True)
import jcbp
from jcbp import kin, plot, search
from jcbp.cases import iiwa_star

sys_ = iiwa_star.system()
levels, gains = iiwa_star.task_levels(sys_, kin.home(sys_.robots[0]))
q, qd, t = iiwa_star.state(sys_, 0.0)
scene = kin.Scene(sys_, (kin.Obstacle("ball", "sphere", (0.1,), pos=(0.5, 0.3, 0.5)),))
kin.named_distances(scene, q)                      # {(geom a, geom b): signed distance [m]}, closest first
ap = search.Approach(sys_, [[levels[0][0]]], scene=scene)   # the task's t = 0 constraints, limits hard
res = ap(search.starts(sys_, 256, jax.random.key(0), "halton"))    # 256 starts in one vmapped loop
best = search.targets(res, criterion="distance", tol=1e-2)          # valid, ranked, de-duplicated
path = search.plan(scene, q, best[0], planner="rrtconnect")          # OMPL, MuJoCo C validity
traj = search.time_parameterise(path)                                # within q̇_max, q̈_max
try:
    frames = plot.render(scene, traj.q, frames=8)                    # MuJoCo offscreen (EGL): (8, H, W, 3)
except RuntimeError as err:                                          # no OpenGL: plot.animate draws with matplotlib
    print(err)
assert len(best) > 0 and search.check_path(scene, traj.q) > 0
