"""The optimal control problem as data (paper section 4): task, objective, bounds, solver.

The solvers read everything from a :class:`Problem`; nothing about the task is a constant
inside them.  Defaults: ``data/default_problem.toml``.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field, fields
from functools import cached_property

from ..config.parameters import ModelParameters
from ..config.schema import ParameterError, build, spec, to_plain
from ..model.body import Body
from .constraints import PathConstraint, path_constraints
from .goals import OBJECTIVE_KINDS, ExcitationRateRegularization, Goal, ObjectiveTerm, Regularization, goal_class

#: gradients of the shooting NLP: exact integrator sensitivities (IPOPT) or the paper's forward
#: differences (SLSQP)
SHOOTING_GRADIENTS = ("sensitivity", "forward-difference")
#: default objective.tracking_weight (kneeforce track): tight tracking, see README
TRACKING_WEIGHT = 1e6


@dataclass(frozen=True)
class Posture:
    """Joint angles (rad; degrees in files): ankle dorsiflexion, knee and hip flexion."""
    ankle_dorsiflexion: float = field(metadata=spec("rad", ge=-0.6, le=0.8))
    knee_flexion: float = field(metadata=spec("rad", ge=0.0, le=2.1))
    hip_flexion: float = field(metadata=spec("rad", ge=-0.3, le=2.4))


#: allowed chair heights (m): from a low stool to a bar stool's lower range; whether the thighs of
#: a given model reach the seat with the feet on the floor in the initial posture is checked by
#: Problem.check (kneeforce.model.seat.reachable_heights)
CHAIR_HEIGHT = spec("m", ge=0.30, le=0.65, doc="seat surface above the floor")


@dataclass(frozen=True)
class Chair:
    """The seat of a rise from a chair (kneeforce.model.seat).  Defaults and sources:
    ``data/default_chair.toml``; a study sets ``[task.chair] height = ...``."""
    height: float = field(metadata=CHAIR_HEIGHT)
    natural_frequency: float = field(metadata=spec("Hz", gt=0.5, le=50.0, doc="seated body on the seat"))
    damping_ratio: float = field(metadata=spec("1", ge=0.0, le=2.0, doc="of the seated body on the seat"))
    clamp_sharpness: float = field(metadata=spec("1", ge=5.0, le=1000.0, doc="of the smooth clamp that keeps "
                                                 "the damping from pulling"))
    contact_fraction: float = field(metadata=spec("1", ge=0.0, le=0.8, doc="contact point from the hip, "
                                                  "fraction of the thigh length"))
    tissue_depth: float = field(metadata=spec("m", ge=0.0, le=0.2, doc="femur axis to the thigh's underside"))
    smoothing: float = field(metadata=spec("m", gt=0.0, le=0.01, doc="softplus length of the force law"))
    seat_off_threshold: float = field(metadata=spec("N", gt=0.0, le=100.0, doc="seat force below which the "
                                                    "thighs are off the seat"))


#: default weight of a ground-force target (x the mean squared error in BW^2): see README
GROUND_FORCE_TARGET_WEIGHT = 100.0


@dataclass(frozen=True)
class GroundForceTarget:
    """A measured vertical ground force the rise must also match (``[task.ground_force_target]``;
    kneeforce.ocp.tasks.ground_force_target): ``file``, a packaged target's name or an OpenSim
    Storage file (kneeforce.problem.target; relative to the study file), time-normalized onto
    0..t_f; ``weight`` x its mean squared error (BW^2) joins the objective."""
    file: str
    weight: float = field(default=GROUND_FORCE_TARGET_WEIGHT, metadata=spec("1", gt=0, le=1e8,
                                                                            doc="x the mean squared error, BW^2"))


@dataclass(frozen=True)
class Task:
    initial: Posture
    final: Posture
    duration: float = field(metadata=spec("s", gt=0.1, le=10.0, doc="fixed final time t_f"))
    # rising from a chair: the seat carries part of the weight until seat-off; the initial
    # posture's knee flexion is then found so the thighs rest on the seat (ocp.boundary)
    chair: Chair | None = None
    # the rise also matches a measured vertical ground force (a tracking term of it alone)
    ground_force_target: GroundForceTarget | None = None


@dataclass(frozen=True)
class Objective:
    """J = integral of sum_i w_i (F_i/F0_i)^2 dt (paper eq 29, w = 1) by default; ``kind``
    names one other term, ``term`` composes several ([[objective.term]] tables)."""
    kind: str | None = field(default=None, metadata={"choices": OBJECTIVE_KINDS})
    weights: dict[str, float] = field(default_factory=dict, metadata=spec("1", ge=0, le=1e3))
    term: list[ObjectiveTerm] | None = None
    # A small penalty on the (scaled) accelerations, tendon-force rates and excitations: the
    # trapezoidal defects leave node-to-node oscillations of these algebraic variables (and the
    # last node's excitation) undetermined by the paper's objective.
    regularization: float = field(default=1e-4, metadata=spec("1", ge=0, le=1.0))
    # weight (s^2) of the integral of sum_i (du_i/dt)^2 dt added by the collocation with free
    # excitations: it removes the node-to-node alternation of the excitations that the
    # trapezoidal activation defects leave undetermined (kneeforce.ocp.collocation,
    # Collocation.excitation_rate_matrix); 0 turns it off
    excitation_rate_regularization: float = field(default=1e-5, metadata=spec("s^2", ge=0, le=1.0))
    # ``kneeforce track`` only: weight of the tracking term (kneeforce.problem.goals.TrackingTerm),
    # weight x (the joint angles' mean squared error in rad^2 + the vertical ground force's mean
    # squared error in body weights^2, with --grf), beside the muscle-stress term(s) above
    tracking_weight: float = field(default=TRACKING_WEIGHT, metadata=spec("1", ge=0, le=1e8,
                                                             doc="kneeforce track: weight of the tracking term"))

    def validate(self, path: str) -> None:
        where = f"{path}." if path else ""
        if self.term is not None and (self.kind is not None or self.weights):
            raise ParameterError(f"{where}term: give objective.kind (and weights) or [[objective.term]] tables, "
                                 f"not both")

    def term_list(self) -> list[ObjectiveTerm]:
        """The terms: the ``term`` tables, or the one term ``kind`` names (with ``weights``)."""
        if self.term is not None:
            return list(self.term)
        c = goal_class(self.kind or "muscle_stress_squared")
        return [ObjectiveTerm(c.kind, 1.0, c.Options(weights=dict(self.weights)))]

    def goals(self) -> tuple[Goal, ...]:
        """The goal objects: the terms, then the two regularizations."""
        return (*(t.goal() for t in self.term_list()), Regularization(self.regularization),
                ExcitationRateRegularization(self.excitation_rate_regularization))

    def muscle_names_used(self) -> set[str]:
        return {n for t in self.term_list() for n in getattr(t.options, "weights", {})}


#: collocation's transcriptions of the free excitations (Solver.controls)
CONTROLS = ("piecewise-constant", "mesh-points")


@dataclass(frozen=True)
class MeshRefinement:
    """``solver.mesh_refinement``: refine the collocation's mesh until every interval's estimated
    local error is at most ``tolerance`` or the next mesh would have more than ``max_intervals``
    intervals (kneeforce.ocp.mesh); ``solver.intervals`` is the first mesh."""
    tolerance: float = field(metadata=spec("1", gt=0, lt=1, doc="largest estimated local error of a state "
                                           "over one interval, relative to the state's scale"))
    max_intervals: int = field(default=400, metadata=spec("1", ge=4, le=2000))


@dataclass(frozen=True)
class Solver:
    method: str = field(default="collocation", metadata={"choices": ("collocation", "shooting")})
    transcription: str = field(default="trapezoidal", metadata={"choices": ("trapezoidal", "hermite-simpson")})
    intervals: int = field(default=50, metadata=spec("1", ge=4, le=2000))
    tolerance: float = field(default=1e-6, metadata=spec("1", gt=0, lt=1))
    max_iterations: int = field(default=3000, metadata=spec("1", ge=1, le=100000))
    shooting_nodes: int = field(default=11, metadata=spec("1", ge=3, le=101))
    shooting_gradient: str = field(default="sensitivity", metadata={"choices": SHOOTING_GRADIENTS})
    # the paper's control parameterization inside collocation: excitations linear between K
    # equally spaced nodes (absent: free excitations at every mesh point)
    excitation_nodes: int | None = field(default=None, metadata=spec("1", ge=2, le=1001))
    # collocation's free excitations (without excitation_nodes): "piecewise-constant", one
    # excitation per mesh interval, held over it, the activations integrated exactly over it
    # (eq 21 is affine in a at constant u); "mesh-points", a value at every mesh point with
    # the activations collocated like the other states, whose trapezoidal defects leave a
    # node-to-node alternation of the excitations undamped (issue #23)
    controls: str = field(default="piecewise-constant", metadata={"choices": CONTROLS})
    cop_within_foot: bool = True
    compressive_contact: bool = True
    # collocation only: refine the mesh from ``intervals`` by its estimated error (absent: one
    # solve on the uniform mesh of ``intervals``)
    mesh_refinement: MeshRefinement | None = None

    def validate(self, path: str) -> None:
        where = f"{path}." if path else ""
        if self.excitation_nodes is not None and self.excitation_nodes > self.intervals + 1:
            raise ParameterError(f"{where}excitation_nodes: must be >= 2 and <= intervals + 1 = {self.intervals + 1}, "
                                 f"got {self.excitation_nodes}")
        m = self.mesh_refinement
        if m is not None and self.method != "collocation":
            raise ParameterError(f"{where}mesh_refinement: refines the collocation's mesh; method must be "
                                 f"collocation, got {self.method}")
        if m is not None and m.max_intervals < self.intervals:
            raise ParameterError(f"{where}mesh_refinement.max_intervals: must be >= intervals = {self.intervals} "
                                 f"and <= 2000, got {m.max_intervals}")


@dataclass(frozen=True)
class ProblemSettings:
    task: Task
    objective: Objective
    solver: Solver


@dataclass(frozen=True)
class Problem:
    """Model parameters + task + objective + solver settings: what every solver reads (the
    goals, kneeforce.problem.goals; the path constraints, kneeforce.problem.constraints; the
    task's end conditions, kneeforce.ocp.tasks)."""
    model: ModelParameters
    settings: ProblemSettings

    @property
    def task(self) -> Task:
        return self.settings.task

    @property
    def objective(self) -> Objective:
        return self.settings.objective

    @property
    def solver(self) -> Solver:
        return self.settings.solver

    @cached_property
    def body(self):
        """The musculoskeletal model of these parameters (built once per problem)."""
        return Body(self.model, chair=self.task.chair)

    def check(self) -> "Problem":
        """Cross-checks of the settings against the model (each term's options, by its kind)."""
        terms = self.objective.term_list()
        for i, t in enumerate(terms):
            where = f"objective.term[{i}]" if self.objective.term is not None else "objective"
            goal_class(t.kind).check(t.options, self.model, where)
        self._check_objective_not_zero(terms)
        if self.task.chair is not None:
            self._check_chair()
        if self.task.ground_force_target is not None:
            self._check_ground_force_target()
        return self

    @property
    def goals(self) -> tuple[Goal, ...]:
        """The objective's goals (kneeforce.problem.goals): the study's terms and the regularizations."""
        return self.objective.goals()

    @property
    def path_constraints(self) -> tuple[PathConstraint, ...]:
        """The path constraints (kneeforce.problem.constraints) of the solver settings."""
        return path_constraints(self.solver)

    def _check_objective_not_zero(self, terms) -> None:
        """At least one term weighs something: with every term's weight 0 (or, for a muscle term,
        every muscle's) the objective is its small regularization alone, which does not say how
        the muscles share the load."""
        def zero(t):
            if t.weight == 0:
                return "weight", "weight 0"
            return goal_class(t.kind).zero(t.options, self.model)
        found = [zero(t) for t in terms]
        if not all(found):
            return
        if len(terms) > 1:
            raise ParameterError("objective.term: every term is zero (weight 0, or weight 0 for every muscle), so "
                                 "nothing but the regularization is minimized; give one a weight > 0")
        where = "objective.term[0]" if self.objective.term is not None else "objective"
        key, what = found[0]
        raise ParameterError(f"{where}.{key}: the objective's only term has {what}, so nothing but the "
                             f"regularization is minimized; give it a weight > 0")

    def _check_chair(self) -> None:
        """The thighs reach the seat with the feet on the floor in the initial posture."""
        from ..model.seat import SEATED_MAX_KNEE, reachable_heights
        p = self.task.initial
        low, high = reachable_heights(self.body, p.ankle_dorsiflexion, p.hip_flexion)
        low, high = max(low, CHAIR_HEIGHT["ge"]), min(high, CHAIR_HEIGHT["le"])
        h = self.task.chair.height
        if not low < h < high:
            raise ParameterError(f"task.chair.height: must be > {low:.3f} m and < {high:.3f} m for this model "
                                 f"(the thighs on the seat, the feet on the floor at ankle dorsiflexion "
                                 f"{math.degrees(p.ankle_dorsiflexion):g} deg, the knee flexed at most "
                                 f"{math.degrees(SEATED_MAX_KNEE):.0f} deg), got {h:g}")

    def _check_ground_force_target(self) -> None:
        """The target file reads (its columns and values); not with a chair."""
        if self.task.chair is not None:
            raise ParameterError("task.ground_force_target: not with [task.chair] (a target is for the "
                                 "squat-to-stand rise)")
        self.ground_force_target()

    def ground_force_target(self):
        """The task's target as read (kneeforce.problem.target.GroundForceTargetData), or None."""
        from .target import read_target
        g = self.task.ground_force_target
        return None if g is None else read_target(g.file)

    def hashed_config(self) -> dict:
        """The configuration that config_hash covers: model and settings as plain SI values."""
        settings = to_plain(self.settings)
        if settings["task"].get("chair") is None:   # no chair: the hash of the tasks before chairs
            settings["task"].pop("chair", None)
        if settings["solver"].get("mesh_refinement") is None:   # no refinement: the hash of the
            settings["solver"].pop("mesh_refinement", None)     # solvers before it
        target = settings["task"].pop("ground_force_target", None)   # none: the hash of the tasks before it
        if target is not None:       # the target's values, not where its file is
            data = self.ground_force_target()
            settings["task"]["ground_force_target"] = {
                "weight": target["weight"], "time": data.time.tolist(), "grf_vertical_bw": data.grf_vertical_bw.tolist()}
        if settings["objective"].get("tracking_weight") == TRACKING_WEIGHT:   # the default: the hash
            settings["objective"].pop("tracking_weight", None)                # of the objectives before tracking
        return {"model": _without_unset_body_keys(to_plain(self.model)), "settings": settings}

    def config_hash(self) -> str:
        """SHA-256 of the complete, validated configuration (SI values)."""
        blob = json.dumps(self.hashed_config(), sort_keys=True, default=float).encode()
        return hashlib.sha256(blob).hexdigest()

    def with_solver(self, **changes) -> "Problem":
        """This problem with solver settings changed, validated as a study's ``[solver]``
        section is: ParameterError names the setting and its allowed range or values."""
        from dataclasses import replace
        solver = build(Solver, {**to_plain(self.solver), **changes})
        return replace(self, settings=replace(self.settings, solver=solver))


#: the name of Problem before tasks were a layer (kneeforce.ocp.tasks), kept for scripts
SquatToStandProblem = Problem


def _without_unset_body_keys(model: dict) -> dict:
    """The plain model without the keys that came after the hashes of earlier versions, where
    they are unset (no subject; a segment's COM on its line; the paper's rolling-sliding knee,
    whose pin data play no part): those hashes stay valid."""
    if model["knee"]["kind"] == "rolling-sliding":
        model["knee"].pop("kind")
        model["knee"].pop("hinge")
    body = model["body"]
    if body.get("subject") is None:
        body.pop("subject", None)
    for seg in body["segments"].values():
        if seg.get("com_offset") == 0.0:
            seg.pop("com_offset")
    return model


def posture_z(coordinates, posture: Posture, **values) -> list[float]:
    """The independent coordinates of a posture, in the order of ``coordinates`` (a body's
    kneeforce.model.coordinates.Coordinates): each joint angle of ``posture`` by its
    coordinate's column stem (ankle_dorsiflexion, knee_flexion, hip_flexion), any other from
    ``values`` by name (e.g. ``x_k=0.01``), else 0 (the foot flat; a found coordinate, the
    knee's contact location, is then found by static optimization)."""
    angles = {c.name: getattr(posture, c.column) for c in coordinates if c.column in {f.name for f in fields(Posture)}}
    return coordinates.vector({**angles, **values})
