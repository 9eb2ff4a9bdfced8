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

The loop, compiled (FMI 2.0 systems whose connections are Real, Integer,
Enumeration or Boolean; anything else runs the general loop, which makes the
same calls through fmpy). Before the first step, the macro step is turned into
a flat list of FMI calls bound to preallocated ctypes arrays
(:meth:`orchestrator.fmu.FMUInstance.raw_get` and friends): value-reference
arrays and value buffers are made once, a value read from a component is
written to its destinations from the same buffer (no copy, no Python list),
and the loop only calls them and checks their status. With the same values
at every call, it saves calls that cannot change any result:

* one ``fmi2Get`` per source component and type for all the connections read
  while its outputs cannot change (no input set, no step in between), instead
  of one per connection;
* Gauss-Seidel: the consistent values at ``t_k`` are not set into an input
  that the same macro step sets again before its component steps, when no
  output of that component depends on it (the model description's
  ``dependencies``): nothing can read the first value;
* observers that do not override :meth:`Observer.step` are not called every step.

The state at every step, every exchanged value and every recorded output are
the same as with the general loop (a test runs both and compares them bit for
bit); so are the errors a failing FMI call gives.
"""

from __future__ import annotations

import csv
import ctypes
import math
import time as _time
from dataclasses import dataclass, field

import numpy as np
from fmpy.fmi1 import FMICallException

from .fmu import RAW_CTYPES, FMUCallError, FMUInstance, base_type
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


def _steps(ob) -> bool:
    """Whether the loop must call ``ob.step`` (an :class:`Observer` that does not override it need not)."""
    return not isinstance(ob, Observer) or type(ob).step is not Observer.step


def _raw_reader(inst, typ, vrs):
    """``(read, values)``: a raw FMI 2.0 read of ``vrs`` into a preallocated array, or None when not possible."""
    if not inst.raw_supported(typ):
        return None
    buf = inst.raw_buffer(typ, len(vrs))
    return inst.raw_get(typ, vrs, buf), buf


class Recorder(Observer):
    """Records outputs (all by default, or a selection) every ``decimation`` macro steps.

    Rows are written to ``path`` (CSV, first column ``time``, then
    ``component.variable``, each value as Python's ``repr`` of the float) every
    ``flush_every`` rows and when the run ends, however it ends, so that a run
    that fails keeps everything recorded before it; they are also kept in memory
    (:meth:`columns`, :attr:`rows`).

    Each row is read by one raw FMI read per component and type straight into a
    preallocated buffer, copied into a block of rows (a numpy array) and
    formatted a block at a time.
    """

    def __init__(self, path=None, variables=None, decimation=1, flush_every=200):
        if decimation < 1:
            raise ValueError(f"decimation = {decimation!r}: must be an integer >= 1")
        self.path = path
        self.selection = variables
        self.decimation = int(decimation)
        self.flush_every = max(1, int(flush_every))
        self.names = []
        self._blocks = []  # full blocks of rows
        self._block = None  # the block being filled
        self._n = 0  # rows in it
        self._written = 0  # rows of it already in the file

    def start(self, sim):
        groups = []
        names = []
        col = 1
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
                    vrs = [v.valueReference for v in vs]
                    raw = _raw_reader(inst, vs[0].type, vrs)
                    view = None
                    if raw is not None:
                        view = np.ctypeslib.as_array(raw[1])  # the read's buffer, as numpy (no copy)
                    groups.append((inst, kind, vs[0].type, vrs, raw, view, col, col + len(vrs)))
                    names += [f"{cname}.{v.name}" for v in vs]
                    col += len(vrs)
        if self.selection is not None:
            missing = sorted(set(self.selection) - set(names))
            if missing:
                raise SystemSpecError([f"--record: no output {m!r}" for m in missing])
        self.groups = groups
        self.names = names
        self._width = len(names) + 1
        self._new_block()
        self._fh = None
        if self.path:
            self._fh = open(self.path, "w", newline="")
            csv.writer(self._fh).writerow(["time"] + names)

    def _new_block(self):
        self._block = np.empty((self.flush_every, self._width))
        self._n = self._written = 0

    def step(self, sim, k, t):
        if k % self.decimation and not sim.last_step:
            return False
        row = self._block[self._n]
        row[0] = t
        for inst, kind, typ, vrs, raw, view, a, b in self.groups:
            if raw is None:
                vals = inst.get_values(typ, vrs)
                row[a:b] = [float(x) for x in vals]
                continue
            st = raw[0]()
            if st > 1:  # what fmpy's getter raises
                raise FMICallException(function=f"fmi2Get{inst.accessor(typ)}", status=st)
            if kind == "Boolean":
                row[a:b] = view != 0  # any non-zero fmi2Boolean is true: 1.0
            else:
                row[a:b] = view
        self._n += 1
        if self._n == self.flush_every:
            self._write()
            self._blocks.append(self._block)
            self._new_block()
        return False

    def _write(self):
        """Write the rows of the current block not written yet, and flush."""
        if self._fh and self._n > self._written:
            rows = self._block[self._written:self._n].tolist()
            # what csv.writer writes for these fields (no field needs quoting), without its per-field work
            self._fh.write("".join([",".join(map(repr, r)) + "\r\n" for r in rows]))
            self._fh.flush()
        self._written = self._n

    def finish(self, sim, status):
        if self._fh:
            self._write()
            self._fh.close()
            self._fh = None

    def _array(self) -> np.ndarray:
        blocks = self._blocks + ([self._block[: self._n]] if self._block is not None else [])
        if not blocks:
            return np.empty((0, len(self.names) + 1))
        return np.concatenate(blocks) if len(blocks) > 1 else blocks[0].copy()

    @property
    def rows(self) -> list:
        """The recorded rows, ``[time, value, ...]`` each, as lists of floats."""
        return self._array().tolist()

    def columns(self) -> dict:
        """``{"time": array, "component.variable": array, ...}``."""
        a = self._array()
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
        self._raw = _raw_reader(inst, "Real", self.vr)

    def step(self, sim, k, t):
        if self._raw is None:
            x = self.inst.get_real(self.vr)
        else:
            st = self._raw[0]()
            if st > 1:
                raise FMICallException(function="fmi2GetReal", status=st)
            x = self._raw[1]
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
    feeds_outputs: bool = True  # an output of ``dst`` depends on one of these inputs (or says nothing)


class _Affine:
    """A compiled-loop step: ``out[i] = values[i] * factor[i] + offset[i]`` (an SSP linear transformation)."""

    def __init__(self, values, out, factor, offset):
        self.values, self.out = values, out
        self.factor, self.offset = [float(x) for x in factor], [float(x) for x in offset]

    def __call__(self):
        out, f, o = self.out, self.factor, self.offset
        for i, x in enumerate(self.values):
            out[i] = x * f[i] + o[i]
        return 0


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

    Attributes
    ----------
    loop : str
        After :meth:`run`: the loop that ran, ``"compiled"`` (raw FMI calls)
        or ``"general"`` (fmpy's bindings).
    """

    def __init__(self, spec, mds, step, stop_time, algorithm="gauss-seidel", overrides=None, observers=(),
                 logging_on=False):
        from .timegrid import number_of_steps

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
        self.loop = None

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
            fed = set(lk.dst_vr)
            lk.feeds_outputs = any(u.dependencies is None or any(d.valueReference in fed and d.type == lk.dst_typ
                                                                  for d in u.dependencies)
                                   for u in self.mds[lk.dst].outputs)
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
        status, error = "failed", None
        self._k = 0  # the macro step reached (RunResult.steps)
        started = []
        try:
            self._initialize()
            for ob in self.observers:
                ob.start(self)
                started.append(ob)
            status = "completed"
            plan = self._compile() if self._compilable() else None
            if plan is None:
                self.loop = "general"
                status, error = self._loop_general()
            else:
                self.loop = "compiled"
                stepping = [ob for ob in self.observers if _steps(ob)]
                if stepping:
                    status = self._loop_observed(plan, stepping)
                else:
                    status = self._loop_fast(plan)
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
        return RunResult(status, self._k, self.time, _time.perf_counter() - wall0, error, list(self.order))

    def _loop_general(self):
        """The loop through fmpy's bindings, for any system (FMI 3.0, String connections, ...)."""
        status, error = "completed", None
        H, t0, n = self.step_size, self.t0, self.n_steps
        mult = {c: self.spec.components[c].step_multiple for c in self.order}
        gs = self.algorithm == "gauss-seidel"
        for k in range(n + 1):
            self._k = k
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
        return status, error

    # -- the compiled loop ------------------------------------------------------------------------------
    #: Largest least common multiple of the rate multiples the compiled loop takes (one plan per residue).
    MAX_PERIOD = 4096

    def _compilable(self) -> bool:
        """FMI 2.0 FMUs only, raw calls possible, every connection between values of one C type."""
        if not all(inst.raw_supported() for inst in self.instances.values()):
            return False
        for links in self.by_dst.values():
            for lk in links:
                src, dst = self.instances[lk.src], self.instances[lk.dst]
                if not (src.raw_supported(lk.typ) and dst.raw_supported(lk.dst_typ)
                        and RAW_CTYPES[lk.typ] is RAW_CTYPES[lk.dst_typ]):
                    return False
        return math.lcm(*(c.step_multiple for c in self.spec.components.values())) <= self.MAX_PERIOD

    def _due(self, k) -> dict:
        return {c: k % self.spec.components[c].step_multiple == 0 for c in self.order}

    def _top_events(self, k, offset):
        """Gauss-Seidel, the consistent values at t_k: ``("T", link, offset)`` in order.

        A connection is left out when the macro step sets it again before its
        destination steps (its source is due and comes first) and no output of
        the destination depends on it: nothing can read the value set here.
        """
        due = self._due(k)
        pos = {c: i for i, c in enumerate(self.order)}
        ev = []
        for c in self.order:
            if not due[c]:
                continue
            for lk in self.by_dst[c]:
                again = due[lk.src] and pos[lk.src] < pos[c]
                if again and not lk.feeds_outputs:
                    continue
                ev.append(("T", lk, offset))
        return ev

    def _cycle_events(self, k):
        """The FMI calls from the values at t_k (after the observers) to the values at t_k+1, as events.

        ``("T", link, offset)``: read the link's source outputs and set its
        destination's inputs (a failure is reported as a transfer failure);
        ``("R", link, offset)`` and ``("W", link, offset)``: the read and the write
        of a Jacobi exchange, apart; ``("S", component, 0)``: a step from t_k.
        ``offset`` is 1 for calls that belong to the values at t_k+1.
        """
        due = self._due(k)
        ev = []
        if self.algorithm == "jacobi":
            comps = [c for c in self.order if due[c]]
            links = [lk for c in comps for lk in self.by_dst[c]]
            ev += [("R", lk, 0) for lk in links if lk.real]
            ev += [("W", lk, 0) if lk.real else ("T", lk, 0) for lk in links]
            ev += [("S", c, 0) for c in comps]
            return ev
        stepped = set()
        for c in self.order:
            if not due[c]:
                continue
            ev += [("T", lk, 0) for lk in self.by_dst[c] if lk.src in stepped]
            ev.append(("S", c, 0))
            stepped.add(c)
        return ev + self._top_events(k + 1, 1)

    def _ops(self, events):
        """Compile events into raw calls: ``[callable() -> status or None]``; their error data in ``self._meta``.

        Reads of one source (and type) are merged into one call, placed at the
        first of them, while nothing can change that source's outputs (no input
        of it set, no step of it); each write takes its values from a view into
        the read's buffer.
        """
        H = self.step_size
        items, open_reads, pending = [], {}, {}

        def invalidate(comp):
            for key in [key for key in open_reads if key[0] == comp]:
                del open_reads[key]

        for kind, x, off in events:
            if kind == "S":
                items.append(("step", x, off))
                invalidate(x)
                continue
            if kind == "W":
                items.append(("write", x, pending.pop(id(x)), "raw", off))
                invalidate(x.dst)
                continue
            lk = x
            key = (lk.src, RAW_CTYPES[lk.typ], self.instances[lk.src].accessor(lk.typ))
            g = open_reads.get(key)
            if g is None:
                g = {"src": lk.src, "typ": lk.typ, "vrs": [], "link": lk, "style": "raw" if kind == "R" else "transfer",
                     "off": off}
                open_reads[key] = g
                items.append(("read", g))
            slot = (g, len(g["vrs"]), len(lk.src_vr))
            g["vrs"] += lk.src_vr
            if kind == "R":
                pending[id(lk)] = slot
            else:
                items.append(("write", lk, slot, "transfer", off))
                invalidate(lk.dst)
        ops = []
        for it in items:
            if it[0] == "read":
                g = it[1]
                inst = self.instances[g["src"]]
                g["buf"] = inst.raw_buffer(g["typ"], len(g["vrs"]))
                op = inst.raw_get(g["typ"], g["vrs"], g["buf"])
                self._meta[id(op)] = ("read", f"fmi2Get{inst.accessor(g['typ'])}", g["link"], g["style"], g["off"])
                ops.append(op)
            elif it[0] == "write":
                _, lk, (g, start, n), style, off = it
                ct = RAW_CTYPES[lk.typ]
                vals = (ct * n).from_buffer(g["buf"], start * ctypes.sizeof(ct))
                if lk.real and not lk.identity:
                    out = (ct * n)()
                    ops.append(_Affine(vals, out, lk.factor, lk.offset))
                    vals = out
                dst = self.instances[lk.dst]
                op = dst.raw_set(lk.dst_typ, lk.dst_vr, vals)
                self._meta[id(op)] = ("write", f"fmi2Set{dst.accessor(lk.dst_typ)}", lk, style, off)
                ops.append(op)
            else:
                _, c, off = it
                inst = self.instances[c]
                ops.append(inst.call_log.clear)  # so that a failing step reports its own log lines
                op = inst.raw_do_step(self._tb, self.spec.components[c].step_multiple * H)
                self._meta[id(op)] = ("step", c, None, None, off)
                ops.append(op)
        return ops

    def _compile(self):
        """``(first, cycles, period)``: the calls before the first observers, and those of each macro step.

        ``cycles[k % period]`` takes the values at t_k to the values at t_k+1.
        """
        self._tb = ctypes.c_double(self.t0)  # the time argument of every raw fmi2DoStep
        self._meta = {}
        period = math.lcm(*(self.spec.components[c].step_multiple for c in self.order))
        first = self._ops(self._top_events(0, 0)) if self.algorithm == "gauss-seidel" else []
        by_pattern, cycles = {}, []
        for r in range(period):
            pattern = (tuple(self._due(r).values()), tuple(self._due(r + 1).values()))
            if pattern not in by_pattern:
                by_pattern[pattern] = self._ops(self._cycle_events(r))
            cycles.append(by_pattern[pattern])
        return first, cycles, period

    def _op_failed(self, op, status, k):
        """A raw call returned ``status`` (non-zero) in the calls of macro step ``k``: raise its error.

        A warning (1) is not a failure: fmpy's bindings do not raise on it either.
        The errors are those of the general loop: :class:`FMUCallError` for a
        step or a transfer, fmpy's ``FMICallException`` for a Jacobi read or write.
        """
        if status == 1:
            return
        kind, name, lk, style, off = self._meta[id(op)]
        self._k = k + off
        self.time = t = self.t0 + self._k * self.step_size
        self._failed = True
        if kind == "step":
            raise self.instances[name].step_failed(status, t)
        if style == "transfer":
            src, dst = self.instances[lk.src], self.instances[lk.dst]
            raise FMUCallError(f"{lk.src} -> {lk.dst}", f"{src.fmi}GetXXX/{dst.fmi}SetXXX", f"status {status}", t,
                               src.log[-3:] + dst.log[-3:])
        raise FMICallException(function=name, status=status)

    def _loop_fast(self, plan):
        """The compiled loop with no observer to call: only FMI calls and status checks per step."""
        first, cycles, period = plan
        t0, H, n, tb, failed = self.t0, self.step_size, self.n_steps, self._tb, self._op_failed
        self._failed = False
        k = 0
        try:
            for op in first:
                if (st := op()):
                    failed(op, st, 0)
            if period == 1:
                ops = cycles[0]
                for k in range(n):
                    tb.value = t0 + k * H
                    for op in ops:
                        if (st := op()):
                            failed(op, st, k)
            else:
                for k in range(n):
                    tb.value = t0 + k * H
                    for op in cycles[k % period]:
                        if (st := op()):
                            failed(op, st, k)
            k = n
            for inst in self.instances.values():
                inst.time = t0 + n * H
            return "completed"
        finally:
            if not self._failed:  # else _op_failed has set them
                self._k = k
                self.time = t0 + k * H

    def _loop_observed(self, plan, observers):
        """The compiled loop with the observers that need it called at every communication point."""
        first, cycles, period = plan
        t0, H, n, tb, failed = self.t0, self.step_size, self.n_steps, self._tb, self._op_failed
        insts = [(self.instances[c], self.spec.components[c].step_multiple) for c in self.order]
        self._failed = False
        self.time, self.last_step = t0, n == 0
        for op in first:
            if (st := op()):
                failed(op, st, 0)
        stop = False
        for ob in observers:
            stop = ob.step(self, 0, t0) or stop
        if stop:
            return "stopped"
        for k in range(n):
            self._k = k
            self.time = t = t0 + k * H
            tb.value = t
            for op in cycles[k % period]:
                if (st := op()):
                    failed(op, st, k)
            for inst, m in insts:
                if k % m == 0:
                    inst.time = t + m * H
            self._k = k1 = k + 1
            self.time = t = t0 + k1 * H
            self.last_step = k1 == n
            stop = False
            for ob in observers:
                stop = ob.step(self, k1, t) or stop
            if stop:
                return "stopped"
        return "completed"

    def _do_step(self, c, t, h):
        if self.instances[c].do_step(t, h) and self.terminated_by is None:
            self.terminated_by = c
