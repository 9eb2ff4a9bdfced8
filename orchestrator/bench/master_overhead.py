"""Bench item 2: the master's cost per macro step, on the trivial two-FMU loop, against its peers.

Every peer runs the same system, the same two trivial C FMUs
(:mod:`orchestrator.bench.trivial`, ``integrator.x -> gain.u``, ``gain.y -> integrator.u``,
1 ms step), in the same process, interleaved round by round:

``ours-gauss-seidel``, ``ours-jacobi``
    This project's master (:class:`orchestrator.engine.Execution`), no observer to call per step: its
    compiled macro step (raw FMI calls) run by its Python loop.
``ours-gauss-seidel+recorder``
    The same with the :class:`~orchestrator.results.recorder.Recorder` in memory (what a run records); shown, not a goal.
``raw-ctypes``
    The floor: a hand-written loop of ``fmi2SetReal``/``fmi2DoStep``/``fmi2GetReal`` through ctypes on the
    FMUs' own libraries, preallocated value-reference and value arrays, status checked, Gauss-Seidel in the
    master's order (``gain`` then ``integrator``), every argument a ctypes object of the exact C type passed
    to functions without declared ``argtypes`` (ctypes converts nothing): the least a Python loop can do.
``raw-ctypes-argtypes``
    The same loop with the functions' ``argtypes`` declared and Python numbers passed (the usual way to use
    ctypes, what fmpy does): shows what argument conversion costs.
``fmpy-FMU2Slave``
    The same loop through fmpy's ``FMU2Slave`` wrapper (``getReal``/``setReal``/``doStep`` with lists).
``fmpy.ssp``
    ``fmpy.ssp.simulate_ssp`` on the packed archive (it records every connector; Jacobi-like).
``libcosim``
    OSP libcosim (libcosimpy): ``CosimExecution.from_ssp_file``, then ``step(n)`` (its C++ loop, Jacobi).
``ecos``
    Ecos in process (ecospy): ``EcosSimulation``, ``init``, then ``step(n)`` (its C++ loop, Jacobi).

Per-step cost, free of set-up costs (loading, instantiation, initialisation,
freeing): each peer runs ``n1`` and ``n2 = 4 n1`` steps, several times; the
cost per step is ``(min T(n2) - min T(n1)) / (n2 - n1)``. ``n2`` is chosen per
peer from two calibration runs (made longer until their difference is a
quarter of the target) so that the longer run takes a fraction of a second
(:data:`SIZES`). This master (``ours-gauss-seidel``) runs the floor's ``n1``
and ``n2``, run by run beside it: each round also gives its cost ratio to the
floor measured within the same second, and the median of those ratios is the
comparison least disturbed by a noisy machine.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from .trivial import STEP, build_trivial, pair_ssd
from ..errors import RendezvousError

ITEM = "master-overhead"
GOAL_FLOOR_RATIO = 1.10
#: Run sizes: the longer run of each peer lasts about ``target_s`` (``n2`` between ``min_steps`` and
#: ``max_steps``, from a calibration run of ``calibration_steps``); ``repeat`` interleaved rounds.
SIZES = {"quick": {"target_s": 0.1, "repeat": 9, "calibration_steps": 2000, "min_steps": 8000,
                   "max_steps": 4_000_000},
         "full": {"target_s": 0.2, "repeat": 21, "calibration_steps": 2000, "min_steps": 8000,
                  "max_steps": 10_000_000}}


class BenchRunError(RendezvousError, RuntimeError):
    """A peer did not complete its run."""


# ----------------------------------------------------------------------------
# The floor: raw ctypes on the FMUs' own libraries
# ----------------------------------------------------------------------------
class _RawFMU:
    """One trivial FMU instantiated through its library's C functions (no fmpy in the loop).

    With ``argtypes=False`` (the floor) the step functions have no ctypes
    ``argtypes``: every argument is passed as a ctypes object of the exact C
    type, so ctypes converts nothing. With ``argtypes=True`` they are declared,
    as usual, and Python floats and ints are converted at each call.
    """

    def __init__(self, fmu_path, instance_name, argtypes=False):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import fmi2CallbackFunctions

        from ..engine.instance import fmi2_callbacks

        md = read_model_description(fmu_path, validate=False)
        self.vrs = {v.name: v.valueReference for v in md.modelVariables}
        self.dir = extract(fmu_path)
        ident = md.coSimulation.modelIdentifier
        self.lib = ctypes.CDLL(os.path.join(self.dir, "binaries", "linux64", f"{ident}.so"))
        P = ctypes.POINTER
        c_vr, c_real = ctypes.c_uint, ctypes.c_double
        c_void, c_int, c_size = ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t

        def fn(name, types, restype=c_int, declare=True):
            f = self.lib[name]  # a fresh function object: these argtypes are ours
            if declare:
                f.argtypes = types
            f.restype = restype
            return f

        self.instantiate = fn("fmi2Instantiate", [ctypes.c_char_p, c_int, ctypes.c_char_p, ctypes.c_char_p,
                                                  P(fmi2CallbackFunctions), c_int, c_int], c_void)
        self.setup = fn("fmi2SetupExperiment", [c_void, c_int, c_real, c_real, c_int, c_real])
        self.enter = fn("fmi2EnterInitializationMode", [c_void])
        self.exit = fn("fmi2ExitInitializationMode", [c_void])
        self.terminate = fn("fmi2Terminate", [c_void])
        self.free = fn("fmi2FreeInstance", [c_void], None)
        self.get_real = fn("fmi2GetReal", [c_void, P(c_vr), c_size, P(c_real)], declare=argtypes)
        self.set_real = fn("fmi2SetReal", [c_void, P(c_vr), c_size, P(c_real)], declare=argtypes)
        self.do_step = fn("fmi2DoStep", [c_void, c_real, c_real, c_int], declare=argtypes)
        self._cb = fmi2_callbacks(lambda *a: None)
        self.c = self.instantiate(instance_name.encode(), 1, md.guid.encode(), b"", ctypes.byref(self._cb), 0, 0)
        if not self.c:
            raise BenchRunError(f"raw-ctypes: fmi2Instantiate of {fmu_path} failed")
        # the component pointer as the step functions take it
        self.arg = self.c if argtypes else ctypes.c_void_p(self.c)

    def init(self, t0):
        for st in (self.setup(self.c, 0, 0.0, t0, 0, 0.0), self.enter(self.c), self.exit(self.c)):
            if st > 1:
                raise BenchRunError(f"raw-ctypes: initialisation failed (status {st})")

    def close(self):
        if self.c:
            self.terminate(self.c)
            self.free(self.c)
            self.c = None
        shutil.rmtree(self.dir, ignore_errors=True)


def raw_pair(fmus: dict, n: int, algorithm: str = "gauss-seidel", h: float = STEP, t0: float = 0.0,
             argtypes: bool = False):
    """Run the trivial pair ``n`` steps with raw ctypes calls; return ``(wall_s, x, y)``.

    ``x`` and ``y`` are the integrator's and the gain's outputs at ``t0 + n h``
    as this master shows them at the last communication point: Gauss-Seidel
    first exchanges ``integrator.x -> gain.u`` (consistent values), Jacobi does not.

    Gauss-Seidel, the master's order: the gain takes ``x(t_k)``, steps; the
    integrator takes the gain's ``y``, steps. Jacobi: both outputs read, both
    inputs set, both step. ``argtypes``: declare the functions' argument types
    and pass Python numbers (see :class:`_RawFMU`); the default passes ctypes
    objects to undeclared functions, the fastest ctypes can call.
    """
    if algorithm not in ("gauss-seidel", "jacobi"):
        raise ValueError(f"algorithm {algorithm!r}: gauss-seidel or jacobi")
    wall0 = time.perf_counter()
    a = _RawFMU(fmus["BenchIntegrator"], "integrator", argtypes)
    try:
        b = _RawFMU(fmus["BenchGain"], "gain", argtypes)
        try:
            Vr1 = ctypes.c_uint * 1
            Re1 = ctypes.c_double * 1
            a_u, a_x, b_u, b_y = Vr1(a.vrs["u"]), Vr1(a.vrs["x"]), Vr1(b.vrs["u"]), Vr1(b.vrs["y"])
            x, y = Re1(), Re1()
            a.init(t0)
            b.init(t0)
            ca, cb = a.arg, b.arg
            one = 1 if argtypes else ctypes.c_size_t(1)
            hh = h if argtypes else ctypes.c_double(h)
            tt = ctypes.c_double(t0)
            get_a, set_a, step_a = a.get_real, a.set_real, a.do_step
            get_b, set_b, step_b = b.get_real, b.set_real, b.do_step
            if algorithm == "gauss-seidel" and argtypes:
                for k in range(n):
                    t = t0 + k * h
                    if get_a(ca, a_x, 1, x) > 1 or set_b(cb, b_u, 1, x) > 1:
                        raise BenchRunError(f"raw-ctypes: exchange failed at t = {t!r}")
                    if step_b(cb, t, h, 1) > 1:
                        raise BenchRunError(f"raw-ctypes: gain doStep failed at t = {t!r}")
                    if get_b(cb, b_y, 1, y) > 1 or set_a(ca, a_u, 1, y) > 1:
                        raise BenchRunError(f"raw-ctypes: exchange failed at t = {t!r}")
                    if step_a(ca, t, h, 1) > 1:
                        raise BenchRunError(f"raw-ctypes: integrator doStep failed at t = {t!r}")
            elif algorithm == "gauss-seidel":
                for k in range(n):
                    tt.value = t0 + k * h
                    if get_a(ca, a_x, one, x) > 1 or set_b(cb, b_u, one, x) > 1:
                        raise BenchRunError(f"raw-ctypes: exchange failed at t = {tt.value!r}")
                    if step_b(cb, tt, hh, 1) > 1:
                        raise BenchRunError(f"raw-ctypes: gain doStep failed at t = {tt.value!r}")
                    if get_b(cb, b_y, one, y) > 1 or set_a(ca, a_u, one, y) > 1:
                        raise BenchRunError(f"raw-ctypes: exchange failed at t = {tt.value!r}")
                    if step_a(ca, tt, hh, 1) > 1:
                        raise BenchRunError(f"raw-ctypes: integrator doStep failed at t = {tt.value!r}")
            else:
                for k in range(n):
                    tt.value = t = t0 + k * h
                    targ = t if argtypes else tt
                    if get_a(ca, a_x, one, x) > 1 or get_b(cb, b_y, one, y) > 1:
                        raise BenchRunError(f"raw-ctypes: read failed at t = {t!r}")
                    if set_b(cb, b_u, one, x) > 1 or set_a(ca, a_u, one, y) > 1:
                        raise BenchRunError(f"raw-ctypes: write failed at t = {t!r}")
                    if step_b(cb, targ, hh, 1) > 1 or step_a(ca, targ, hh, 1) > 1:
                        raise BenchRunError(f"raw-ctypes: doStep failed at t = {t!r}")
            get_a(ca, a_x, one, x)
            if algorithm == "gauss-seidel":
                set_b(cb, b_u, one, x)
            get_b(cb, b_y, one, y)
            out = (x[0], y[0])
        finally:
            b.close()
    finally:
        a.close()
    return time.perf_counter() - wall0, out[0], out[1]


# ----------------------------------------------------------------------------
# The peers
# ----------------------------------------------------------------------------
def fmpy_wrapper_pair(fmus: dict, n: int, h: float = STEP, t0: float = 0.0):
    """The raw loop's Gauss-Seidel through fmpy's ``FMU2Slave`` methods; ``(wall_s, x, y)``."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    wall0 = time.perf_counter()
    insts = []
    try:
        for name, inst in (("BenchIntegrator", "integrator"), ("BenchGain", "gain")):
            md = read_model_description(fmus[name], validate=False)
            d = extract(fmus[name])
            f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=inst)
            f.instantiate()
            insts.append((f, d, {v.name: v.valueReference for v in md.modelVariables}))
        (a, _, va), (b, _, vb) = insts
        for f, _, _ in insts:
            f.setupExperiment(startTime=t0)
            f.enterInitializationMode()
            f.exitInitializationMode()
        a_u, a_x, b_u, b_y = [va["u"]], [va["x"]], [vb["u"]], [vb["y"]]
        for k in range(n):
            t = t0 + k * h
            b.setReal(b_u, a.getReal(a_x))
            b.doStep(t, h)
            a.setReal(a_u, b.getReal(b_y))
            a.doStep(t, h)
        b.setReal(b_u, a.getReal(a_x))
        out = (a.getReal(a_x)[0], b.getReal(b_y)[0])
    finally:
        for f, d, _ in insts:
            try:
                f.terminate()
                f.freeInstance()
            finally:
                shutil.rmtree(d, ignore_errors=True)
    return time.perf_counter() - wall0, out[0], out[1]


def ours_pair(system, n: int, algorithm: str = "gauss-seidel", record: bool = False):
    """This project's master on the loaded trivial system; ``(wall_s, x, y)`` at the last point."""
    from orchestrator.engine import Execution
    from orchestrator.results.recorder import Recorder

    wall0 = time.perf_counter()
    rec, last = Recorder(), _last_values_observer()
    sim = Execution(system, STEP, n * STEP, algorithm, observers=[rec if record else last])
    res = sim.run()
    wall = time.perf_counter() - wall0
    if res.status != "completed":
        raise BenchRunError(f"this master ({algorithm}): {res.status}: {res.error}")
    if record:
        last = rec.rows[-1]
        x, y = last[rec.names.index("integrator.x") + 1], last[rec.names.index("gain.y") + 1]
    else:
        x, y = last.x, last.y
    return wall, x, y


def _last_values_observer():
    """An observer that keeps ``integrator.x`` and ``gain.y`` as they are when the run ends."""
    from orchestrator.engine import Observer

    class LastValues(Observer):
        """Keeps the pair's outputs as they are at the last communication point.

        It overrides ``start`` and ``finish`` but not ``observe``, so the master
        does not call it per step; both values are connected outputs, which the
        step reads anyway: its watches add no FMI call to the loop.
        """

        def start(self, view):
            self._x = view.watch("integrator", "Real", [view.variable("integrator", "x").valueReference])
            self._y = view.watch("gain", "Real", [view.variable("gain", "y").valueReference])

        def finish(self, view, status):
            self.x, self.y = float(self._x.values[0]), float(self._y.values[0])

    return LastValues()


def fmpy_ssp_pair(ssp, n: int):
    """``fmpy.ssp.simulate_ssp`` on the packed pair for ``n`` steps; ``(wall_s, x, y)`` of its last row."""
    from fmpy.ssp.simulation import simulate_ssp

    wall0 = time.perf_counter()
    r = simulate_ssp(os.path.abspath(ssp), stop_time=n * STEP, step_size=STEP)
    return time.perf_counter() - wall0, float(r["integrator.x"][-1]), float(r["gain.y"][-1])


def libcosim_pair(ssp, n: int):
    """libcosim on the packed pair: load, ``step(n)`` (its own loop), free; ``(wall_s, None, None)``."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)
    wall0 = time.perf_counter()
    ex = CosimExecution.from_ssp_file(ssp_path=os.path.abspath(ssp), step_size=int(round(STEP * 1e9)))
    if ex is None or not ex.step(n):
        raise BenchRunError(f"libcosim: {n} steps failed")
    del ex
    return time.perf_counter() - wall0, None, None


def ecos_pair(ssp, n: int):
    """Ecos in process on the packed pair: load, ``init``, ``step(n)`` (its own loop), free; ``(wall_s, x, y)``."""
    from orchestrator.interop import import_ecospy
    from orchestrator.system.ssd import PARAMETER_SET_NAME

    ecospy = import_ecospy()
    wall0 = time.perf_counter()
    sim = ecospy.EcosSimulation(step_size=STEP, ssp_path=os.path.abspath(ssp))
    try:
        if not sim.init(parameter_set=PARAMETER_SET_NAME):
            raise BenchRunError(f"ecos: initialisation failed: {ecospy.EcosLib.get_last_error()}")
        sim.step(n)
        x, y = sim.get_real("integrator::x"), sim.get_real("gain::y")
        sim.terminate()
    finally:
        sim.free()
    return time.perf_counter() - wall0, x, y


PEERS = ("ours-gauss-seidel", "ours-jacobi", "ours-gauss-seidel+recorder", "raw-ctypes",
         "raw-ctypes-argtypes", "fmpy-FMU2Slave", "fmpy.ssp", "libcosim", "ecos")
#: Peers run with the floor's numbers of steps, run by run beside it (a paired ratio).
SAME_SIZE_AS_FLOOR = ("ours-gauss-seidel",)
#: Peers the goal "faster than every peer" is checked against.
OTHER_TOOLS = ("fmpy-FMU2Slave", "fmpy.ssp", "libcosim", "ecos")


def runners(work_dir) -> dict:
    """``{peer: run(n) -> (wall_s, x, y)}`` on the trivial pair built in ``work_dir``."""
    from orchestrator.system import load_system, pack

    work_dir = Path(work_dir)
    fmus = build_trivial(work_dir / "fmus")
    ssd = pair_ssd(work_dir / "pair.ssd", fmus)
    ssp = pack(ssd, work_dir / "pair.ssp")
    system = load_system(ssd, work_dir=str(work_dir))  # its FMUs go with the work folder
    return {
        "ours-gauss-seidel": lambda n: ours_pair(system, n, "gauss-seidel"),
        "ours-jacobi": lambda n: ours_pair(system, n, "jacobi"),
        "ours-gauss-seidel+recorder": lambda n: ours_pair(system, n, "gauss-seidel", record=True),
        "raw-ctypes": lambda n: raw_pair(fmus, n),
        "raw-ctypes-argtypes": lambda n: raw_pair(fmus, n, argtypes=True),
        "fmpy-FMU2Slave": lambda n: fmpy_wrapper_pair(fmus, n),
        "fmpy.ssp": lambda n: fmpy_ssp_pair(ssp, n),
        "libcosim": lambda n: libcosim_pair(ssp, n),
        "ecos": lambda n: ecos_pair(ssp, n),
    }


def bench_master_overhead(quick: bool = False, work_dir=None, log=None, peers=None) -> list[dict]:
    """Per-macro-step cost of every peer on the trivial pair; one row per peer.

    Parameters
    ----------
    quick : bool
        Fewer repeats and shorter runs.
    work_dir : str or Path, optional
        Where the FMUs and archives are built (default: a temporary folder, removed afterwards).
    log : callable, optional
        Progress messages.
    peers : list of str, optional
        A subset of :data:`PEERS` (``raw-ctypes`` is always run: the ratios are to it).

    Returns
    -------
    list of dict
        Row keys: ``item``, ``case``, ``impl``, ``us_per_step``, ``vs_floor`` (this peer's cost per
        step / the raw-ctypes floor's), ``vs_floor_paired`` (for the floor and this master: the median
        over the rounds of the ratio of costs measured side by side, run by run, in the same round; the
        figure the goal uses), ``vs_ours`` (this peer's / ``ours-gauss-seidel``'s: above 1 is slower than
        ours), ``steps`` (``n1``/``n2``), ``repeats``, ``error``.
    """
    log = log or (lambda m: None)
    own = work_dir is None
    work_dir = Path(work_dir or tempfile.mkdtemp(prefix="rdv_bench_pair_"))
    try:
        run = runners(work_dir)
        names = [p for p in PEERS if peers is None or p in peers or p == "raw-ctypes"]
        size = SIZES["quick" if quick else "full"]
        repeat, nc = size["repeat"], size["calibration_steps"]
        sizes, errors = {}, {}
        # the floor first: this master then runs the floor's numbers of steps (a like-for-like pair)
        names.sort(key=lambda p: p != "raw-ctypes")
        for p in names:  # warm-up, and calibration from two run lengths (set-up costs cancel)
            if p in SAME_SIZE_AS_FLOOR and "raw-ctypes" in sizes:
                run[p](200)
                sizes[p] = sizes["raw-ctypes"]
                continue
            try:
                run[p](200)
                n_cal = nc
                while True:  # longer calibration runs until their difference is long enough to time
                    dt = (min(run[p](4 * n_cal)[0] for _ in range(2))
                          - min(run[p](n_cal)[0] for _ in range(2)))  # best of two: one hiccup is not the cost
                    if dt >= 0.25 * size["target_s"] or 4 * n_cal >= size["max_steps"]:
                        break
                    n_cal *= 8
                per_step = dt / (3 * n_cal)
                n2 = int(min(size["max_steps"], max(size["min_steps"], size["target_s"] / max(per_step, 1e-8))))
                n2 -= n2 % 4
                sizes[p] = (n2 // 4, n2)
            except Exception as exc:  # noqa: BLE001 - a peer that cannot run is reported, not fatal
                errors[p] = f"{type(exc).__name__}: {exc}"
                log(f"bench: {p} unavailable: {errors[p]}")
        times = {p: {n: [] for n in sizes[p]} for p in sizes}
        # the floor and this master run as one block, run by run (floor n1, ours n1, ..., floor n2,
        # ours n2, ...): each round gives a paired ratio to the floor, measured within a second
        block = [p for p in ("raw-ctypes",) + SAME_SIZE_AS_FLOOR if p in sizes and sizes[p] == sizes.get("raw-ctypes")]
        units = [block] + [[p] for p in sizes if p not in block]
        paired = {p: [] for p in block}
        for r in range(repeat):  # interleaved: a noisy moment hits every peer
            log(f"bench: master overhead, round {r + 1}/{repeat}")
            for unit in units[r % len(units):] + units[:r % len(units)]:  # rotated: no peer always follows another
                unit = [p for p in unit if p in sizes]
                for n in (sizes[unit[0]] if unit else ()):
                    for p in unit:
                        try:
                            times[p][n].append(run[p](n)[0])
                        except Exception as exc:  # noqa: BLE001 - reported in the row
                            errors[p] = f"{type(exc).__name__}: {exc}"
                            sizes.pop(p)
                            unit.remove(p)
                if "raw-ctypes" in unit:
                    n1, n2 = sizes["raw-ctypes"]
                    c0 = times["raw-ctypes"][n2][-1] - times["raw-ctypes"][n1][-1]
                    for p in unit:
                        paired[p].append((times[p][n2][-1] - times[p][n1][-1]) / c0 if c0 > 0 else float("nan"))
        cost = {}
        for p, (n1, n2) in sizes.items():
            cost[p] = (min(times[p][n2]) - min(times[p][n1])) / (n2 - n1)
        floor, ours = cost.get("raw-ctypes"), cost.get("ours-gauss-seidel")
        rows = []
        for p in [p for p in PEERS if p in names]:
            row = {"item": ITEM, "case": "two trivial C FMUs, 1 ms step", "impl": p}
            if p in cost:
                pr = [x for x in paired.get(p, []) if x == x]  # NaN left out
                row.update({"us_per_step": cost[p] * 1e6,
                            "vs_floor": cost[p] / floor if floor else None,
                            "vs_floor_paired": statistics.median(pr) if pr else None,
                            "vs_ours": cost[p] / ours if ours else None,
                            "steps": f"{sizes[p][0]}/{sizes[p][1]}", "repeats": repeat, "error": None})
            else:
                row.update({"us_per_step": None, "vs_floor": None, "vs_floor_paired": None, "vs_ours": None,
                            "steps": None, "repeats": repeat, "error": errors.get(p, "not run")})
            rows.append(row)
        return rows
    finally:
        if own:
            shutil.rmtree(work_dir, ignore_errors=True)


def goals(rows) -> dict:
    """The item's goals, from its rows: within 10 % of the floor (the paired ratio), faster than every other tool."""
    by = {r["impl"]: r for r in rows if r["item"] == ITEM}
    ours = by.get("ours-gauss-seidel", {}).get("us_per_step")
    ratio = by.get("ours-gauss-seidel", {}).get("vs_floor_paired")
    if ratio is None:  # no usable paired round (runs too short): the ratio of the best times
        ratio = by.get("ours-gauss-seidel", {}).get("vs_floor")
    out = {}
    if ratio is not None:
        out["within 10 % of the raw-ctypes floor"] = {"value": ratio, "goal": f"<= {GOAL_FLOOR_RATIO}",
                                                      "met": ratio <= GOAL_FLOOR_RATIO}
    others = {p: by[p]["us_per_step"] for p in OTHER_TOOLS if p in by and by[p]["us_per_step"] is not None}
    if ours is not None and others:
        fastest = min(others, key=others.get)
        out["faster than every peer"] = {"value": f"ours {ours:.2f} us vs fastest peer {fastest} "
                                                  f"{others[fastest]:.2f} us", "goal": "ours < every peer",
                                         "met": all(ours < v for v in others.values())}
    return out
