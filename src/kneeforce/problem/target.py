"""A measured vertical ground force as the target of a predicted rise (``[task.ground_force_target]``).

The file is an OpenSim Storage file (.sto/.mot, kneeforce.io.storage) with the columns ``time``
(s) and ``grf_vertical_bw`` (the vertical ground force under both feet, in body weights of the
measured person).  Its time span is mapped linearly onto the task's 0..t_f (time-normalized:
the first row at t = 0, the last at t_f) and the force onto the model's body weight
(kneeforce.ocp.tasks.ground_force_target).  A name without a folder or an extension is a
packaged target, ``data/targets/NAME.sto``, made from real squats with force plates by
scripts/ground_force_target.py (its source, subject, window and processing in its header).
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..config.schema import ParameterError
from ..io.storage import read_storage_checked

#: the force column of a target file
COLUMN = "grf_vertical_bw"
#: fewest rows of a target (a force history, not a value)
MIN_ROWS = 3
#: the largest force a target may ask for (BW): no rise from a squat comes near it
MAX_BW = 10.0


def packaged_targets() -> list[str]:
    """Names of the targets shipped with the package (data/targets/*.sto)."""
    folder = resources.files("kneeforce.data").joinpath("targets")
    return sorted(p.name[:-4] for p in folder.iterdir() if p.name.endswith(".sto"))


def is_name(file: str) -> bool:
    """Whether ``file`` reads as a packaged target's name (no folder, no extension)."""
    return bool(file) and not any(c in file for c in "/\\.")


def target_path(file: str, where: str = "task.ground_force_target.file") -> Path:
    """The file a target names: a packaged target's name, or a path."""
    if not is_name(file):
        return Path(file)
    if file not in packaged_targets():
        raise ParameterError(f"{where}: {file!r} is neither a file nor a packaged target; packaged: "
                             f"{', '.join(packaged_targets())}")
    return Path(str(resources.files("kneeforce.data").joinpath("targets", f"{file}.sto")))


@dataclass(frozen=True)
class GroundForceTargetData:
    """A target as read: ``time`` (s, as in the file, increasing), ``grf_vertical_bw`` (BW), the header."""
    path: Path
    time: np.ndarray
    grf_vertical_bw: np.ndarray
    header: dict

    def on(self, t, duration: float, body_weight: float) -> np.ndarray:
        """The target (N) at the task's times ``t`` (0..duration): time-normalized."""
        s = (self.time - self.time[0]) / (self.time[-1] - self.time[0])
        return np.interp(np.asarray(t, float) / float(duration), s, self.grf_vertical_bw) * float(body_weight)


def read_target(file: str, where: str = "task.ground_force_target.file") -> GroundForceTargetData:
    """Read and check a target file; ParameterError (one line, naming ``where``) on any problem."""
    path = target_path(file, where)
    header, cols = read_storage_checked(path, "file", lambda message: ParameterError(f"{where}: {message}"))
    for label, what in (("time", "s"), (COLUMN, "the vertical ground force in body weights")):
        if label not in cols:
            raise ParameterError(f"{where}: {path.name}: no column {label!r} ({what}); the file has: "
                                 f"{', '.join(cols)}")
    t, v = np.asarray(cols["time"], float), np.asarray(cols[COLUMN], float)
    if len(t) < MIN_ROWS:
        raise ParameterError(f"{where}: {path.name}: {len(t)} rows; a ground-force target needs >= {MIN_ROWS}")
    if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)):
        raise ParameterError(f"{where}: {path.name}: column 'time' must be finite and increase strictly")
    bad = ~np.isfinite(v) | (v < 0) | (v > MAX_BW)
    if bad.any():
        k = int(np.argmax(bad))
        raise ParameterError(f"{where}: {path.name}: column {COLUMN!r} is {v[k]:.4g} at t = {t[k]:g} s (row {k + 1}); "
                             f"it must be >= 0 and <= {MAX_BW:g} body weights")
    return GroundForceTargetData(path, t, v, header)
