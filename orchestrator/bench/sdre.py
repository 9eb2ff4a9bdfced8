"""Bench item 1: the SDRE's Riccati solve, ours against scipy and the paper's literal method.

Each case is one (A, B, Q, R) of the paper's problems, built from ``models``:

``position``
    Table 1 state on the elliptic target orbit at apogee (eqs. 3, 44 exact form).
``attitude``
    A 6-state relative-attitude problem (eqs. 52-58 exact form), no wheels.
``attitude-wheels``
    The same with wheel momentum (asymmetric inertia, h_w != 0).
``repeated-eigenvalues``
    Isotropic inertia with weights that make every axis critically damped:
    three equal defective stable eigenvalue pairs, where the paper's
    eigenvector method fails.

Peers, timed on the same matrices in the same run, interleaved, best of
several repeats (these machines are shared and noisy): ``ours``
(:func:`models.riccati.solve_care`, the default ``"auto"``), ``scipy``
(:func:`scipy.linalg.solve_continuous_are`) and ``paper-eigen`` (the
literal eigenvector method, eq. 61). A ``floor-dgeev`` row times LAPACK's
eigen-decomposition of the prebuilt Hamiltonian alone: not a solver, but the
least any eigenvector method does, so its ``scipy_over_this`` bounds what
such a method can gain over scipy on this machine. Each row also gives the relative
Riccati residual (:func:`models.riccati.riccati_residual`) and the
solution's difference from scipy's.

Closed-loop sequences (issue 18: the warm start)
------------------------------------------------
The (A, B) of every controller step of a monolithic run
(:func:`models.closedloop.simulate`) of ``paper-position`` and
``docking-6dof``, recorded from the controllers while they run
(:func:`record_sequences`); one case per (scenario, controller). On each
sequence, in order: ``warm`` (the controller's own solve,
``_SDREBase._riccati``: :class:`models.riccati.WarmRiccati`, warm-started
Newton-Kleinman steps from the previous steps' solutions, a cold solve when
they are not accepted), ``cold`` (:func:`models.riccati.solve_care` on each
matrix) and ``scipy`` (:func:`scipy.linalg.solve_continuous_are` on each
matrix). The sequence is cut into chunks of :data:`CHUNK` steps; each chunk
is solved by the three in turn (the order rotating from chunk to chunk), so
that a noisy moment hits all three. Each row gives the microseconds per
step (the total over the sequence), ``scipy_over_this`` (scipy's total over
this one's) and ``scipy_over_this_paired`` (the median over the chunks of
the same ratio within the chunk), the relative residual of every step's
solution (median and maximum), the largest relative difference from scipy's
P, and for ``warm`` the cold solves, the fallbacks (warm starts that were
not accepted), the mean number of Newton steps and how many accepted solves
began with a chord step (:func:`models.riccati.solve_care_warm`).

The FMU figure (``fmu-doStep+F``)
--------------------------------
The built ``SDREController`` FMU through fmpy (``FMU2Slave``), position loop
only (``control_attitude = false``, the docking scenario's weights), driven
along the recorded ``docking-6dof`` controller inputs (a slowly moving
state, 0.04 s steps): per step ``setReal`` of the 9 inputs, ``doStep`` and
``getReal`` of ``F``, against scipy's solve of the same step's Riccati
problem, in interleaved chunks; ``scipy_over_this_paired`` is the median of
the chunks' ratios. The same with both loops (``F`` and ``tau`` read, two
Riccati solves per step) is reported beside it, without a goal.
"""

from __future__ import annotations

import statistics
import time
import timeit

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

from models import paper
from models.constants import MU_EARTH
from models.errors import RiccatiError
from models.plant import PlantParams
from models.riccati import hamiltonian, riccati_residual, solve_care, solve_eigen
from models.sdc import attitude_AB, position_A, position_B


def cases() -> dict:
    """``{name: (A, B, Q, R)}``: the benchmark's Riccati problems."""
    o = PlantParams().orbit.state(0.0)
    x = np.array(paper.TABLE1_R0 + paper.TABLE1_V0)
    out = {"position": (position_A(x, o.r, o.omega, o.omegadot, MU_EARTH), position_B(paper.CHASER_MASS),
                        paper.Q_position(), paper.R_position())}
    xa = np.array([0.02, -0.03, 0.01, 0.004, -0.008, 0.002])
    I_C = 520.0 * np.eye(3)
    A, B = attitude_AB(xa, I_C, np.linalg.inv(I_C))
    out["attitude"] = (A, B, paper.Q_attitude(), paper.R_attitude())
    I_a = np.diag([520.0, 610.0, 430.0])
    A, B = attitude_AB(xa, I_a, np.linalg.inv(I_a), np.array([1.0, -2.0, 0.5]))
    out["attitude-wheels"] = (A, B, paper.Q_attitude(), paper.R_attitude())
    J, r, qq = 520.0, 0.1, 1000.0
    A, B = attitude_AB(np.zeros(6), I_C, np.linalg.inv(I_C))
    out["repeated-eigenvalues"] = (A, B, np.diag([qq] * 3 + [np.sqrt(qq * J * J * r)] * 3), r * np.eye(3))
    return out


def _peers():
    return {"ours": lambda A, B, Q, R: solve_care(A, B, Q, R),
            "scipy": lambda A, B, Q, R: sla.solve_continuous_are(A, B, Q, R),
            "paper-eigen": lambda A, B, Q, R: solve_eigen(A, B, Q, R)[0]}


#: The floor row's name: LAPACK's eigen-decomposition of the Hamiltonian alone, not a solver.
FLOOR = "floor-dgeev"


def _floor(A, B, Q, R):
    """``dgeev`` of the prebuilt 2n x 2n Hamiltonian (eigenvalues and right eigenvectors), as a timed callable.

    The least an eigenvector method (eq. 61, the paper's and ours) has to do;
    scipy's time over this is the most any such method could gain over scipy.
    """
    H = np.asfortranarray(hamiltonian(A, B, Q, R))
    return lambda: lapack.dgeev(H, compute_vl=0)


def bench_sdre(quick: bool = False, fmu_dir="build/fmus", sequences: bool = True, log=None) -> list[dict]:
    """Time every peer on every case; one row per (case, peer).

    Row keys: ``item`` (``"sdre"``), ``case``, ``impl``, ``us_per_solve``
    (best of the repeats), ``residual``, ``diff_vs_scipy`` (max |P - P_scipy| /
    max |P_scipy|), ``scipy_over_this`` (scipy's time / this peer's: above 1
    is faster than scipy), ``error`` (when the method fails on the case).
    With ``sequences``, then the rows of :func:`bench_sequences` and :func:`bench_fmu` (the
    SDREController FMU is built into ``fmu_dir`` when missing or older than its sources).
    """
    number, repeat = (20, 5) if quick else (100, 15)
    rows = []
    for name, (A, B, Q, R) in cases().items():
        Ps = sla.solve_continuous_are(A, B, Q, R)
        results = {}
        for impl, fn in _peers().items():
            try:
                P = fn(A, B, Q, R)
            except RiccatiError as exc:
                results[impl] = {"error": str(exc).split(":")[0]}
                continue
            results[impl] = {"P": P, "times": []}
        results[FLOOR] = {"times": []}
        floor = _floor(A, B, Q, R)
        # interleave the peers' repeats so that a noisy moment hits all of them
        for _ in range(repeat):
            for impl, fn in _peers().items():
                if "times" in results[impl]:
                    t = timeit.timeit(lambda: fn(A, B, Q, R), number=number)
                    results[impl]["times"].append(t / number * 1e6)
            results[FLOOR]["times"].append(timeit.timeit(floor, number=number) / number * 1e6)
        t_scipy = min(results["scipy"]["times"])
        for impl, r in results.items():
            row = {"item": "sdre", "case": name, "impl": impl}
            if "error" in r:
                row.update({"us_per_solve": None, "residual": None, "diff_vs_scipy": None,
                            "scipy_over_this": None, "error": r["error"]})
            elif impl == FLOOR:
                t = min(r["times"])
                row.update({"us_per_solve": t, "residual": None, "diff_vs_scipy": None,
                            "scipy_over_this": t_scipy / t, "error": None})
            else:
                t = min(r["times"])
                row.update({"us_per_solve": t, "residual": riccati_residual(r["P"], A, B, Q, R),
                            "diff_vs_scipy": float(np.abs(r["P"] - Ps).max() / np.abs(Ps).max()),
                            "scipy_over_this": t_scipy / t, "error": None})
            rows.append(row)
    if sequences:
        recorded = record_sequences(quick)
        rows += bench_sequences(recorded, quick)
        rows += bench_fmu(recorded, quick, fmu_dir, log)
    return rows


#: The issue's goal: at least this many times faster than scipy, at a residual no worse than scipy's.
GOAL_SPEEDUP = 20.0


def goals(rows) -> dict:
    """Per case: ours at least :data:`GOAL_SPEEDUP` times faster than scipy, residual no worse than scipy's."""
    out = {}
    by = {(r["case"], r["impl"]): r for r in rows if r.get("item") == "sdre"}
    for case in dict.fromkeys(c for c, _ in by):
        ours, sp = by.get((case, "ours")), by.get((case, "scipy"))
        if not ours or not sp or ours.get("error") or sp.get("error"):
            continue
        fast = ours["scipy_over_this"]
        out[f"{case}: >= {GOAL_SPEEDUP:g}x faster than scipy"] = {
            "value": fast, "goal": f">= {GOAL_SPEEDUP:g}", "met": fast >= GOAL_SPEEDUP}
        out[f"{case}: residual no worse than scipy's"] = {
            "value": ours["residual"], "goal": f"<= {sp['residual']:.3g}", "met": ours["residual"] <= sp["residual"]}
    for case in dict.fromkeys(c for c, _ in by):
        warm, sp = by.get((case, "warm")), by.get((case, "scipy"))
        if warm and sp:
            fast = warm["scipy_over_this_paired"]
            out[f"{case}: warm >= {GOAL_SEQUENCE_SPEEDUP:g}x faster than scipy per step (paired)"] = {
                "value": fast, "goal": f">= {GOAL_SEQUENCE_SPEEDUP:g}", "met": fast >= GOAL_SEQUENCE_SPEEDUP}
            med, mx = warm["residual_median"], warm["residual_max"]
            out[f"{case}: warm residual no worse than scipy's (median, max)"] = {
                "value": f"{med:.3g}, {mx:.3g}", "goal": f"<= {sp['residual_median']:.3g}, {sp['residual_max']:.3g}",
                "met": med <= sp["residual_median"] and mx <= sp["residual_max"]}
        fmu = by.get((case, "fmu-doStep+read"))
        if fmu and "position loop" in case:
            fast = fmu["scipy_over_this_paired"]
            out[f"{case}: >= {GOAL_FMU_SPEEDUP:g}x faster than one scipy solve (paired)"] = {
                "value": fast, "goal": f">= {GOAL_FMU_SPEEDUP:g}", "met": fast >= GOAL_FMU_SPEEDUP}
    return out


# ----------------------------------------------------------------------------
# Closed-loop sequences and the FMU figure (issue 18)
# ----------------------------------------------------------------------------
#: Scenarios whose controller steps are recorded, and their simulated duration [s] (full, quick).
SEQUENCES = {"paper-position": (30000.0, 3000.0), "docking-6dof": (600.0, 60.0)}

#: Steps per interleaved chunk.
CHUNK = 100

#: The issue's goals: Riccati cost per closed-loop step (warm) against scipy's, and the FMU figure.
GOAL_SEQUENCE_SPEEDUP = 20.0
GOAL_FMU_SPEEDUP = 12.0


def record_sequences(quick: bool = False) -> dict:
    """The controllers' problems along monolithic runs of :data:`SEQUENCES`.

    Returns
    -------
    dict
        ``{(scenario, "position" | "attitude"): {"A": [...], "B": [...], "inputs": [...], "Q", "R",
        "ctrl": a fresh controller of the same kind and weights}}``; ``inputs`` are the
        arguments of each ``command`` call.
    """
    from models import closedloop, sdre

    out = {}
    current = {}
    solve, pos_cmd, att_cmd = (sdre._SDREBase._solve, sdre.SDREPositionController.command,
                               sdre.SDREAttitudeController.command)

    def key(self):
        return current["name"], "position" if isinstance(self, sdre.SDREPositionController) else "attitude"

    def rec_solve(self, A, B, x, *args, **kw):
        d = out.setdefault(key(self), {"A": [], "B": [], "inputs": [], "ctrl": self})
        d["A"].append(A.copy())
        d["B"].append(B.copy())
        return solve(self, A, B, x, *args, **kw)

    def rec_pos(self, *args, **kw):
        out.setdefault(key(self), {"A": [], "B": [], "inputs": [], "ctrl": self})["inputs"].append(args)
        return pos_cmd(self, *args, **kw)

    def rec_att(self, *args, **kw):
        out.setdefault(key(self), {"A": [], "B": [], "inputs": [], "ctrl": self})["inputs"].append(args)
        return att_cmd(self, *args, **kw)

    try:
        sdre._SDREBase._solve = rec_solve
        sdre.SDREPositionController.command = rec_pos
        sdre.SDREAttitudeController.command = rec_att
        for name, (full, short) in SEQUENCES.items():
            current["name"] = name
            closedloop.simulate(closedloop.scenarios()[name].with_(stop_time=short if quick else full))
    finally:
        sdre._SDREBase._solve = solve
        sdre.SDREPositionController.command = pos_cmd
        sdre.SDREAttitudeController.command = att_cmd
    for d in out.values():
        c = d.pop("ctrl")
        d["Q"], d["R"] = c.Q, c.R
        d["kind"] = type(c)
        d["args"] = ((c.mass, c.Q, c.R, c.u_max) if isinstance(c, sdre.SDREPositionController)
                     else (c.I_C, c.Q, c.R, c.u_max, c.wheels))
    return out


def _fresh(d):
    return d["kind"](*d["args"])


def bench_sequences(recorded: dict, quick: bool = False) -> list[dict]:
    """``warm``, ``cold`` and ``scipy`` on each recorded sequence, interleaved by chunks; three rows per case."""
    from models.riccati import solve_care

    rows = []
    for (scenario, loop), d in recorded.items():
        As, Bs, Q, R = d["A"], d["B"], d["Q"], d["R"]
        N = len(As)
        ctrl = _fresh(d)
        constant = all(np.array_equal(B, Bs[0]) for B in Bs)
        if constant:  # the controller's own B, one object for every step, as in the controller
            ctrl.B = Bs = [Bs[0]] * N
        riccati = ctrl._riccati
        out = {"warm": [None] * N, "cold": [None] * N, "scipy": [None] * N}
        times = {k: [] for k in out}

        def warm(lo, hi, P=out["warm"]):
            for i in range(lo, hi):
                P[i] = riccati(As[i], Bs[i], constant)

        def cold(lo, hi, P=out["cold"]):
            for i in range(lo, hi):
                P[i] = solve_care(As[i], Bs[i], Q, R)

        def scipy(lo, hi, P=out["scipy"]):
            for i in range(lo, hi):
                P[i] = sla.solve_continuous_are(As[i], Bs[i], Q, R)

        peers = {"warm": warm, "cold": cold, "scipy": scipy}
        order = list(peers)
        for c, lo in enumerate(range(0, N, CHUNK)):
            hi = min(N, lo + CHUNK)
            for impl in order[c % 3:] + order[:c % 3]:
                t0 = time.perf_counter()
                peers[impl](lo, hi)
                times[impl].append(time.perf_counter() - t0)
        w = ctrl.riccati
        steps = None
        # the Newton steps of each warm solve, replayed (not timed) for the mean
        replay = _fresh(d)
        if constant:
            replay.B = Bs[0]
        n_steps = []
        for i in range(N):
            replay._riccati(As[i], Bs[i], constant)
            if replay.riccati.last[0] == "warm":
                n_steps.append(replay.riccati.last[1])
        chords = replay.riccati.n_chord
        steps = float(np.mean(n_steps)) if n_steps else None
        t_scipy = sum(times["scipy"])
        for impl, Ps in out.items():
            res = [riccati_residual(P, A, B, Q, R) for P, A, B in zip(Ps, As, Bs)]
            diff = max(float(np.abs(P - Pz).max() / np.abs(Pz).max()) for P, Pz in zip(Ps, out["scipy"]))
            t = sum(times[impl])
            paired = statistics.median(s / x for s, x in zip(times["scipy"], times[impl]))
            rows.append({"item": "sdre", "case": f"{scenario}: {loop} sequence", "impl": impl, "steps": N,
                         "us_per_step": t / N * 1e6, "scipy_over_this": t_scipy / t,
                         "scipy_over_this_paired": paired,
                         "residual_median": float(np.median(res)), "residual_max": float(max(res)),
                         "diff_vs_scipy_max": diff,
                         "cold_solves": w.n_cold if impl == "warm" else None,
                         "fallbacks": w.n_fallback if impl == "warm" else None,
                         "newton_steps_mean": steps if impl == "warm" else None,
                         "chord_first_steps": chords if impl == "warm" else None})
    return rows


def bench_fmu(recorded: dict, quick: bool = False, fmu_dir="build/fmus", log=None) -> list[dict]:
    """The SDREController FMU's doStep and read of its command through fmpy, against scipy's solve of the same
    step's problem: interleaved chunks along the recorded ``docking-6dof`` controller inputs."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from fmus.build import ensure_built

    path = ensure_built(["SDREController"], fmu_dir, log=log)["SDREController"]
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    pos, att = recorded[("docking-6dof", "position")], recorded[("docking-6dof", "attitude")]
    N = len(pos["inputs"])
    h = 0.04
    rows = []
    unzipdir = extract(path)
    try:
        for case, both in (("docking-6dof: FMU doStep + F (position loop)", False),
                           ("docking-6dof: FMU doStep + F, tau (both loops)", True)):
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                            instanceName="sdre-bench")
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            Qp, Rp = pos["Q"], pos["R"]
            params = {"Q_r": Qp[0, 0], "Q_v": Qp[3, 3], "R_F": Rp[0, 0], "mass": pos["args"][0]}
            fmu.setReal([vr[k] for k in params], list(params.values()))
            fmu.setBoolean([vr["control_attitude"]], [both])
            if both:
                Qa, Ra = att["Q"], att["R"]
                ap = {"Q_q": Qa[0, 0], "Q_w": Qa[3, 3], "R_tau": Ra[0, 0], "tau_max": att["args"][3]}
                fmu.setReal([vr[k] for k in ap], list(ap.values()))
                fmu.setBoolean([vr["wheels"]], [bool(att["args"][4])])
            fmu.exitInitializationMode()
            names = [f"r[{i}]" for i in (1, 2, 3)] + [f"v[{i}]" for i in (1, 2, 3)] + ["r_T", "omega_T", "omegadot_T"]
            if both:
                names += [f"q[{i}]" for i in (1, 2, 3, 4)] + [f"w[{i}]" for i in (1, 2, 3)] + [f"h_w[{i}]" for i in (1, 2, 3)]
            in_vr = [vr[n] for n in names]
            out_vr = [vr[f"F[{i}]"] for i in (1, 2, 3)] + ([vr[f"tau[{i}]"] for i in (1, 2, 3)] if both else [])
            values = []
            for k in range(N):
                x, r_T, om, omd, _ = pos["inputs"][k]
                v = list(x) + [r_T, om, omd]
                if both:
                    q, w, hw = att["inputs"][k]
                    v += list(q) + list(w) + list(hw)
                values.append([float(a) for a in v])
            As, Bs, Q, R = pos["A"], pos["B"], pos["Q"], pos["R"]
            t_fmu, t_scipy = [], []
            set_real, get_real, do_step = fmu.setReal, fmu.getReal, fmu.doStep
            for ci, lo in enumerate(range(0, N, CHUNK)):
                hi = min(N, lo + CHUNK)
                for which in ((0, 1) if ci % 2 == 0 else (1, 0)):
                    t0 = time.perf_counter()
                    if which == 0:
                        for k in range(lo, hi):
                            set_real(in_vr, values[k])
                            do_step(k * h, h)
                            get_real(out_vr)
                        t_fmu.append(time.perf_counter() - t0)
                    else:
                        for k in range(lo, hi):
                            sla.solve_continuous_are(As[k], Bs[k], Q, R)
                        t_scipy.append(time.perf_counter() - t0)
            fmu.terminate()
            fmu.freeInstance()
            paired = statistics.median(s / f for s, f in zip(t_scipy, t_fmu))
            rows.append({"item": "sdre", "case": case, "impl": "fmu-doStep+read", "steps": N,
                         "us_per_step": sum(t_fmu) / N * 1e6, "scipy_us_per_solve": sum(t_scipy) / N * 1e6,
                         "scipy_over_this": sum(t_scipy) / sum(t_fmu), "scipy_over_this_paired": paired})
    finally:
        import shutil

        shutil.rmtree(unzipdir, ignore_errors=True)
    return rows
