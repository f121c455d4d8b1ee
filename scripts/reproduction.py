"""The reproduction study of the paper's main claim (optimal control ~8 BW against static
optimization ~5 BW), and the Fig 3 study (why this model's rise starts with a launch).

* ``reproduction``: peak tibiofemoral contact force of optimal control, inverse-dynamics and
  quasi-static static optimization as functions of the control parameterization (excitation
  nodes), the activation time constants and tendon compliance.
* ``fig3``: one factor at a time from the default, the vertical ground force (its peak, the
  peak's time, its minimum after the peak) and the peak contact force as the candidate causes
  of the launch change: muscle strengths, activation time constants, the initial state,
  tendon compliance, the control parameterization, the final time, the final standing posture
  and the objective.
* ``fig3-target``: the default rise beside the same rise made to match a measured vertical
  ground force of a real squat's rising phase (``[task.ground_force_target]``, each packaged
  target: two subjects), with their loads.

Run:  python scripts/reproduction.py [--part reproduction|fig3|fig3-target|all] [--intervals N] [--out docs/img]
Writes OUT/reproduction.{png,svg,json} (about a minute on 2 cores),
OUT/reproduction_fig3{,_mechanism}.png with OUT/reproduction_fig3.json (about 4 minutes) and
OUT/reproduction_fig3_target.{png,json} (under a minute); docs/reproduction.md discusses them.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import kneeforce
from kneeforce.io.atomic import atomic_write_text
from kneeforce.ocp.tasks.squat_to_stand import PaperEnds, SquatToStand
from kneeforce.problem.constraints import InitialState
from kneeforce.run.solve import solve


def cases(intervals: int):
    """(group, label, study mapping) of every case, on the default model."""
    base = {"solver": {"intervals": intervals}}
    out = [("reference", "default (free excitations)", base)]
    for K in (6, 11, 21):
        out.append(("excitation nodes", f"{K} nodes", {"solver": {"intervals": intervals, "excitation_nodes": K}}))
    for rise, fall in ((0.020, 0.200), (0.030, 0.300)):
        out.append(("activation", f"tau {1000 * rise:.0f}/{1000 * fall:.0f} ms",
                    {"solver": {"intervals": intervals},
                     "model": {"body": {"activation": {"tau_rise": rise, "tau_fall": fall}}}}))
    for eps in (0.06, 0.10):
        muscles = {m: {"tendon_strain_at_F0": eps} for m in kneeforce.load_study().model.body.muscles}
        out.append(("tendon", f"tendon strain at F0 {100 * eps:.0f} %",
                    {"solver": {"intervals": intervals}, "model": {"body": {"muscles": muscles}}}))
    out.append(("combined", "11 nodes + tau 20/200 ms",
                {"solver": {"intervals": intervals, "excitation_nodes": 11},
                 "model": {"body": {"activation": {"tau_rise": 0.020, "tau_fall": 0.200}}}}))
    return out


def run(intervals: int) -> list[dict]:
    rows = []
    for group, label, study in cases(intervals):
        t0 = time.perf_counter()
        try:
            sol = kneeforce.solve(study)
            m = sol.summary
            rows.append({"group": group, "case": label, "converged": True,
                         "optimal_control_bw": m["peak_tibiofemoral_force_bw"],
                         "inverse_dynamics_bw": m.get("peak_tibiofemoral_force_static_bw"),
                         "quasi_static_bw": m.get("peak_tibiofemoral_force_quasistatic_bw"),
                         "objective": m["objective"], "iterations": m["iterations"],
                         "wall_time_s": time.perf_counter() - t0})
        except Exception as e:   # noqa: BLE001 -- a case that does not converge is a result too
            rows.append({"group": group, "case": label, "converged": False, "reason": str(e)[:200],
                         "wall_time_s": time.perf_counter() - t0})
        r = rows[-1]
        print(f"{group:17s} {label:28s} " + (f"OC {r['optimal_control_bw']:.2f}  ID {r['inverse_dynamics_bw']:.2f}  "
                                              f"QS {r['quasi_static_bw']:.2f} BW" if r["converged"] else
                                              f"FAILED: {r['reason']}"), flush=True)
    return rows


def figure(rows, path: Path) -> None:
    from kneeforce.output.figures import plt, save
    ok = [r for r in rows if r["converged"]]
    fig, ax = plt.subplots(figsize=(9.5, 4.2), constrained_layout=True)
    y = range(len(ok))
    ax.plot([r["optimal_control_bw"] for r in ok], y, "o", color="#1b3a6b", label="optimal control")
    ax.plot([r["inverse_dynamics_bw"] for r in ok], y, "s", color="#e08214", mfc="none",
            label="static optimization, inverse dynamics")
    ax.plot([r["quasi_static_bw"] for r in ok], y, "^", color="#7b3294", label="static optimization, quasi-static")
    ax.axvline(8.0, color="#1b3a6b", ls=":", lw=1)
    ax.axvline(5.0, color="#7b3294", ls=":", lw=1)
    ax.text(8.0, len(ok) - 0.5, " paper OC ~8", va="top", fontsize=8)
    ax.text(5.0, len(ok) - 0.5, " paper SO ~5", va="top", fontsize=8)
    ax.set_yticks(list(y), [f"{r['group']}: {r['case']}" for r in ok], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("peak tibiofemoral contact force per knee (BW)")
    ax.set_title("Where could the paper's 8 against 5 BW come from?")
    ax.legend(fontsize=8, loc="lower right")
    save(fig, path)


# ---------------------------------------------------------------------------- the Fig 3 study
#: gait2392, the Delp 1990 lineage's model (opensim-models
#: Models/Gait2392_Simbody/gait2392_thelen2003muscle.osim @ 20a888b; body mass 75.1646 kg):
#: right-leg max_isometric_force (N) of the members of each lumped actuator, grouped as
#: default_body.toml groups Rajagopal et al. 2016's (TA: tibialis anterior and the long toe
#: extensors; OPF: the other deep plantarflexors and the peronei)
DELP1990_F0_PER_LEG = {
    "TA": {"tib_ant": 905, "ext_dig": 512, "ext_hal": 162},
    "SOL": {"soleus": 3549},
    "OPF": {"tib_post": 1588, "flex_dig": 310, "flex_hal": 322, "per_brev": 435, "per_long": 943},
    "GAS": {"med_gas": 1558, "lat_gas": 683},
    "VAS": {"vas_med": 1294, "vas_int": 1365, "vas_lat": 1871},
    "RF": {"rect_fem": 1169},
    "HAMS": {"semimem": 1288, "semiten": 410, "bifemlh": 896},
    "GMAX": {"glut_max1": 573, "glut_max2": 819, "glut_max3": 552},
}
GAIT2392_BODY_MASS = 75.1646      # kg, sum of the gait2392 segment masses

#: quiet standing (Woodhull, Maltrud & Mello 1985, Eur J Appl Physiol 54:109; 15 subjects):
#: horizontal distance anterior to the ankle (m) of the knee, the hip (greater trochanter) and
#: the shoulder
WOODHULL_1985_ANTERIOR_OF_ANKLE = {"knee": 0.038, "hip": 0.062, "shoulder": 0.038}

#: the activation pair of the Pandy/Anderson code (jmp54params.h "NOMINAL": 45 and 5 1/s),
#: read in the paper's eq 21 (tau_rise = 1/(k1 + k2), tau_fall = 1/k2) and in Pandy's handbook
#: form (tau_rise = 1/k1)
PANDY_NOMINAL = (0.020, 0.200)
PANDY_HANDBOOK = (1 / 45, 0.200)


def delp1990_F0(problem) -> dict[str, float]:
    """Lumped F0 (N) of the gait2392 (Delp 1990) sums, as default_body.toml derives Rajagopal
    2016's: x legs, scaled by body mass (this model's / gait2392's)."""
    mass, legs = problem.body.skeleton.total_mass, problem.model.body.legs
    return {m: legs * sum(v.values()) * mass / GAIT2392_BODY_MASS for m, v in DELP1990_F0_PER_LEG.items()}


def quiet_standing_posture(problem) -> dict[str, float]:
    """Joint angles (deg) that put this model's knee centre, hip centre and HAT top (shoulder)
    at Woodhull et al. 1985's distances anterior to the ankle, foot flat; and the body centre of
    mass anterior to the ankle, the knee and the hip (m) in that posture."""
    from scipy.optimize import fsolve
    body, sk = problem.body, problem.body.skeleton
    hat_length = problem.model.body.segments.hat.length

    def points(angles):
        ankle_df, knee, hip = angles
        q = sk.q_from_z([0.0, ankle_df, hip, body.knee.passive_x_k(knee), knee])
        f = sk.frames(q)
        x = [float(sk.to_ground(f["shank"], sk.knee_centre)[0]), float(f["hat"][0][0]),
             float(sk.to_ground(f["hat"], (0.0, hat_length))[0])]
        return float(f["foot"][0][0]), np.array(x), float(sk.body_com(q)[0])

    target = np.array([WOODHULL_1985_ANTERIOR_OF_ANKLE[k] for k in ("knee", "hip", "shoulder")])
    sol, info, ok, msg = fsolve(lambda a: points(a)[1] - points(a)[0] - target, [0.05, 0.02, -0.05],
                                full_output=True)
    if ok != 1:
        raise RuntimeError(f"quiet standing posture: {msg}")
    ankle_x, x, com = points(sol)
    return {"ankle_dorsiflexion_deg": math.degrees(sol[0]), "knee_flexion_deg": math.degrees(sol[1]),
            "hip_flexion_deg": math.degrees(sol[2]), "com_anterior_of_ankle_m": com - ankle_x,
            "com_anterior_of_knee_m": com - x[0], "com_anterior_of_hip_m": com - x[1]}


class HeldInitialExcitation(SquatToStand):
    """The squat held up to t = 0 by its own excitations: u(0) is fixed to the excitations that
    hold the static activations (eq 21 with da/dt = 0), so da/dt(0) = 0.  (The default leaves
    u(0) free, as the paper's first excitation node was.)  A task: the default's end
    constraints and one more, on the controls at t = 0."""
    name = "squat-to-stand, u(0) held"

    def end_constraints(self, fm):
        held = InitialState({"u": self.initial_rest(fm).u}, "the squat's excitations at t = 0")
        return (*super().end_constraints(fm), held)


@dataclass
class Fig3Case:
    group: str
    label: str
    study: dict
    task: type = SquatToStand      # a task (kneeforce.ocp.tasks): its end conditions; PaperEnds: eqs 31-32 only
    note: str = ""


def _deg(v: float) -> dict:
    return {"value": v, "unit": "deg"}


def fig3_cases(intervals: int) -> list[Fig3Case]:
    """The candidate causes of the launch, each changed alone from the default, then the
    sourced combinations."""
    default = kneeforce.load_study()
    muscles = list(default.model.body.muscles)
    solver = {"intervals": intervals}

    def case(group, label, task=SquatToStand, note="", **sections):
        study = {"solver": {**solver, **sections.pop("solver", {})}, **sections}
        return Fig3Case(group, label, study, task, note)

    def activation(pair):
        return {"body": {"activation": {"tau_rise": pair[0], "tau_fall": pair[1]}}}

    def tendon(strain):
        return {"body": {"muscles": {m: {"tendon_strain_at_F0": strain} for m in muscles}}}

    delp = {"body": {"muscles": {m: {"F0": F} for m, F in delp1990_F0(default).items()}}}
    lineage = {"body": {**delp["body"], **activation(PANDY_NOMINAL)["body"]}}
    stand = quiet_standing_posture(default)
    out = [case("reference", "default"),
           case("strength", "Delp 1990 (gait2392) sums", model=delp)]
    out += [case("strength", f"all F0 x {k:g}", model={"muscles": {"strength_scale": k}}) for k in (0.5, 0.6, 0.7, 1.3)]
    out += [case("activation", "20/200 ms (Pandy code NOMINAL)", model=activation(PANDY_NOMINAL)),
            case("activation", "22/200 ms (handbook reading)", model=activation(PANDY_HANDBOOK)),
            case("initial state", "u(0) held (da/dt(0) = 0)", HeldInitialExcitation),
            case("initial state", "11 nodes, u(0) held", HeldInitialExcitation, solver={"excitation_nodes": 11}),
            case("tendon", "strain at F0 6 %", model=tendon(0.06)),
            case("tendon", "strain at F0 10 %", model=tendon(0.10)),
            case("controls", "11 linear nodes", solver={"excitation_nodes": 11})]
    out += [case("final time", f"t_f = {T:g} s", task={"duration": T}) for T in (0.8, 1.5, 2.0)]
    out += [case("final state", "quiet standing (Woodhull 1985)",
                 note=", ".join(f"{k} {v:.3g}" for k, v in stand.items()),
                 task={"final": {"ankle_dorsiflexion": _deg(round(stand["ankle_dorsiflexion_deg"], 1)),
                                 "knee_flexion": _deg(round(stand["knee_flexion_deg"], 1)),
                                 "hip_flexion": _deg(round(stand["hip_flexion_deg"], 1))}}),
            case("final state", "flexed 3/5/5 deg (no source)",
                 task={"final": {"ankle_dorsiflexion": _deg(3), "knee_flexion": _deg(5), "hip_flexion": _deg(5)}}),
            case("final state", "eqs 31-32 only (final velocities free)", PaperEnds),
            case("objective", "activation squared", objective={"kind": "activation_squared"}),
            case("combined", "Delp 1990 + 20/200 ms", model=lineage),
            case("combined", "Delp 1990 + 20/200 ms, eqs 31-32 only", PaperEnds, model=lineage),
            case("combined", "Delp 1990 + 20/200 ms, t_f = 1.5 s", model=lineage, task={"duration": 1.5})]
    return out


#: the time histories kept per case (the figures read them back from the JSON)
SERIES = ("grf_vertical_bw", "tibiofemoral_force_per_knee_bw", "hip_flexion_velocity_deg_s",
          "knee_flexion_velocity_deg_s", "knee_flexion_deg") + tuple(
    f"{kind}_{m}" for m in ("GMAX", "VAS") for kind in ("excitation", "activation", "stress"))


def solve_fig3_case(c: Fig3Case):
    problem = kneeforce.load_study(c.study)
    return solve(problem, task=c.task(problem))


def fig3_metrics(sol) -> dict:
    """The ground-force and contact-force numbers of one solution."""
    o, m = sol.optimal, sol.summary
    t, g = o.time, o["grf_vertical_bw"]
    k = int(np.argmax(g))
    j = k + int(np.argmin(g[k:]))
    stress2 = sum(o[f"stress_{n}"] ** 2 for n in o.muscles)
    knee = o["knee_flexion_deg"]
    return {"peak_grf_bw": float(g[k]), "peak_grf_time_s": float(t[k]),
            "min_grf_after_peak_bw": float(g[j]), "min_grf_after_peak_time_s": float(t[j]),
            "optimal_control_bw": m["peak_tibiofemoral_force_bw"],
            "optimal_control_time_s": m["peak_tibiofemoral_force_time_s"],
            "inverse_dynamics_bw": m.get("peak_tibiofemoral_force_static_bw"),
            "quasi_static_bw": m.get("peak_tibiofemoral_force_quasistatic_bw"),
            "objective": m["objective"], "iterations": m["iterations"],
            # the paper's eq 29 on the solution, whatever the case's objective
            "stress_squared_integral": float(np.sum(0.5 * (stress2[1:] + stress2[:-1]) * np.diff(t))),
            "stress_squared_rate_squat_1_s": float(stress2[0]), "stress_squared_rate_standing_1_s": float(stress2[-1]),
            # when the rise is as good as done: the knee within 10 deg of its final angle
            "knee_within_10_deg_s": float(t[np.argmax(np.abs(knee - knee[-1]) <= 10.0)]),
            # the extensors' reserve: the activation that holds the squat, and the peak
            "initial_activation_GMAX": float(o["activation_GMAX"][0]),
            "initial_activation_VAS": float(o["activation_VAS"][0]),
            "peak_activation_GMAX": float(np.max(o["activation_GMAX"])),
            "peak_activation_VAS": float(np.max(o["activation_VAS"])),
            "final_knee_velocity_deg_s": float(o["knee_flexion_velocity_deg_s"][-1]),
            "final_hip_velocity_deg_s": float(o["hip_flexion_velocity_deg_s"][-1])}


def run_fig3(intervals: int) -> tuple[list[dict], dict]:
    """Every case's row (numbers and time histories), and the cost of rising without a launch."""
    rows, sols = [], {}
    for c in fig3_cases(intervals):
        t0 = time.perf_counter()
        row = {"group": c.group, "case": c.label, "study": c.study, "boundary_conditions": c.task.__name__,
               "note": c.note}
        try:
            sol = solve_fig3_case(c)
            sols[c.label] = sol
            o = sol.optimal
            row.update(converged=True, **fig3_metrics(sol), wall_time_s=time.perf_counter() - t0,
                       series={k: np.round(np.asarray(o[k], float), 4).tolist() for k in ("time_s",) + SERIES})
        except Exception as e:   # noqa: BLE001 -- a case that does not converge is a result too
            row.update(converged=False, reason=str(e)[:200], wall_time_s=time.perf_counter() - t0)
        rows.append(row)
        print(f"{c.group:14s} {c.label:44s} " + (
            f"GRF {row['peak_grf_bw']:.2f} BW at {row['peak_grf_time_s']:.2f} s, "
            f"min {row['min_grf_after_peak_bw']:.2f} "
            f"at {row['min_grf_after_peak_time_s']:.2f} s; TF OC {row['optimal_control_bw']:.2f} ID "
            f"{row['inverse_dynamics_bw']:.2f} QS {row['quasi_static_bw']:.2f} BW; J {row['objective']:.4f}, "
            f"{row['iterations']} it" if row["converged"] else f"FAILED: {row['reason']}"), flush=True)
    swap = cost_without_launch(sols["default"], sols[NO_LAUNCH_CASE], intervals)
    print(f"eq 29 of the default muscles (inverse-dynamics static optimization): along its own motion "
          f"{swap['launch']['stress_squared_integral']:.4f}, along the {NO_LAUNCH_CASE} motion "
          f"{swap['no_launch']['stress_squared_integral']:.4f}", flush=True)
    return rows, swap


#: the case whose motion has no launch (the default's muscles are made to rise along it)
NO_LAUNCH_CASE = "Delp 1990 (gait2392) sums"


def cost_without_launch(default, no_launch, intervals: int) -> dict:
    """What rising without a launch would cost the default model: the paper's eq 29 integral
    and the peak contact force of inverse-dynamics static optimization with the default muscles
    along the default's motion and along a motion without a launch (the accelerations
    prescribed, no muscle dynamics: a lower bound of what optimal control would pay to follow
    it)."""
    from kneeforce.run.readings import static_along_motion
    problem = kneeforce.load_study({"solver": {"intervals": intervals}})
    out = {"no_launch_motion": NO_LAUNCH_CASE}
    for key, sol in (("launch", default), ("no_launch", no_launch)):
        so = static_along_motion(problem, sol.optimal)
        t = so.time
        stress2 = sum(np.nan_to_num(so[f"stress_{n}"]) ** 2 for n in so.muscles)
        out[key] = {"stress_squared_integral": float(np.sum(0.5 * (stress2[1:] + stress2[:-1]) * np.diff(t))),
                    "peak_tibiofemoral_force_bw": float(np.nanmax(so["tibiofemoral_force_per_knee_bw"])),
                    "peak_grf_bw": float(np.max(sol.optimal["grf_vertical_bw"])),
                    "failed_frames": len(so.meta["stats"].get("failed_frames", [])),
                    "stress_squared_rate_1_s": {f"{t[i]:.2f}": float(stress2[i])
                                                for i in range(0, len(t), max(1, len(t) // 10))}}
    return out


def fig3_table(rows) -> str:
    """The Markdown table of docs/reproduction.md's Fig 3 section."""
    head = ("| group | case | peak GRF (BW) | at (s) | GRF min after (BW) | at (s) | TF OC | TF ID | TF QS | "
            "knee within 10 deg at (s) | eq 29 integral | objective | iterations |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for r in rows:
        if not r["converged"]:
            lines.append(f"| {r['group']} | {r['case']} | {r['reason'].split(';')[0].split(' (')[0]} |" + " |" * 10)
            continue
        lines.append(f"| {r['group']} | {r['case']} | {r['peak_grf_bw']:.2f} | {r['peak_grf_time_s']:.2f} | "
                     f"{r['min_grf_after_peak_bw']:.2f} | {r['min_grf_after_peak_time_s']:.2f} | "
                     f"{r['optimal_control_bw']:.2f} | {r['inverse_dynamics_bw']:.2f} | {r['quasi_static_bw']:.2f} | "
                     f"{r['knee_within_10_deg_s']:.2f} | {r['stress_squared_integral']:.4f} | "
                     f"{r['objective']:.4f} | {r['iterations']} |")
    return head + "\n".join(lines) + "\n"


FIG3_PANELS = (("strength",), ("activation",), ("initial state", "controls"), ("tendon",), ("final time",),
               ("final state", "objective"), ("combined",))


def fig3_figure(rows, path: Path) -> None:
    """Vertical ground force against time, one panel per group with the default beside it; the
    last panel: peak contact force against peak ground force of every case."""
    from kneeforce.output.figures import plt, save
    ok = [r for r in rows if r["converged"]]
    ref = next(r for r in ok if r["group"] == "reference")
    fig, axes = plt.subplots(4, 2, figsize=(11, 12.5), constrained_layout=True)
    for ax, groups in zip(axes.ravel(), FIG3_PANELS):
        s = ref["series"]
        ax.plot(s["time_s"], s["grf_vertical_bw"], color="k", lw=2.2, label="default")
        for r in (r for r in ok if r["group"] in groups):
            s = r["series"]
            ax.plot(s["time_s"], s["grf_vertical_bw"], lw=1.4, label=r["case"])
        ax.axhline(1.0, color="grey", ls=":", lw=1)
        ax.set(title=" / ".join(groups), xlabel="time (s)", ylabel="vertical ground force (BW)", ylim=(0.4, 2.0))
        ax.legend(fontsize=7, loc="upper right")
    ax = axes.ravel()[-1]
    for r in ok:
        ax.plot(r["peak_grf_bw"], r["optimal_control_bw"], "o", color="#1b3a6b")
        ax.plot(r["peak_grf_bw"], r["quasi_static_bw"], "^", color="#7b3294")
    ax.plot([], [], "o", color="#1b3a6b", label="optimal control (every case)")
    ax.plot([], [], "^", color="#7b3294", label="static optimization, quasi-static")
    ax.axvspan(0.9, 1.3, color="grey", alpha=0.15, label="Fig 3's 'near body weight' (0.9-1.3 BW, our reading)")
    ax.set(title="peak contact force follows the launch", xlabel="peak vertical ground force (BW)",
           ylabel="peak tibiofemoral force per knee (BW)")
    ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("Fig 3 study: the vertical ground force of the predicted rise, one cause changed at a time")
    save(fig, path, formats=("png",), tight=False)


#: the cases of the mechanism figure
MECHANISM_CASES = ("default", "Delp 1990 (gait2392) sums", "all F0 x 0.7", "20/200 ms (Pandy code NOMINAL)",
                   "11 nodes, u(0) held", "t_f = 2 s")


def mechanism_figure(rows, path: Path, t_end: float = 0.3) -> None:
    """GMAX and VAS excitation, activation and force (F/F0), the hip and knee angular velocities
    and the ground force over the first t_end seconds, for the telling cases."""
    from kneeforce.output.figures import plt, save
    by = {r["case"]: r for r in rows if r["converged"]}
    fig, axes = plt.subplots(3, 3, figsize=(13, 10), constrained_layout=True, sharex=True)
    panels = [("excitation_GMAX", "GMAX excitation"), ("activation_GMAX", "GMAX activation"),
              ("stress_GMAX", "GMAX force (F/F0)"), ("excitation_VAS", "VAS excitation"),
              ("activation_VAS", "VAS activation"), ("stress_VAS", "VAS force (F/F0)"),
              ("hip_flexion_velocity_deg_s", "hip flexion velocity (deg/s)"),
              ("knee_flexion_velocity_deg_s", "knee flexion velocity (deg/s)"),
              ("grf_vertical_bw", "vertical ground force (BW)")]
    for ax, (key, title) in zip(axes.ravel(), panels):
        for i, name in enumerate(n for n in MECHANISM_CASES if n in by):
            s = by[name]["series"]
            t = np.asarray(s["time_s"])
            keep = t <= t_end + 1e-9
            ax.plot(t[keep], np.asarray(s[key])[keep], lw=2.2 if i == 0 else 1.4, color="k" if i == 0 else None,
                    label=name, marker="." if i == 0 else None)
        ax.set(title=title, xlim=(0, t_end))
        if key.startswith(("excitation", "activation")):
            ax.set_ylim(0, 1.05)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"The launch: gluteus maximus and vasti over the first {t_end:g} s")
    save(fig, path, formats=("png",), tight=False)


#: the packaged targets of the fig3-target part (kneeforce.problem.target; scripts/ground_force_target.py)
TARGETS = {"subject 6": "squat_rise_subject6", "subject 2": "squat_rise_subject2"}


def run_fig3_target(intervals: int) -> tuple[list[dict], dict]:
    """The default rise and the rise with each packaged ground-force target (default weight):
    the ground force, its error to each target, the loads."""
    from kneeforce.problem.target import read_target
    targets = {k: read_target(v) for k, v in TARGETS.items()}
    studies = [("default (eq 29 alone)", None)] + [(f"target: {k}", k) for k in TARGETS]
    rows = []
    for label, key in studies:
        study = {"solver": {"intervals": intervals}}
        if key is not None:
            study["task"] = {"ground_force_target": {"file": TARGETS[key]}}
        t0 = time.perf_counter()
        sol = kneeforce.solve(study)
        o, m = sol.optimal, sol.summary
        t, g = o.time, o["grf_vertical_bw"]
        row = {"case": label, "target": key, **fig3_metrics(sol), "wall_time_s": time.perf_counter() - t0,
               "weight": m.get("ground_force_target_weight"),
               "objective_term_tracking": m.get("objective_term_tracking"),
               "peak_acl_bw": m["peak_acl_force_bw"], "peak_acl_time_s": m["peak_acl_force_time_s"],
               "peak_pcl_bw": m["peak_pcl_force_bw"], "peak_pcl_time_s": m["peak_pcl_force_time_s"],
               "peak_acl_inverse_dynamics_bw": m.get("peak_acl_force_static_bw"),
               "peak_acl_quasi_static_bw": m.get("peak_acl_force_quasistatic_bw"),
               "peak_pcl_quasi_static_bw": m.get("peak_pcl_force_quasistatic_bw"),
               # RMS of the model's vertical ground force against each target on the mesh (BW)
               "rms_error_bw": {k: float(np.sqrt(np.mean((g - d.on(t, t[-1], 1.0)) ** 2))) for k, d in targets.items()},
               "series": {"time_s": np.round(t, 4).tolist(), "grf_vertical_bw": np.round(g, 4).tolist(),
                          "tibiofemoral_optimal_control_bw": np.round(o["tibiofemoral_force_per_knee_bw"], 4).tolist(),
                          "tibiofemoral_inverse_dynamics_bw":
                              np.round(sol.static["tibiofemoral_force_per_knee_bw"], 4).tolist(),
                          "tibiofemoral_quasi_static_bw":
                              np.round(sol.quasistatic["tibiofemoral_force_per_knee_bw"], 4).tolist()}}
        rows.append(row)
        print(f"{label:24s} GRF {row['peak_grf_bw']:.2f} BW at {row['peak_grf_time_s']:.2f} s, RMS to the targets "
              + ", ".join(f"{k} {v:.3f}" for k, v in row["rms_error_bw"].items())
              + f"; TF OC {row['optimal_control_bw']:.2f} at {row['optimal_control_time_s']:.2f} s, ID "
              f"{row['inverse_dynamics_bw']:.2f}, QS {row['quasi_static_bw']:.2f} BW; ACL {row['peak_acl_bw']:.3f}, "
              f"PCL {row['peak_pcl_bw']:.3f} BW; eq 29 {row['stress_squared_integral']:.4f}; "
              f"{row['iterations']} it", flush=True)
    return rows, {k: {"time_s": d.time.tolist(), "grf_vertical_bw": d.grf_vertical_bw.tolist(),
                      "file": TARGETS[k], "header": d.header} for k, d in targets.items()}


def fig3_target_table(rows) -> str:
    """The Markdown table of docs/reproduction.md's ground-force target subsection."""
    keys = list(TARGETS)
    head = ("| case | peak GRF (BW) | at (s) | " + " | ".join(f"RMS to {k} (BW)" for k in keys)
            + " | TF OC | at (s) | TF ID | TF QS | ACL (BW) | PCL (BW) | eq 29 integral | iterations |\n"
            + "|---" * (12 + len(keys) - 1) + "|\n")
    lines = [f"| {r['case']} | {r['peak_grf_bw']:.2f} | {r['peak_grf_time_s']:.2f} | "
             + " | ".join(f"{r['rms_error_bw'][k]:.3f}" for k in keys)
             + f" | {r['optimal_control_bw']:.2f} | {r['optimal_control_time_s']:.2f} | {r['inverse_dynamics_bw']:.2f} | "
             f"{r['quasi_static_bw']:.2f} | {r['peak_acl_bw']:.3f} | {r['peak_pcl_bw']:.3f} | "
             f"{r['stress_squared_integral']:.4f} | {r['iterations']} |" for r in rows]
    return head + "\n".join(lines) + "\n"


def fig3_target_figure(rows, targets, path: Path) -> None:
    """Left: the vertical ground force of each rise with the targets (dashed); right: the
    tibiofemoral force per knee of each (optimal control solid, quasi-static dotted)."""
    from kneeforce.output.figures import plt, save
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.6), constrained_layout=True)
    colors = {None: "k", "subject 6": "#1b6b3a", "subject 2": "#b5541b"}
    for r in rows:
        s, c = r["series"], colors[r["target"]]
        a.plot(s["time_s"], s["grf_vertical_bw"], color=c, lw=2, label=r["case"])
        b.plot(s["time_s"], s["tibiofemoral_optimal_control_bw"], color=c, lw=2, label=f"{r['case']}: optimal control")
        b.plot(s["time_s"], s["tibiofemoral_quasi_static_bw"], color=c, lw=1.2, ls=":",
               label=f"{r['case']}: quasi-static")
    for k, d in targets.items():
        a.plot(d["time_s"], d["grf_vertical_bw"], color=colors[k], lw=1.2, ls="--",
               label=f"measured, {k} (time-normalized)")
    a.axhline(1.0, color="grey", ls=":", lw=1)
    a.set(xlabel="time (s)", ylabel="vertical ground force (BW)", title="ground force: predicted and measured")
    b.set(xlabel="time (s)", ylabel="tibiofemoral force per knee (BW)", title="contact force")
    a.legend(fontsize=7)
    b.legend(fontsize=7)
    fig.suptitle("The rise by eq 29 alone, and the same rise made to match a measured ground force")
    save(fig, path, formats=("png",), tight=False)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--intervals", type=int, default=50)
    ap.add_argument("--out", type=Path, default=Path("docs/img"))
    ap.add_argument("--part", choices=("reproduction", "fig3", "fig3-target", "all"), default="all")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    if a.part in ("reproduction", "all"):
        rows = run(a.intervals)
        atomic_write_text(a.out / "reproduction.json", json.dumps({"intervals": a.intervals, "rows": rows}, indent=1))
        figure(rows, a.out / "reproduction")
        print(f"wrote {a.out / 'reproduction.png'} and {a.out / 'reproduction.json'}")
    if a.part in ("fig3", "all"):
        rows, swap = run_fig3(a.intervals)
        atomic_write_text(a.out / "reproduction_fig3.json",
                          json.dumps({"intervals": a.intervals, "rows": rows, "cost_without_launch": swap}, indent=1))
        fig3_figure(rows, a.out / "reproduction_fig3")
        mechanism_figure(rows, a.out / "reproduction_fig3_mechanism")
        print(fig3_table(rows))
        print(f"wrote {a.out / 'reproduction_fig3.png'}, {a.out / 'reproduction_fig3_mechanism.png'} and "
              f"{a.out / 'reproduction_fig3.json'}")
    if a.part in ("fig3-target", "all"):
        rows, targets = run_fig3_target(a.intervals)
        atomic_write_text(a.out / "reproduction_fig3_target.json",
                          json.dumps({"intervals": a.intervals, "rows": rows, "targets": targets}, indent=1))
        fig3_target_figure(rows, targets, a.out / "reproduction_fig3_target")
        print(fig3_target_table(rows))
        print(f"wrote {a.out / 'reproduction_fig3_target.png'} and {a.out / 'reproduction_fig3_target.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
