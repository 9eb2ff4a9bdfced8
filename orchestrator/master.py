"""The co-simulation master: fixed-step Gauss-Seidel and Jacobi on fmpy's FMI 2.0 and FMI 3.0 bindings.

Structure (after libcosim): the *system* (:mod:`orchestrator.ssp`, validated
by :mod:`orchestrator.validate`), the *algorithm* (:data:`ALGORITHMS`), the
*execution* (:class:`Simulation`: initialise, integer-counted step loop,
terminate and free in ``finally``) and *observers* (recorder, progress, stop
conditions) that the loop calls but that never change it.

Algorithms, at macro step k from ``t_k = t0 + k H`` (never accumulated):

``gauss-seidel``
    Components in an order derived from the connections and the declared
    output dependencies (a component whose outputs feed another directly,
    through outputs that depend on its inputs, comes first). Each component,
    in turn, takes its inputs from the current outputs of its sources (the
    ones already stepped give their values at ``t_k+1``) and steps.
``jacobi``
    All outputs are read at ``t_k``, all inputs set, then every component
    steps: what libcosim and Ecos do.

Multi-rate: a component with rate multiple m steps every m-th macro step,
over ``m H``, and holds its outputs in between.

FMI 2.0 and FMI 3.0 co-simulation FMUs can be mixed: every FMI call goes
through the version-neutral methods of :class:`orchestrator.fmu.FMUInstance`
(FMI 3.0 ``Float64`` values are FMI 2.0 ``Real`` ones). An FMI 3.0 FMU that
sets ``terminateSimulation`` in a step ends the run (status ``stopped``).
"""

from __future__ import annotations

import csv
import math
import os
import time as _time
from dataclasses import dataclass, field

import numpy as np

from .fmu import FMUCallError, FMUInstance, base_type
from .ssp import SystemSpec, SystemSpecError
from .validate import convert

ALGORITHMS = ("gauss-seidel", "jacobi")


class SimulationError(RuntimeError):
    """A run failed: the message names the component, the FMI call, the time and the FMU's log."""


# ----------------------------------------------------------------------------
# Observers
# ----------------------------------------------------------------------------
class Observer:
    """Called by the loop; never changes the simulation. ``step`` may return True to stop the run."""

    def start(self, sim: "Simulation"):
        pass

    def step(self, sim: "Simulation", k: int, t: float):
        return False

    def finish(self, sim: "Simulation", status: str):
        pass


class Recorder(Observer):
    """Records outputs (all by default, or a selection) every ``decimation`` macro steps.

    Rows are written to ``path`` (CSV, first column ``time``, then
    ``component.variable``) as they come, flushed regularly, so that a run that
    fails keeps everything recorded before it; they are also kept in memory
    (:meth:`columns`).
    """

    def __init__(self, path=None, variables=None, decimation=1, flush_every=200):
        if decimation < 1:
            raise ValueError(f"decimation = {decimation!r}: must be an integer >= 1")
        self.path = path
        self.selection = variables
        self.decimation = int(decimation)
        self.flush_every = flush_every
        self.rows = []
        self.names = []

    def start(self, sim):
        groups = []
        names = []
        for cname, inst in sim.instances.items():
            outs = [v for v in inst.md.modelVariables if v.causality == "output"]
            if self.selection is not None:
                outs = [v for v in outs if f"{cname}.{v.name}" in self.selection]
            # Real (FMI 3.0 Float64, ...) columns, then Boolean, then Integer and Enumeration ones; one read
            # per FMI accessor (FMI 2.0: getReal, getBoolean, getInteger)
            for kind in ("Real", "Boolean", "Integer"):
                by_accessor = {}
                for v in outs:
                    if _kind(v.type) == kind:
                        by_accessor.setdefault(inst.accessor(v.type), []).append(v)
                for vs in by_accessor.values():
                    groups.append((inst, kind, vs[0].type, [v.valueReference for v in vs]))
                    names += [f"{cname}.{v.name}" for v in vs]
        if self.selection is not None:
            missing = sorted(set(self.selection) - set(names))
            if missing:
                raise SystemSpecError([f"--record: no output {m!r}" for m in missing])
        self.groups = groups
        self.names = names
        self._fh = None
        if self.path:
            self._fh = open(self.path, "w", newline="")
            self._w = csv.writer(self._fh)
            self._w.writerow(["time"] + names)

    def step(self, sim, k, t):
        if k % self.decimation and not sim.last_step:
            return False
        row = [t]
        for inst, kind, typ, vrs in self.groups:
            vals = inst.get_values(typ, vrs)
            if kind == "Real":
                row += vals
            elif kind == "Boolean":
                row += [1.0 if b else 0.0 for b in vals]
            else:
                row += [float(x) for x in vals]
        self.rows.append(row)
        if self._fh:
            self._w.writerow([repr(float(x)) for x in row])
            if len(self.rows) % self.flush_every == 0:
                self._fh.flush()
        return False

    def finish(self, sim, status):
        if self._fh:
            self._fh.close()
            self._fh = None

    def columns(self) -> dict:
        """``{"time": array, "component.variable": array, ...}``."""
        a = np.array(self.rows, dtype=float).reshape(len(self.rows), len(self.names) + 1)
        out = {"time": a[:, 0]}
        for i, n in enumerate(self.names):
            out[n] = a[:, i + 1]
        return out


class ProgressObserver(Observer):
    """A progress bar on stderr for runs longer than a second."""

    def __init__(self, label):
        from .progress import ProgressBar

        self.bar = ProgressBar(label)

    def step(self, sim, k, t):
        self.bar(k, sim.n_steps)
        return False


class DockedStop(Observer):
    """Stop when the range and the relative speed are below thresholds (docked)."""

    def __init__(self, component="plant", max_range=0.05, max_speed=1e-3):
        self.component, self.max_range, self.max_speed = component, max_range, max_speed
        self.time = None

    def start(self, sim):
        inst = sim.instances[self.component]
        self.vr = inst.vr(["r[1]", "r[2]", "r[3]", "v[1]", "v[2]", "v[3]"])
        self.inst = inst

    def step(self, sim, k, t):
        x = self.inst.get_real(self.vr)
        if math.hypot(*x[0:3]) < self.max_range and math.hypot(*x[3:6]) < self.max_speed:
            self.time = t
            return True
        return False


def _kind(typ):
    """What a recorded column is read as: ``Real``, ``Boolean``, ``Integer`` (with Enumeration), or other."""
    b = base_type(typ)
    return "Integer" if b == "Enumeration" else b


# ----------------------------------------------------------------------------
# Execution
# ----------------------------------------------------------------------------
@dataclass
class _Link:
    """Values passed from one source component to one destination component.

    ``typ`` and ``dst_typ`` are the model-description types at the two ends
    (the same in FMI 2.0; ``Real`` and ``Float64`` between FMI 2.0 and 3.0).
    """

    src: str
    dst: str
    typ: str
    src_vr: list
    dst_vr: list
    factor: np.ndarray
    offset: np.ndarray
    identity: bool
    dst_typ: str = ""
    real: bool = False


@dataclass
class RunResult:
    status: str  # "completed", "stopped", "failed", "interrupted"
    steps: int
    end_time: float
    wall_time_s: float
    error: str | None = None
    order: list = field(default_factory=list)


def execution_order(spec: SystemSpec, mds: dict) -> list[str]:
    """Gauss-Seidel order: sources of direct-feedthrough connections before their destinations.

    An edge A -> B exists when A's output feeding B depends directly on A's
    inputs (declared in its model description; no declaration means it
    depends on all of them). Ties keep the SSD order. A cycle of such edges is
    an algebraic loop: :class:`SystemSpecError`.
    """
    names = list(spec.components)
    feedthrough = {}
    for n, md in mds.items():
        ft = set()
        for u in md.outputs:
            if u.dependencies is None or len(u.dependencies) > 0:
                ft.add(u.variable.name)
        feedthrough[n] = ft
    edges = {n: set() for n in names}
    for c in spec.connections:
        if c.start_element != c.end_element and c.start_connector in feedthrough.get(c.start_element, ()):
            edges[c.start_element].add(c.end_element)
    indeg = {n: 0 for n in names}
    for a in names:
        for b in edges[a]:
            indeg[b] += 1
    order, ready = [], [n for n in names if indeg[n] == 0]
    while ready:
        n = ready.pop(0)
        order.append(n)
        for b in sorted(edges[n], key=names.index):
            indeg[b] -= 1
            if indeg[b] == 0:
                ready.append(b)
        ready.sort(key=names.index)
    if len(order) < len(names):
        loop = [n for n in names if n not in order]
        raise SystemSpecError([f"{spec.file}: algebraic loop through direct-feedthrough outputs among "
                               f"{', '.join(loop)}: Gauss-Seidel needs an order; use --algorithm jacobi"])
    return order


class Simulation:
    """One co-simulation run of a validated system.

    Parameters
    ----------
    spec : SystemSpec
    mds : dict
        ``{component: ModelDescription}`` from :func:`orchestrator.validate.validate`.
    step, stop_time : float
        Communication step and stop time [s].
    algorithm : {"gauss-seidel", "jacobi"}
    overrides : dict
        ``{component: {variable: text}}`` (``--set``), applied after the bindings.
    observers : list of Observer
    logging_on : bool
        FMU debug logging (their log lines go into error messages).
    """

    def __init__(self, spec, mds, step, stop_time, algorithm="gauss-seidel", overrides=None, observers=(),
                 logging_on=False):
        from models.closedloop import number_of_steps

        if algorithm not in ALGORITHMS:
            raise SystemSpecError([f"algorithm {algorithm!r}: use one of {', '.join(ALGORITHMS)}"])
        self.spec, self.mds = spec, mds
        self.t0 = float(spec.start_time)
        self.step_size = float(step)
        self.stop_time = float(stop_time)
        try:
            self.n_steps = number_of_steps(self.stop_time - self.t0, self.step_size)
        except Exception as exc:
            raise SystemSpecError([f"{spec.file}: {exc}"]) from None
        for name, c in spec.components.items():
            if self.n_steps % c.step_multiple:
                raise SystemSpecError([f"{spec.file}: component {name!r}: rate multiple {c.step_multiple} does not "
                                       f"divide the {self.n_steps} macro steps"])
        self.algorithm = algorithm
        self.overrides = overrides or {}
        self.observers = list(observers)
        self.logging_on = logging_on
        self.order = execution_order(spec, mds) if algorithm == "gauss-seidel" else list(spec.components)
        self.instances: dict[str, FMUInstance] = {}
        self.last_step = False
        self.time = self.t0
        self.terminated_by = None  # the first component that asked to end the run (FMI 3.0 terminateSimulation)

    # -- set-up ------------------------------------------------------------------
    def _links(self):
        links = {}
        for c in self.spec.connections:
            vs = {v.name: v for v in self.mds[c.start_element].modelVariables}
            vd = {v.name: v for v in self.mds[c.end_element].modelVariables}
            a, b = vs[c.start_connector], vd[c.end_connector]
            key = (c.start_element, c.end_element, a.type, b.type)
            if key not in links:
                links[key] = _Link(c.start_element, c.end_element, a.type, [], [], [], [], True, b.type,
                                   base_type(a.type) == "Real")
            lk = links[key]
            lk.src_vr.append(a.valueReference)
            lk.dst_vr.append(b.valueReference)
            lk.factor.append(c.factor)
            lk.offset.append(c.offset)
        for lk in links.values():
            lk.factor = np.array(lk.factor)
            lk.offset = np.array(lk.offset)
            lk.identity = bool(np.all(lk.factor == 1.0) and np.all(lk.offset == 0.0))
        by_dst = {n: [] for n in self.spec.components}
        for lk in links.values():
            by_dst[lk.dst].append(lk)
        return by_dst

    def _transfer(self, lk: _Link):
        from fmpy.fmi1 import FMICallException

        try:
            self._transfer_values(lk)
        except FMICallException as exc:
            src, dst = self.instances[lk.src], self.instances[lk.dst]
            raise FMUCallError(f"{lk.src} -> {lk.dst}", f"{src.fmi}GetXXX/{dst.fmi}SetXXX", f"status {exc.status}",
                               self.time, src.log[-3:] + dst.log[-3:]) from None

    def _transfer_values(self, lk: _Link):
        vals = self.instances[lk.src].get_values(lk.typ, lk.src_vr)
        if lk.real and not lk.identity:
            vals = list(np.asarray(vals) * lk.factor + lk.offset)
        self.instances[lk.dst].set_values(lk.dst_typ, lk.dst_vr, vals)

    def _values(self, cname, values: dict):
        vs = {v.name: v for v in self.mds[cname].modelVariables}
        return {k: convert(vs[k], v, f"{cname}.{k}") for k, v in values.items()}

    def _initialize(self):
        for name in self.spec.components:
            comp = self.spec.components[name]
            inst = FMUInstance(comp.source, name, logging_on=self.logging_on)
            self.instances[name] = inst
        for name, inst in self.instances.items():
            inst.setup_experiment(self.t0, self.stop_time)
            params = {k: p.value for k, p in self.spec.components[name].parameters.items()}
            params.update(self.overrides.get(name, {}))
            if params:
                inst.set(self._values(name, params))
        for inst in self.instances.values():
            inst.enter_initialization_mode()
        # propagate connected values until they settle (outputs are computed in initialisation mode)
        links = [lk for n in self.order for lk in self.by_dst[n]]
        last = {}
        for _ in range(len(self.instances) + 2):
            changed = False
            for lk in links:
                self._transfer(lk)
                src = self.instances[lk.src]
                vals = tuple(src.get_values(lk.typ, lk.src_vr)) if lk.real else None
                if vals is not None and last.get(id(lk)) != vals:
                    last[id(lk)] = vals
                    changed = True
            if not changed:
                break
        for inst in self.instances.values():
            inst.exit_initialization_mode()

    # -- the loop --------------------------------------------------------------
    def run(self) -> RunResult:
        """Initialise, step to the stop time (or a stop condition), terminate and free every FMU."""
        wall0 = _time.perf_counter()
        self.by_dst = self._links()
        status, error, k = "failed", None, 0
        started = []
        try:
            self._initialize()
            for ob in self.observers:
                ob.start(self)
                started.append(ob)
            H, t0, n = self.step_size, self.t0, self.n_steps
            mult = {c: self.spec.components[c].step_multiple for c in self.order}
            status = "completed"
            gs = self.algorithm == "gauss-seidel"
            for k in range(n + 1):
                t = t0 + k * H
                self.time = t
                self.last_step = k == n
                if gs:
                    # consistent values at t_k: inputs from the current outputs, in order (a component
                    # that is not due this macro step keeps its inputs: its outputs are held)
                    for c in self.order:
                        if k % mult[c] == 0:
                            for lk in self.by_dst[c]:
                                self._transfer(lk)
                stop = False
                for ob in self.observers:
                    stop = ob.step(self, k, t) or stop
                if stop:
                    status = "stopped"
                    break
                if self.terminated_by is not None:  # after the values at the end of that step are recorded
                    status = "stopped"
                    error = (f"component {self.terminated_by!r} asked to end the simulation (terminateSimulation) "
                             f"in its step to t = {t!r}")
                    break
                if k == n:
                    break
                if self.algorithm == "jacobi":
                    due = [c for c in self.order if k % mult[c] == 0]
                    reads = []
                    for c in due:
                        for lk in self.by_dst[c]:
                            src = self.instances[lk.src]
                            reads.append((lk, src.get_values(lk.typ, lk.src_vr) if lk.real else None))
                    for lk, vals in reads:
                        if vals is None:
                            self._transfer(lk)
                        else:
                            if not lk.identity:
                                vals = list(np.asarray(vals) * lk.factor + lk.offset)
                            self.instances[lk.dst].set_values(lk.dst_typ, lk.dst_vr, vals)
                    for c in due:
                        self._do_step(c, t, mult[c] * H)
                else:
                    stepped = set()
                    for c in self.order:
                        if k % mult[c]:
                            continue
                        for lk in self.by_dst[c]:
                            if lk.src in stepped:  # the others were set just above
                                self._transfer(lk)
                        self._do_step(c, t, mult[c] * H)
                        stepped.add(c)
        except FMUCallError as exc:
            status, error = "failed", str(exc)
        except KeyboardInterrupt:
            status, error = "interrupted", f"interrupted at t = {self.time!r}"
        except SystemSpecError:
            raise
        except Exception as exc:  # noqa: BLE001 - any FMU-side failure must still free everything
            status, error = "failed", f"at t = {self.time!r}: {type(exc).__name__}: {exc}"
        finally:
            for ob in started:
                try:
                    ob.finish(self, status)
                except Exception:
                    pass
            for inst in self.instances.values():
                inst.free()
        return RunResult(status, k, self.time, _time.perf_counter() - wall0, error, list(self.order))

    def _do_step(self, c, t, h):
        if self.instances[c].do_step(t, h) and self.terminated_by is None:
            self.terminated_by = c
