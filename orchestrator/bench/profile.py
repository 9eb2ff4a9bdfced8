"""Bench item ``profile``: where a shipped run spends its time, per macro step, part by part.

``rendezvous bench --item profile`` runs ``docking-6dof`` and ``paper-position``
as ``rendezvous run NAME --no-plots --quiet`` runs them
(:func:`orchestrator.run.execute`: the master, the recorder writing
``results.csv``, the docking monitor, the metrics and ``metrics.json``), in
this process, once without and once with timers, and reports for each part
its exclusive time per macro step (nested parts are not counted twice), its
calls per macro step and its cost per call:

``master``
    the step loop of :class:`orchestrator.engine.Execution` (its own Python,
    and the ctypes call of each raw FMI function);
``FMI crossing``
    from the master's call of an FMI function of this project's binary
    (``fmus/native/fmi2_python.c``) to the slave's ``_fmi`` (or ``_fmi_get_real``...) and back: the
    GIL, the C-to-Python argument and result conversions. It is not timed
    in the run (a timer there would cost more than the crossing): each kind
    of call of the run (function and number of values) is timed afterwards
    on a ThrusterActuator FMU, as the time of the raw call minus the time
    inside ``_fmi``, and multiplied by the run's count;
``FMU slave layer``
    ``fmus/slave.py`` (``_fmi`` and the direct ``_fmi_get_real``..., ``get_real``/``set_real``, ``do_step``'s checks);
``<component>: state save``
    the component's rollback snapshot (``snapshot``, by default its ``get_state``: ``do_step`` saves it to
    roll back a failed step; none for a component whose step is a no-op);
``RelativeMotionPlant: integrator`` and ``RelativeMotionPlant: rhs``
    :meth:`models.integrate.DormandPrince.integrate` (and ``integrate_list``) without the right-hand
    sides, and the right-hand-side evaluations (their count per macro step is
    the ``calls_per_step`` column);
``RelativeMotionPlant: step``, ``RelativeMotionPlant: outputs``
    the rest of the plant's step, and its outputs;
``SDREController: SDC build``, ``SDREController: Riccati solve``, ``SDREController: outputs``
    :mod:`models.sdc`'s factorisations, :mod:`models.riccati`'s functions
    as :mod:`models.sdre` calls them, and the rest of the controller;
``ReactionWheelActuator: ...``, the recorder (``recorder``, ``recorder: CSV``), the docking monitor,
``metrics`` and ``set-up`` (instantiation and initialisation, per macro step of the run);
``timer overhead``
    the timers' own cost (calibrated per timed call, taken out of the part it falls in).

Each scenario also gets a ``total`` row (the timed run) and an ``untimed``
row: the same run without timers, whose wall time per step is the figure to
quote; ``timed_over_untimed`` says how much the timers cost beyond their
calibrated overhead. The parts add up to the timed total.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import shutil
import statistics
import tempfile
import time
from collections import defaultdict

ITEM = "profile"
#: The scenarios profiled (their durations: :data:`orchestrator.bench.endtoend.DURATIONS`, full and quick).
SCENARIOS = ("docking-6dof", "paper-position")


class Timers:
    """Exclusive time of nested timed regions.

    A region's exclusive time is its time minus that of the regions inside it
    (and minus the calibrated overhead of their timers, :attr:`overhead_s`,
    which goes to the part ``timer overhead``). Each region is named by its
    label and by the component it runs in (the innermost open component
    region), ``"component: label"``.
    """

    def __init__(self):
        self.excl = defaultdict(float)
        self.count = defaultdict(int)
        self.stack = []  # [child time] per open region
        self.components = []  # open component names
        self.overhead_s = 0.0
        self.calls = defaultdict(int)  # (FMI call, number of values) -> count

    def part(self, label):
        return f"{self.components[-1]}: {label}" if self.components else label

    def wrap(self, label, fn, component=None, rhs_of=None):
        """``fn`` timed as ``label`` (``component``: the region is that component's; ``rhs_of``: the
        positional argument of ``fn`` that is a right-hand side, timed as ``rhs``)."""
        perf, stack, excl, count, comps = time.perf_counter, self.stack, self.excl, self.count, self.components
        timers = self

        def timed(*args, **kw):
            if rhs_of is not None:
                args = list(args)
                args[rhs_of] = timers.wrap("rhs", args[rhs_of])
            if component is not None:
                comps.append(component)
            part = timers.part(label)
            stack.append(0.0)
            t0 = perf()
            try:
                return fn(*args, **kw)
            finally:
                dt = perf() - t0
                child = stack.pop()
                if component is not None:
                    comps.pop()
                excl[part] += dt - child
                count[part] += 1
                if stack:
                    stack[-1] += dt + timers.overhead_s
                    excl["timer overhead"] += timers.overhead_s

        timed.__wrapped__ = fn
        return timed

    def calibrate(self, n=20000):
        """The cost of one timed call beyond the call itself (measured, median of 5) [s]."""
        def f():
            return None

        g = self.wrap("calibration", f)
        outer = self.wrap("calibration-outer", lambda: [g() for _ in range(n)])
        samples = []
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(n):
                f()
            bare = time.perf_counter() - t0
            self.excl.clear()
            t0 = time.perf_counter()
            outer()
            timed = time.perf_counter() - t0
            samples.append(max(0.0, (timed - bare) / n))
        self.excl.clear()
        self.count.clear()
        self.overhead_s = statistics.median(samples)
        return self.overhead_s


def _bundled_prefixes() -> list[str]:
    """The package prefixes of the copies of ``models`` and ``fmus`` that the FMUs imported (``rdv_<hash>.``)."""
    import sys

    return sorted({n[: -len("fmus.slave")] for n in list(sys.modules)
                   if n.endswith(".fmus.slave") and n.startswith("rdv_")})


def _patch_copy(prefix, patch):
    """Install the timers on one copy of ``models`` and ``fmus`` (``prefix`` ``""``: this process's own)."""
    import importlib
    import sys

    def mod(name):
        return sys.modules.get(prefix + name) or (importlib.import_module(name) if not prefix else None)

    slave, components, integrate, sdre = (mod(n) for n in ("fmus.slave", "models.components",
                                                           "models.integrate", "models.sdre"))
    if slave is not None:
        patch(slave.ComponentSlave, "_fmi", "FMU slave layer", fmi=True)
        for call in ("get_real", "set_real", "get_boolean", "do_step"):  # the binary's direct calls
            patch(slave.ComponentSlave, f"_fmi_{call}", "FMU slave layer", fmi=call)
    if components is not None:
        for cls in components.COMPONENTS.values():
            patch(cls, "step", "step", component=cls.NAME)
            patch(cls, "compute_outputs", "outputs", component=cls.NAME)
            patch(cls, "get_state", "state save", component=cls.NAME)
            patch(cls, "snapshot", "state save", component=cls.NAME)  # the rollback's own form (the plant's)
    if integrate is not None:
        patch(integrate.DormandPrince, "integrate", "integrator", rhs_of=1)
        patch(integrate.DormandPrince, "integrate_list", "integrator", rhs_of=1)  # the plant's (lists in and out)
    if sdre is not None:
        for name, obj in list(vars(sdre).items()):
            m = getattr(obj, "__module__", None) or ""
            if callable(obj) and not isinstance(obj, type) and m.endswith("models.sdc"):
                patch(sdre, name, "SDC build")
            elif callable(obj) and not isinstance(obj, type) and m.endswith("models.riccati"):
                patch(sdre, name, "Riccati solve")
            elif isinstance(obj, type) and m.endswith("models.riccati"):
                for meth in [k for k in vars(obj) if not k.startswith("__") and (callable(vars(obj)[k]) or
                                                                   isinstance(vars(obj)[k], (staticmethod, classmethod)))]:
                    patch(obj, meth, "Riccati solve")


@contextlib.contextmanager
def patched(timers: Timers):
    """Install the timers on the classes and functions the shipped scenarios run; remove them at the end.

    The FMUs run their own copies of ``models`` and ``fmus`` (``rdv_<hash>.models``...), imported when
    they are instantiated: those are timed from the end of the set-up on (and by :func:`patch_bundled`).
    """
    from orchestrator import results as results_pkg
    from orchestrator.engine import execution
    from orchestrator.results import docking, recorder, sinks

    undo = []
    done = set()

    def patch(owner, name, label, fmi=False, **kw):
        if name not in vars(owner) or (id(owner), name) in done:
            return
        orig = vars(owner)[name]
        if fmi is True:  # _fmi(name, args)
            fmi_timed = timers.wrap(label, orig)

            def wrapped(self, call, args):
                n = len(args[0]) if call in ("get_real", "set_real") else 0
                timers.calls[(call, n)] += 1
                return fmi_timed(self, call, args)
        elif fmi:  # _fmi_<call>(*args): the binary's direct call of FMI call ``fmi``
            fmi_timed, call = timers.wrap(label, orig), fmi

            def wrapped(self, *args):
                n = len(args[0]) if call in ("get_real", "set_real") else 0
                timers.calls[(call, n)] += 1
                return fmi_timed(self, *args)
        elif isinstance(orig, (staticmethod, classmethod)):  # timed as the function it holds, kept its kind
            wrapped = type(orig)(timers.wrap(label, orig.__func__, **kw))
        else:
            wrapped = timers.wrap(label, orig, **kw)
        setattr(owner, name, wrapped)
        done.add((id(owner), name))
        undo.append((owner, name, orig))

    def bundled():
        for prefix in _bundled_prefixes():
            _patch_copy(prefix, patch)

    orig_init = execution.Execution._initialize

    def initialize(self):
        try:
            return orig_init(self)
        finally:
            bundled()

    patch(execution.Execution, "_loop", "master")
    execution.Execution._initialize = timers.wrap("set-up", initialize)
    undo.append((execution.Execution, "_initialize", orig_init))
    patch(recorder.Recorder, "observe", "recorder")
    patch(sinks.CsvSink, "rows", "recorder: CSV")
    patch(sinks.CsvSink, "close", "recorder: CSV")
    patch(docking.DockingMonitor, "observe", "docking monitor")
    patch(results_pkg, "compute_metrics", "metrics")
    patch(sinks, "_write_json", "metrics")
    _patch_copy("", patch)
    timers.patch_bundled = bundled
    try:
        yield timers
    finally:
        for owner, name, orig in reversed(undo):
            setattr(owner, name, orig)


def crossing_costs(calls, fmu_dir, rounds=5, n=300) -> dict:
    """``{(FMI call, number of values): seconds}``: the crossing's cost of each kind of call, beyond ``_fmi``.

    Timed on a ThrusterActuator FMU of ``fmu_dir`` (its ``_fmi`` is timed in the same loop and taken out):
    ``get_real`` of its outputs, ``set_real`` of its input ``tau_cmd``, each repeated to the call's number of
    values, ``do_step`` of 1 ms steps. The median of ``rounds`` rounds of ``n`` calls.
    """
    from orchestrator.engine.instance import FMUInstance

    timers = Timers()
    with patched(timers):
        inst = FMUInstance(os.path.join(fmu_dir, "ThrusterActuator.fmu"), "crossing", logging_on=False)
        timers.patch_bundled()
        try:
            inst.setup_experiment(0.0, None)
            inst.enter_initialization_mode()
            inst.exit_initialization_mode()
            v = inst.variables
            outs = [v[f"tau[{i}]"].valueReference for i in (1, 2, 3)]
            ins = [v[f"tau_cmd[{i}]"].valueReference for i in (1, 2, 3)]
            tb = ctypes.c_double(0.0)
            out = {}
            for (name, k) in sorted(calls):
                if name in ("get_real", "set_real"):
                    vrs = ((outs if name == "get_real" else ins) * (k // 3 + 1))[:k]
                    buf = inst.raw_buffer("Real", k)
                    op = (inst.raw_get if name == "get_real" else inst.raw_set)("Real", vrs, buf)
                elif name == "do_step":
                    op = inst.raw_do_step(tb, 1e-3)
                else:
                    continue
                samples = []
                for _ in range(rounds):
                    timers.excl.clear()
                    t0 = time.perf_counter()
                    for _ in range(n):
                        op()
                        if name == "do_step":
                            tb.value += 1e-3
                    total = time.perf_counter() - t0
                    inner = sum(timers.excl.values())
                    samples.append(max(0.0, (total - inner) / n))
                out[(name, k)] = statistics.median(samples)
        finally:
            inst.free()
    return out


def _run(name, stop_time, fmu_dir, out_dir):
    """``rendezvous run NAME --no-plots --quiet`` (to ``stop_time``) in this process: ``(wall_s, steps)``."""
    from orchestrator.run import execute
    from orchestrator.system import load_system

    with load_system(name, fmu_dir=fmu_dir, log=lambda m: None) as system:
        t0 = time.perf_counter()
        out = execute(system, out_dir=out_dir, stop_time=stop_time, progress=False, plots=False)
        wall = time.perf_counter() - t0
    if out.result.status not in ("completed", "stopped"):
        raise RuntimeError(f"profile of {name}: {out.result.status}: {out.result.error}")
    return wall, out.result.steps


def profile_scenario(name, stop_time, fmu_dir, out_dir, crossing=None) -> list[dict]:
    """One scenario's rows: every part, ``total`` and ``untimed`` (see the module docstring)."""
    untimed, steps_u = _run(name, stop_time, fmu_dir, os.path.join(out_dir, "untimed"))
    timers = Timers()
    timers.calibrate()
    with patched(timers):
        wall, steps = _run(name, stop_time, fmu_dir, os.path.join(out_dir, "timed"))
    costs = crossing_costs(timers.calls, fmu_dir) if crossing is None else crossing
    cross = sum(costs.get(k, 0.0) * c for k, c in timers.calls.items())
    excl = dict(timers.excl)
    # the crossing ran inside the master's (or an observer's) exclusive time: the master's raw calls
    calls_total = sum(timers.calls.values())
    loop_calls = calls_total  # every FMI call of the run is made by the master, an observer or the set-up
    share_master = excl.get("master", 0.0)
    take = min(cross, share_master)
    excl["master"] = share_master - take
    rest = cross - take
    for part in ("recorder", "docking monitor", "set-up"):
        if rest <= 0:
            break
        t = min(rest, excl.get(part, 0.0))
        excl[part] = excl.get(part, 0.0) - t
        rest -= t
    excl["FMI crossing"] = cross - rest
    counts = dict(timers.count)
    counts["FMI crossing"] = loop_calls
    accounted = sum(excl.values())
    excl["other (outside the timed parts)"] = max(0.0, wall - accounted)
    steps = max(1, steps)
    rows = []
    for part in sorted(excl, key=lambda p: -excl[p]):
        c = counts.get(part)
        rows.append({"item": ITEM, "case": name, "impl": part, "us_per_step": 1e6 * excl[part] / steps,
                     "share": excl[part] / wall if wall > 0 else None,
                     "calls_per_step": None if c is None else c / steps,
                     "us_per_call": None if not c else 1e6 * excl[part] / c, "steps": steps})
    rows.append({"item": ITEM, "case": name, "impl": "total", "us_per_step": 1e6 * wall / steps, "share": 1.0,
                 "calls_per_step": None, "us_per_call": None, "steps": steps})
    rows.append({"item": ITEM, "case": name, "impl": "untimed", "us_per_step": 1e6 * untimed / max(1, steps_u),
                 "share": untimed / wall if wall > 0 else None, "calls_per_step": None, "us_per_call": None,
                 "steps": steps_u})
    return rows


def bench_profile(quick: bool = False, fmu_dir="build/fmus", log=None, scenarios=None) -> list[dict]:
    """The profile rows of :data:`SCENARIOS` (durations of :data:`orchestrator.bench.endtoend.DURATIONS`).

    Parameters
    ----------
    quick : bool
        The quick durations.
    fmu_dir : str
        This project's FMUs (built there first when missing or stale).
    scenarios : dict, optional
        ``{scenario: stop time [s]}`` instead.

    Returns
    -------
    list of dict
        Row keys: ``item``, ``case`` (scenario), ``impl`` (the part), ``us_per_step`` (exclusive time per
        macro step), ``share`` (of the timed run), ``calls_per_step``, ``us_per_call``, ``steps``.
    """
    from fmus.build import FMUS
    from fmus.build import ensure_built

    from . import endtoend

    log = log or (lambda m: None)
    ensure_built(FMUS, fmu_dir, log=log)
    cases = scenarios or {n: endtoend.DURATIONS[n][1 if quick else 0] for n in SCENARIOS}
    work = tempfile.mkdtemp(prefix="rdv_bench_profile_")
    rows = []
    try:
        for name, T in cases.items():
            log(f"bench: profile {name} ({T:g} s)")
            rows += profile_scenario(name, T, fmu_dir, os.path.join(work, name))
        return rows
    finally:
        shutil.rmtree(work, ignore_errors=True)


def goals(rows) -> dict:
    """No goal of its own: the profile explains the figures of the other items."""
    return {}
