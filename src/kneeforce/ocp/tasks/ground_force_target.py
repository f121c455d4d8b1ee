"""Squat-to-stand that also matches a measured vertical ground force (``[task.ground_force_target]``).

The paper's task (:mod:`.squat_to_stand`: the static squat at rest at t = 0, standing at rest
at t_f, eq 29 or the study's terms) plus the tracking term of :mod:`.tracking`
(kneeforce.problem.goals.TrackingTerm) on the vertical ground force alone: weight x the mean
squared error of F_V in body weights.  The target (kneeforce.problem.target) is time-normalized
onto 0..t_f and scaled by the model's body weight; its value at each mesh point is that point's
reference.  Why (issue #23, docs/reproduction.md "Fig 3"): eq 29 over a fixed 1 s makes this
model launch (about 1.7 BW); a person rising from a squat pushes about 1 BW, and the rise that
has to do so shows what the launch does to the loads.
"""
from __future__ import annotations

import numpy as np

from ...problem.goals import TrackingTerm
from .base import register_task
from .squat_to_stand import SquatToStand
from .tracking import ground_force_errors


@register_task
class GroundForceTargetRise(SquatToStand):
    """Squat-to-stand with a tracking term of the vertical ground force."""

    name = "squat-to-stand with a ground-force target"

    def __init__(self, problem):
        super().__init__(problem)
        self.target = problem.ground_force_target()
        self.weight = problem.task.ground_force_target.weight

    @classmethod
    def applies(cls, problem) -> bool:
        return problem.task.ground_force_target is not None

    def goals(self) -> tuple:
        return (TrackingTerm(self.weight, self.duration, (), grf=True),)

    def target_force(self, t) -> np.ndarray:
        """The target vertical ground force (N) at the times ``t``."""
        return self.target.on(t, self.duration, self.problem.body.body_weight)

    def reference(self, fm, t) -> np.ndarray:
        return self.target_force(t)[None, :]

    def outputs(self, sol) -> dict:
        t = sol.raw.t
        return {**ground_force_errors(sol.optimal["grf_vertical_N"], self.target_force(t),
                                      self.problem.body.body_weight),
                "ground_force_target_file": str(self.target.path), "ground_force_target_weight": self.weight}

    def infeasible_hint(self) -> str:
        return super().infeasible_hint() + " (a lower task.ground_force_target.weight lets the ground force deviate)"
