"""jcbp.task — geometric primitives, constraints e(q, p, t), linearisation by autodiff, references
and bounds, trajectory profiles, and the Tab. 4.1 mapping of priority levels to solver problems (thesis Ch. 2-3, Sec. 4.3.2-4.3.3)."""

from .constraints import (
    EQUALITY,
    INEQUALITY,
    Constraint,
    Linearisation,
    angle_line_plane,
    cartesian_pose,
    check_against,
    coincident,
    coincident_frames,
    collision,
    equal_distances,
    evaluate,
    inside_sphere,
    joint_acceleration_limits,
    joint_position_limits,
    joint_target,
    joint_velocity_limits,
    linearise,
    link_position,
    link_velocity,
    parallel,
    point_distance,
    point_on_line,
    second_order,
    self_collision,
    signed_distance,
    tangent,
)
from .diagnose import (
    CONTRADICTION,
    DEPENDENT,
    REDUNDANT,
    SACRIFICED,
    UNREACHABLE,
    Diagnosis,
    Finding,
    diagnose,
)
from .geometry import Cylinder, Frame, Line, Plane, Point, Segment, Sphere, resolve
from .levels import CONTROLS, Gains, system_dynamics, to_problem
from .paths import circle_path, polyline_path, segment_path, star_path
from .profiles import sinusoidal, trapezoidal, trapezoidal_duration
from .references import (
    acceleration_lower_bound,
    acceleration_reference,
    acceleration_upper_bound,
    flacco_velocity_bound,
    velocity_lower_bound,
    velocity_reference,
    velocity_upper_bound,
)

__all__ = [name for name in dir() if not name.startswith("_")]
