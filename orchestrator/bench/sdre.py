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
"""

from __future__ import annotations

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


def bench_sdre(quick: bool = False) -> list[dict]:
    """Time every peer on every case; one row per (case, peer).

    Row keys: ``item`` (``"sdre"``), ``case``, ``impl``, ``us_per_solve``
    (best of the repeats), ``residual``, ``diff_vs_scipy`` (max |P - P_scipy| /
    max |P_scipy|), ``scipy_over_this`` (scipy's time / this peer's: above 1
    is faster than scipy), ``error`` (when the method fails on the case).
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
    return rows


def main():  # pragma: no cover - a quick look from the command line
    for r in bench_sdre(quick=True):
        if r["error"]:
            print(f"{r['case']:22s} {r['impl']:12s} fails: {r['error']}")
        elif r["residual"] is None:
            print(f"{r['case']:22s} {r['impl']:12s} {r['us_per_solve']:8.1f} us  x{r['scipy_over_this']:.1f} vs scipy")
        else:
            print(f"{r['case']:22s} {r['impl']:12s} {r['us_per_solve']:8.1f} us  residual {r['residual']:.1e}  "
                  f"x{r['scipy_over_this']:.1f} vs scipy")


if __name__ == "__main__":
    main()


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
    return out
