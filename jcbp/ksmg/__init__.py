"""jcbp.ksmg — tasks as files (thesis 2.3, 5.1-5.4): the KSMG task language (Context, Motion
Description, Constraints, Stop Condition), the action/element API (LaserTracing, Welding,
Deburring), scene files (TOML) and the pipeline behind `jcbp run scene.toml task.task`
(approach search → OMPL approach path → process motion with joint limits and collision avoidance →
optional retreat)."""

from .actions import Deburring, LaserTracing, Welding, deburring_surface
from .lang import Task, TaskFileError, load_tasks, parse_tasks
from . import scenefile
from .values import Edge, Namespace, Rectangle

__all__ = [
    "Deburring",
    "Edge",
    "scenefile",
    "LaserTracing",
    "Namespace",
    "Rectangle",
    "Task",
    "TaskFileError",
    "Welding",
    "deburring_surface",
    "load_tasks",
    "parse_tasks",
]
