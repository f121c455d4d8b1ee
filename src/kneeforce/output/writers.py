"""Everything written beside the trajectories of a results folder.

``write_outputs(folder, ...)`` (called by ``kneeforce run`` inside the temporary results
folder, or on a saved folder to re-render it) writes::

    figures/<name>.png, .svg        paper Figs 3-7, joint angles, muscles (figures.FIGURES)
    animation.gif (.mp4)            stick figure + knee close-up (animation.py)
    opensim/motion.mot, states.sto, controls.sto   (opensim.py)
    validation.json                 predictions beside published data (analysis.validate, validation.py)
    report.html                     self-contained (report.py; its validation table is validation.json's)
"""
from __future__ import annotations

from pathlib import Path

from ..results import folder as results
from ..results.folder import load_problem
from .report import write_report


def write_outputs(folder, problem=None, optimal=None, static=None, summary=None, figures=True, animation=True,
              opensim=True, report=True, validation=True, quasistatic=None, parallel: bool = False) -> dict:
    """Write figures, animation, OpenSim files, validation.json and report.html into ``folder``;
    what is not given is read from the folder (trajectories, summary; the model from config.json).
    ``parallel``: the figures drawn on a second processor while the rest is written
    (kneeforce.run.fork.both: the same files; the report, which embeds them, comes after).
    Returns {"figures": {...}, "animation": [...], "opensim": [...], "validation": [...], "report": path}."""
    folder = Path(folder)
    if optimal is None or summary is None:
        o, s, m = results.load(folder)
        optimal = o if optimal is None else optimal
        static = s if static is None else static
        summary = m if summary is None else summary
    if quasistatic is None:
        quasistatic = results.load_quasistatic(folder)
    out = {}
    body = (problem or load_problem(folder)).body if (animation or opensim) else None
    from ..run.fork import both

    def draw():
        from .figures import write_figures
        return write_figures(folder / "figures", optimal, static, quasistatic=quasistatic)

    def the_rest():
        if animation:
            from .animation import write_animation
            out["animation"] = write_animation(folder / "animation", body, optimal)
        if opensim:
            from .opensim import write_opensim
            out["opensim"] = write_opensim(folder / "opensim", optimal, tibiofemoral=body.knee.joint)
        if validation:
            out["validation"] = _write_validation(folder, problem, optimal, static, summary)
    if figures:
        _, out["figures"] = both(the_rest, draw, parallel=parallel)
    else:
        the_rest()
    if report:
        out["report"] = write_report(folder, optimal, static, summary, problem)
    # a saved folder's manifest records what was written now (so --force still replaces it)
    from ..io.folders import record_entries
    paths = [*(p for ps in out.get("figures", {}).values() for p in ps), *out.get("animation", []),
             *out.get("opensim", []), *out.get("validation", []), *([out["report"]] if "report" in out else [])]
    record_entries(folder, [Path(p).relative_to(folder).as_posix() for p in paths])
    return out


def _write_validation(folder, problem, optimal, static, summary) -> list[Path]:
    """validation.json: the rows the report's validation section shows (same inputs, same
    function)."""
    from ..analysis.validate import quadriceps_of, validation_rows
    from .validation import write_validation
    body = None
    try:
        body = (problem if problem is not None else load_problem(folder)).body
    except (ValueError, KeyError, TypeError, OSError):   # no usable config.json: default quadriceps
        body = None
    rows = validation_rows(optimal, summary, static, quadriceps=quadriceps_of(body),
                           knee=getattr(body, "knee", None))
    return write_validation(folder, rows, figure=False)
