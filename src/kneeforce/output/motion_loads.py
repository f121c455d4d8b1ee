"""The results folder of an analysis along a measured motion (``kneeforce analyze``): what
kneeforce.analysis.motion_loads computed, written: the readings' trajectories,
filtered_motion.mot, measured_ground_force.csv (with a measured ground force), summary.json,
config.json, the figures and the animation."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..analysis.motion_loads import MEASURED_COLUMNS, READINGS, Analysis, measured_cop


def filtered_motion_text(a: Analysis) -> str:
    """filtered_motion.mot: the columns used, filtered and resampled, with the input's names
    and signs (angles in degrees, x_k in m)."""
    from ..io.storage import storage_text
    m = a.motion
    cols = {"time": m.t}
    for lab, rot in m.mapping.rotational.items():
        v = m.smoothed.values[lab]
        cols[lab] = np.degrees(v) if rot else v
    note = (f"kneeforce analyze: {m.file.path.name} filtered (cut-off {m.smoothed.cutoff_hz:g} Hz, 0 = none), "
            f"resampled at {m.smoothed.rate_hz:g} Hz; {m.mapping.convention} signs as in the input")
    return storage_text("kneeforce_filtered_motion", cols, True, [note])


def measured_grf_columns(a: Analysis, body_weight: float) -> dict:
    """measured_ground_force.csv: the measured and model vertical ground force (both feet);
    where the measured centre of pressure is applied, its moment about the MTP (N m), the
    centre of pressure from the MTP (m) and the MTP in the plates' frame (m)."""
    cols = {"time_s": a.motion.t, MEASURED_COLUMNS["vertical"]: a.grf_on_grid["vertical"],
            "grf_vertical_measured_bw": a.grf_on_grid["vertical"] / body_weight}
    if "horizontal" in a.grf_on_grid:
        cols[MEASURED_COLUMNS["horizontal"]] = a.grf_on_grid["horizontal"]
    if "moment" in a.grf_on_grid:
        cols.update({MEASURED_COLUMNS["moment"]: a.grf_on_grid["moment"],
                     "cop_x_measured_m": measured_cop(a.grf_on_grid),
                     "mtp_lab_x_m": a.mtp_lab[:, 0], "mtp_lab_y_m": a.mtp_lab[:, 1]})
    for r in READINGS:
        cols[f"grf_vertical_{r.key}_N"] = a.trajectories[r.stem]["grf_vertical_N"]
        cols[f"grf_vertical_{r.key}_bw"] = a.trajectories[r.stem]["grf_vertical_bw"]
    return cols


def write_analysis(folder: Path, problem, a: Analysis, settings: dict, figures: bool = True,
                   parallel: bool = False) -> None:
    """The results folder of an analysis (``folder`` exists): trajectories, filtered_motion.mot,
    summary.json, config.json, measured_ground_force.csv (with --grf), figures and animation;
    ``parallel``: the figures and the animation on two processors (kneeforce.run.fork.both:
    the same files; each is written atomically, so the folder is the same either way)."""
    from ..config.schema import to_plain
    from ..io.atomic import atomic_write_text, csv_text
    folder = Path(folder)
    for stem, traj in a.trajectories.items():
        traj.save(folder, stem)
    atomic_write_text(folder / "filtered_motion.mot", filtered_motion_text(a))
    if a.grf is not None:
        atomic_write_text(folder / "measured_ground_force.csv", csv_text(measured_grf_columns(a, problem.body.body_weight)))
    atomic_write_text(folder / "config.json", json.dumps(
        {"model": to_plain(problem.model), "settings": to_plain(problem.settings), "analysis": settings,
         "config_hash": problem.config_hash()}, indent=2, default=float))
    atomic_write_text(folder / "summary.json", json.dumps(a.summary, indent=2, sort_keys=True, default=float))
    if figures:
        from ..run.fork import both
        from .animation import write_animation
        from .figures import write_analysis_figures
        static = a.trajectories["static_optimization"]

        def animation():
            if not np.any(np.isnan(static["tibiofemoral_force_per_knee_N"])):
                write_animation(folder / "animation", problem.body, static)
        both(animation, lambda: write_analysis_figures(
            folder / "figures", static, a.grf_on_grid.get("vertical"),
            flagged=a.summary.get("consistency_flagged_frame_list_static", ()),
            thresholds=a.summary.get("residual_thresholds", {}).get("thresholds")), parallel=parallel)
