"""CasADi's bundled OpenBLAS (MUMPS's BLAS) runs with one thread unless KNEEFORCE_BLAS_THREADS
says otherwise; a bad value is refused with the variable named."""
from __future__ import annotations

import ctypes
import glob
import os

import casadi
import pytest

from kneeforce.ocp import blas

LIBS = sorted(glob.glob(os.path.join(os.path.dirname(casadi.__file__), "libcasadi-tp-openblas.so*")))


@pytest.mark.skipif(not LIBS, reason="this CasADi build has no bundled OpenBLAS")
@pytest.mark.parametrize("value, expected", [(None, 1), ("2", 2), ("1", 1)])
def test_thread_count_is_set(monkeypatch, value, expected):
    monkeypatch.setattr(blas, "_done", False)
    if value is None:
        monkeypatch.delenv("KNEEFORCE_BLAS_THREADS", raising=False)
    else:
        monkeypatch.setenv("KNEEFORCE_BLAS_THREADS", value)
    assert blas.limit_blas_threads() == expected
    assert ctypes.CDLL(LIBS[0]).openblas_get_num_threads() == expected
    assert blas.limit_blas_threads() is None          # once per process


@pytest.mark.parametrize("value", ["0", "-3", "many"])
def test_bad_value_is_refused(monkeypatch, value):
    monkeypatch.setattr(blas, "_done", False)
    monkeypatch.setenv("KNEEFORCE_BLAS_THREADS", value)
    with pytest.raises(ValueError, match="KNEEFORCE_BLAS_THREADS must be a positive integer"):
        blas.limit_blas_threads()


def test_command_line_refuses_a_bad_value_and_writes_nothing(tmp_path):
    import subprocess
    import sys
    out = tmp_path / "results"
    env = {**os.environ, "KNEEFORCE_BLAS_THREADS": "zero"}
    r = subprocess.run([sys.executable, "-m", "kneeforce", "run", "--out", str(out), "--no-figures", "-q"],
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "KNEEFORCE_BLAS_THREADS must be a positive integer (>= 1), got 'zero'" in r.stderr
    assert "internal error" not in r.stderr and not out.exists()
