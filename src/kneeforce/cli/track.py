"""``kneeforce track MOTION [--grf GRF] [STUDY]``: optimal control (collocation, the
musculotendon dynamics on) that tracks a measured motion's joint angles (and its vertical
ground force, with --grf); the objective is the study's muscle-stress term plus the tracking
term weighted by ``objective.tracking_weight``.  Writes the same results folder as ``run``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .common import (
    EXIT_FAILED,
    EXIT_OK,
    INTERVALS,
    UsageError,
    add_motion_options,
    add_subject_options,
    check_out,
    in_range,
    load_study,
    solve_or_report,
    subject_option,
    subject_setting,
    write,
)
from .studies import study_argument


def _study_after_options(parser_class):
    """argparse takes both positionals of ``MOTION [STUDY]`` from the first run of arguments
    (STUDY empty) when options stand between them (``track m.mot --cutoff 0 study.toml``) and
    leaves STUDY unrecognized: such a single leftover argument is the study."""
    class TrackParser(parser_class):
        def parse_known_args(self, args=None, namespace=None):
            ns, extras = super().parse_known_args(args, namespace)
            loose = [e for e in extras if not e.startswith("-")]
            if getattr(ns, "study", None) is None and len(loose) == 1:
                try:
                    ns.study = study_argument(loose[0])
                except argparse.ArgumentTypeError as e:
                    self.error(f"argument STUDY: {e}")
                extras = [e for e in extras if e is not loose[0]]
            return ns, extras
    return TrackParser


def register(sub, commands) -> None:
    a = sub.add_parser(
        "track", help="optimal control that tracks a measured motion (OpenSim .mot/.sto); write a results folder",
        description="Read an OpenSim motion as 'kneeforce analyze' does (gait2392 or Rajagopal-derived coordinate "
                    "names, or kneeforce's own motion.mot; filtered and differentiated), and solve the optimal "
                    "control problem over its duration with the musculotendon dynamics on: minimize the study's "
                    "muscle-stress term plus objective.tracking_weight x the mean squared error of the joint "
                    "angles (rad^2; and of the vertical ground force in body weights, with --grf). The initial "
                    "and final states are free (tracked). Then static optimization along the tracked motion, "
                    "as 'kneeforce run'.",
        epilog="Exit codes: 0 ok, 1 the optimizer did not converge (nothing written), 2 bad arguments, an "
               "unusable motion or study file (nothing written), 130 interrupted.")
    a.add_argument("motion", type=Path, metavar="MOTION", help="OpenSim motion file (.mot or .sto, Storage format)")
    a.add_argument("study", nargs="?", type=study_argument, default=None, metavar="STUDY",
                   help="study TOML file or scenario name (the model, objective.tracking_weight, the solver; "
                        "default: the paper's model)")
    add_motion_options(a, "measured ground reaction force (OpenSim external-loads .mot): its vertical force is tracked")
    add_subject_options(a)
    a.add_argument("--out", type=Path, default=Path("kneeforce-tracking"), help="results folder (default: %(default)s)")
    a.add_argument("--intervals", type=INTERVALS, default=None, metavar="N",
                   help="mesh intervals over the motion (default: duration x --rate)")
    a.add_argument("--rate", type=in_range(0, 10000, lo_open=True), default=None, metavar="HZ",
                   help="mesh intervals per second of motion when --intervals is not given (default: 50)")
    a.add_argument("--transcription", choices=("trapezoidal", "hermite-simpson"), default=None,
                   help="override solver.transcription")
    a.add_argument("--force", action="store_true", help="replace a results folder that kneeforce wrote")
    a.add_argument("--no-figures", action="store_true", help="skip figures, animation, OpenSim files and the report")
    a.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors (no live progress)")
    a.__class__ = _study_after_options(type(a))
    commands.update(track=cmd_track)


def cmd_track(args) -> int:
    from ..analysis.motion_tracking import load_tracked_motion, tracking_columns, tracking_settings
    from ..motion.filter import FilterError
    from ..motion.read import MotionFileError
    from ..ocp.tasks.tracking import tracking_problem
    from ..results.folder import write_solution
    from ..run.solve import solve_tracking
    from .run import _figures_and_report

    problem = load_study(args.study, subject=subject_option(args))
    if problem.solver.method != "collocation":
        raise UsageError(f"solver.method: kneeforce track solves by collocation only, got {problem.solver.method!r}")
    if args.transcription is not None:
        problem = problem.with_solver(transcription=args.transcription)
    protected = [p for p in (args.motion, args.grf, args.study, args.subject) if isinstance(p, Path) and p.exists()]
    check_out(args, protected=protected)
    if args.grf is None and args.grf_columns is not None:
        raise UsageError("--grf-columns: needs --grf")
    try:
        tm = load_tracked_motion(args.motion, args.side, args.convention, args.cutoff, args.intervals, args.rate,
                                 problem.solver.transcription, args.grf, args.grf_columns, problem.body.person_weight,
                                 coordinates=problem.body.coordinates, body=problem.body)
    except (MotionFileError, FilterError) as e:
        raise UsageError(str(e)) from None
    problem = tracking_problem(problem, tm.reference, tm.intervals)
    if not args.quiet:
        m = tm.motion.mapping
        print(f"kneeforce track: {args.motion.name}: {tm.reference.duration:g} s, {m.convention} convention, side "
              f"{m.side or 'unsuffixed'}, cut-off {args.cutoff:g} Hz; {problem.solver.transcription}, "
              f"{tm.intervals} intervals; tracking the joint angles{' and the vertical ground force' if tm.grf else ''}"
              f" (objective.tracking_weight {problem.objective.tracking_weight:g}); configuration "
              f"{problem.config_hash()[:12]}", file=sys.stderr)
    sol = solve_or_report("track", lambda: solve_tracking(problem, tm.reference, progress=None if args.quiet else sys.stderr,
                                                               parallel=True))
    if sol is None:
        return EXIT_FAILED
    sol.summary.update({"motion_file": args.motion.name, "coordinate_convention": tm.motion.mapping.convention,
                        "side": tm.motion.mapping.side or "unsuffixed", "cutoff_hz": float(args.cutoff)})
    settings = {"motion": str(args.motion), "grf": None if args.grf is None else str(args.grf),
                "grf_columns": args.grf_columns, "side": args.side, "cutoff_hz": args.cutoff,
                "intervals": args.intervals, "rate_hz": args.rate, "convention": args.convention,
                "study": None if args.study is None else str(args.study), "subject": subject_setting(args)}

    def fill(folder):
        from ..io.atomic import atomic_write_text, csv_text
        write_solution(folder, problem, sol, config_extra={"tracking": tracking_settings(tm, settings)})
        atomic_write_text(folder / "tracking.csv", csv_text(tracking_columns(tm, sol.optimal,
                                                                            problem.body.body_weight)))
        if not args.no_figures:
            _figures_and_report(folder, problem, sol)
    write(args, fill, "results", protected=protected)
    if not args.quiet:
        s = sol.summary
        print(f"converged: {s['solver_status']} in {s['iterations']} iterations, {s['wall_time_s']:.1f} s")
        errs = ", ".join(f"{n} {s[f'tracking_rms_error_{n}_deg']:.3g}" for n in tm.reference.tracked)
        print(f"tracking error (RMS, deg): {errs}"
              + (f"; vertical ground force {s['tracking_rms_error_grf_vertical_bw']:.3f} BW" if tm.grf else ""))
        print(f"peak tibiofemoral force {s['peak_tibiofemoral_force_bw']:.2f} BW per knee "
              f"(static optimization {s.get('peak_tibiofemoral_force_static_bw', float('nan')):.2f} BW); "
              f"peak ACL {s['peak_acl_force_bw']:.2f} BW, PCL {s['peak_pcl_force_bw']:.2f} BW")
        print(f"wrote {args.out}")
    return EXIT_OK
