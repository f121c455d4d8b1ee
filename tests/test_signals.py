"""Signals (issue 14, item 5): SIGTERM/SIGINT at any moment of ``kneeforce run`` ends it with
exit 130 and no results folder (or, if it came after the folder was complete, leaves that
folder identical to a clean run's); inside compiled code that does not return to Python
(the shooting integrator, which swallows KeyboardInterrupt) the watchdog ends the process
within its grace period."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

SRC = str(Path(__file__).resolve().parents[1] / "src")
ENV = {**os.environ, "PYTHONPATH": SRC, "KNEEFORCE_INTERRUPT_GRACE": "1"}
RUN = [sys.executable, "-m", "kneeforce", "run", "--intervals", "6", "--no-figures", "-q"]


def _default_sigint():
    # a test run started in the background of a shell without job control inherits SIGINT
    # ignored (POSIX), and so would every child: give the child the default disposition
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(args, cwd):
    return subprocess.Popen(args, cwd=cwd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)


def _arrays(folder):
    with np.load(folder / "optimal_control.npz") as a, np.load(folder / "static_optimization.npz") as b:
        return {**{f"o.{k}": a[k] for k in a.files}, **{f"s.{k}": b[k] for k in b.files}}


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """A clean run and its duration: the shorter of two runs, because the first one in a fresh
    environment also pays one-time costs (byte-compiling, Matplotlib's font cache) that would
    push every later signal past the end of the run."""
    durations = []
    for name in ("warm-up", "clean"):
        d = tmp_path_factory.mktemp(name)
        t0 = time.perf_counter()
        p = _start(RUN + ["--out", "res"], d)
        out, err = p.communicate(timeout=600)
        assert p.returncode == 0, err
        durations.append(time.perf_counter() - t0)
    return d / "res", min(durations)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_at_any_moment_of_a_run(clean, sig, tmp_path):
    reference, duration = clean
    ref = _arrays(reference)
    interrupted = 0
    for k, frac in enumerate((0.1, 0.3, 0.5, 0.65, 0.8, 0.9)):
        d = tmp_path / f"d{k}"
        d.mkdir()
        p = _start(RUN + ["--out", "res"], d)
        time.sleep(frac * duration)
        if p.poll() is not None:
            continue
        sent = time.perf_counter()
        p.send_signal(sig)
        out, err = p.communicate(timeout=600)
        waited = time.perf_counter() - sent
        assert "Traceback" not in err, err
        assert not [q for q in d.iterdir() if q.name.startswith(".res.")], "temporary folder left"
        if p.returncode == 130 and "had already been written completely" in err:
            assert (d / "res").is_dir()       # the signal came after the rename: said so, and whole
            assert _arrays(d / "res").keys() == ref.keys()
        elif p.returncode == 130:
            interrupted += 1
            assert not (d / "res").exists(), f"results folder written after the signal at {frac}"
            assert err.strip().splitlines()[-1] == "kneeforce run: interrupted; nothing was written"
            assert waited < 1 + 5, f"{waited:.1f} s from the signal to the exit"
        else:
            # the signal came after the folder was complete: it must be the clean run's
            assert p.returncode in (0, -sig, 128 + sig), (p.returncode, err)
            got = _arrays(d / "res")
            assert got.keys() == ref.keys()
            for key in ref:
                np.testing.assert_array_equal(got[key], ref[key], err_msg=key)
    assert interrupted >= 3


@pytest.mark.parametrize("grace", ["1", "60"])
def test_shooting_stops_promptly(tmp_path, grace):
    """CVODES turns a KeyboardInterrupt in the shooting right-hand side into an error: the
    integration loop checks the interrupt flag (grace 60 s: no watchdog needed), and the
    watchdog would end it anyway (grace 1 s)."""
    p = subprocess.Popen([sys.executable, "-m", "kneeforce", "run", "--method", "shooting", "--intervals", "6",
                          "--no-figures", "-q", "--out", "res"], cwd=tmp_path,
                         env={**ENV, "KNEEFORCE_INTERRUPT_GRACE": grace},
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(6.0)
    assert p.poll() is None
    sent = time.perf_counter()
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert time.perf_counter() - sent < 1 + 5
    assert "Traceback" not in err and "interrupted; nothing was written" in err
    assert list(tmp_path.iterdir()) == []


def test_serial_sweep_stops_promptly_and_keeps_its_case_files(tmp_path):
    """A serial sweep solves in this process: an interrupt inside the (slow, shooting) solve
    ends it within the grace period, with the sweep's own exit code and message."""
    sweep = tmp_path / "s.toml"
    sweep.write_text('[sweep]\nmode = "grid"\nintervals = 6\nfallback = false\n[[sweep.parameter]]\n'
                     'path = "model.knee.condyle.a"\nvalues = [0.0295, 0.03]\n'
                     '[study.solver]\nmethod = "shooting"\n')
    p = _start([sys.executable, "-m", "kneeforce", "sweep", str(sweep), "--serial", "--no-figures", "-q",
                "--out", "sw"], tmp_path)
    time.sleep(8.0)
    assert p.poll() is None
    sent = time.perf_counter()
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 128 + signal.SIGTERM, err
    assert time.perf_counter() - sent < 1 + 5
    assert "Traceback" not in err and "finished cases are kept" in err
    assert not (tmp_path / "sw" / "sweep.csv").exists()
    assert [q.name for q in (tmp_path / "sw" / "cases").iterdir()] == []


@pytest.mark.parametrize("wrapped", [RuntimeError("Error calling __set_name__ on 'Field' instance"),
                                     ValueError("an error CasADi made of the interrupt")])
def test_an_interrupt_that_comes_out_wrapped_is_an_interrupt(monkeypatch, capsys, wrapped):
    """A signal during a lazy import can surface as a RuntimeError (Python wraps exceptions from
    __set_name__), or compiled code can turn it into its own error: once the signal was seen,
    the command reports an interrupt (exit 130), not an internal error (exit 1)."""
    import argparse

    from kneeforce.cli import main
    from kneeforce.io import folders

    def handler(args):
        folders.SIGNALLED.append(signal.SIGTERM)
        raise wrapped

    monkeypatch.setattr(folders, "SIGNALLED", [])
    monkeypatch.setattr(main, "_quiet_after_interrupt", lambda: None)
    monkeypatch.setattr(main, "_FINAL_SAID", [])
    assert main._run(handler, argparse.Namespace(command="run")) == 130
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1] == "kneeforce run: interrupted; nothing was written"
    assert "internal error" not in err
    # without a signal the same error stays an internal error
    monkeypatch.setattr(folders, "SIGNALLED", [])
    assert main._run(lambda args: (_ for _ in ()).throw(wrapped), argparse.Namespace(command="run")) == 1
    assert "internal error" in capsys.readouterr().err


def test_an_interrupt_python_cannot_raise_is_not_printed(monkeypatch, capsys):
    """A signal during a weakref callback (importlib's module-lock cleanup) makes an
    'Exception ignored ... Traceback' on stderr by default: once the signal is flagged it
    is silent; any other unraisable exception, or an interrupt without a signal, is printed."""
    import gc

    from kneeforce.cli import main
    from kneeforce.io import folders

    class Raises:
        def __init__(self, exc):
            self.exc = exc

        def __del__(self):
            raise self.exc

    def drop(exc):
        Raises(exc)          # __del__ runs here; Python cannot propagate what it raises
        gc.collect()
        return capsys.readouterr().err

    monkeypatch.setattr(sys, "unraisablehook", main._unraisable)
    monkeypatch.setattr(folders, "SIGNALLED", [])
    assert "KeyboardInterrupt" in drop(KeyboardInterrupt())     # no signal seen: reported
    folders.SIGNALLED.append(signal.SIGTERM)
    assert drop(KeyboardInterrupt()) == ""
    assert "a real defect" in drop(ValueError("a real defect"))
