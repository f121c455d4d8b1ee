"""Solver benchmark: direct collocation vs the paper's single shooting, plus static optimization.

    cd /work/main && PYTHONPATH=src python benchmarks/bench_solve.py [--quick] [--shooting-budget S]
        [--mesh-refinement [--mesh-tolerance TOL]]

(a) Collocation (trapezoidal, IPOPT) cold solves at 25, 50, 100, 200 mesh intervals; wall
    time includes building the NLP (stats["wall_time_s"]).
(b) Static optimization of 101 frames along the N = 100 collocation motion (its 101 mesh
    points): the per-frame NLPs and every solver a frame may try (SQP first, IPOPT as the
    fallback; kneeforce.ocp.static) are built once (timed separately), and then the frames
    are solved one by one (static_101_wall_s is the solve time; elastic frames, frames
    solved by IPOPT and frames without a static solution are reported, and every failed
    attempt is part of the time).  Beside it, the same frames by IPOPT alone
    (static_101_wall_s_ipopt: the plain NLP, then the elastic one), and the largest force
    difference between the two.
(c) The paper's method (kneeforce.ocp.shooting: excitation nodes, forward integration) on
    the same problem with the default shooting_nodes, under a wall-time budget, with the
    default gradient (solver.shooting_gradient = "sensitivity": exact Radau sensitivities,
    IPOPT with L-BFGS on the lifted form; --shooting-gradient forward-difference for the
    paper's forward differences with SLSQP), from its own initial guess (the squat-holding
    excitations) and, in the full run, from the N = 50 collocation solution; beside it
    collocation with the same control parameterization (solver.excitation_nodes =
    shooting_nodes, full run only).

"Same tolerance": both methods run with the problem's solver tolerance (1e-6 by default;
IPOPT's tol, SLSQP's ftol) and their objectives are compared on the same quantity, the
integral of sum_i w_i (F_i/F0_i)^2 dt (collocation: trapezoidal sum on its mesh, without
its 1e-4 regularization term; shooting: the CVODES quadrature), together with the final
terminal-constraint violation.  speedup_vs_shooting = shooting wall time / collocation
wall time at 50 intervals; if shooting did not converge within its budget the ratio is
a lower bound (speedup_is_lower_bound = true); with both converged it is a measured ratio.

--quick: collocation at 25 and 50 intervals only, the static frames along the N = 50
motion interpolated to 101 frames, and a shooting run truncated to a few iterations
(reported as truncated), no warm-started run.  The last line printed is one JSON object.

(d) Compiled derivatives (kneeforce.ocp.compiled) against CasADi's virtual machine, side by
    side in one run: the first compile into an empty cache (a temporary one unless --cache
    is given; compile_s), then every collocation figure on both paths (the compiled one with
    the warm cache, build included): ``collocation_wall_s`` and the other existing keys are
    the compiled path's when a compiler is present (``compiled``), the ``*_vm`` keys the
    virtual machine's; ``ms_per_iteration`` is IPOPT's solve time per iteration;
    ``hermite_simpson_wall_s_50``; ``warm_resolve_wall_s``: a 5 % change of the vasti's
    strength at 50 intervals warm-started from the base solution with its multipliers (build
    of the changed problem included); ``sweep_cases_per_minute``: a grid of --sweep-cases
    strengths at 50 intervals on a 2-worker LocalCluster, warm-started from the base case.
    The machine's load (os.getloadavg) is printed with the figures.  --no-shooting skips (c).

--mesh-refinement: instead of (a)-(d), mesh refinement with error control (solver.mesh_refinement,
    kneeforce.ocp.mesh) against uniform meshes, side by side in this process (each NLP built anew,
    the compiled derivatives as above): uniform 200 and 400 intervals, and refined from 25
    intervals with tolerance --mesh-tolerance (default 0.03) and max_intervals 400; per run the
    wall time of ``kneeforce.run.solve.solve`` (static optimization along the motion off), the
    final intervals, the peak tibiofemoral force (BW per knee) and its difference to the
    400-interval solution's.
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from kneeforce.model import musculotendon as mt
from kneeforce.ocp.collocation import Collocation
from kneeforce.ocp.formulation import Formulation
from kneeforce.ocp.shooting import solve_shooting
from kneeforce.ocp.static import StaticOptimizer
from kneeforce.problem.study import problem_from_mapping


def stress_integral(problem, t, X, Y):
    """Integral of the objective's terms (no regularization) by the trapezoidal rule on the samples."""
    fm = Formulation(problem)
    c = np.array(fm.term_integrands.map(len(t))(X.T, Y.T, np.zeros((fm.n_reference, len(t))))).sum(axis=0)
    return float(np.sum(0.5 * (c[1:] + c[:-1]) * np.diff(t)))


def collocation_terminal_violation(problem, X):
    from kneeforce.ocp.tasks import task_for
    fm = Formulation(problem)
    L = fm.x_layout
    final = {n: v for n, v in task_for(problem).final_coordinates(fm).items() if not fm.coordinates[n].fixed}
    return float(np.max(np.abs(np.r_[[X[-1, L.index("z", n)] - v for n, v in final.items()],
                                     [X[-1, L.index("zd", n)] for n in final]])))


def growth_of(col, meshes):
    growth = {}
    for a, b in itertools.pairwise(meshes):
        growth[f"{a}-{b}"] = math.log(col[b]["wall"] / col[a]["wall"]) / math.log(b / a)
    if len(meshes) > 1:
        growth[f"{meshes[0]}-{meshes[-1]}"] = (math.log(col[meshes[-1]]["wall"] / col[meshes[0]]["wall"])
                                               / math.log(meshes[-1] / meshes[0]))
    return growth


SHOOTING_KEYS = ("shooting_wall_s", "shooting_status", "shooting_converged", "shooting_truncated",
                 "shooting_iterations", "shooting_objective_eq29", "shooting_terminal_violation", "shooting_nodes",
                 "shooting_forward_integrations", "shooting_failed_integrations", "shooting_budget_s",
                 "speedup_vs_shooting", "speedup_is_lower_bound", "shooting_gradient",
                 "shooting_objective_rel_to_collocation", "shooting_warm_wall_s", "shooting_warm_converged",
                 "shooting_warm_iterations", "shooting_warm_objective_eq29", "shooting_warm_terminal_violation",
                 "collocation_excitation_nodes_objective_eq29", "collocation_excitation_nodes_converged")


def run_shooting(args, problem, col, budget, sh_iters, tol):
    """(c): the shooting runs; {"keys": their JSON entries, "describe": prints their table}."""
    changes = {"max_iterations": sh_iters} if sh_iters else {}
    if args.shooting_gradient:
        changes["shooting_gradient"] = args.shooting_gradient
    sp = problem.with_solver(method="shooting", **changes)
    grad = sp.solver.shooting_gradient
    nlp_name = "IPOPT (L-BFGS, exact sensitivities)" if grad == "sensitivity" else f"SLSQP ftol {tol:g}"
    print(f"  shooting: {sp.solver.shooting_nodes} nodes x 8 muscles, {grad} gradients, {nlp_name}, "
          f"max {sp.solver.max_iterations} iterations, budget {budget:.0f} s ...", flush=True)
    progress = sys.stderr if args.progress else None

    def shooting_run(guess=None):
        res = solve_shooting(sp, progress=progress, max_wall_time=budget, guess=guess)
        st = res.stats
        conv = bool(st["success"])
        trunc = (not conv) and (str(st["return_status"]).startswith("Maximum_WallTime_Exceeded")
                                or st["iterations"] >= sp.solver.max_iterations)
        stress = stress_integral(problem, res.t, res.x, res.y) if np.all(np.isfinite(res.x)) else float("nan")
        return res, st, conv, trunc, stress

    sh, sst, sh_conv, truncated, sh_stress = shooting_run()
    sh_wall = sst["wall_time_s"]
    print(f"  shooting (own guess): {sh_wall:.1f} s, {sst['iterations']} iterations, {sst['return_status']}",
          flush=True)
    warm = None
    if not args.quick:
        warm = shooting_run(col[50]["result"])
        print(f"  shooting (collocation warm start): {warm[1]['wall_time_s']:.1f} s, {warm[1]['iterations']} "
              f"iterations, {warm[1]['return_status']}", flush=True)
    col_k = None
    if not args.quick:
        K = sp.solver.shooting_nodes
        rk = Collocation(problem.with_solver(intervals=50, excitation_nodes=K)).solve()
        col_k = {"K": K, "converged": bool(rk.stats["success"]), "wall": rk.stats["wall_time_s"],
                 "stress_integral": stress_integral(problem, rk.t, rk.x, rk.y)}
        print(f"  collocation N=50 with excitation_nodes={K}: {col_k['wall']:.1f} s "
              f"({rk.stats['return_status']})", flush=True)

    def describe_all():
        print()
        print(f"Shooting (paper section 4.2: excitation nodes; {grad} gradients, {nlp_name})")
        ref = col[50]["stress_integral"]

        def describe(label, st, conv, trunc, stress):
            print(f"  {label}: status: {st['return_status']}  success: {conv}"
                  + ("  (TRUNCATED: budget/iteration limit)" if trunc else ""))
            print(f"    wall {st['wall_time_s']:.1f} s, {st['iterations']} iterations, {st.get('function_evaluations')} "
                  f"function and {st.get('gradient_evaluations')} gradient evaluations, "
                  f"{st['failed_integrations']} failed integrations")
            print(f"    objective (eq 29) {st['objective']:.5f} (trapezoid on its samples {stress:.5f}), "
                  f"{100 * (st['objective'] / ref - 1):+.2f} % against collocation N=50 {ref:.5f}; terminal violation "
                  f"{st['constraint_violation']:.2e} (collocation N=50 "
                  f"{collocation_terminal_violation(problem, col[50]['result'].x):.1e})")
            if st.get("cvodes_terminal_violation") is not None or st.get("open_loop_terminal_violation") is not None:
                print(f"    open-loop re-simulation of its excitations from x0: terminal violation "
                      f"{st.get('open_loop_terminal_violation')} (same integrator), "
                      f"{st.get('cvodes_terminal_violation')} (CVODES)")

        describe("own initial guess", sst, sh_conv, truncated, sh_stress)
        if warm is not None:
            describe("collocation warm start", warm[1], warm[2], warm[3], warm[4])
        if col_k is not None:
            print(f"  collocation N=50 with the same parameterization (excitation_nodes = {col_k['K']}): objective "
                  f"{col_k['stress_integral']:.5f}; shooting {100 * (sst['objective'] / col_k['stress_integral'] - 1):+.2f} %")
        speed = sh_wall / col[50]["wall"]
        label = "lower bound (shooting not converged)" if not sh_conv else "both converged: measured ratio"
        print(f"  speedup of collocation N=50 over shooting: {speed:.1f}x  [{label}]")

    ref = col[50]["stress_integral"]
    speed = sh_wall / col[50]["wall"]
    keys = {
        "shooting_wall_s": sh_wall,
        "shooting_status": sst["return_status"],
        "shooting_converged": sh_conv,
        "shooting_truncated": truncated,
        "shooting_iterations": sst["iterations"],
        "shooting_objective_eq29": sst["objective"],
        "shooting_terminal_violation": sst["constraint_violation"],
        "shooting_nodes": sst["shooting_nodes"],
        "shooting_forward_integrations": sst["forward_integrations"],
        "shooting_failed_integrations": sst["failed_integrations"],
        "shooting_budget_s": budget,
        "speedup_vs_shooting": speed,
        "speedup_is_lower_bound": not sh_conv,
        "shooting_gradient": grad,
        "shooting_objective_rel_to_collocation": sst["objective"] / ref - 1,
        "shooting_warm_wall_s": None if warm is None else warm[1]["wall_time_s"],
        "shooting_warm_converged": None if warm is None else warm[2],
        "shooting_warm_iterations": None if warm is None else warm[1]["iterations"],
        "shooting_warm_objective_eq29": None if warm is None else warm[1]["objective"],
        "shooting_warm_terminal_violation": None if warm is None else warm[1]["constraint_violation"],
        "collocation_excitation_nodes_objective_eq29": None if col_k is None else col_k["stress_integral"],
        "collocation_excitation_nodes_converged": None if col_k is None else col_k["converged"],
    }
    return {"keys": keys, "describe": describe_all}


def static_frames_by_ipopt(so, z, zd, zdd, x_k, F_sqp) -> dict:
    """The static frames solved by IPOPT alone, from the same starts as
    StaticOptimizer.solve: the plain NLP, then the elastic one; the side-by-side figure of (b)."""
    i_phi = so.coordinates.index("phi_k")
    nm, n = so.n_muscles, so.w_layout.size
    (lbx, ubx), (lbx_e, ubx_e) = so.variable_bounds("plain"), so.variable_bounds("elastic")
    plain, elastic = so.nlpsol("ipopt"), so.nlpsol("ipopt", "elastic")
    failed, diff = 0, 0.0
    t0 = time.perf_counter()
    for k in range(len(z)):
        w0, p = so.guess(z[k, i_phi], x_k[k]), so.parameters(z[k], zd[k], zdd[k])
        sol = plain(x0=w0, p=p, lbx=lbx, ubx=ubx, lbg=so.lbg, ubg=so.ubg)
        if not plain.stats()["success"]:
            sol = elastic(x0=np.r_[w0, np.zeros(2 * nm)], p=p, lbx=lbx_e, ubx=ubx_e, lbg=so.lbg, ubg=so.ubg)
            if not elastic.stats()["success"]:
                failed += 1
                continue
        if F_sqp is not None:
            F = mt.forces(so.body.muscles, np.array(sol["x"]).ravel()[:n][so.w_layout["f"]])
            diff = max(diff, float(np.max(np.abs(F - F_sqp[k]))))
    return {"wall_s": time.perf_counter() - t0, "failed": failed, "max_force_difference_N": diff}


def mesh_refinement_figures(problem, tolerance: float, compiled: bool) -> dict:
    """--mesh-refinement: uniform 200 and 400 intervals and refined from 25, side by side."""
    from kneeforce.ocp import collocation as colmod
    from kneeforce.run.solve import solve
    os.environ["KNEEFORCE_COMPILE"] = "auto" if compiled else "0"
    solve(problem.with_solver(intervals=10), static_along=False)         # this process's one-time costs
    cases = {"uniform_200": problem.with_solver(intervals=200), "uniform_400": problem.with_solver(intervals=400),
             "refined_from_25": problem.with_solver(intervals=25, mesh_refinement={
                 "tolerance": tolerance, "max_intervals": 400})}
    runs = {}
    for name, prob in cases.items():
        colmod._NLP_CACHE.clear()           # every figure builds its NLPs, as a new process would
        t0 = time.perf_counter()
        sol = solve(prob, static_along=False)
        wall = time.perf_counter() - t0
        s = sol.summary
        runs[name] = {"wall_s": wall, "intervals": s.get("mesh_intervals", s["intervals"]),
                      "refinements": s.get("mesh_refinements"), "mesh_max_error": s.get("mesh_max_error"),
                      "iterations_last_solve": s["iterations"], "converged": s["converged"],
                      "peak_tf_bw": s["peak_tibiofemoral_force_bw"],
                      "peak_tf_time_s": s["peak_tibiofemoral_force_time_s"]}
        print(f"  {name:>16}: {wall:6.2f} s, {runs[name]['intervals']} intervals, peak TF "
              f"{runs[name]['peak_tf_bw']:.4f} BW at {runs[name]['peak_tf_time_s']:.3f} s", flush=True)
    os.environ.pop("KNEEFORCE_COMPILE", None)
    ref = runs["uniform_400"]["peak_tf_bw"]
    for r in runs.values():
        r["peak_tf_difference_to_400"] = r["peak_tf_bw"] / ref - 1
    print()
    print(f"Mesh refinement (tolerance {tolerance:g}, max_intervals 400) against uniform meshes; load average "
          f"{os.getloadavg()[0]:.2f}")
    print(f"{'':>16} {'wall s':>8} {'intervals':>9} {'peak TF BW':>10} {'vs 400':>8}")
    for name, r in runs.items():
        print(f"{name:>16} {r['wall_s']:8.2f} {r['intervals']:9d} {r['peak_tf_bw']:10.4f} "
              f"{100 * r['peak_tf_difference_to_400']:+7.2f}%"
              + (f"  ({r['refinements']} refinements, largest estimated error {r['mesh_max_error']:.2e})"
                 if r["refinements"] is not None else ""))
    return {"mode": "mesh_refinement", "mesh_tolerance": tolerance, "mesh_refinement": runs}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="reduced run (under a minute)")
    ap.add_argument("--shooting-budget", type=float, default=None,
                    help="wall-time budget for shooting in s (default 600; quick: 25)")
    ap.add_argument("--shooting-iterations", type=int, default=None,
                    help="iteration limit (default: the problem's max_iterations; quick: 2)")
    ap.add_argument("--shooting-gradient", choices=("sensitivity", "forward-difference"), default=None,
                    help="override solver.shooting_gradient (default: the problem's, sensitivity)")
    ap.add_argument("--progress", action="store_true", help="print shooting iterations to stderr")
    ap.add_argument("--no-shooting", action="store_true", help="skip the shooting runs (c)")
    ap.add_argument("--cache", default=None,
                    help="cache folder of the compiled derivatives (default: a new temporary one, so that "
                         "the first compile is measured)")
    ap.add_argument("--sweep-cases", type=int, default=8, help="cases of the sweep figure (0: none)")
    ap.add_argument("--mesh-refinement", action="store_true",
                    help="only the mesh-refinement figures: uniform 200 and 400 against refined from 25")
    ap.add_argument("--mesh-tolerance", type=float, default=0.03,
                    help="solver.mesh_refinement.tolerance of --mesh-refinement (default 0.03)")
    args = ap.parse_args(argv)
    own_cache = None
    if args.cache is None:
        own_cache = tempfile.TemporaryDirectory(prefix="kneeforce-bench-cache-")
        args.cache = own_cache.name
    os.environ["KNEEFORCE_CACHE_DIR"] = args.cache

    problem = problem_from_mapping({})
    meshes = [25, 50] if args.quick else [25, 50, 100, 200]
    budget = args.shooting_budget if args.shooting_budget is not None else (25.0 if args.quick else 600.0)
    sh_iters = args.shooting_iterations if args.shooting_iterations is not None else (2 if args.quick else None)
    tol = problem.solver.tolerance
    print(f"kneeforce solver benchmark ({'quick' if args.quick else 'full'}); tolerance {tol:g} for every NLP")

    # (d) the first compile (empty cache) ------------------------------------------------------
    from kneeforce.ocp import compiled as compiled_mod
    load = os.getloadavg()
    print(f"  load average before: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (1, 5, 15 min) on "
          f"{os.cpu_count()} cores", flush=True)
    fm0 = Formulation(problem)
    compile_s = None
    have_cc = compiled_mod.compiler() is not None and compiled_mod.mode() != "off"
    if have_cc:
        t0 = time.perf_counter()
        pf = fm0.point_functions("sync")
        compile_s = pf.compile_s if pf.compiled else None
        have_cc = pf.compiled
        print(f"  first compile (empty cache {args.cache}): "
              + ("failed" if not have_cc else "cached already (--cache)" if compile_s is None else
                 f"{compile_s:.1f} s (whole call {time.perf_counter() - t0:.1f} s)"),
              flush=True)
    else:
        print("  no C compiler (or KNEEFORCE_COMPILE=0): virtual machine only", flush=True)

    if args.mesh_refinement:
        out = mesh_refinement_figures(problem, args.mesh_tolerance, compiled=have_cc)
        print(json.dumps({**out, "compiled": have_cc, "load_average_before": list(load),
                          "load_average_after": list(os.getloadavg())}))
        return

    def run_col(prob, use_compiled, **kw):
        from kneeforce.ocp import collocation as colmod
        colmod._NLP_CACHE.clear()           # every figure builds its NLP, as a new process would
        r = Collocation(prob, compiled=use_compiled).solve(**kw)
        st = r.stats
        return r, {"result": r, "wall": st["wall_time_s"], "build": st["build_time_s"], "solve": st["solve_time_s"],
                   "iterations": st["iterations"], "converged": bool(st["success"]), "status": st["return_status"],
                   "objective": r.objective, "stress_integral": stress_integral(problem, r.t, r.x, r.y),
                   "violation": st["constraint_violation"], "compiled": bool(st.get("compiled")),
                   "ms_per_iteration": 1000 * st["solve_time_s"] / max(1, st["iterations"])}

    # (a) collocation, both paths side by side ------------------------------------------------
    paths = ["vm", "compiled"] if have_cc else ["vm"]
    fresh = {}
    for path in paths:      # a new process, as `kneeforce run` (import excluded, build included)
        code = ("import json,time;from kneeforce.problem.study import problem_from_mapping as p;"
                "from kneeforce.ocp.collocation import Collocation as C;t=time.perf_counter();"
                f"r=C(p({{}}).with_solver(intervals=50),compiled={path == 'compiled'}).solve();"
                "print(json.dumps([r.stats['wall_time_s'],time.perf_counter()-t,r.stats['iterations'],"
                "r.stats['compiled']]))")
        env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1] / "src"))
        outp = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
        try:
            fresh[path] = json.loads(outp.stdout.strip().splitlines()[-1])
        except (ValueError, IndexError):
            fresh[path] = [float("nan"), float("nan"), None, None]
        print(f"  new process, N=50 {path:>8}: wall_time_s {fresh[path][0]:.2f} s (Collocation() + solve "
              f"{fresh[path][1]:.2f} s, {fresh[path][2]} iterations)", flush=True)
    t0 = time.perf_counter()
    for path in paths:      # one-time costs of this process (plugins, libraries, the per-key functions)
        Collocation(problem.with_solver(intervals=4), compiled=path == "compiled").solve()
    print(f"  process warm-up (both paths, N=4): {time.perf_counter() - t0:.2f} s", flush=True)
    cols = {k: {} for k in paths}
    for N in meshes:
        for path in paths:
            _, cols[path][N] = run_col(problem.with_solver(intervals=N), path == "compiled")
            c = cols[path][N]
            print(f"  collocation N={N:4d} {path:>8}: {c['wall']:7.2f} s ({c['iterations']} iterations, "
                  f"{c['ms_per_iteration']:.1f} ms/iteration, build {c['build']:.2f} s, {c['status']})", flush=True)
    main_path = "compiled" if have_cc else "vm"
    col = cols[main_path]
    hs = {}
    for path in paths:
        _, hs[path] = run_col(problem.with_solver(intervals=50, transcription="hermite-simpson"), path == "compiled")
        print(f"  Hermite-Simpson N=  50 {path:>8}: {hs[path]['wall']:7.2f} s ({hs[path]['iterations']} iterations, "
              f"{hs[path]['status']})", flush=True)
    rewarm = {}
    stronger = problem_from_mapping({"model": {"muscles": {"VAS": {"strength_scale": 1.05}}}})
    for path in paths:
        base50 = cols[path][50]["result"]
        cold_r, cold = run_col(stronger, path == "compiled")
        from kneeforce.ocp import collocation as colmod
        t0 = time.perf_counter()
        rw = Collocation(stronger, compiled=path == "compiled").solve(warm=base50)   # NLP reused (same process)
        wall = time.perf_counter() - t0
        rewarm[path] = {"wall": wall, "iterations": rw.stats["iterations"], "cold_wall": cold["wall"],
                      "cold_iterations": cold["iterations"], "converged": bool(rw.stats["success"]),
                      "objective_rel_to_cold": rw.objective / cold_r.objective - 1}
        print(f"  warm re-solve after +5 % vasti strength, N=50 {path:>8}: {wall:.2f} s ({rw.stats['iterations']} "
              f"iterations; cold {cold['wall']:.2f} s, {cold['iterations']} iterations; objective "
              f"{rewarm[path]['objective_rel_to_cold']:+.1e} relative to cold)", flush=True)
        del colmod
    sweep_cpm = {}
    if args.sweep_cases:
        from kneeforce.sweep.plan import plan_from_mapping
        from kneeforce.sweep.run import run_sweep
        k = args.sweep_cases
        values = [round(0.9 + 0.2 * i / max(1, k - 1), 6) for i in range(k)]
        plan = plan_from_mapping({"sweep": {"mode": "grid", "intervals": 50, "parameter": [
            {"path": "model.muscles.VAS.strength_scale", "values": values}]}})
        for path in paths:
            os.environ["KNEEFORCE_COMPILE"] = "auto" if path == "compiled" else "0"
            with tempfile.TemporaryDirectory(prefix="kneeforce-bench-sweep-") as tmp:
                t0 = time.perf_counter()
                res = run_sweep(plan, Path(tmp) / "sw", workers=2, figures=False)
                wall = time.perf_counter() - t0
            sweep_cpm[path] = 60.0 * k / wall
            print(f"  sweep of {k} cases, N=50, 2 workers {path:>8}: {wall:.1f} s, {sweep_cpm[path]:.1f} cases/min "
                  f"({res.ok} ok)", flush=True)
        os.environ.pop("KNEEFORCE_COMPILE", None)

    # (b) static optimization along the motion -------------------------------------------------
    src_N = 100 if 100 in col else 50
    r = col[src_N]["result"]
    t101 = np.linspace(0.0, problem.task.duration, 101)
    if len(r.t) == 101:
        X, Y = r.x, r.y
    else:
        X = np.column_stack([np.interp(t101, r.t, r.x[:, i]) for i in range(r.x.shape[1])])
        Y = np.column_stack([np.interp(t101, r.t, r.y[:, i]) for i in range(r.y.shape[1])])
    t0 = time.perf_counter()
    so = StaticOptimizer(problem)
    # the build: every solver a frame may try (kneeforce.ocp.static.StaticOptimizer.solve_frame)
    for method, kind in (("sqp", "feasibility"), ("sqp", "elastic"), ("ipopt", "plain"), ("ipopt", "elastic")):
        so.nlpsol(method, kind)
    t1 = time.perf_counter()
    static_ok, static_status, static_iters = True, "Solve_Succeeded", None
    try:
        L = so.formulation.x_layout, so.formulation.y_layout
        s = so.solve(t101, X[:, L[0]["z"]], X[:, L[0]["zd"]], Y[:, L[1]["zdd"]], x_k_guess=X[:, L[0].index("z", "x_k")],
                     skip_failed=True)
        static_iters = s.stats["iterations"]
        static_status = (f"{len(s.stats['elastic_frames'])} elastic frame(s), "
                         f"{len(s.stats['ipopt_frames'])} solved by IPOPT, the rest by SQP")
        if s.stats["failed_frames"]:
            static_ok, static_status = False, f"frames without a static solution: {s.stats['failed_frames']}"
    except Exception as e:                      # noqa: BLE001  (reported, not hidden)
        static_ok, static_status = False, f"failed: {e}"
    t2 = time.perf_counter()
    static_build, static_solve = t1 - t0, t2 - t1
    print(f"  static optimization, 101 frames along N={src_N}: build {static_build:.2f} s, "
          f"solve {static_solve:.2f} s ({static_status})", flush=True)
    static_ipopt = static_frames_by_ipopt(so, X[:, L[0]["z"]], X[:, L[0]["zd"]], Y[:, L[1]["zdd"]], X[:, 3],
                                          s.F_mt if static_ok else None)
    print(f"  the same frames by IPOPT alone (plain, then elastic): {static_ipopt['wall_s']:.2f} s "
          f"({static_ipopt['failed']} without a solution; forces against SQP's: "
          f"{static_ipopt['max_force_difference_N']:.2g} N at most)", flush=True)

    # (c) shooting ------------------------------------------------------------------------------
    shooting = None if args.no_shooting else run_shooting(args, problem, col, budget, sh_iters, tol)

    # table -------------------------------------------------------------------------------------
    print()
    print("Collocation (trapezoidal, IPOPT + MUMPS, exact derivatives), cold start")
    print(f"{'N':>5} {'wall s':>8} {'build s':>8} {'solve s':>8} {'iter':>5} {'ms/interval':>11} "
          f"{'conv':>5} {'J (eq 29)':>10} {'J + reg':>10}")
    for N in meshes:
        c = col[N]
        print(f"{N:5d} {c['wall']:8.2f} {c['build']:8.2f} {c['solve']:8.2f} {c['iterations']:5d} "
              f"{1000 * c['wall'] / N:11.1f} {c['converged']!s:>5} {c['stress_integral']:10.5f} "
              f"{c['objective']:10.5f}")
    growth = growth_of(col, meshes)
    print("growth exponent of wall time in N (t ~ N^p): " + ", ".join(f"p({k}) = {v:.2f}" for k, v in growth.items()))
    print()
    print(f"Compiled derivatives against CasADi's virtual machine (first compile: "
          f"{'-' if compile_s is None else f'{compile_s:.1f} s'}; load average {load[0]:.2f} before, "
          f"{os.getloadavg()[0]:.2f} now)")
    print(f"{'':>26}" + "".join(f"{p:>12}" for p in paths))
    for N in meshes:
        print(f"{f'wall s, N={N}':>26}" + "".join(f"{cols[p][N]['wall']:12.2f}" for p in paths))
        print(f"{f'iterations, N={N}':>26}" + "".join(f"{cols[p][N]['iterations']:12d}" for p in paths))
        print(f"{f'ms/iteration, N={N}':>26}" + "".join(f"{cols[p][N]['ms_per_iteration']:12.1f}" for p in paths))
    print(f"{'growth exponent':>26}" + "".join(
        f"{growth_of(cols[p], meshes).get(f'{meshes[0]}-{meshes[-1]}', float('nan')):12.2f}" for p in paths))
    print(f"{'Hermite-Simpson N=50 s':>26}" + "".join(f"{hs[p]['wall']:12.2f}" for p in paths))
    print(f"{'warm re-solve s':>26}" + "".join(f"{rewarm[p]['wall']:12.2f}" for p in paths))
    if sweep_cpm:
        print(f"{'sweep cases/minute':>26}" + "".join(f"{sweep_cpm[p]:12.1f}" for p in paths))
    print()
    print(f"Static optimization, 101 frames: build {static_build:.2f} s, solve {static_solve:.2f} s "
          f"({1000 * static_solve / 101:.1f} ms/frame, {static_iters} iterations in all, {static_status}); "
          f"IPOPT alone {static_ipopt['wall_s']:.2f} s ({static_ipopt['wall_s'] / max(static_solve, 1e-9):.1f}x)")
    if shooting is not None:
        shooting["describe"]()
    out = {
        "mode": "quick" if args.quick else "full",
        "tolerance": tol,
        "collocation_wall_s": {str(N): col[N]["wall"] for N in meshes},
        "collocation_build_s": {str(N): col[N]["build"] for N in meshes},
        "collocation_iterations": {str(N): col[N]["iterations"] for N in meshes},
        "collocation_converged": {str(N): col[N]["converged"] for N in meshes},
        "collocation_objective_eq29": {str(N): col[N]["stress_integral"] for N in meshes},
        "collocation_growth_exponent": growth,
        "static_101_wall_s": static_solve,
        "static_101_wall_s_ipopt": static_ipopt["wall_s"],
        "static_101_build_s": static_build,
        "static_101_converged": static_ok,
        "static_source_intervals": src_N,
    }
    out.update(shooting["keys"] if shooting is not None else {k: None for k in SHOOTING_KEYS})
    # (d) compiled against the virtual machine
    vm = cols["vm"]
    out.update({
        "compiled": main_path == "compiled",
        "compile_s": compile_s,
        "ms_per_iteration": {str(N): col[N]["ms_per_iteration"] for N in meshes},
        "hermite_simpson_wall_s_50": hs[main_path]["wall"],
        "hermite_simpson_iterations_50": hs[main_path]["iterations"],
        "warm_resolve_wall_s": rewarm[main_path]["wall"],
        "warm_resolve_iterations": rewarm[main_path]["iterations"],
        "warm_resolve_cold_wall_s": rewarm[main_path]["cold_wall"],
        "warm_resolve_cold_iterations": rewarm[main_path]["cold_iterations"],
        "sweep_cases_per_minute": sweep_cpm.get(main_path),
        "collocation_wall_s_vm": {str(N): vm[N]["wall"] for N in meshes},
        "collocation_build_s_vm": {str(N): vm[N]["build"] for N in meshes},
        "collocation_iterations_vm": {str(N): vm[N]["iterations"] for N in meshes},
        "collocation_growth_exponent_vm": growth_of(vm, meshes),
        "ms_per_iteration_vm": {str(N): vm[N]["ms_per_iteration"] for N in meshes},
        "hermite_simpson_wall_s_50_vm": hs["vm"]["wall"],
        "warm_resolve_wall_s_vm": rewarm["vm"]["wall"],
        "sweep_cases_per_minute_vm": sweep_cpm.get("vm"),
        "objective_compiled_minus_vm": ({str(N): col[N]["objective"] - vm[N]["objective"] for N in meshes}
                                        if main_path == "compiled" else None),
        "fresh_process_wall_s_50": fresh[main_path][0],
        "fresh_process_wall_s_50_vm": fresh["vm"][0],
        "load_average_before": list(load),
        "load_average_after": list(os.getloadavg()),
    })
    print(json.dumps(out))


if __name__ == "__main__":
    main()
