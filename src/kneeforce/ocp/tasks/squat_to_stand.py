"""Squat-to-stand (paper sections 4 and 4.1): from a static squat to standing at rest in t_f.

* t = 0: the static squat (:class:`~kneeforce.problem.constraints.InitialState`).  The body is
  at rest in the task's initial posture (kneeforce.ocp.boundary.rest_state: static
  optimization, eq 33, the activations that hold the forces and the excitations that hold
  those).
* t = t_f: standing at rest: the joint angles of the final posture (eq 31, FinalPosture; the
  coordinates the knee declares found, the contact location x_k, are free), zero velocities
  and accelerations (FinalRest), so that the vertical ground force equals body weight (eq 32),
  and steady musculotendon forces and activations (SteadyFinalState).
* The initial guess: a minimum-jerk joint motion from the squat to standing; forces,
  activations and the knee slide blended between the rest states at both ends.

:class:`PaperEnds` is the same task with the paper's terminal conditions only (eqs 31-32: the
posture and the body weight on the feet at t_f; velocities, accelerations and force rates free).
"""
from __future__ import annotations

import numpy as np

from ...model import musculotendon as mt
from ...problem.constraints import FinalBodyWeight, FinalPosture, FinalRest, InitialState, SteadyFinalState
from ...problem.definition import posture_z
from ..boundary import RestState, rest_state
from ..static import StaticOptimizer
from .base import Task, register_task


@register_task
class SquatToStand(Task):
    """Rest to rest: the static squat to standing (the paper's task)."""

    name = "squat-to-stand"
    #: what the initial state is, in messages and in the InitialState constraint
    initial_phase = "initial squat"

    def __init__(self, problem):
        super().__init__(problem)
        self._fm = self._optimizer = self._initial = self._final = None

    @classmethod
    def applies(cls, problem) -> bool:
        return True

    def _on(self, fm) -> None:
        """The rest states are those of one formulation (computed once for it)."""
        if fm is not self._fm:
            self._fm, self._optimizer, self._initial, self._final = fm, None, None, None

    def optimizer(self, fm) -> StaticOptimizer:
        self._on(fm)
        if self._optimizer is None:
            self._optimizer = StaticOptimizer(fm)
        return self._optimizer

    def initial_rest(self, fm) -> RestState:
        """The rest state at t = 0 (raises Infeasible if the posture cannot be held)."""
        self._on(fm)
        if self._initial is None:
            self._initial = self._initial_rest(fm)
        return self._initial

    def _initial_rest(self, fm) -> RestState:
        return rest_state(fm, self.problem.task.initial, 0.0, self.optimizer(fm), self.initial_phase)

    def final_rest(self, fm) -> RestState:
        """The rest state at t_f, standing (raises Infeasible if it cannot be held)."""
        self._on(fm)
        if self._final is None:
            self._final = rest_state(fm, self.problem.task.final, self.duration, self.optimizer(fm),
                                     "final standing posture")
        return self._final

    def check(self, fm) -> None:
        """The feasibility test of both end postures: two static optimizations."""
        self.initial_rest(fm), self.final_rest(fm)

    def final_coordinates(self, fm) -> dict[str, float]:
        """{coordinate: value} fixed at t_f (eq 31): every coordinate static optimization is
        given (the found ones, the knee's contact location, are free)."""
        coords = fm.coordinates
        zf = posture_z(coords, self.problem.task.final)
        return {n: float(zf[coords.index(n)]) for n in coords.given}

    def end_postures(self, fm) -> list:
        """The coordinates of the initial and final postures (the found ones are static
        optimization's to find)."""
        return [posture_z(fm.coordinates, p) for p in (self.problem.task.initial, self.problem.task.final)]

    def initial_state(self, fm) -> InitialState:
        return InitialState(self.initial_rest(fm).state(fm), f"the {self.initial_phase} at rest")

    def end_constraints(self, fm) -> tuple:
        return (self.initial_state(fm), FinalPosture(self.final_coordinates(fm)), FinalRest(), SteadyFinalState())

    def initial_guess(self, fm, t):
        """Minimum-jerk joint motion from the initial rest state to the final one; forces,
        activations and the knee slide blended between them."""
        r0, r1 = self.initial_rest(fm), self.final_rest(fm)
        T = self.duration
        s = t / T
        b = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
        bd = (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4) / T
        bdd = (60 * s - 180 * s ** 2 + 120 * s ** 3) / T ** 2
        muscles = fm.body.muscles
        n = len(t)
        a = r0.a + np.outer(b, r1.a - r0.a)
        z = r0.z + np.outer(b, r1.z - r0.z)
        X = fm.x_layout.join({"z": z, "zd": np.outer(bd, r1.z - r0.z),
                              "f": mt.normalized_forces(muscles, r0.F_mt + np.outer(b, r1.F_mt - r0.F_mt)),
                              "a": a}, rows=n)
        phi = z[:, fm.coordinates.index("phi_k")]
        Y = fm.y_layout.join({"zdd": np.outer(bdd, r1.z - r0.z),
                              "df": mt.normalized_forces(muscles, np.outer(bd, r1.F_mt - r0.F_mt)),
                              "u": np.clip(a, 0, 1), "S": (r0.S + b * (r1.S - r0.S))[:, None],
                              "alpha": np.array([fm.body.knee.patella.initial_guess(v) for v in phi])[:, None]},
                             rows=n)
        return X, Y

    def infeasible_hint(self) -> str:
        hint = (f"the end postures can be held at rest, so the likely cause is muscles too weak or too slow for "
                f"the rise in t_f = {self.duration:g} s")
        s, tau_fall = self.problem.solver, self.problem.body.activation.tau_fall
        h = self.duration / s.intervals
        if s.method == "collocation" and s.controls == "piecewise-constant" and s.excitation_nodes is None \
                and h > tau_fall:
            # measured: the default is infeasible at 4 intervals (0.25 s holds), solves at 10
            hint += (f", or a mesh too coarse for held excitations: each is held for {h:g} s, longer than "
                     f"tau_fall = {tau_fall:g} s (more solver.intervals)")
        return hint


class PaperEnds(SquatToStand):
    """Squat-to-stand with the paper's terminal conditions only: the final posture (eq 31) and
    the vertical ground force equal to body weight (eq 32) at t_f; the final velocities,
    accelerations and force rates are free and the activations need not be steady."""

    name = "squat-to-stand (eqs 31-32)"

    @classmethod
    def applies(cls, problem) -> bool:
        return False

    def end_constraints(self, fm) -> tuple:
        return (self.initial_state(fm), FinalPosture(self.final_coordinates(fm)), FinalBodyWeight())
