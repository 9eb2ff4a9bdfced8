"""``rendezvous report``: reproduce the paper's four simulations (and the 6-DOF docking) and document them.

Writes ``OUT/README.md`` (tables, assumptions, errata with evidence,
sensitivity, convergence, robustness), ``OUT/summary.json`` (every number in
the tables; the tests pin the headline metrics against it) and the figures
(PNG). The headline runs, the step-halving check and the robustness runs are
co-simulations of the FMUs under the master; the robustness runs are Monte
Carlo campaigns of :mod:`orchestrator.campaign` (``rendezvous montecarlo``)
with its default dispersion, ``orchestrator/scenarios/dispersion-paper.toml``,
and its success criteria. The sensitivity sweeps use the monolithic loop of
``models/``, which the system tests show gives the same numbers. Everything is
seeded: regenerating changes nothing but the date.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import shutil
import tempfile
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from models import paper

CASES = ("paper-position", "paper-attitude-thrusters", "paper-attitude-hr0610", "paper-attitude-hr12",
         "docking-6dof")
PREFIX = {"paper-position": "position_", "paper-attitude-thrusters": "thrusters_",
          "paper-attitude-hr0610": "hr0610_", "paper-attitude-hr12": "hr12_", "docking-6dof": "docking_"}
HEADLINE = {
    "paper-position": ("time_to_1m_s", "target_periods_at_1m", "force_effort_kNs", "max_force_N"),
    "paper-attitude-thrusters": ("settling_time_s", "max_torque_Nm", "torque_effort_Nms"),
    "paper-attitude-hr0610": ("settling_time_s", "max_torque_Nm", "torque_effort_Nms"),
    "paper-attitude-hr12": ("settling_time_s", "max_torque_Nm", "torque_effort_Nms"),
    "docking-6dof": ("time_to_1m_s", "force_effort_kNs", "settling_time_s", "torque_effort_Nms"),
}
from orchestrator.campaign.common import DEFAULT_SEED as SEED  # noqa: E402 - one definition of the seed


def _cosim(name, fmu_dir, step=None, figures=None):
    """One co-simulation of a shipped case, through the run pipeline in memory (no results folder): ``{step_s,
    stop_time_s, status, metrics, error, figures, record}``; ``figures``: ``(folder, prefix)`` to draw its plots;
    ``record``: what produced it (:mod:`orchestrator.results.record`: the system and its sha256, every FMU's
    sha256 and GUID, every parameter value, the master settings, the versions)."""
    from orchestrator.run import RunSettings, run

    out = run(RunSettings(name, step=step, fmu_dir=fmu_dir, progress=False, plots=False, files=False,
                          command=("rendezvous", "report")))
    if out.result.status == "interrupted":  # the user's interrupt ends the report, not only this run
        raise KeyboardInterrupt
    files = _figures(out, *figures) if figures else []
    return {"step_s": out.spec.step if step is None else step, "stop_time_s": out.spec.stop_time,
            "status": out.result.status, "metrics": out.metrics, "error": out.result.error,
            "figures": [os.path.basename(f) for f in files], "record": out.record}


def _halved(args):
    """A step-halving run in a worker: ``(name, step, fmu_dir) -> metrics`` ({} when the run fails: a failed
    run is a result, not the end of the report)."""
    name, step, fmu_dir = args
    try:
        return _cosim(name, fmu_dir, step)["metrics"]
    except Exception:  # noqa: BLE001
        return {}


def _pool_map(fn, items, workers):
    if workers <= 1:
        return [fn(x) for x in items]
    with ProcessPoolExecutor(max_workers=workers) as ex:
        return list(ex.map(fn, items))


def _mono(args):
    from models.closedloop import scenarios, simulate

    name, changes = args
    return simulate(scenarios()[name].with_(**changes)).metrics


# ----------------------------------------------------------------------------
# Robustness: a Monte Carlo campaign (orchestrator.campaign) with its default dispersion
# ----------------------------------------------------------------------------
def robustness(name, runs, fmu_dir, workers, log=None):
    """The robustness runs of case ``name``: ``rendezvous montecarlo NAME --runs RUNS --seed SEED``.

    The campaign's default dispersion (:data:`orchestrator.campaign.dispersion.DEFAULT`, read from
    ``orchestrator/scenarios/dispersion-paper.toml``: the paper's 10 % state and parameter uncertainty and
    1e-4 disturbances, plant dispersed, controller nominal) and its success criteria. One seed for every
    case, so each case's runs are exactly those of that command (run ``i`` of two cases shares its
    generator, ``SeedSequence(SEED, spawn_key=(i,))``; the cases are summarised separately). Serial for
    ``workers`` 1, else a dask LocalCluster of ``workers`` processes (the same rows either way). The
    campaign's folder is temporary. The spread is over the successful runs (sample std, as the campaign's).
    """
    from orchestrator.campaign import run_campaign

    d = tempfile.mkdtemp(prefix="rdv_report_mc_")
    try:
        mode = {"serial": True} if workers <= 1 else {"workers": workers}
        res = run_campaign(name, runs, SEED, out_dir=d, fmu_dir=fmu_dir, progress=False, plots=False,
                           log=log or (lambda m: None), **mode)
    finally:
        shutil.rmtree(d, ignore_errors=True)
    if res.interrupted:
        raise KeyboardInterrupt
    if not res.complete:
        raise RuntimeError(f"robustness campaign of {name}: {len(res.rows)} of {runs} runs finished")
    return robustness_entry(res.summary, res.rows, HEADLINE[name])


def robustness_entry(summary, rows, keys) -> dict:
    """The report's ``robustness`` entry of one case from its campaign's summary and rows."""
    spread = {}
    for k in keys:
        vals = np.array([float(r[k]) for r in rows if r["success"] and r.get(k) is not None], float)
        if vals.size:
            spread[k] = {"mean": float(vals.mean()), "std": float(vals.std(ddof=1)) if vals.size > 1 else 0.0,
                         "min": float(vals.min()), "max": float(vals.max())}
    return {"runs": summary["runs"], "successes": summary["successes"], "failed": summary["failed"],
            "success_rate_ci95": summary["success_rate_ci95"], "spread": spread,
            "errors": [f["error"] for f in summary["failures"] if f["error"]][:3],
            "seed": summary["seed"], "criteria": summary["criteria"],
            "dispersion": {"source": summary["dispersion"]["source"],
                           "description": summary["dispersion"]["description"]}}


# ----------------------------------------------------------------------------
# Errata evidence
# ----------------------------------------------------------------------------
def errata():
    from models.constants import MU_EARTH
    from models.frames import lvlh_basis, relative_to_eci
    from models.orbit import paper_orbit_rate
    from models.plant import PlantParams
    from models.quaternion import normalize, xi
    from models.sdc import attitude_AB, attitude_f, paper_attitude_AB, paper_position_A, position_A, position_f

    orbit = PlantParams().orbit
    per = orbit.state(orbit.period / 2)
    out = {"eq8_ratio_at_perigee": per.omega / paper_orbit_rate(per.r),
           "eq8_ratio_expected": math.sqrt(1 + orbit.e)}
    st = orbit.state(0.0)
    x = np.array(paper.TABLE1_R0 + paper.TABLE1_V0)
    args = (st.r, st.omega, st.omegadot, MU_EARTH)
    f = position_f(x, *args)

    def acc(A):
        return float(np.linalg.norm(A[3:] @ x - f[3:]) / np.linalg.norm(f[3:]))

    out["eq44_residual"] = acc(paper_position_A(x, *args))
    out["ours_position_residual"] = acc(position_A(x, *args))
    I = np.diag([520.0, 600.0, 450.0])
    Ii = np.linalg.inv(I)
    xa = np.array([0.05, -0.04, 0.06] + list(paper.TABLE2_W0))
    h = np.array([1.0, -2.0, 0.5])
    fa = attitude_f(xa, I, Ii, h)
    A, _ = attitude_AB(xa, I, Ii, h)
    Ap, _ = paper_attitude_AB(xa, I, Ii, I, Ii, h, wheels=True)
    out["eq57_residual"] = float(np.linalg.norm(Ap @ xa - fa) / np.linalg.norm(fa))
    out["ours_attitude_residual"] = float(np.linalg.norm(A @ xa - fa) / np.linalg.norm(fa))
    q = normalize([0.1, -0.2, 0.3, 0.9])
    w = np.array([0.01, -0.02, 0.03])
    wx, wy, wz = w
    omega54 = np.array([[0, wz, -wy, wx], [-wz, 0, wx, wy], [wy, -wx, 0, wz], [-wx, -wy, wz, 0]])
    out["eq54_residual"] = float(np.linalg.norm(0.5 * omega54 @ q - 0.5 * xi(q) @ w) / np.linalg.norm(0.5 * xi(q) @ w))
    # eq. 67 as printed (z radial, x along-track; its second O_h read as O_theta), against the corrected form
    rT, vT = orbit.eci(0.0)
    C = lvlh_basis(rT, vT)
    X, Y, Z = paper.TABLE1_R0  # eq. 3 axes: X radial, Y along, Z normal
    Xd, Yd, Zd = paper.TABLE1_V0
    z, zd, xd, yd = X, Xd, Yd, Zd  # the paper's labels: z radial, x along-track, y normal
    v_printed = (st.rdot + zd - st.omega * (st.r + z)) * C[0] + (xd + st.omega * (st.r + z)) * C[1] + yd * C[2]
    _, v_true = relative_to_eci(rT, vT, [X, Y, Z], [Xd, Yd, Zd])
    out["eq67_velocity_error_mps"] = float(np.linalg.norm(v_printed - v_true))
    out["eq67_chaser_speed_mps"] = float(np.linalg.norm(v_true))
    out["period_s"] = orbit.period
    out["eccentricity"] = orbit.e
    return out


# ----------------------------------------------------------------------------
# The report
# ----------------------------------------------------------------------------
def verdict(ours, theirs):
    if ours is None:
        return "not reached", None
    d = (ours - theirs) / theirs
    a = abs(d)
    v = "reproduced" if a <= 0.02 else ("close" if a <= 0.10 else "not reproduced")
    return v, d


def _g(x, nd=4):
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    return f"{x:.{nd}g}"


def rewrite_markdown(out_dir="docs/results"):
    """Regenerate README.md from an existing summary.json (no runs)."""
    with open(os.path.join(out_dir, "summary.json")) as fh:
        summary = json.load(fh)
    with open(os.path.join(out_dir, "README.md"), "w") as fh:
        fh.write(markdown(summary))


def generate(out_dir="results/report", fmu_dir="build/fmus", runs=50, workers=2, quick=False, log=print):
    """Run everything and write the report; return the summary dict."""
    from fmus.build import ensure_built
    from fmus.build import FMUS

    os.makedirs(out_dir, exist_ok=True)
    ensure_built(FMUS, fmu_dir, log=log)
    summary = {"cases": {}, "convergence": {}, "robustness": {}, "sensitivity": {}}
    # 1. the headline co-simulations, with figures
    for name in CASES:
        log(f"report: {name}")
        r = _cosim(name, fmu_dir, figures=(out_dir, PREFIX[name]))
        summary["cases"][name] = {k: r[k] for k in ("step_s", "stop_time_s", "status", "metrics", "figures",
                                                     "record")}
    # 2. convergence: the same runs at half the step
    items = [(n, summary["cases"][n]["step_s"] / 2, fmu_dir) for n in CASES]
    log("report: step-halving runs")
    for n, half in zip(CASES, _pool_map(_halved, items, workers)):
        rows = {}
        for k in HEADLINE[n]:
            a, b = summary["cases"][n]["metrics"].get(k), half.get(k)
            rows[k] = {"H": a, "H/2": b, "change": None if (a is None or b is None or a == 0) else (b - a) / a}
        summary["convergence"][n] = rows
    # 3. sensitivity (monolithic)
    if not quick:
        log("report: sensitivity sweeps")
        thetas = [k * math.pi / 4 for k in range(8)]
        from models.plant import PlantParams

        res = _pool_map(_mono, [("paper-position", {"plant": PlantParams(theta0=t)}) for t in thetas], workers)
        summary["sensitivity"]["theta0"] = [{"theta0_rad": t, **{k: m[k] for k in HEADLINE["paper-position"]}}
                                            for t, m in zip(thetas, res)]
        inertias = [300.0, 400.0, 520.0, 650.0, 800.0]
        sweeps = []
        for name in ("paper-attitude-thrusters", "paper-attitude-hr0610", "paper-attitude-hr12"):
            for J in inertias:
                sweeps.append((name, J))
        res = _pool_map(_mono, [(n, {"plant": PlantParams(I_C=tuple(map(tuple, J * np.eye(3))),
                                                           I_T=tuple(map(tuple, J * np.eye(3)))),
                                      "controller_inertia": tuple(map(tuple, J * np.eye(3)))})
                                for n, J in sweeps], workers)
        summary["sensitivity"]["inertia"] = [{"case": n, "inertia_kgm2": J,
                                              **{k: m[k] for k in HEADLINE["paper-attitude-thrusters"]}}
                                             for (n, J), m in zip(sweeps, res)]
        asym = _pool_map(_mono, [(n, {"plant": PlantParams(I_C=tuple(map(tuple, np.diag([400.0, 520.0, 650.0])))),
                                      "controller_inertia": tuple(map(tuple, np.diag([400.0, 520.0, 650.0])))})
                                 for n in ("paper-attitude-thrusters", "paper-attitude-hr0610")], workers)
        summary["sensitivity"]["asymmetric_inertia"] = {
            "inertia_kgm2": [400.0, 520.0, 650.0],
            "thrusters_effort_Nms": asym[0]["torque_effort_Nms"], "hr0610_effort_Nms": asym[1]["torque_effort_Nms"]}
        sett = {}
        from models.closedloop import scenarios, simulate
        from models.metrics import compute_metrics

        r = simulate(scenarios()["paper-attitude-thrusters"])
        for frac in (0.05, 0.02, 0.01, 0.005):
            sett[str(frac)] = compute_metrics(r.t, q=r.series["q"], w=r.series["w"], settle_fraction=frac)[
                "settling_time_s"]
        summary["sensitivity"]["settling_threshold"] = sett
    # 4. robustness (co-simulation)
    for name in ("paper-position", "paper-attitude-thrusters"):
        n = max(5, runs // 5) if quick else runs
        log(f"report: robustness, {name}, {n} runs (rendezvous montecarlo {name} --runs {n} --seed {SEED})")
        summary["robustness"][name] = robustness(name, n, fmu_dir, workers, log)
    summary["errata"] = errata()
    with open(os.path.join(out_dir, "summary.json"), "w") as fh:
        json.dump(summary, fh, indent=2, sort_keys=True)
    rewrite_markdown(out_dir)  # from summary.json as written: README.md is markdown() of that file
    return summary


def _figures(out, out_dir, prefix):
    """The run's plots (the same as ``rendezvous run`` draws), as ``out_dir/<prefix><name>.png``."""
    from orchestrator.results import run_plots

    return run_plots(out.columns, None, out_dir, prefix)


def _ordered(d, order=CASES):
    """The items of ``d`` in ``order`` (then any other key): the README's tables do not depend on the order
    of summary.json, whose keys are sorted."""
    return [(k, d[k]) for k in order if k in d] + [(k, v) for k, v in d.items() if k not in order]


def _robustness_markdown(R) -> list:
    first = next((r for _, r in _ordered(R)), {})
    disp = first.get("dispersion", {})
    L = ["## Robustness: 10 % state and parameter uncertainty, 1e-4 disturbances", "",
         "Each case is a Monte Carlo campaign (`orchestrator.campaign`, as `rendezvous montecarlo CASE --runs N "
         f"--seed {first.get('seed', SEED)}`) with the campaign's default dispersion, "
         f"`{disp.get('source', '-')}`: the plant perturbed (mass, initial state, and inertia for attitude, each "
         "by a uniform factor in [0.9, 1.1]; a constant 1e-4 N or N.m disturbance in a random direction), the "
         "controller nominal. Success is the dispersion's criteria (below); the spread is over the successful "
         "runs (std: sample standard deviation); the interval is the success rate's 95 % Wilson interval.", "",
         "| case | runs | successes | 95 % interval | quantity | mean | std | min | max |",
         "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for n, r in _ordered(R):
        ci = r.get("success_rate_ci95")
        ci = f"{100 * ci[0]:.1f}-{100 * ci[1]:.1f} %" if ci else "-"
        first_row = True
        for k, s in _ordered(r["spread"], HEADLINE.get(n, ())):
            head = (n, r["runs"], r["successes"], ci) if first_row else ("", "", "", "")
            L.append("| " + " | ".join(map(str, head)) + f" | {k} | {_g(s['mean'], 6)} | {_g(s['std'], 3)} | "
                     f"{_g(s['min'], 6)} | {_g(s['max'], 6)} |")
            first_row = False
    L.append("")
    for n, r in _ordered(R):
        if r.get("criteria"):
            L.append(f"* {n}: success when the run completes and " + "; ".join(r["criteria"]) + ".")
        if r.get("errors"):
            L.append(f"* {n}, first errors: " + "; ".join(f"`{e}`" for e in r["errors"]))
    L.append("")
    return L


def _asym_diff(S):
    a = S["sensitivity"].get("asymmetric_inertia")
    if not a:
        return "- (sweep not run)"
    d = (a["hr0610_effort_Nms"] - a["thrusters_effort_Nms"]) / a["thrusters_effort_Nms"]
    return (f"{100 * d:+.3f} % (thrusters {a['thrusters_effort_Nms']:.5g}, HR0610 {a['hr0610_effort_Nms']:.5g} "
            "N.m.s)")


def _initial_momentum() -> str:
    """The chaser's initial angular momentum, I |w0| (Table 2; isotropic inertia), as printed in the README."""
    inertia = paper.INERTIA_C[0][0]
    w0 = math.sqrt(sum(x * x for x in paper.TABLE2_W0))  # rad/s
    return f"{inertia:g} kg.m^2 x {math.degrees(w0):.4f} deg/s = {inertia * w0:.4g} N.m.s"


def _settling(S) -> str:
    """``5 %: 13.87 s, 2 %: ...``: each settling threshold with its own value, largest threshold first (the
    keys of summary.json are fractions as text, sorted as text there: not in this order)."""
    sett = S["sensitivity"].get("settling_threshold")
    if not sett:
        return "- (sweep not run)"
    pairs = sorted(((float(k), v) for k, v in sett.items()), reverse=True)
    return ", ".join(f"{100 * f:g} %: {_g(v)} s" for f, v in pairs)


def markdown(S) -> str:
    c = S["cases"]
    L = ["# Reproducing Navabi & Akhromadi: results", "",
         "Generated by `rendezvous report` (" + datetime.date.today().isoformat() + "); every number below is in "
         "`summary.json`. The headline runs, the step-halving runs and the robustness runs are co-simulations "
         "of this project's FMUs under its master (Gauss-Seidel), the robustness runs as Monte Carlo campaigns "
         "of `rendezvous montecarlo`; the sensitivity sweeps use the monolithic loop of `models/`, which gives "
         "the same numbers (`tests/system`).", ""]
    L += ["## Results against the paper", ""]
    for name, rows in paper.REPORTED.items():
        m = c[name]["metrics"]
        L += [f"### {name} (communication step {c[name]['step_s']:g} s, {c[name]['stop_time_s']:g} s)", "",
              "| quantity | paper | ours | difference | verdict | definition used |",
              "| --- | --- | --- | --- | --- | --- |"]
        for key, theirs, unit, definition in rows:
            ours = m.get(key)
            v, d = verdict(ours, theirs)
            L.append(f"| {key} | {theirs:g} {unit} | {_g(ours, 6)} {unit} | "
                     f"{'-' if d is None else f'{100 * d:+.1f} %'} | {v} | {definition} |")
        L.append("")
    L += ["Verdicts: reproduced within 2 %, close within 10 %, otherwise not reproduced.", ""]
    L += ["What the paper says that is not a number: the HR12 run saturates at first (ours: "
          f"max axis torque {_g(c['paper-attitude-hr12']['metrics']['max_torque_axis_Nm'])} N.m, the 0.2 N.m limit, "
          "on x, y and z at the start), settles later than the thrusters "
          f"({_g(c['paper-attitude-hr12']['metrics']['settling_time_s'])} s against "
          f"{_g(c['paper-attitude-thrusters']['metrics']['settling_time_s'])} s), and the wheels keep a constant "
          f"momentum afterwards ({_g(c['paper-attitude-hr0610']['metrics']['final_wheel_momentum_Nms'])} N.m.s, "
          f"the chaser's initial angular momentum {_initial_momentum()}).", ""]
    E = S["errata"]
    L += ["## Why some values are not reproduced", "",
          f"* **Rendezvous time and target periods are inconsistent in the paper**: 20 235 s is "
          f"{20235 / E['period_s']:.3f} periods of the stated orbit ({E['period_s']:.0f} s), not 1.79; 1.79 periods "
          f"would be {1.79 * E['period_s']:.0f} s. Ours ({_g(c['paper-position']['metrics']['time_to_1m_s'], 6)} s, "
          f"{_g(c['paper-position']['metrics']['target_periods_at_1m'])} periods) lies between the two.",
          "* **Settling time**: the paper gives no criterion. Ours, by threshold (a fraction of each signal's "
          "peak): " + _settling(S) + ". None gives 45 s.",
          "* **HR0610 effort (7.334 against 7.417 without wheels)**: with an isotropic inertia and the Table 2 start "
          "the chaser turns about a fixed axis, h_w stays parallel to the body rate and the wheel term omega x h_w "
          "vanishes: thrusters and HR0610 give identical trajectories (ours: both "
          f"{_g(c['paper-attitude-thrusters']['metrics']['torque_effort_Nms'], 5)} N.m.s). Even with an asymmetric "
          f"inertia diag(400, 520, 650) kg.m^2 the wheel term changes the effort by only {_asym_diff(S)}: the "
          "paper's 1.1 % difference does not come from the physics; its eq. (56) FO term (which carries I_T and is "
          "not the wheels' gyroscopic term) is the likely source.",
          "* **HR12 effort** depends on how the saturated phase is counted and on the inertia (sweep below).", ""]
    L += ["## Assumptions where the paper is silent", "",
          "| item | choice | why |", "| --- | --- | --- |",
          "| axes | eq. (3): x radial, y along-track, z orbit normal; Table 1 applied in these axes | eqs. (4), (44), (65) use another labelling; eq. (3) is the model |",
          "| target initial true anomaly | pi (apogee) | the start consistent with the reported effort and peak force (sweep below) |",
          "| inertias | chaser isotropic 520 kg.m^2, target the same | the no-wheel effort then matches 7.417 (sweep below) |",
          "| effort | integral of norm(u) dt | the definition under which the paper's numbers are consistent, whatever units it prints |",
          "| position thrust | not saturated | no force limit is stated |",
          f"| SDRE re-solution | at every communication step ({paper.POSITION_STEP:g} s position, "
          f"{paper.ATTITUDE_STEP:g} s attitude), command held | sample-and-hold, as in the co-simulation; "
          "the attitude step is the one at which every headline number changes by less than 0.5 % when halved |",
          "| rendezvous criterion | first time the range is below 1 m | the paper's final spiral is about 1 m |",
          "| settling criterion | 2 % of each signal's peak | usual; the paper gives none |",
          "| attitude run length | 150 s | the paper's figures end after the transient |",
          "| disturbances | 1e-4 N and 1e-4 N.m, constant, random direction | the paper gives no unit |",
          "| mu, Earth radius | 3.986004418e14 m^3/s^2, 6378137 m | WGS-84 |", ""]
    L += ["## Errata in the paper, with evidence", "",
          f"* **Eqs. (8)-(9)**: omega = sqrt(mu/r^3) holds only on a circle. At perigee the exact rate h/r^2 is "
          f"{E['eq8_ratio_at_perigee']:.4f} times it (sqrt(1 + e) = {E['eq8_ratio_expected']:.4f}); eq. (9) inherits "
          "the slip. Tested against finite differences of the Kepler solution (`tests/models/test_orbit.py`).",
          f"* **Eq. (44)** is not a factorisation of eq. (3): the acceleration rows of A(x) x differ from the dynamics "
          f"by {E['eq44_residual']:.3f} (relative) at the Table 1 state; ours: {E['ours_position_residual']:.1e}.",
          f"* **Eqs. (52)-(58)**: relative residual {E['eq57_residual']:.3f} at a 10-degree attitude error (the "
          f"kinematics block lacks the 1/2 of eq. 53, CO is not the Euler term); ours {E['ours_attitude_residual']:.1e}.",
          f"* **Eq. (54)**: the (4, 3) entry of Omega has the wrong sign: 1/2 Omega q differs from 1/2 Q(q) omega "
          f"(eq. 15) by {E['eq54_residual']:.3f} (relative) for a generic state.",
          f"* **Eq. (67)** as printed (its radial term -omega (r_T + z), O_h twice): the chaser velocity it gives at "
          f"the Table 1 state is off by {E['eq67_velocity_error_mps']:.0f} m/s (of {E['eq67_chaser_speed_mps']:.0f} "
          "m/s); the corrected form is in `models/frames.py` and is checked against the inertial truth.",
          "* **Eq. (6)** (no-drift condition) is written for the other axis labelling; in the eq. (3) axes it is "
          "ydot0 = -2 n x0 (`models.translation.cw_drift_free_ydot`, tested).", ""]
    L += ["## Convergence: each headline number at half the communication step", "",
          "| case | quantity | H | H/2 | change |", "| --- | --- | --- | --- | --- |"]
    for n, rows in _ordered(S["convergence"]):
        for k, r in _ordered(rows, HEADLINE[n]):
            ch = r["change"]
            L.append(f"| {n} | {k} | {_g(r['H'], 7)} | {_g(r['H/2'], 7)} | "
                     f"{'-' if ch is None else f'{100 * ch:+.3f} %'} |")
    worst = max((abs(r["change"]) for rows in S["convergence"].values() for r in rows.values()
                 if r["change"] is not None), default=0.0)
    L += ["", f"Largest change: {100 * worst:.3f} % (target: below 0.5 %).", ""]
    if S["sensitivity"].get("theta0"):
        L += ["## Sensitivity", "", "Target initial true anomaly, position case:", "",
              "| theta0 [rad] | time to 1 m [s] | periods | effort [kN.s] | max force [N] |",
              "| --- | --- | --- | --- | --- |"]
        for r in S["sensitivity"]["theta0"]:
            L.append(f"| {r['theta0_rad']:.4f} | {_g(r['time_to_1m_s'], 6)} | {_g(r['target_periods_at_1m'])} | "
                     f"{_g(r['force_effort_kNs'], 5)} | {_g(r['max_force_N'], 5)} |")
        L += ["", "Chaser inertia (isotropic, controller nominal = plant), attitude cases:", "",
              "| case | inertia [kg.m^2] | settling [s] | max torque [N.m] | effort [N.m.s] |",
              "| --- | --- | --- | --- | --- |"]
        for r in S["sensitivity"]["inertia"]:
            L.append(f"| {r['case']} | {r['inertia_kgm2']:g} | {_g(r['settling_time_s'])} | "
                     f"{_g(r['max_torque_Nm'])} | {_g(r['torque_effort_Nms'], 5)} |")
        L.append("")
    L += _robustness_markdown(S["robustness"])
    L += ["## Figures", "", "| paper | figure |", "| --- | --- |"]
    figs = [("Fig. 2, relative position", "position_relative_position.png"), ("range (log)", "position_range.png"),
            ("Fig. 3, control force", "position_control_force.png"),
            ("Fig. 4, relative trajectory", "position_relative_trajectory.png"),
            ("Fig. 5, relative velocity", "position_relative_velocity.png"),
            ("Fig. 6, inertial trajectories", "position_eci_trajectories.png"),
            ("Fig. 7, quaternions (thrusters)", "thrusters_quaternions.png"),
            ("Fig. 8, angular velocity (thrusters)", "thrusters_angular_velocity.png"),
            ("Fig. 9, control torque (thrusters)", "thrusters_control_torque.png"),
            ("Fig. 10, quaternions (HR0610)", "hr0610_quaternions.png"),
            ("Fig. 11, angular velocity (HR0610)", "hr0610_angular_velocity.png"),
            ("Fig. 12, control torque (HR0610)", "hr0610_control_torque.png"),
            ("Fig. 13, wheel momentum (HR0610)", "hr0610_wheel_momentum.png"),
            ("Fig. 14, quaternions (HR12)", "hr12_quaternions.png"),
            ("Fig. 15, angular velocity (HR12)", "hr12_angular_velocity.png"),
            ("Fig. 16, control torque (HR12)", "hr12_control_torque.png"),
            ("Fig. 17, wheel momentum (HR12)", "hr12_wheel_momentum.png")]
    for cap, f in figs:
        L.append(f"| {cap} | ![{cap}]({f}) |")
    L += ["", "The 6-DOF docking case (not in the paper): `docking_*.png`; its metrics: "
          + ", ".join(f"{k} {_g(c['docking-6dof']['metrics'].get(k), 5)}" for k in HEADLINE["docking-6dof"]) + ".",
          ""]
    return "\n".join(L)
