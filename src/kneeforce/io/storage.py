"""OpenSim Storage files (.mot, .sto): write and read.

Format (OpenSim Storage, version 1): a name line, ``version=1``, ``nRows=``,
``nColumns=`` (time included), ``inDegrees=yes|no``, optional comment lines, ``endheader``,
then one tab-separated line of column labels and the rows.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


def storage_text(name: str, columns: dict, in_degrees: bool, comments=()) -> str:
    """OpenSim Storage text; ``columns`` maps labels (``time`` first) to equal-length arrays."""
    labels = list(columns)
    data = np.column_stack([np.asarray(columns[k], float) for k in labels])
    head = [name, "version=1", f"nRows={data.shape[0]}", f"nColumns={data.shape[1]}",
            f"inDegrees={'yes' if in_degrees else 'no'}", *comments, "endheader", "\t".join(labels)]
    rows = ["\t".join(repr(float(v)) for v in row) for row in data]
    return "\n".join(head + rows) + "\n"


def read_storage(path: str | Path) -> tuple[dict, dict[str, np.ndarray]]:
    """(header {key: value}, {label: column}) from a .mot/.sto file; checks nRows/nColumns and
    that every row holds one number per label (a ValueError names the row and its line)."""
    lines = Path(path).read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip() == "endheader")
    header = {"name": lines[0].strip()}
    for line in lines[1:end]:
        if "=" in line:
            k, v = line.split("=", 1)
            header[k.strip()] = v.strip()
    labels = lines[end + 1].split("\t")
    rows = [(n, line.split("\t")) for n, line in enumerate(lines[end + 2:], start=end + 3) if line.strip()]
    for k, (n, row) in enumerate(rows):
        if len(row) != len(labels):
            raise ValueError(f"row {k + 1} (line {n}) has {len(row)} values for the {len(labels)} column labels")
    try:
        data = np.array([row for _, row in rows], float).reshape(len(rows), len(labels))
    except ValueError:
        for k, (n, row) in enumerate(rows):
            for label, v in zip(labels, row):
                try:
                    float(v)
                except ValueError:
                    raise ValueError(f"row {k + 1} (line {n}), column {label.strip()!r}: not a number: {v!r}") from None
        raise
    if int(header.get("nRows", len(rows))) != len(rows) or int(header.get("nColumns", len(labels))) != len(labels):
        raise ValueError(f"{path}: header nRows/nColumns do not match the data")
    return header, {k: data[:, i] for i, k in enumerate(labels)}


def read_storage_checked(path: str | Path, what: str, fail) -> tuple[dict, dict[str, np.ndarray]]:
    """:func:`read_storage` for a file a user names: a missing file, one without ``endheader``
    and one that cannot be read are raised as ``fail(message)`` (one line, naming the file and
    ``what`` it is meant to be); the column labels are stripped."""
    path = Path(path)
    if not path.is_file():
        raise fail(f"{path}: no such {what}")
    try:
        header, cols = read_storage(path)
    except StopIteration:
        raise fail(f"{path.name}: not an OpenSim Storage {what} (no 'endheader' line)") from None
    except (ValueError, IndexError, UnicodeDecodeError, OSError) as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise fail(f"{path.name}: not a readable OpenSim Storage {what}: {first}") from None
    return header, {k.strip(): v for k, v in cols.items()}
