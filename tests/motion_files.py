"""Helpers shared by the measured-motion tests (test_motion, test_track): synthetic motion
files in gait-model names, windows of real ones, results summaries, and the one-line refusal
check."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from kneeforce.cli.main import main
from kneeforce.io.storage import storage_text


def summary(folder):
    return json.loads((folder / "summary.json").read_text())


def write_motion(path, cols, in_degrees=True, name="Coordinates"):
    path.write_text(storage_text(name, cols, in_degrees))
    return path


def motion_window(src, t0, t1, out):
    """The rows of an OpenSim Storage file with t0 <= time <= t1 (s), as written, its nRows
    updated (a window of a recording of tests/data/recordings; also benchmarks/bench_motion.py)."""
    lines = Path(src).read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    rows = [r for r in lines[end + 2:] if r.strip() and t0 - 1e-9 <= float(r.split()[0]) <= t1 + 1e-9]
    head = [f"nRows={len(rows)}" if line.startswith("nRows=") else line for line in lines[:end + 2]]
    Path(out).write_text("\n".join(head + rows) + "\n")
    return Path(out)


def gait_columns(n=60, rate=50.0, knee_sign=-1.0, flex_max=90.0, suffix="_r"):
    """A squat-like motion in gait-model names (deg): flexion from flex_max to 0."""
    t = np.arange(n) / rate
    s = 0.5 * (1 + np.cos(np.pi * t / t[-1]))          # 1 -> 0
    flex, ankle, trunk = flex_max * s, 25.0 * s, -30.0 * s
    thigh = -ankle + flex                              # foot flat
    return {"time": t, "pelvis_tilt": trunk, f"hip_flexion{suffix}": thigh - trunk,
            f"knee_angle{suffix}": knee_sign * flex, f"ankle_angle{suffix}": ankle}


def refused(capsys, argv, *words):
    """The command exits 2 with one line naming ``words``, and writes nothing."""
    out = Path(argv[argv.index("--out") + 1])
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for w in words:
        assert w in err, err
    assert not out.exists()
    return err
