"""Bench item ``isolation``: the FMUs in process against the FMUs in a model process of their own.

The FMU binary decides at the first instantiation of each loaded copy where its
models run (``docs/export.md``, "In process and out of process"); with
``RENDEZVOUS_FMU_ISOLATE=1`` in the environment at that moment, in a model
process. Each system loaded here extracts its FMUs afresh (new copies of the
binary), so one process measures both modes, alternately:

``fmi2GetReal of 3 values``
    Two copies of the plant FMU, one in process and one isolated, each
    initialised; ``fmi2GetReal`` of 3 outputs called through ctypes in a loop, the
    two loops alternating. The row gives the time per call of each and their
    difference, the forwarding's cost (the goal: at most 5 us).
``docking-6dof``
    :func:`orchestrator.bench.endtoend.cosim` (what ``rendezvous run
    docking-6dof --no-plots`` does after loading) with every FMU in process, and
    with every FMU isolated, alternating: in the one model process the three FMUs
    share (``RENDEZVOUS_FMU_ISOLATE=1``, the default), and in a model process
    each (``=fmu``); Gauss-Seidel, and Jacobi, whose steps could in principle
    overlap across model processes (this master calls them one after the other).
    The goal: isolated at most 1.5x the in-process wall time (Gauss-Seidel, one
    model process, the paired ratio's median).

Every figure compares runs made in this process, one after the other; none is
a pass/fail test.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import shutil
import statistics
import tempfile
import time

ITEM = "isolation"
GOAL_CALL_US = 5.0
GOAL_RATIO = 1.5
ENV = "RENDEZVOUS_FMU_ISOLATE"
#: simulated duration of docking-6dof [s] (full, quick), runs of each (full, quick)
DURATION = (600.0, 20.0)
REPEATS = (3, 2)
CALLS = (20000, 5000)


#: The isolated variants measured: (algorithm, RENDEZVOUS_FMU_ISOLATE, the row's impl).
VARIANTS = (("gauss-seidel", "1", "every FMU, one model process"),
            ("gauss-seidel", "fmu", "every FMU, a model process each"),
            ("jacobi", "1", "every FMU, one model process"))


@contextlib.contextmanager
def isolated(on):
    """``RENDEZVOUS_FMU_ISOLATE`` set for the instantiations inside: ``on`` a value ("1", "fmu"), True ("1") or
    False ("0")."""
    old = os.environ.get(ENV)
    os.environ[ENV] = on if isinstance(on, str) else ("1" if on else "0")
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(ENV, None)
        else:
            os.environ[ENV] = old


class _Plant:
    """An initialised instance of the plant FMU, extracted into its own folder (its own copy of the binary)."""

    def __init__(self, fmu, work, isolate):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(fmu)
        self.dir = extract(fmu, unzipdir=tempfile.mkdtemp(prefix="iso_", dir=work))
        with isolated(isolate):
            self.s = FMU2Slave(guid=md.guid, unzipDirectory=self.dir, modelIdentifier=md.coSimulation.modelIdentifier,
                               instanceName="bench")
            self.s.instantiate()
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()
        self.s.exitInitializationMode()
        outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"][:3]
        self.vr = (ctypes.c_uint * 3)(*outs)
        self.vals = (ctypes.c_double * 3)()
        self.get = self.s.dll.fmi2GetReal

    def time_calls(self, n) -> float:
        get, c, vr, vals = self.get, self.s.component, self.vr, self.vals
        t0 = time.perf_counter()
        for _ in range(n):
            get(c, vr, 3, vals)
        return (time.perf_counter() - t0) / n

    def close(self):
        self.s.terminate()
        self.s.freeInstance()


def bench_isolation(quick: bool = False, fmu_dir="build/fmus", work_dir=None, log=None) -> list[dict]:
    """The two comparisons above; rows with ``case`` ``fmi2GetReal(3)`` and ``docking-6dof (<algorithm>)``.

    Returns
    -------
    list of dict
        Call rows: ``in_process_us``, ``isolated_us``, ``overhead_us`` (the best of the alternating rounds each);
        run rows: ``in_process_s``, ``isolated_s`` (best walls), ``ratio`` (best / best), ``ratio_paired``
        (median of the ratios of runs made one after the other), ``simulated_s``, ``repeats``.
    """
    from orchestrator.bench.endtoend import cosim
    from fmus.build import ensure_built

    from fmus.build import FMUS

    log = log or (lambda m: None)
    ensure_built(FMUS, fmu_dir, log=log)
    own = work_dir is None
    work_dir = work_dir or tempfile.mkdtemp(prefix="rdv_bench_iso_")
    rows = []
    try:
        fmu = os.path.join(fmu_dir, "RelativeMotionPlant.fmu")
        local, remote = _Plant(fmu, work_dir, False), _Plant(fmu, work_dir, True)
        n = CALLS[1 if quick else 0]
        best = {"in": float("inf"), "iso": float("inf")}
        for i in range(5):
            log(f"bench: isolation, fmi2GetReal of 3 values, round {i + 1}/5")
            for key, p in ((("in", local), ("iso", remote)) if i % 2 == 0 else (("iso", remote), ("in", local))):
                best[key] = min(best[key], p.time_calls(n))
        local.close()
        remote.close()
        rows.append({"item": ITEM, "case": "fmi2GetReal(3)", "impl": "forwarded call", "calls": n, "in_process_us": best["in"] * 1e6,
                     "isolated_us": best["iso"] * 1e6, "overhead_us": (best["iso"] - best["in"]) * 1e6})
        T = DURATION[1 if quick else 0]
        reps = REPEATS[1 if quick else 0]
        for algorithm, mode, impl in VARIANTS:
            walls = {False: [], True: []}
            for i in range(reps):
                for iso in ((False, True) if i % 2 == 0 else (True, False)):
                    log(f"bench: isolation, docking-6dof ({algorithm}, {T:g} s), run {i + 1}/{reps}: "
                        f"{impl if iso else 'in process'}")
                    with isolated(mode if iso else False):
                        w, _, _ = cosim("docking-6dof", T, fmu_dir, os.path.join(work_dir, "run"),
                                        algorithm=algorithm)
                    walls[iso].append(w)
            pairs = [b / a for a, b in zip(walls[False], walls[True])]
            rows.append({"item": ITEM, "case": f"docking-6dof ({algorithm})", "impl": impl, "simulated_s": T,
                         "in_process_s": min(walls[False]), "isolated_s": min(walls[True]),
                         "ratio": min(walls[True]) / min(walls[False]), "ratio_paired": statistics.median(pairs),
                         "repeats": reps})
        return rows
    finally:
        if own:
            shutil.rmtree(work_dir, ignore_errors=True)


def goals(rows) -> dict:
    """The issue's two goals: the forwarded call's cost, and docking-6dof isolated against in process."""
    out = {}
    for r in rows:
        if r["item"] != ITEM:
            continue
        if r["case"] == "fmi2GetReal(3)":
            v = r["overhead_us"]
            out[f"a forwarded fmi2GetReal of 3 values costs at most {GOAL_CALL_US:g} us more"] = {
                "value": v, "goal": f"<= {GOAL_CALL_US:g} us", "met": v <= GOAL_CALL_US}
        elif r["case"] == "docking-6dof (gauss-seidel)" and r["impl"] == VARIANTS[0][2]:
            v = r["ratio_paired"]
            out[f"docking-6dof isolated within {GOAL_RATIO}x of in process"] = {
                "value": v, "goal": f"<= {GOAL_RATIO}", "met": v <= GOAL_RATIO}
    return out
