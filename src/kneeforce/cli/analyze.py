"""``kneeforce analyze MOTION``: knee loads along a measured motion (an OpenSim .mot/.sto) by
static optimization on the measured coordinates, velocities and accelerations (inverse
dynamics), the tibiofemoral contact location free."""
from __future__ import annotations

import sys
from pathlib import Path

from .common import (
    EXIT_FAILED,
    EXIT_OK,
    UsageError,
    add_motion_options,
    add_subject_options,
    check_out,
    in_range,
    load_study,
    subject_option,
    subject_setting,
    write,
)
from .studies import study_argument


def register(sub, commands) -> None:
    a = sub.add_parser(
        "analyze", help="knee loads along a measured motion (OpenSim .mot/.sto): static optimization",
        description="Read an OpenSim motion (gait2392 or Rajagopal-derived coordinate names, or kneeforce's own "
                    "motion.mot), low-pass filter it, differentiate it with splines, map it onto the planar model "
                    "and run static optimization along it (the measured velocities and accelerations; the "
                    "tibiofemoral contact location free). Writes a results folder.",
        epilog="Exit codes: 0 ok, 1 no frame has a static solution, 2 bad arguments or an unusable file "
               "(nothing written).")
    a.add_argument("motion", type=Path, metavar="MOTION", help="OpenSim motion file (.mot or .sto, Storage format)")
    add_recording_options(a)
    a.add_argument("--out", type=Path, default=Path("kneeforce-analysis"), help="results folder (default: %(default)s)")
    a.add_argument("--study", type=study_argument, default=None, metavar="FILE_OR_SCENARIO",
                   help="study TOML file or scenario name for the model (default: the paper's model)")
    a.add_argument("--force", action="store_true", help="replace a results folder that kneeforce wrote")
    a.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    commands.update(analyze=cmd_analyze)


#: the options of a recording's analysis (add_recording_options), as the namespace names them
RECORDING_OPTIONS = ("grf", "grf_columns", "side", "cutoff", "convention", "subject", "height", "mass", "rate",
                     "no_figures")


def add_recording_options(a) -> None:
    """The options of an analysis of a recording (``analyze``, ``validate --motion``): the
    motion options, the person, --rate and --no-figures."""
    add_motion_options(a, "measured ground reaction force: OpenSim external-loads .mot (compared with the model's)")
    add_subject_options(a)
    a.add_argument("--rate", type=in_range(0, 10000, lo_open=True), default=None, metavar="HZ",
                   help="resample to this rate (Hz; default: the file's)")
    a.add_argument("--no-figures", action="store_true", help="skip the figures and the animation")


def refuse_recording_options(parser, args, needs: str) -> None:
    """UsageError naming the first recording option given (not at ``parser``'s default) without
    ``needs``."""
    for name in RECORDING_OPTIONS:
        if getattr(args, name) != parser.get_default(name):
            raise UsageError(f"--{name.replace('_', '-')}: needs {needs}")


def read_recording(args, command: str):
    """(problem, motion, grf, protected input files) of ``args``: the study's model for the
    person, the motion read, filtered and mapped onto it, the measured ground force.  Nothing
    is solved or printed yet; bad input is a UsageError, and nothing is written."""
    from ..analysis.motion_loads import load_motion
    from ..motion.filter import FilterError
    from ..motion.grf import on_grid, read_grf
    from ..motion.read import MotionFileError

    problem = load_study(args.study, subject=subject_option(args))
    protected = [p for p in (args.motion, args.grf, args.study, args.subject) if isinstance(p, Path) and p.exists()]
    check_out(args, protected=protected)
    try:
        motion = load_motion(args.motion, args.side, args.convention, args.cutoff, args.rate,
                             problem.body)
        grf = None if args.grf is None else read_grf(args.grf, args.side, args.grf_columns,
                                                     problem.body.person_weight)
        if grf is not None:
            on_grid(grf, motion.t, args.cutoff)      # refuses a file that does not cover the motion
        if grf is None and args.grf_columns is not None:
            raise UsageError("--grf-columns: needs --grf")
    except (MotionFileError, FilterError) as e:
        raise UsageError(str(e)) from None
    return problem, motion, grf, protected


def analyze_recording(args, command: str, problem, motion, grf):
    """The analysis (analysis.motion_loads.analyze) and config.json's settings of it, or None
    after saying why no frame has a static solution.  The recording is said first (the input
    is checked by then: a refusal stays one line)."""
    from ..analysis.motion_loads import AnalysisFailed, analyze
    from ..motion.filter import FilterError
    from ..motion.read import MotionFileError
    if not args.quiet:
        m = motion.mapping
        print(f"kneeforce {command}: {args.motion.name}: {len(motion.t)} frames at {motion.smoothed.rate_hz:g} Hz, "
              f"{m.convention} convention, side {m.side or 'unsuffixed'}, cut-off {args.cutoff:g} Hz",
              file=sys.stderr)
    try:
        result = analyze(problem, motion, grf, args.cutoff, parallel=True)
    except AnalysisFailed as e:
        print(f"kneeforce {command}: FAILED: {e}", file=sys.stderr)
        return None, None
    except (MotionFileError, FilterError) as e:
        raise UsageError(str(e)) from None
    settings = {"motion": str(args.motion), "grf": None if args.grf is None else str(args.grf),
                "grf_columns": args.grf_columns, "side": args.side, "cutoff_hz": args.cutoff, "rate_hz": args.rate,
                "convention": args.convention, "study": None if args.study is None else str(args.study),
                "subject": subject_setting(args)}
    return result, settings


def cmd_analyze(args) -> int:
    from ..output.motion_loads import write_analysis

    problem, motion, grf, protected = read_recording(args, "analyze")
    result, settings = analyze_recording(args, "analyze", problem, motion, grf)
    if result is None:
        return EXIT_FAILED
    write(args, lambda folder: write_analysis(folder, problem, result, settings, figures=not args.no_figures,
                                              parallel=True), "analysis", protected=protected)
    if not args.quiet:
        s = result.summary
        print(f"peak tibiofemoral force {s['peak_tibiofemoral_force_static_bw']:.2f} BW per knee (static "
              f"optimization); peak ACL {s['peak_acl_force_static_bw']:.2f} BW, PCL {s['peak_pcl_force_static_bw']:.2f} "
              f"BW; {s['static_failed_frames']} frame(s) without a solution")
        print(f"dynamic consistency: {s['consistency_verdict_static']} the thresholds (peak residual force "
              f"{max(s['peak_residual_force_x_static_N'], s['peak_residual_force_y_static_N']):.1f} N, moment "
              f"{s['peak_residual_moment_static_Nm']:.1f} N m; {s['consistency_flagged_frames_static']} frame(s) "
              f"flagged, figures/fig8_residuals)")
        if grf is not None:
            print(f"vertical ground force: measured peak {s['peak_vertical_grf_measured_bw']:.2f} BW, model peak "
                  f"{s['peak_vertical_grf_static_bw']:.2f} BW ({s['measured_grf_combination']})")
        print(f"wrote {args.out}")
    return EXIT_OK

