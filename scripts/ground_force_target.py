"""Make the packaged ground-force targets (src/kneeforce/data/targets/*.sto) from the force plates
of a real squat (tests/data/recordings), for ``[task.ground_force_target]`` (issue #23).

Per recording: the knee flexion of both legs (the IK file) and the vertical force of both plates
(read by kneeforce.motion.grf.read_grf, both feet summed), then

* body weight: the mean plate force over the trial's quiet standing, the frames where both
  knees are within 5 deg of the trial's most extended mean knee angle and move slower than
  5 deg/s (the knee angle low-passed at 6 Hz);
* the force low-passed at 6 Hz (4th-order zero-lag Butterworth, kneeforce.motion.filter, the
  cutoff ``kneeforce track`` uses by default);
* the rising phase: from the bottom (the largest mean knee flexion in the squat's window) to
  standing (the first frame after it where the mean knee flexion is within 1 deg of its
  smallest value up to the window's end);
* time-normalized: that phase mapped linearly onto 0-1 s (the model's t_f), the force divided
  by body weight and sampled every 0.01 s.

Run: python scripts/ground_force_target.py (prints the numbers the SOURCE note quotes).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kneeforce.io.atomic import atomic_write_text
from kneeforce.io.storage import storage_text
from kneeforce.motion.filter import lowpass, sample_rate
from kneeforce.motion.grf import read_grf
from kneeforce.motion.read import read_storage_file

ROOT = Path(__file__).resolve().parents[1]
RECORDINGS = ROOT / "tests" / "data" / "recordings"
OUT = ROOT / "src" / "kneeforce" / "data" / "targets"
CUTOFF_HZ = 6.0
STANDING_KNEE_DEG, STANDING_SPEED_DEG_S = 5.0, 5.0
TOP_KNEE_DEG = 1.0
SAMPLES = 101


@dataclass(frozen=True)
class Recording:
    name: str               # the target's file stem
    folder: str
    ik: str
    grf: str
    window: tuple[float, float]   # one squat (s), tests/data/recordings/README.md
    subject: str
    licence: str


RECORDINGS_USED = (
    Recording("squat_rise_subject6", "opencap_subject6_expert1", "squats1.mot", "squats1_grf.mot", (2.30, 4.90),
              "OpenCap validation data set, subject 6 (AddBiomechanics 'Expert1'), trial squats1, second squat",
              "force plates processed by AddBiomechanics (stanfordnmbl/addbiomechanics-paper b11f26c, "
              "Uhlrich2022OpenCap/Processed/subject6/osim_results/ID/squats1_grf.mot; knee angles from keenon/"
              "AddBiomechanics paper_data/Expert1/squats1.mot, GPL-3.0 + data-sharing agreement); AddBiomechanics "
              "processed data CC BY 4.0; cite Uhlrich et al. 2023 PLoS Comput Biol 19:e1011462 and Werling et al. "
              "(AddBiomechanics)"),
    Recording("squat_rise_subject2", "addbio_subject2_squats1", "squats1_ik.mot", "squats1_grf.mot", (1.65, 3.13),
              "OpenCap validation data set, subject 2, trial squats1, second squat",
              "force plates and knee angles processed by AddBiomechanics (stanfordnmbl/addbiomechanics-paper b11f26c, "
              "Uhlrich2022OpenCap/Processed/subject2/osim_results/ID/squats1_grf.mot and IK/squats1_ik.mot); "
              "AddBiomechanics processed data CC BY 4.0; cite Uhlrich et al. 2023 PLoS Comput Biol 19:e1011462 and "
              "Werling et al. (AddBiomechanics)"),
)


def rising_phase(rec: Recording) -> dict:
    """The rising phase of ``rec``'s squat, normalized (see the module docstring)."""
    folder = RECORDINGS / rec.folder
    ik = read_storage_file(folder / rec.ik)
    grf = read_grf(folder / rec.grf)
    t = ik.time
    if not np.allclose(t, grf.t):
        raise SystemExit(f"{rec.name}: the IK and force files have different times")
    fs = sample_rate(t)
    knee = np.degrees(0.5 * (ik.column("knee_angle_r", True) + ik.column("knee_angle_l", True)))
    knee_f = lowpass(knee, fs, CUTOFF_HZ)
    speed = np.abs(np.gradient(knee_f, t))
    standing = (knee_f < knee_f.min() + STANDING_KNEE_DEG) & (speed < STANDING_SPEED_DEG_S)
    bw = float(np.mean(grf.vertical[standing]))
    force = lowpass(grf.vertical, fs, CUTOFF_HZ)
    a, b = rec.window
    win = np.flatnonzero((t >= a) & (t <= b))
    i0 = int(win[np.argmax(knee_f[win])])
    after = np.arange(i0, win[-1] + 1)
    i1 = int(after[np.argmax(knee_f[after] <= knee_f[after].min() + TOP_KNEE_DEG)])
    s = np.linspace(0.0, 1.0, SAMPLES)
    tn = (t[i0:i1 + 1] - t[i0]) / (t[i1] - t[i0])
    target = np.interp(s, tn, force[i0:i1 + 1] / bw)
    return {"bw_N": bw, "standing_frames": int(standing.sum()), "trial_mean_N": float(np.mean(grf.vertical)),
            "t_bottom": float(t[i0]), "t_top": float(t[i1]), "knee_bottom": float(knee_f[i0]),
            "knee_top": float(knee_f[i1]), "time": s, "grf_vertical_bw": target, "fs": fs}


def write(rec: Recording, r: dict) -> Path:
    g = r["grf_vertical_bw"]
    comments = [
        f"source={rec.subject}: {rec.folder}/{rec.grf} and {rec.ik} (tests/data/recordings)",
        f"licence={rec.licence}",
        f"window=rising phase t = {r['t_bottom']:.2f} s (bottom, mean knee flexion {r['knee_bottom']:.1f} deg) "
        f"to {r['t_top']:.2f} s (standing, {r['knee_top']:.1f} deg): {r['t_top'] - r['t_bottom']:.2f} s",
        f"body_weight=plates' mean over quiet standing ({r['standing_frames']} frames, both knees within "
        f"{STANDING_KNEE_DEG:g} deg of the trial's most extended and slower than {STANDING_SPEED_DEG_S:g} deg/s): "
        f"{r['bw_N']:.1f} N (the whole trial's mean: {r['trial_mean_N']:.1f} N)",
        f"processing=both plates' vertical force summed, low-passed at {CUTOFF_HZ:g} Hz (4th-order zero-lag "
        f"Butterworth), divided by body weight; time-normalized: the rising phase mapped onto 0-1 s and sampled "
        f"every {1 / (SAMPLES - 1):g} s (scripts/ground_force_target.py)",
        "columns=time (s, the time-normalized rise), grf_vertical_bw (vertical ground force under both feet, "
        "body weights)",
        f"peak={g.max():.3f} BW at {r['time'][np.argmax(g)]:.2f}, min={g.min():.3f} BW at "
        f"{r['time'][np.argmin(g)]:.2f}, first={g[0]:.3f}, last={g[-1]:.3f}",
    ]
    path = OUT / f"{rec.name}.sto"
    atomic_write_text(path, storage_text(rec.name, {"time": r["time"], "grf_vertical_bw": g}, False, comments))
    return path


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for rec in RECORDINGS_USED:
        r = rising_phase(rec)
        p = write(rec, r)
        g = r["grf_vertical_bw"]
        print(f"{rec.name}: BW {r['bw_N']:.1f} N ({r['standing_frames']} standing frames; trial mean "
              f"{r['trial_mean_N']:.1f} N), rise {r['t_bottom']:.2f}-{r['t_top']:.2f} s "
              f"(knee {r['knee_bottom']:.1f} -> {r['knee_top']:.1f} deg), peak {g.max():.3f} BW at "
              f"{r['time'][np.argmax(g)]:.2f}, min {g.min():.3f} at {r['time'][np.argmin(g)]:.2f}, "
              f"mean {g.mean():.3f} -> {p.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
