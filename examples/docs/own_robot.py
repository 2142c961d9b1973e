# examples/docs/own_robot.py
import jax

jax.config.update("jax_enable_x64", True)
import numpy as np
import jcbp
from jcbp import kin

robot = kin.from_file("examples/own_robot/three_link.urdf")   # URDF or MJCF, through MuJoCo's compiler
robot.joint_names, robot.frame_names          # ('yaw', 'shoulder', 'elbow'); every link is a frame: … 'link3', 'tip'
kin.collision_pairs(robot)[1]   # unnamed geoms are named <robot>/<body>/<k>: ('three_link/base_link/0', 'three_link/link2/0'), …
scene = kin.Scene(kin.System((robot,)), (kin.Obstacle("ball", "sphere", (0.1,), pos=(0.0, -0.4, 0.3)),),
                  allow=())                    # allow=(("three_link/link3/0", "obstacle/ball"),) for an intended contact
q = np.array([0.0, 0.3, 0.6])
kin.named_distances(scene, q)                  # {('obstacle/ball', 'three_link/link1/0'): 0.25, …} [m], closest first
pos, quat = kin.frame_pose(robot, q, "tip")
assert ("three_link/base_link/0", "three_link/link1/0") not in kin.collision_pairs(robot)[1]  # the root link and its child
assert min(kin.named_distances(scene, q).values()) > 0
