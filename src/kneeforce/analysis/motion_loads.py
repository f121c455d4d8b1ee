"""Knee loads along a measured motion (``kneeforce analyze``): read and smooth an OpenSim
motion, map it onto the planar model (kneeforce.motion), and run the readings of static
optimization on it; the measured ground force, if given, is compared with the model's.

A *reading* is one way of running static optimization along the motion; each gives one
trajectory (``<stem>.csv/.npz/.json``) and its summary keys (``peak_<output>_<key>_bw`` ...).
``READINGS`` lists them: the inverse-dynamics reading (the measured velocities and
accelerations; the contact location x_k free) is ``static_optimization``, the quasi-static
one (each posture held at rest) ``quasistatic_optimization``.  Both carry residual actuators
on the HAT and reserve torques at the joints (kneeforce.ocp.static, with ``actuators``), so
that every frame has a solution; their columns and their verdict against published thresholds
(kneeforce.analysis.consistency) say how far the motion and the model agree.  With a measured
ground force the inverse-dynamics reading applies it to the feet (the residuals are then what
the kinematics cannot explain beside it); where the plates give their centre of pressure and
the motion places its feet in the plates' frame (:func:`mtp_in_lab`), the measured moment
about the MTP too (the toe torque S is then the measured one, the residual moment takes the
rest); without one the ground force is found.  This module computes the analysis;
kneeforce.output.motion_loads writes its results folder.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Callable

import numpy as np

from ..config.schema import spec
from .consistency import consistency_summary, load_thresholds
from ..motion.filter import Smoothed, smooth
from ..motion.grf import MeasuredGRF, on_grid
from ..motion.mapping import MAPPED, PELVIS, Mapping, chain_closure, mapping_for
from ..motion.read import MotionFileError, StorageFile, read_storage_file
from ..problem.definition import Task
from ..results.summary import peaks, share, subject_summary
from ..results.trajectory import Trajectory
from ..version import versions

#: the low-pass cut-off's allowed range (--cutoff of kneeforce analyze and track, kneeforce.track's
#: ``cutoff``; below the file's Nyquist frequency too, kneeforce.motion.filter.check_cutoff)
CUTOFF = spec("Hz", ge=0, le=1000, doc="low-pass cut-off, 0 = no filter")


#: a motion's duration (s): task.duration's range, the horizons the model takes.  Both ``analyze``
#: and ``track`` refuse a motion of MIN_DURATION_S or less (the filter asks more at a low
#: cut-off: motion.filter.MIN_CUTOFF_PERIODS); ``track`` also one longer than MAX_DURATION_S
_DURATION = {f.name: f.metadata for f in fields(Task)}["duration"]
MIN_DURATION_S, MAX_DURATION_S = _DURATION["gt"], _DURATION["le"]
#: the columns that place the pelvis origin in the recording's lab (m), read beside the mapping's
#: (filtered as they are) to place the feet under the plates (mtp_in_lab, with pelvis_tilt)
PELVIS_TRANSLATION = ("pelvis_tx", "pelvis_ty")
#: measured_ground_force.csv's column of each measured axis an inverse-dynamics reading applies
#: (kneeforce static --along of an analysis folder reads them back)
MEASURED_COLUMNS = {"horizontal": "grf_horizontal_measured_N", "vertical": "grf_vertical_measured_N",
                    "moment": "grf_moment_mtp_measured_Nm"}
#: below this measured vertical force (N) the feet have no centre of pressure: the plates' contact
#: threshold (commonly 10-20 N above zero, kneeforce.motion.grf); cop_x_measured_m is 0 there
#: and such frames are left out of the centre of pressure's comparison
COP_MIN_VERTICAL_N = 20.0


@dataclass
class MeasuredMotion:
    """A motion on the model's coordinates: z, z', z'' (K x len(MAPPED), SI, columns named by
    motion.mapping.MAPPED) on the uniform grid t."""
    file: StorageFile
    mapping: Mapping
    smoothed: Smoothed
    t: np.ndarray
    z: np.ndarray
    zd: np.ndarray
    zdd: np.ndarray
    x_k_measured: bool
    chain_closure_rad: float | None = None

    def on(self, coordinates) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """z, z', z'' in the order of a model's ``coordinates`` (Coordinates; by name)."""
        return tuple(coordinates.select(v, MAPPED) for v in (self.z, self.zd, self.zdd))

    @property
    def x_k_guess(self) -> np.ndarray | None:
        """The file's x_k (K,), the start of the contact search, if it has one."""
        return self.z[:, MAPPED.index("x_k")] if self.x_k_measured else None


def load_motion(path, side=None, convention=None, cutoff=6.0, rate=None, body=None,
                flat_foot=False) -> MeasuredMotion:
    """Read, check, filter (``cutoff`` Hz, 0 = none), differentiate and resample (``rate`` Hz,
    default the file's) a motion file, mapped onto ``body`` (kneeforce.model.body.Body, for its
    HAT's lumbar share and its ankle offset; None: the default body's: motion.mapping) and,
    with ``flat_foot``, the foot held flat (motion.mapping.Mapping.with_foot_flat: optimal
    control's reference).  Raises motion.read.MotionFileError or motion.filter.FilterError."""
    f = read_storage_file(path)
    duration = float(f.time[-1] - f.time[0])
    if not duration > MIN_DURATION_S:
        raise MotionFileError(f"{f.path.name}: the motion lasts {duration:g} s; it must last more than "
                              f"{MIN_DURATION_S:g} s (the shortest horizon the model takes, task.duration)")
    m = mapping_for(f, side, convention, body)
    if flat_foot:
        m = m.with_foot_flat()
    raw = {lab: f.column(lab, rot) for lab, rot in m.rotational.items()}
    if PELVIS in raw and all(lab in f.labels() for lab in PELVIS_TRANSLATION):
        raw.update({lab: f.column(lab, False) for lab in PELVIS_TRANSLATION})
    sm = smooth(f.time, raw, cutoff, rate)
    return MeasuredMotion(f, m, sm, sm.t, m.z(sm.values), m.z(sm.d1, True), m.z(sm.d2, True), bool(m.terms["x_k"]),
                          chain_closure(m, sm.values))


def mtp_in_lab(body, motion: MeasuredMotion) -> np.ndarray | None:
    """The model's MTP in the recording's lab (K, 2: x anterior, y up, m), where the plates
    give their centre of pressure, or None when the motion has no pelvis_tx, pelvis_ty and
    pelvis_tilt: then the feet cannot be placed under the plates.

    Derived from the recording's own coordinates, down the chain the motion mapping reads: the
    hip centre in the lab is the pelvis origin (pelvis_tx, pelvis_ty) plus the hip from it
    (``body.hip_in_pelvis``: the subject's model's, or the default pelvis's) turned by
    pelvis_tilt; the MTP is that hip less the planar model's hip from its MTP at the mapped
    coordinates (thigh, shank and foot turned as kneeforce.motion.mapping turns them: the foot
    by its recorded angle; x_k the file's, else the knee's passive path).  The model is anchored
    at the hip rather than at a foot point of the subject's model: the HAT, most of the mass,
    then stands where the recording puts it, and the moment arms of its weight and of the
    measured centre of pressure about the MTP are taken from the same point.

    Assumptions: the recording's ground frame is the plates' (OpenSim expresses both in
    ground: x anterior, y up, one origin); the sagittal projection (pelvis_list and
    pelvis_rotation taken as 0: a hip 8 cm off the midline moves 7 mm at 5 deg of pelvis
    rotation); both legs in the read side's posture, as the lumped model has them; the MTP is
    the model's pivot, placed frame by frame where the chain puts it (a foot that lifts or
    slides moves it; the model's MTP itself does not move), its height the chain's too (not
    taken on the floor: the horizontal force's moment about it counts).  Against OpenSim's MTP
    joint in the recordings' poses (tests/test_kinematics_opensim.py): within 2.4 mm in the
    gait10dof walk, 1.4 cm in subject 6's squat to 60 deg of knee flexion and 3.0 cm at its
    105 deg (the planar knee and the subject's part in deep flexion)."""
    import casadi as ca
    values = motion.smoothed.values
    if not all(lab in values for lab in (*PELVIS_TRANSLATION, PELVIS)):
        return None
    coords = body.coordinates
    z = np.array(motion.on(coords)[0], float)
    if "x_k" in coords.names and not motion.x_k_measured:
        phi = z[:, coords.index("phi_k")]
        grid = np.linspace(phi.min(), phi.max() + 1e-9, 41)
        z[:, coords.index("x_k")] = np.interp(phi, grid, [body.knee.passive_x_k(float(p)) for p in grid])
    zs = body.symbols["z"]
    hip_fn = ca.Function("hip", [zs], [ca.vertcat(*body.skeleton.frames(body.skeleton.q_from_z(zs))["hat"][0])])
    hip_model = np.array(hip_fn.map(len(z))(z.T)).T
    tilt, (hx, hy) = values[PELVIS], body.hip_in_pelvis
    hip_lab = np.c_[values["pelvis_tx"] + np.cos(tilt) * hx - np.sin(tilt) * hy,
                    values["pelvis_ty"] + np.sin(tilt) * hx + np.cos(tilt) * hy]
    return hip_lab - hip_model


def measured_cop(ground: dict) -> np.ndarray:
    """The measured centre of pressure from the MTP (m, + anterior; ``ground`` an analysis's
    grid with "moment"): the measured moment about the MTP over the measured vertical force,
    as the model's cop_x_m is S / F_V; 0 where the vertical force is below COP_MIN_VERTICAL_N."""
    F_V = ground["vertical"]
    contact = F_V >= COP_MIN_VERTICAL_N
    return np.where(contact, ground["moment"] / np.where(contact, F_V, 1.0), 0.0)


def reading_optimizer(problem, ground: dict | None = None):
    """The readings' static optimizer: residual and reserve actuators, and the measured ground
    force's axes (``ground``: motion.grf.on_grid's {axis: (K,) N}, and "moment" about the MTP,
    N m, where analyze placed the feet) applied to the feet (also kneeforce static --along of
    an analysis folder, which reproduces its readings)."""
    from ..ocp.static import GROUND_AXES, StaticOptimizer
    axes = tuple(a for a in GROUND_AXES if a in (ground or {}))
    return StaticOptimizer(problem, actuators=True, ground=axes)


def inverse_dynamics_reading(problem, motion: MeasuredMotion, optimizer=None, ground: dict | None = None) -> Trajectory:
    """Static optimization on the measured coordinates, velocities and accelerations, the
    contact location x_k free (started at the file's x_k if it has one, else on the passive
    path), with residual and reserve actuators and, given ``ground`` (motion.grf.on_grid's
    {axis: (K,) N} on motion.t; "moment", N m about the MTP, applied too where it has it, and
    the measured centre of pressure then a column, ``cop_x_measured_m``), the measured ground
    force on the feet (``optimizer``, if given, built for the same axes).  x_k's velocity and
    acceleration are the file's where it has x_k (kneeforce's own files), else zero: the gait
    models have no knee translation of their own, and the femur's millimetres along the
    plateau are then taken as quasi-static."""
    from ..run.readings import static_optimization
    z, zd, zdd = motion.on(problem.body.coordinates)
    so = optimizer if optimizer is not None else reading_optimizer(problem, ground)
    measured = np.column_stack([ground[a] for a in so.ground]) if so.ground else None
    out = static_optimization(problem, motion.t, z, zd, zdd, x_k_guess=motion.x_k_guess, optimizer=so,
                              ground=measured)
    if "moment" in so.ground:
        out.columns["cop_x_measured_m"] = measured_cop(ground)
    return out


def quasistatic_reading(problem, motion: MeasuredMotion, optimizer=None, ground: dict | None = None) -> Trajectory:
    """Static optimization in each measured posture held at rest (zero velocities and
    accelerations), with residual and reserve actuators: the paper's Fig 5 caption reading.
    A measured ground force belongs to the motion, not to the postures at rest: ``ground`` is
    not applied."""
    from ..run.readings import static_optimization
    z, _, _ = motion.on(problem.body.coordinates)
    so = optimizer if optimizer is not None else reading_optimizer(problem)
    out = static_optimization(problem, motion.t, z, x_k_guess=motion.x_k_guess, optimizer=so)
    out.meta["kind"] = "quasistatic_optimization"
    return out


@dataclass(frozen=True)
class Reading:
    stem: str                   # file stem of its trajectory
    key: str                    # summary.json key part: peak_<output>_<key>_bw
    run: Callable               # (problem, MeasuredMotion, optimizer, ground) -> Trajectory
    measured_ground: bool       # applies a measured ground force


READINGS = (Reading("static_optimization", "static", inverse_dynamics_reading, True),
            Reading("quasistatic_optimization", "quasistatic", quasistatic_reading, False))


@dataclass
class Analysis:
    motion: MeasuredMotion
    trajectories: dict                              # reading stem -> Trajectory
    grf: MeasuredGRF | None = None
    grf_on_grid: dict = field(default_factory=dict)   # vertical, horizontal (N), moment (N m, MTP) on motion.t
    summary: dict = field(default_factory=dict)
    mtp_lab: np.ndarray | None = None               # (K, 2) m: the MTP in the plates' frame (mtp_in_lab)
    cop_note: str | None = None                     # whether the measured centre of pressure is applied, why not


class AnalysisFailed(RuntimeError):
    """No frame of the motion has a static solution."""


def analyze(problem, motion: MeasuredMotion, grf: MeasuredGRF | None = None, cutoff: float = 6.0,
            parallel: bool = False) -> Analysis:
    """Every reading along ``motion``; raises AnalysisFailed if a reading solves no frame.
    ``parallel``: the two readings on two processors (kneeforce.run.fork.both; the command
    line's choice: the same results, in about the time of the longer reading)."""
    from ..run.fork import both
    grid = on_grid(grf, motion.t, cutoff) if grf is not None else {}
    grid, mtp, note = _with_measured_moment(problem.body, motion, grid) if grid else (grid, None, None)
    optimizers = {False: reading_optimizer(problem)}     # built once, shared by the readings that need it
    if grid:
        optimizers[True] = reading_optimizer(problem, grid)

    def reading(r: Reading):
        ground = grid if r.measured_ground else None
        return lambda: r.run(problem, motion, optimizers[bool(ground)], ground)
    trajs = dict(zip((r.stem for r in READINGS), both(*(reading(r) for r in READINGS), parallel=parallel)))
    for r in READINGS:
        if np.all(np.isnan(trajs[r.stem]["tibiofemoral_force_per_knee_N"])):
            raise AnalysisFailed(f"{r.stem}: no frame of the motion has a static solution")
    a = Analysis(motion, trajs, grf, grid, mtp_lab=mtp, cop_note=note)
    a.summary = summarize_analysis(problem, a)
    return a


def _with_measured_moment(body, motion: MeasuredMotion, grid: dict) -> tuple[dict, np.ndarray | None, str]:
    """(the grid with "moment", the measured moment about the MTP, N m, where it can be
    placed; the MTP in the lab or None; the summary's note on it).  The moment about the
    ground origin moves to the MTP at (x, y): M_MTP = M_origin - (x F_V - y F_H)."""
    origin = grid.get("moment_origin")
    grid = {k: v for k, v in grid.items() if k != "moment_origin"}
    if origin is None:
        return grid, None, ("not applied: the plates give no centre of pressure (<prefix>_px, _py and _vx; "
                            "--grf-columns names forces only); the centre of pressure is the model's, within the foot")
    mtp = mtp_in_lab(body, motion)
    if mtp is None:
        return grid, None, (f"not applied: the motion has no {', '.join(PELVIS_TRANSLATION)} and {PELVIS}, so its "
                            "feet cannot be placed under the plates; the centre of pressure is the model's, within "
                            "the foot")
    M = origin - (mtp[:, 0] * grid["vertical"] - mtp[:, 1] * grid["horizontal"])
    return {**grid, "moment": M}, mtp, (
        "applied: the measured moment about the MTP, placed in the plates' frame from pelvis_tx, pelvis_ty, "
        "pelvis_tilt and the leg's chain (kneeforce.analysis.motion_loads.mtp_in_lab); the residual moment takes "
        "what the kinematics cannot explain")


def _with_key(name: str, key: str) -> str:
    """peak_tibiofemoral_force_bw -> peak_tibiofemoral_force_static_bw (the unit stays last)."""
    for unit in ("_time_s", "_bw", "_N"):
        if name.endswith(unit):
            return f"{name[:-len(unit)]}_{key}{unit}"
    return f"{name}_{key}"


def _peak_external_force(a: Analysis, traj: Trajectory, r: Reading) -> float:
    """The largest ground force on the feet (N, magnitude): the measured one where a reading
    applies it, else the model's."""
    g = a.grf_on_grid if (a.grf_on_grid and r.measured_ground) else {
        "vertical": traj["grf_vertical_N"], "horizontal": traj["grf_horizontal_N"]}
    return float(np.nanmax(np.hypot(g["vertical"], g.get("horizontal", 0.0))))


def summarize_analysis(problem, a: Analysis) -> dict:
    """summary.json of an analysis: the settings, the convention used, and per reading the
    peaks (``peak_<output>_<key>_bw``, ``_N``, ``_time_s``), the contact force's shares and the
    frames without a solution, the residual and reserve actuators against their thresholds
    (analysis.consistency); with a measured ground force, the comparison."""
    m, body = a.motion, problem.body
    out = {"kind": "analysis", "motion_file": m.file.path.name, "frames": int(len(m.t)),
           "coordinate_convention": m.mapping.convention, "side": m.mapping.side or "unsuffixed",
           "coordinate_mapping": m.mapping.describe(), "cutoff_hz": m.smoothed.cutoff_hz,
           "rate_hz": m.smoothed.rate_hz, "file_rate_hz": m.smoothed.file_rate_hz,
           "duration_s": float(m.t[-1] - m.t[0]), "x_k_from_file": m.x_k_measured,
           "chain_closure_max_deg": None if m.chain_closure_rad is None else float(np.degrees(m.chain_closure_rad)),
           "body_weight_N": body.body_weight, **subject_summary(problem), "config_hash": problem.config_hash(),
           "versions": versions()}
    for r in READINGS:
        tr = a.trajectories[r.stem]
        st = tr.meta.get("stats", {})
        out.update({_with_key(k, r.key): v for k, v in peaks(tr, body).items()})
        out[f"{r.key}_elastic_frames"] = len(st.get("elastic_frames", []))
        out[f"{r.key}_failed_frames"] = len(st.get("failed_frames", []))
        out[f"{r.key}_max_bound_excess"] = st.get("max_bound_excess", 0.0)
        out[f"{r.key}_max_bound_deficit"] = st.get("max_bound_deficit", 0.0)
        for part in ("ligament", "gravity_inertia", "muscle"):
            out[f"{part}_share_of_contact_{r.key}"] = share(tr, part)
        out[f"measured_grf_applied_{r.key}"] = bool(a.grf_on_grid) and r.measured_ground
        out[f"measured_cop_applied_{r.key}"] = "moment" in a.grf_on_grid and r.measured_ground
        out.update(consistency_summary(body, tr, r.key, _peak_external_force(a, tr, r)))
    out["residual_thresholds"] = load_thresholds()
    if a.grf is not None:
        bw = body.body_weight
        meas = a.grf_on_grid["vertical"]
        out["measured_grf_combination"] = a.grf.combination
        out["measured_grf_columns"] = {k: [f"{c:g} x {lab}" for lab, c in v] for k, v in a.grf.columns.items()}
        out["peak_vertical_grf_measured_bw"] = float(np.max(meas) / bw)
        for r in READINGS:
            model = a.trajectories[r.stem]["grf_vertical_N"]
            ok = np.isfinite(model)
            out[f"vertical_grf_rms_difference_{r.key}_bw"] = float(np.sqrt(np.mean((model[ok] - meas[ok]) ** 2)) / bw)
        out["measured_cop"] = a.cop_note
        if "moment" in a.grf_on_grid:
            out.update(_cop_summary(problem.body, a))
    return out


def _cop_summary(body, a: Analysis) -> dict:
    """The measured centre of pressure against each reading's (m from the MTP, RMS over the
    frames in contact, measured vertical force >= COP_MIN_VERTICAL_N, that have a solution), the
    frames in contact where it lies beyond the model's foot (behind the heel or ahead of the
    MTP), and the MTP's range in the plates' frame."""
    cop = measured_cop(a.grf_on_grid)
    contact = a.grf_on_grid["vertical"] >= COP_MIN_VERTICAL_N
    out = {"measured_cop_outside_foot_frames": int(np.sum(contact & ((cop < body.heel_x) | (cop > 0.0)))),
           "mtp_lab_x_min_m": float(a.mtp_lab[:, 0].min()), "mtp_lab_x_max_m": float(a.mtp_lab[:, 0].max()),
           "mtp_lab_y_min_m": float(a.mtp_lab[:, 1].min()), "mtp_lab_y_max_m": float(a.mtp_lab[:, 1].max())}
    for r in READINGS:
        model = a.trajectories[r.stem]["cop_x_m"]
        ok = contact & np.isfinite(model)
        out[f"cop_rms_difference_{r.key}_m"] = float(np.sqrt(np.mean((model[ok] - cop[ok]) ** 2))) if ok.any() else None
    return out
