"""``kneeforce run`` (optimal control, then static optimization along the motion) and
``kneeforce static`` (static optimization at the task's postures or along a saved motion)."""
from __future__ import annotations

import sys
from pathlib import Path

from .. import interrupts
from .common import (
    EXIT_FAILED,
    EXIT_OK,
    INTERVALS,
    UsageError,
    check_out,
    inputs,
    load_study,
    solve_or_report,
    write,
)
from .studies import study_argument


def register(sub, commands) -> None:
    r = sub.add_parser("run", help="solve the squat-to-stand optimal control problem; write a results folder",
                       description="Predictive optimal control of rising from a static squat (paper section 4), "
                                   "then static optimization along the same motion. With no arguments: the "
                                   "paper's problem on the embedded default model.")
    r.add_argument("study", nargs="?", type=study_argument, default=None,
                   help="study TOML file or scenario name (see 'kneeforce scenarios'; default: the paper's problem)")
    _run_options(r)

    st = sub.add_parser("static", help="static optimization (eq 33) at the initial squat and final stance, or "
                                       "along the motion of a results folder")
    st.add_argument("study", nargs="?", type=study_argument, default=None,
                    help="study TOML file or scenario name (see 'kneeforce scenarios'); with --along: the "
                         "folder's own configuration is used, and a study that differs from it is refused")
    st.add_argument("--along", type=Path, default=None,
                    help="results folder (run, track, validate) or analysis folder (analyze) whose motion to use, "
                         "with the model and settings it was solved with (its config.json)")
    st.add_argument("--reading", choices=("inverse-dynamics", "quasi-static"), default="inverse-dynamics",
                    help="along a motion: its velocities and accelerations (inverse dynamics, default) or its "
                         "postures held at rest (quasi-static, the paper's Fig 5 caption)")
    st.add_argument("--out", type=Path, default=Path("kneeforce-static"), help="output folder (default: %(default)s)")
    st.add_argument("--force", action="store_true", help="replace an output folder that kneeforce wrote")
    st.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    commands.update(run=cmd_run, static=cmd_static)


def _run_options(r):
    r.add_argument("--out", type=Path, default=Path("kneeforce-results"), help="results folder (default: %(default)s)")
    r.add_argument("--force", action="store_true", help="replace a results folder that kneeforce wrote")
    r.add_argument("--method", choices=("collocation", "shooting"), default=None, help="override solver.method")
    r.add_argument("--transcription", choices=("trapezoidal", "hermite-simpson"), default=None,
                   help="override solver.transcription")
    r.add_argument("--intervals", type=INTERVALS, default=None, help="override solver.intervals (mesh intervals)")
    r.add_argument("--no-figures", action="store_true", help="skip figures and the report")
    r.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors (no live progress)")


def cmd_run(args) -> int:
    from ..results.folder import write_solution
    from ..run.solve import solve

    problem = load_study(args.study, args)
    check_out(args, protected=inputs(args))
    if not args.quiet:
        s = problem.solver
        print(f"kneeforce run: {s.method}, {s.transcription}, {s.intervals} intervals, "
              f"t_f = {problem.task.duration:g} s; configuration {problem.config_hash()[:12]}", file=sys.stderr)
    sol = solve_or_report("run", lambda: solve(problem, progress=None if args.quiet else sys.stderr))
    if sol is None:
        return EXIT_FAILED

    def fill(folder):
        write_solution(folder, problem, sol)
        if not args.no_figures:
            _figures_and_report(folder, problem, sol)
    write(args, fill, "results", protected=inputs(args))
    if not args.quiet:
        m = sol.summary
        mesh = ("" if m.get("mesh_intervals") is None else f" on the last mesh ({m['mesh_intervals']} intervals "
                f"after {m['mesh_refinements']} refinements, largest estimated error {m['mesh_max_error']:.2g})")
        print(f"converged: {m['solver_status']} in {m['iterations']} iterations{mesh}, {m['wall_time_s']:.1f} s")
        print(f"peak tibiofemoral force {m['peak_tibiofemoral_force_bw']:.2f} BW per knee "
              f"(static optimization {m.get('peak_tibiofemoral_force_static_bw', float('nan')):.2f} BW, "
              f"quasi-static {m.get('peak_tibiofemoral_force_quasistatic_bw', float('nan')):.2f} BW); "
              f"peak ACL {m['peak_acl_force_bw']:.2f} BW, PCL {m['peak_pcl_force_bw']:.2f} BW; "
              f"peak vertical ground force {m['peak_vertical_grf_bw']:.2f} BW")
        print(f"wrote {args.out}")
    return EXIT_OK


def _figures_and_report(folder, problem, sol):
    """Figures, animation, OpenSim files and the report (kneeforce.output.writers)."""
    from ..output.writers import write_outputs
    write_outputs(folder, problem=problem, optimal=sol.optimal, static=sol.static, summary=sol.summary,
                  quasistatic=sol.quasistatic, parallel=True)


def _along(folder: Path, study_problem, study) -> tuple:
    """(the saved folder, whose ``motion`` is solved along, and the problem it was solved with) of
    ``static --along DIR``: the folder's own configuration (config.json, its values checked
    against its config_hash); a study
    given on the command line must agree with it (the differing keys are named).  UsageError
    for a folder without a motion or without its configuration."""
    from ..config.schema import differing_keys
    from ..results.folder import KINDS, read_config
    from .outputs import folder_problem, load_folder, refuse_kind
    saved = load_folder(folder, "--along: ")
    if saved.motion is None:
        raise UsageError("--along: " + str(refuse_kind(saved, "--along", f"the motion of {KINDS['results']} "
                                                                          f"or {KINDS['analysis']}")))
    problem = folder_problem(folder, "--along: ")
    stored = read_config(folder).get("config_hash")
    if problem.config_hash() != stored:
        what = "has no config_hash" if stored is None else "its values do not give its config_hash"
        raise UsageError(f"--along: {folder / 'config.json'}: {what} (edited or damaged since it was written), so "
                         f"it is not the configuration the motion was solved with")
    if study_problem is not None and study_problem.config_hash() != problem.config_hash():
        keys = differing_keys(study_problem.hashed_config(), problem.hashed_config())
        shown = ", ".join(keys[:4]) + (f" and {len(keys) - 4} more" if len(keys) > 4 else "")
        raise UsageError(f"--along: the study {study} differs from {folder / 'config.json'} (the configuration "
                         f"the motion was solved with) in {shown}; leave the study out to use the folder's own")
    return saved, problem


def _along_readings_optimizer(saved, problem, reading: str):
    """An analysis folder's readings carry the residual and reserve actuators, its
    inverse-dynamics reading the measured ground force (and its moment about the MTP) where it
    applied one (its measured_ground_force.csv): (the optimizer, the ground force per frame or None) that
    reproduce them; (None, None) for a run's motion (the predictive static optimization)."""
    import numpy as np

    from ..analysis.motion_loads import MEASURED_COLUMNS, reading_optimizer
    from ..results.folder import MEASURED_GRF
    if saved.kind != "analysis":
        return None, None
    grid = {}
    if reading == "inverse-dynamics" and saved.summary.get("measured_grf_applied_static"):
        table = saved.tables[MEASURED_GRF]
        grid = {axis: table[column] for axis, column in MEASURED_COLUMNS.items() if column in table}
    so = reading_optimizer(problem, grid)
    return so, (np.column_stack([grid[a] for a in so.ground]) if so.ground else None)


def cmd_static(args) -> int:
    import json

    import numpy as np

    from ..ocp.static import OptimizationFailed
    from ..run.readings import READINGS, static_at_task_postures
    from ..run.solve import SolveFailed

    problem = load_study(args.study) if args.along is None or args.study is not None else None
    check_out(args, protected=inputs(args) + ([args.along] if args.along is not None else []))
    if args.along is not None:
        saved, problem = _along(args.along, problem, args.study)
    try:
        if args.along is not None:
            so, ground = _along_readings_optimizer(saved, problem, args.reading)
            traj = READINGS[args.reading](problem, saved.motion, so, **({} if ground is None else {"ground": ground}))
        else:
            traj = static_at_task_postures(problem)
    except (SolveFailed, OptimizationFailed) as e:
        interrupts.check()
        print(f"kneeforce static: FAILED: {e}", file=sys.stderr)
        return EXIT_FAILED
    except RuntimeError as e:     # the model's own failures (e.g. no passive equilibrium: ligaments too soft)
        interrupts.check()
        print(f"kneeforce static: analysis failed: {e}", file=sys.stderr)
        return EXIT_FAILED
    interrupts.check()
    tag = "quasistatic" if args.along is not None and args.reading == "quasi-static" else "static"
    summary = {"frames": int(len(traj.time)), "reading": args.reading if args.along is not None else "at rest",
               f"peak_tibiofemoral_force_{tag}_bw": float(np.nanmax(traj["tibiofemoral_force_per_knee_bw"])),
               f"peak_acl_force_{tag}_bw": float(np.nanmax(traj["ACL_force_per_knee_bw"])),
               "failed_frames": len(traj.meta.get("stats", {}).get("failed_frames", [])),
               "config_hash": problem.config_hash()}

    def fill(folder):
        from ..io.atomic import atomic_write_text
        traj.save(folder, "quasistatic_optimization" if args.along is not None and args.reading == "quasi-static"
                  else "static_optimization")
        atomic_write_text(folder / "static_summary.json", json.dumps(summary, indent=2, sort_keys=True))
    write(args, fill, "static", protected=inputs(args) + ([args.along] if args.along is not None else []))
    if not args.quiet:
        print(f"static optimization ({summary['reading']}): {summary['frames']} frames; peak tibiofemoral force "
              f"{summary[f'peak_tibiofemoral_force_{tag}_bw']:.2f} BW per knee; wrote {args.out}")
    return EXIT_OK
