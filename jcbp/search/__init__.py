"""jcbp.search — vectorised approach-motion search (thesis 5.2): many starts solved at once by an
eSNS CLIK on the task's t = 0 constraints, target selection, and collision-free approach paths."""

from .approach import Approach, ApproachResult, approach
from .ik import IK, IKError, IKOptions, IKResult, IKStatus, solve_ik
from .ksmg import approach_targets, plan_to_first, tracking_levels
from .planning import PLANNERS, Path, Trajectory, check_path, collision_free, densify, plan, time_parameterise
from .sampling import SAMPLERS, halton, joint_box, roberts, starts
from .select import CRITERIA, first_plannable, select, targets
from .track import track_ik

__all__ = [
    "Approach",
    "ApproachResult",
    "approach",
    "IK",
    "IKError",
    "IKOptions",
    "IKResult",
    "IKStatus",
    "solve_ik",
    "track_ik",
    "SAMPLERS",
    "halton",
    "joint_box",
    "roberts",
    "starts",
    "CRITERIA",
    "first_plannable",
    "select",
    "targets",
    "PLANNERS",
    "Path",
    "Trajectory",
    "check_path",
    "collision_free",
    "densify",
    "plan",
    "time_parameterise",
    "approach_targets",
    "plan_to_first",
    "tracking_levels",
]
