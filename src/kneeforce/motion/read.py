"""Reading OpenSim Storage files (.mot, .sto) of a measured motion or of external loads.

Every problem with a file is a :class:`MotionFileError`: one line naming the file, the
column and what is wrong (the command line reports it with exit code 2).  Columns come back
in SI units: rotational columns in radians when the header says ``inDegrees=yes`` (OpenSim's
default, when the header does not say, is radians); the caller says which columns are
rotational.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..io.storage import read_storage_checked


class MotionFileError(ValueError):
    """A motion or external-loads file that cannot be used (one line)."""


@dataclass
class StorageFile:
    path: Path
    header: dict
    columns: dict = field(repr=False)     # label -> values, as written in the file

    @property
    def time(self) -> np.ndarray:
        return self.columns["time"]

    @property
    def in_degrees(self) -> bool:
        return self.header.get("inDegrees", "no").strip().lower() == "yes"

    def labels(self) -> list[str]:
        return [k for k in self.columns if k != "time"]

    def column(self, label: str, rotational: bool, need: str = "") -> np.ndarray:
        """A column in SI (rotational ones in rad); refuses a missing column (naming it and
        what it is needed for) and NaN or infinite values."""
        if label not in self.columns:
            some = ", ".join(self.labels()[:8]) + (", ..." if len(self.labels()) > 8 else "")
            raise MotionFileError(f"{self.path.name}: no column {label!r}{' (needed for ' + need + ')' if need else ''}; "
                                  f"the file has: {some}")
        v = np.asarray(self.columns[label], float)
        bad = ~np.isfinite(v)
        if bad.any():
            k = int(np.argmax(bad))
            raise MotionFileError(f"{self.path.name}: column {label!r} is not a number (NaN or infinite) at "
                                  f"t = {self.time[k]:g} s (row {k + 1})")
        return np.radians(v) if (rotational and self.in_degrees) else v


def read_storage_file(path: str | Path, what: str = "motion file") -> StorageFile:
    """An OpenSim Storage file with a strictly increasing ``time`` column."""
    path = Path(path)
    header, cols = read_storage_checked(path, what, MotionFileError)
    first = header.get("name", "")
    if "=" in first:        # OpenSim 4's STOFileAdapter writes no name line: the first is a key
        k, v = first.split("=", 1)
        header.setdefault(k.strip(), v.strip())
    degrees = header.get("inDegrees")
    if degrees is not None and degrees.strip().lower() not in ("yes", "no"):
        raise MotionFileError(f"{path.name}: header inDegrees must be yes or no, got {degrees!r}")
    time_label = next((k for k in cols if k.lower() == "time"), None)
    if time_label is None:
        raise MotionFileError(f"{path.name}: not an OpenSim Storage {what} (no 'time' column)")
    cols["time"] = cols.pop(time_label)
    cols = {"time": cols["time"], **{k: v for k, v in cols.items() if k != "time"}}
    f = StorageFile(path, header, cols)
    t = f.time
    if len(t) < 2:
        raise MotionFileError(f"{path.name}: {len(t)} row(s); a {what} needs at least 2")
    if not np.all(np.isfinite(t)):
        raise MotionFileError(f"{path.name}: column 'time' is not a number (NaN or infinite) at row "
                              f"{int(np.argmax(~np.isfinite(t))) + 1}")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise MotionFileError(f"{path.name}: time must increase strictly, but t = {t[k]:g} s at row {k + 1} "
                              f"is followed by t = {t[k + 1]:g} s")
    return f
