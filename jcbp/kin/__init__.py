"""jcbp.kin — robot models, forward kinematics, Jacobians, quaternion maps and the MJX bridge."""

from .dynamics import (
    bias_forces,
    collision_distances,
    collision_pairs,
    forward_dynamics,
    gravity_forces,
    inverse_dynamics,
    mass_matrix,
    mass_matrix_and_bias,
    mjx_model,
)
from .fk import (
    analytic_jacobian,
    batch_pose_and_jacobian,
    body_transforms,
    check_configuration,
    check_q,
    frame_jacobians,
    frame_pose,
    frame_poses,
    frame_transform,
    jacobian,
    jdot_qdot,
    pose_and_jacobian,
    reach,
)
from .model import PRISMATIC, REVOLUTE, ZOO, ModelFileError, Robot, compile_model, from_file, home, load
from .quat import (
    T,
    T_double_prime,
    T_prime,
    mat_to_quat,
    orientation_error,
    pose_error,
    quat_mul,
    quat_to_mat,
    skew,
)
from .scene import (
    OBSTACLE_TYPES,
    Obstacle,
    Scene,
    min_distance,
    named_distances,
    primitive_box_distance,
    scene_distances,
)
from .system import System, system_frame_pose, system_jacobian

__all__ = [name for name in dir() if not name.startswith("_")]
