"""Tasks: what the motion must do, beside the model and the goals of the problem.

A :class:`Task` supplies its horizon (``duration``), its end constraints (named objects,
kneeforce.problem.constraints: the initial state, the final posture, rest at the end ...),
the initial guess of a transcription, the goals it adds (a tracking term), the per-point
reference those read, and its outputs (summary.json extras).  Every solver reads a task
through this interface only, so a new task is a new module here (a subclass, registered with
:func:`register_task` if a problem's data select it) plus its data; the solvers are not
edited.  The package's tasks: squat-to-stand (:mod:`.squat_to_stand`, the paper's), the rise
from a chair (:mod:`.chair_rise`, ``[task.chair]``), squat-to-stand with a measured ground
force to match (:mod:`.ground_force_target`, ``[task.ground_force_target]``) and tracking a measured motion
(:mod:`.tracking`, ``kneeforce track``).
"""
from . import chair_rise, ground_force_target, squat_to_stand  # noqa: F401  (the package's tasks; each registers itself)
from .base import Task, register_task, task_for

__all__ = ["Task", "register_task", "task_for"]
