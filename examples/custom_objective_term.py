"""
A new objective term, defined in a script
=========================================

An objective term is a class (kneeforce.problem.goals.Goal): its kind, its options (a
dataclass that the study schema validates like any study-file field), its check against the
model and its integrand, written once on the quantities of one point.  Registered with
``register_goal``, its kind can be named in a study's ``[[objective.term]]`` like the
package's own, and every solver evaluates it (collocation and shooting as a term of the
objective, static optimization frame by frame).

Here: a penalty on one muscle's stress above a threshold, beside the paper's eq 29, which
caps the vasti's peak stress during the rise.

Run: python examples/custom_objective_term.py   (about 30 s)
"""
from dataclasses import dataclass, field

import casadi as ca
import matplotlib.pyplot as plt

import kneeforce
from kneeforce.config.schema import ParameterError, spec
from kneeforce.problem.goals import Goal, register_goal


@dataclass(frozen=True)
class StressCap:
    """The options of the term: the study-file keys beside kind and weight."""
    muscle: str = "VAS"
    threshold: float = field(default=0.3, metadata=spec("1", ge=0.0, le=1.0, doc="F/F0 above which it costs"))


@register_goal
class StressAboveThreshold(Goal):
    """(F/F0 - threshold)^2 of one muscle where its stress exceeds the threshold (a smooth max,
    so the solvers' derivatives stay defined)."""
    kind = "stress_above_threshold"
    Options = StressCap

    @classmethod
    def check(cls, options, model, where):       # model: the model's parameters (its muscles ...)
        if options.muscle not in model.body.muscles:
            raise ParameterError(f"{where}.muscle: unknown muscle {options.muscle!r}; allowed: "
                                 f"{', '.join(model.body.muscles)}")

    def integrand(self, q):
        d = q.f[q.body.muscle_names.index(self.options.muscle)] - self.options.threshold
        excess = 0.5 * (d + ca.sqrt(d * d + 1e-6))          # max(d, 0), smoothed over 1e-3
        return excess * excess


plain = kneeforce.solve("paper", intervals=20, static_along=False)
capped = kneeforce.solve({"objective": {"term": [
    {"kind": "muscle_stress_squared"},
    {"kind": "stress_above_threshold", "weight": 100.0, "muscle": "VAS", "threshold": 0.3}]}},
    intervals=20, static_along=False)
for name, sol in (("eq 29", plain), ("eq 29 + VAS cap", capped)):
    d = sol.to_dataframe()
    peaks = ", ".join(f"{m} {d[f'stress_{m}'].max():.2f}" for m in ("VAS", "RF", "GMAX", "HAMS"))
    print(f"{name:16s}: peak stress {peaks}; peak contact {sol.summary['peak_tibiofemoral_force_bw']:.2f} BW; "
          f"objective terms {sol.stats['objective_terms']}")

# the term's options are checked like any study-file field: one line naming the key
try:
    kneeforce.load_study({"objective": {"term": [{"kind": "stress_above_threshold", "threshold": 5}]}})
except ParameterError as e:
    print("refused:", e)

# %%
# The vasti's stress along the rise with either objective: capped near 0.4 F0, the knee's
# extension moment comes partly from the rectus femoris instead (its peak stress 0.06 -> 0.34 at
# 20 intervals), and the peak tibiofemoral contact force falls (7.6 -> 5.3 BW per knee).
fig, ax = plt.subplots(figsize=(6.4, 3.8), layout="constrained")
for name, sol in (("eq 29", plain), ("eq 29 + VAS cap", capped)):
    d = sol.to_dataframe()
    ax.plot(d.index, d["stress_VAS"], label=name)
ax.axhline(0.3, color="0.6", lw=0.8, ls="--")
ax.set(xlabel="time (s)", ylabel="VAS stress F/F0 (-)")
ax.legend()
