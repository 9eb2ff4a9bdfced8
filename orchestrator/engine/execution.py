"""The execution of a co-simulation: instantiate, initialise, step on an integer counter, terminate, free.

Structure (after libcosim): the *system* (:class:`orchestrator.system.System`,
validated before any step), the *algorithm* (:mod:`.algorithms`: which FMI
calls make a macro step, as events), the *execution* (:class:`Execution`:
initialise, the step loop, terminate and free in ``finally``), *observers*
that only observe (:mod:`.observers`) and *stop conditions* (:mod:`.stop`).

FMI 2.0 and FMI 3.0 co-simulation FMUs can be mixed: every FMI call goes
through the version-neutral methods of :class:`.instance.FMUInstance` (FMI 3.0
``Float64`` values are FMI 2.0 ``Real`` ones). An FMI 3.0 FMU that sets
``terminateSimulation`` in a step ends the run (status ``stopped``).

How the events become calls. Before the first step, each macro step's
events are turned into a flat list of calls, ``() -> status``:

``raw`` (systems of FMI 2.0 and FMI 3.0 FMUs whose connections are of one C type:
FMI 2.0 Real, Integer, Enumeration or Boolean, FMI 3.0 Float64, Int32 or Boolean)
    raw FMI calls bound to preallocated ctypes arrays
    (:meth:`.instance.FMUInstance.raw_get` and friends): value-reference
    arrays and value buffers are made once, a value read from a component is
    written to its destinations from the same buffer (no copy, no Python
    list), and reads of one source and type are merged into one call while
    its outputs cannot change (no input set, no step in between);
``fmpy`` (any other system: String connections, an FMI 2.0 Boolean to an FMI 3.0 one, ...)
    the same events through fmpy's bindings, one call each.

Both give the same state at every step, the same exchanged and recorded
values, and the same errors for a failing call (a test runs both and
compares them bit for bit). ``Execution.loop`` says which ran.
"""

from __future__ import annotations

import ctypes
import math
import time as _time
from dataclasses import dataclass, field

import numpy as np
from fmpy.fmi1 import FMICallException

from .. import interrupts
from ..errors import InputError
from ..system.spec import SystemSpecError
from .algorithms import ALGORITHMS, AlgebraicLoopError, execution_order
from .instance import FMUCallError, FMUInstance
from .links import Affine, Read, ReadGroup, Step, Transfer, Write, make_links
from .observers import observes


@dataclass
class RunResult:
    status: str  # "completed", "stopped", "failed", "interrupted"
    steps: int
    end_time: float
    wall_time_s: float
    error: str | None = None
    order: list = field(default_factory=list)
    #: Observers that failed (raised): "<observer>: <error> (at t = ... s)" each; the run went on without them.
    observer_errors: list = field(default_factory=list)


@dataclass(frozen=True)
class _CallInfo:
    """What a call of the plan is, for the error its failure gives."""

    kind: str  # "read", "write" or "step"
    name: str  # the FMI function, or the component for a step
    link: object
    transfer: bool  # a Transfer's read or write (a transfer failure), else a Jacobi read or write
    offset: int


class Watch:
    """Values of some variables of one component at the current communication point (:meth:`Execution.watch`).

    Attributes
    ----------
    component : str
    vrs : list of int
        The value references, in the order of :attr:`values`.
    values : numpy.ndarray
        Their values, brought up to date by the execution at every communication point, before the observers
        and the stop conditions are called (from the first one, at the start time, on). Read it then; never
        write it. Raw calls: a view of the read's own buffer (float64 for Real and Float64, int32 for Integer,
        Int32 and an FMI 2.0 Boolean: any non-zero fmi2Boolean is true; bool for an FMI 3.0 Boolean); otherwise
        float64 (booleans as 1.0 and 0.0).
    """

    __slots__ = ("component", "vrs", "values")

    def __init__(self, component, vrs):
        self.component, self.vrs, self.values = component, list(vrs), None


class _WatchGroup:
    """Every watched variable of one component and FMI accessor: one read per communication point.

    Raw calls: the read that also gives this component's connected outputs at the end of a macro step
    (the last read of it once nothing changes it any more) reads these too, into one buffer shared by
    every macro step's calls, so the links' values are in it as well (:attr:`link_start`).
    """

    def __init__(self, component, typ, accessor):
        self.component, self.typ, self.accessor = component, typ, accessor
        self.vrs = []  # each watch a contiguous run of it (then, raw, the links' source references)
        self.watches = []  # (Watch, start)
        self.link_start = {}  # id(link) -> where the link's values are in vrs (raw)
        self.buffer = None
        self.array = None

    def place(self, vrs) -> int:
        """Where ``vrs`` is, or is put, as a contiguous run of :attr:`vrs`."""
        n = len(vrs)
        for i in range(len(self.vrs) - n + 1):
            if self.vrs[i:i + n] == vrs:
                return i
        self.vrs += vrs
        return len(self.vrs) - n


class RunView:
    """What observers and stop conditions see of a run: the time, the names, the watched values. Read-only.

    No instance, no setter, no step: an observer cannot change the simulation. From ``start`` on, it may
    :meth:`watch` variables, whose values the execution brings up to date at every communication point.
    """

    __slots__ = ("_ex",)

    def __init__(self, execution):
        self._ex = execution

    @property
    def time(self) -> float:
        """The current communication point [s]."""
        return self._ex.time

    @property
    def last_step(self) -> bool:
        """Whether this communication point is the stop time."""
        return self._ex.last_step

    @property
    def n_steps(self) -> int:
        """The macro steps from the start to the stop time."""
        return self._ex.n_steps

    @property
    def t0(self) -> float:
        return self._ex.t0

    @property
    def step_size(self) -> float:
        return self._ex.step_size

    @property
    def stop_time(self) -> float:
        return self._ex.stop_time

    @property
    def components(self) -> tuple:
        """The components' names, in the system's order."""
        return tuple(self._ex.spec.components)

    def variables(self, component) -> tuple:
        """``component``'s model variables (its model description's: name, type, causality, value reference)."""
        return tuple(self._ex.mds[component].modelVariables)

    def variable(self, component, name):
        """One model variable of ``component``, by name (KeyError if it has none of that name)."""
        for v in self._ex.mds[component].modelVariables:
            if v.name == name:
                return v
        raise KeyError(f"{component}.{name}")

    def accessor(self, component, typ) -> str:
        """The FMI accessor that reads a variable of model-description type ``typ`` (one read per accessor)."""
        return self._ex.instances[component].accessor(typ)

    def watch(self, component, typ, vrs):
        """See :meth:`Execution.watch`."""
        return self._ex.watch(component, typ, vrs)


class Execution:
    """One co-simulation run of a loaded system.

    Parameters
    ----------
    system : orchestrator.system.System
        The loaded, validated system (its FMUs, its typed parameter values).
    step, stop_time : float, optional
        Communication step and stop time [s]; default the system's.
    algorithm : {"gauss-seidel", "jacobi"}, optional
        Default the system's, else Gauss-Seidel.
    observers : list of Observer
        Each is handed a :class:`RunView`. One that raises is dropped and named in
        :attr:`RunResult.observer_errors`; the run goes on (a stop condition decides, and may fail a run).
    stop_conditions : list of StopCondition
    logging_on : bool
        FMU debug logging (their log lines go into error messages).

    Raises
    ------
    SystemSpecError
        No step or stop time, a stop time not after the start, a step that does
        not divide the run, a rate multiple that does not divide the macro
        steps, an unknown algorithm, an algebraic loop for Gauss-Seidel.

    Attributes
    ----------
    loop : str
        After :meth:`run`: how the events were called, ``"compiled"`` (raw FMI
        calls) or ``"general"`` (fmpy's bindings).
    """

    #: Largest least common multiple of the rate multiples for which every macro step's calls are made before
    #: the first step (one list per residue); above it, per pattern of due components, when first needed.
    MAX_PERIOD = 4096

    def __init__(self, system, step=None, stop_time=None, algorithm=None, observers=(), stop_conditions=(),
                 logging_on=False):
        from models.timegrid import number_of_steps

        spec = system.spec
        self.system, self.spec, self.mds = system, spec, system.model_descriptions
        H = step if step is not None else spec.step
        T = stop_time if stop_time is not None else spec.stop_time
        if H is None:
            raise SystemSpecError([f"{spec.file}: no communication step: give --step"])
        if T is None:
            raise SystemSpecError([f"{spec.file}: no stop time: give --stop-time"])
        self.t0 = float(spec.start_time or 0.0)
        if not T > self.t0:
            what = f"--stop-time {T!r}" if stop_time is not None else f"stop time {T!r}"
            raise SystemSpecError([f"{spec.file}: {what} s is not after the start time {self.t0!r} s"])
        name = algorithm or spec.algorithm or "gauss-seidel"
        if name not in ALGORITHMS:
            raise SystemSpecError([f"algorithm {name!r}: use one of {', '.join(ALGORITHMS)}"])
        self.step_size = float(H)
        self.stop_time = float(T)
        try:
            self.n_steps = number_of_steps(self.stop_time - self.t0, self.step_size)
        except Exception as exc:
            raise SystemSpecError([f"{spec.file}: {exc}"]) from None
        self.multiples = {n: c.step_multiple for n, c in spec.components.items()}
        for n, m in self.multiples.items():
            if self.n_steps % m:
                raise SystemSpecError([f"{spec.file}: component {n!r}: rate multiple {m} does not "
                                       f"divide the {self.n_steps} macro steps"])
        try:
            order = execution_order(spec, self.mds) if name == "gauss-seidel" else list(spec.components)
        except AlgebraicLoopError as exc:
            raise SystemSpecError([f"{spec.file}: {exc}: Gauss-Seidel needs an order; use --algorithm jacobi"]) \
                from None
        self.links = make_links(spec, self.mds)
        self.algorithm = ALGORITHMS[name](order, self.multiples, self.links)
        self.order = self.algorithm.order
        self.observers = list(observers)
        self.stop_conditions = list(stop_conditions)
        self.logging_on = logging_on
        self.instances: dict[str, FMUInstance] = {}
        self.last_step = False
        self.time = self.t0
        self.terminated_by = None  # the first component that asked to end the run (FMI 3.0 terminateSimulation)
        self.loop = None
        self._watch_groups = None  # {(component, accessor): _WatchGroup}, open while observers start
        self.view = RunView(self)
        self._observer_errors = []  # (observer, text)
        self._running = []  # the observers started

    # -- set-up ------------------------------------------------------------------
    def _initialize(self):
        """Instantiate, set the values, initialise; an FMU that refuses its values (when they are set, or on
        leaving initialisation mode: its own checks, e.g. a relation between parameters) is bad input, a
        :class:`SystemSpecError` naming the component, the ``--set`` arguments its message names (else the
        system's file) and the FMU's own message."""
        try:
            self._initialize_fmus()
        except FMUCallError:
            problems = self._refused()
            if not problems:
                raise
            raise SystemSpecError(problems) from None

    @classmethod
    def check_initialisation(cls, system):
        """Instantiate and initialise every FMU of ``system`` with its values, then free them, without a step
        (``rendezvous validate``): raise :class:`SystemSpecError` as :meth:`run` would for an FMU that refuses
        its values, or :class:`FMUCallError` for any other failure. The system needs no step or algorithm here:
        the FMUs are initialised in the order of its components, with its stop time when it has one."""
        spec = system.spec
        t0 = float(spec.start_time or 0.0)
        stop = float(spec.stop_time) if spec.stop_time is not None and spec.stop_time > t0 else t0 + 1.0
        periods = math.lcm(*(int(c.step_multiple) for c in spec.components.values())) if spec.components else 1
        cls(system, (stop - t0) / periods, stop, "jacobi")._initialise_and_free()

    def _initialise_and_free(self):
        try:
            self._initialize()
        finally:
            with interrupts.deferred():
                for inst in self.instances.values():
                    inst.free()
                self.instances.clear()

    def _refused(self) -> list:
        """One line per instance that failed a call during initialisation, with its first error message."""
        import re

        out = []
        for name, inst in self.instances.items():
            msgs = [m for s, _, m in inst.log if s in ("error", "fatal")]
            if not msgs and inst.worst not in ("error", "fatal"):
                continue
            model = getattr(self.mds[name], "modelName", "") or "?"
            msg = msgs[0] if msgs else f"status {inst.worst}, nothing logged"
            own = f"{name} ({model}), "
            msg = msg[len(own):] if msg.startswith(own) else msg
            given = [pv.where for var, pv in self.system.values.get(name, {}).items() if pv.origin == "--set"
                     and pv.where and re.search(rf"\b{re.escape(var.split('[', 1)[0])}\b", msg)]
            blame = "; ".join(dict.fromkeys(given)) or self.spec.file
            out.append(f"{blame}: component {name!r} ({model}) refused its parameters when initialised: {msg}")
        return out

    def _initialize_fmus(self):
        for name, comp in self.spec.components.items():
            self.instances[name] = FMUInstance(comp.source, name, logging_on=self.logging_on,
                                               unzipdir=self.system.unzipdir(name),
                                               model_description=self.mds[name])
        for name, inst in self.instances.items():
            inst.setup_experiment(self.t0, self.stop_time)
            values = self.system.values.get(name)
            if values:
                inst.set({k: pv.value for k, pv in values.items()})
        for inst in self.instances.values():
            inst.enter_initialization_mode()
        # propagate connected values until they settle (outputs are computed in initialisation mode)
        links = [lk for n in self.order for lk in self.links[n]]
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

    def _transfer(self, lk):
        try:
            vals = self.instances[lk.src].get_values(lk.typ, lk.src_vr)
            self.instances[lk.dst].set_values(lk.dst_typ, lk.dst_vr, lk.transform(vals))
        except FMICallException as exc:
            src, dst = self.instances[lk.src], self.instances[lk.dst]
            raise FMUCallError(f"{lk.src} -> {lk.dst}", f"{src.fmi}GetXXX/{dst.fmi}SetXXX", f"status {exc.status}",
                               self.time, src.log[-3:] + dst.log[-3:]) from None

    # -- values for the observers -------------------------------------------------------
    def watch(self, component, typ, vrs) -> Watch:
        """The values of ``component``'s variables ``vrs`` (model-description type ``typ``) at every
        communication point, read by the execution (:class:`Watch`).

        For observers and stop conditions, from their ``start``: the variables of one component and FMI
        accessor are read by one call at each communication point, shared by every watch (raw calls: also
        with the read of that component's connected outputs), rather than by one call per observer.
        """
        if self._watch_groups is None:
            raise RuntimeError("Execution.watch: call it from an observer's or a stop condition's start()")
        inst = self.instances[component]
        acc = inst.accessor(typ)
        g = self._watch_groups.get((component, acc))
        if g is None:
            g = self._watch_groups[(component, acc)] = _WatchGroup(component, typ, acc)
        w = Watch(component, vrs)
        g.watches.append((w, g.place(w.vrs)))
        return w

    def _setup_watches(self, raw):
        """The buffers of the watched values; raw calls: the links' source references placed beside them."""
        for (comp, acc), g in self._watch_groups.items():
            inst = self.instances[comp]
            if raw:
                for links in self.links.values():
                    for lk in links:
                        if lk.src == comp and inst.accessor(lk.typ) == acc:
                            g.link_start[id(lk)] = g.place(list(lk.src_vr))
                g.buffer = inst.raw_buffer(g.typ, max(1, len(g.vrs)))
                g.array = np.ctypeslib.as_array(g.buffer)
            else:
                g.array = np.zeros(len(g.vrs))
            for w, start in g.watches:
                w.values = g.array[start:start + len(w.vrs)]

    # -- the run ------------------------------------------------------------------
    def run(self, initialised=None) -> RunResult:
        """Initialise, step to the stop time (or a stop condition), terminate and free every FMU.

        ``initialised``: called with no argument once every FMU has accepted its values and left
        initialisation mode, before the observers start (the run's results folder is prepared then: values
        an FMU refuses leave it as it was); an :class:`~orchestrator.errors.InputError` it raises ends the run as bad
        input."""
        wall0 = _time.perf_counter()
        status, error = "failed", None
        self._k = 0  # the macro step reached (a failure's time)
        self._seen = 0  # the last communication point the observers saw whole (RunResult.steps, end_time)
        started = []
        try:
            self._initialize()
            if initialised is not None:
                initialised()
            self._watch_groups = {}
            self._observer_errors = []
            for ob in self.observers:
                try:
                    ob.start(self.view)
                except InputError:  # bad input, before any step
                    raise
                except Exception as exc:  # noqa: BLE001 - an observer cannot end a run
                    self._observer_failed(ob, exc)
                    continue
                started.append(ob)
            self._running = started
            for sc in self.stop_conditions:
                sc.start(self.view)
            raw = self._raw_possible()
            self.loop = "compiled" if raw else "general"
            self._setup_watches(raw)
            status, error = self._loop(raw)
        except KeyboardInterrupt:
            status, error = "interrupted", f"interrupted at t = {self._seen_time()!r} s"
        except InputError:  # bad input (a value an FMU refuses, an --out that cannot be used): exit status 2
            raise
        except Exception as exc:  # noqa: BLE001 - any FMU-side failure must still free everything
            if interrupts.requested() is not None:  # an FMU turned the user's interrupt into an FMI error
                status, error = "interrupted", f"interrupted at t = {self._seen_time()!r} s"
            elif isinstance(exc, FMUCallError):
                status, error = "failed", str(exc)
            else:
                status, error = "failed", f"at t = {self.time!r}: {type(exc).__name__}: {exc}"
        finally:
            with interrupts.deferred():  # an interrupt now waits until every FMU is freed
                failed = self._failed_observers()
                for ob in started:  # a failed one too: it may hold a file to close
                    try:
                        ob.finish(self.view, status)
                    except Exception as exc:  # noqa: BLE001 - reported, the FMUs are still freed
                        if ob not in failed:
                            self._observer_failed(ob, exc)
                for inst in self.instances.values():
                    inst.free()
        # the run's end is the last communication point observed whole (the recorder's last row), whatever
        # ended it: a failure in the calls of the macro step after it names its own time in the error
        return RunResult(status, self._seen, self._seen_time(), _time.perf_counter() - wall0, error,
                         list(self.order), [text for _, text in self._observer_errors])

    def _seen_time(self) -> float:
        return self.t0 + self._seen * self.step_size if self._seen else self.t0

    def _observer_failed(self, ob, exc):
        name = type(ob).__name__
        self._observer_errors.append((ob, f"observer {name} failed at t = {self.time!r} s and was dropped: "
                                          f"{type(exc).__name__}: {exc}"))

    def _failed_observers(self):
        return [ob for ob, _ in self._observer_errors]

    def _observe(self, observers, k, t):
        """Call the observers at communication point ``k``; one that raises is dropped (and named at the end)."""
        view = self.view
        for ob in observers:
            try:
                ob.observe(view, k, t)
            except Exception as exc:  # noqa: BLE001 - an observer cannot end a run
                self._observer_failed(ob, exc)
        if self._observer_errors:
            failed = self._failed_observers()
            observers[:] = [ob for ob in observers if ob not in failed]

    def _raw_possible(self) -> bool:
        """Raw calls possible for every FMU (FMI 2.0 or 3.0), every connection between values of one C type."""
        if not all(inst.raw_supported() for inst in self.instances.values()):
            return False
        for links in self.links.values():
            for lk in links:
                src, dst = self.instances[lk.src], self.instances[lk.dst]
                if not (src.raw_supported(lk.typ) and dst.raw_supported(lk.dst_typ)
                        and src.raw_ctype(lk.typ) is dst.raw_ctype(lk.dst_typ)):
                    return False
        return True

    def _loop(self, raw):
        """The step loop: the calls of each macro step, then the observers and the stop conditions."""
        self._tb = ctypes.c_double(self.t0)  # the time argument of every fmi2DoStep (set before each macro step)
        self._info = {}
        calls = self._raw_calls if raw else self._fmpy_calls
        algo = self.algorithm
        t0, H, n, tb = self.t0, self.step_size, self.n_steps, self._tb
        insts = [(self.instances[c], self.multiples[c]) for c in self.order]
        observers = [ob for ob in self._running if observes(ob)]
        conditions = self.stop_conditions
        period = math.lcm(*self.multiples.values())
        patterns = {}

        def cycle_of(k):
            key = (tuple(algo.due(k).values()), tuple(algo.due(k + 1).values()))
            if key not in patterns:
                patterns[key] = calls(algo.cycle(k), 1)
            return patterns[key]

        cycles = [cycle_of(r) for r in range(period)] if period <= self.MAX_PERIOD else None
        self._failed = False
        self.time, self.last_step = t0, n == 0
        view, observe = self.view, self._observe
        self._run_calls(calls(algo.first(), 0), 0)
        observe(observers, 0, t0)
        if any([sc.reached(view, 0, t0) for sc in conditions]):
            return "stopped", None
        hold, release = interrupts.hold, interrupts.release
        for k in range(n):
            self._k = k
            self.time = t = t0 + k * H
            tb.value = t
            self._run_calls(cycles[k % period] if cycles is not None else cycle_of(k), k)
            for inst, m in insts:
                if k % m == 0:
                    inst.time = t + m * H
            # the communication point is reached, and observed, whole: an interrupt waits until the observers
            # have seen it, so that what the run reports (steps, end time) is what was recorded
            hold()
            try:
                self._k = k1 = k + 1
                self.time = t = t0 + k1 * H
                self.last_step = k1 == n
                if observers:
                    observe(observers, k1, t)
                self._seen = k1
            finally:
                release()
            if conditions and any([sc.reached(view, k1, t) for sc in conditions]):
                return "stopped", None
            if self.terminated_by is not None:  # after the values at the end of that step are observed
                return "stopped", (f"component {self.terminated_by!r} asked to end the simulation "
                                   f"(terminateSimulation) in its step to t = {t!r}")
        return "completed", None

    def _run_calls(self, ops, k):
        for op in ops:
            if (st := op()):
                self._op_failed(op, st, k)

    # -- events as calls through fmpy ---------------------------------------------------------------------
    def _fmpy_calls(self, events, end_offset):
        """Each event as one call through fmpy's bindings: ``() -> 0``; a failure raises as it happens.

        Then the reads of the watched values (:meth:`watch`), which belong to the values at t_k+``end_offset``.
        """
        ops, pending, advanced = [], {}, False
        H = self.step_size
        for ev in events:
            if ev.offset and not advanced:
                ops.append(self._advance)  # what follows belongs to the values at t_k+1: fail there
                advanced = True
            if isinstance(ev, Step):
                c = ev.component
                ops.append(self._fmpy_step(c, self.multiples[c] * H))
            elif isinstance(ev, Transfer):
                ops.append(self._fmpy_transfer(ev.link))
            elif isinstance(ev, Read):
                box = pending[id(ev.link)] = []
                ops.append(self._fmpy_read(ev.link, box))
            else:
                ops.append(self._fmpy_write(ev.link, pending.pop(id(ev.link))))
        if self._watch_groups:
            if end_offset and not advanced:
                ops.append(self._advance)
            ops += [self._fmpy_watch(g) for g in self._watch_groups.values()]
        return ops

    def _fmpy_watch(self, g):
        inst, arr = self.instances[g.component], g.array

        def read():
            arr[:] = inst.get_values(g.typ, g.vrs)
            return 0
        return read

    def _advance(self):
        self._k += 1
        self.time = self.t0 + self._k * self.step_size
        return 0

    def _fmpy_step(self, c, h):
        inst, tb = self.instances[c], self._tb

        def step():
            if inst.do_step(tb.value, h) and self.terminated_by is None:
                self.terminated_by = c
            return 0
        return step

    def _fmpy_transfer(self, lk):
        def transfer():
            self._transfer(lk)
            return 0
        return transfer

    def _fmpy_read(self, lk, box):
        src = self.instances[lk.src]

        def read():
            box[:] = [src.get_values(lk.typ, lk.src_vr)]
            return 0
        return read

    def _fmpy_write(self, lk, box):
        dst = self.instances[lk.dst]

        def write():
            dst.set_values(lk.dst_typ, lk.dst_vr, lk.transform(box[0]))
            return 0
        return write

    # -- events as raw FMI calls ----------------------------------------------------------------------
    def _raw_calls(self, events, end_offset):
        """Events as raw calls: ``[callable() -> status]``, their error data in ``self._info``.

        Reads of one source (and type) are merged into one call, placed at the
        first of them, while nothing can change that source's outputs (no input
        of it set, no step of it); each write takes its values from a view into
        the read's buffer. The watched values (:meth:`watch`) of a component are
        read by its last read, when nothing changes it after that one (into the
        watch's buffer, shared by every macro step's calls); else, when the
        events step it or set one of its inputs (``first``: always), by a read
        at the end, which belongs to the values at t_k+``end_offset``.
        """
        H = self.step_size
        items, open_reads, pending = [], {}, {}

        def invalidate(comp):
            for key in [key for key in open_reads if key[0] == comp]:
                del open_reads[key]

        for ev in events:
            if isinstance(ev, Step):
                items.append(ev)
                invalidate(ev.component)
                continue
            lk = ev.link
            if isinstance(ev, Write):
                items.append((ev, pending.pop(id(lk))))
                invalidate(lk.dst)
                continue
            key = (lk.src, self.instances[lk.src].raw_ctype(lk.typ), self.instances[lk.src].accessor(lk.typ))
            g = open_reads.get(key)
            if g is None:
                g = open_reads[key] = ReadGroup(lk.src, lk.typ, lk, isinstance(ev, Transfer), ev.offset)
                items.append(g)
            slot = g.add(lk)
            if isinstance(ev, Read):
                pending[id(lk)] = slot
            else:
                items.append((ev, slot))
                invalidate(lk.dst)
        canonical, at_end = {}, []  # id(ReadGroup) -> the _WatchGroup it reads into; the reads at the end
        for (comp, acc), wg in (self._watch_groups or {}).items():
            touched, final = end_offset == 0, None
            for it in items:
                if isinstance(it, Step):
                    hit = it.component == comp
                elif isinstance(it, ReadGroup):
                    if it.source == comp and self.instances[comp].accessor(it.typ) == acc:
                        final = it
                    continue
                else:
                    hit = it[0].link.dst == comp
                if hit:
                    touched, final = True, None
            if final is not None:
                canonical[id(final)] = wg
            elif touched:
                at_end.append(wg)
        items += at_end
        ops = []
        for it in items:
            if isinstance(it, _WatchGroup):
                inst = self.instances[it.component]
                op = inst.raw_get(it.typ, it.vrs, it.buffer)
                self._info[id(op)] = _CallInfo("read", f"{inst.fmi}Get{it.accessor}", None, False, end_offset)
                ops.append(op)
            elif isinstance(it, ReadGroup):
                inst = self.instances[it.source]
                wg = canonical.get(id(it))
                if wg is None:
                    it.buffer = inst.raw_buffer(it.typ, len(it.vrs))
                    op = inst.raw_get(it.typ, it.vrs, it.buffer)
                else:
                    it.buffer = wg
                    op = inst.raw_get(wg.typ, wg.vrs, wg.buffer)
                self._info[id(op)] = _CallInfo("read", f"{inst.fmi}Get{inst.accessor(it.typ)}", it.first,
                                               it.transfer, it.offset)
                ops.append(op)
            elif isinstance(it, Step):
                inst = self.instances[it.component]
                ops.append(inst.call_log.clear)  # so that a failing step reports its own log lines
                op = inst.raw_do_step(self._tb, self.multiples[it.component] * H)
                self._info[id(op)] = _CallInfo("step", it.component, None, False, it.offset)
                ops.append(op)
                if inst.raw_terminate is not None:  # FMI 3.0: the FMU may ask to end the simulation
                    ops.append(self._raw_terminated(it.component, inst.raw_terminate))
            else:
                ev, slot = it
                lk = ev.link
                ct = self.instances[lk.src].raw_ctype(lk.typ)
                src = slot.group.buffer
                if isinstance(src, _WatchGroup):  # the read into the watched values' buffer
                    vals = (ct * slot.size).from_buffer(src.buffer, src.link_start[id(lk)] * ctypes.sizeof(ct))
                else:
                    vals = (ct * slot.size).from_buffer(src, slot.start * ctypes.sizeof(ct))
                if lk.real and not lk.identity:
                    out = (ct * slot.size)()
                    ops.append(Affine(vals, out, lk.factor, lk.offset))
                    vals = out
                dst = self.instances[lk.dst]
                op = dst.raw_set(lk.dst_typ, lk.dst_vr, vals)
                self._info[id(op)] = _CallInfo("write", f"{dst.fmi}Set{dst.accessor(lk.dst_typ)}", lk,
                                               isinstance(ev, Transfer), ev.offset)
                ops.append(op)
        return ops

    def _raw_terminated(self, component, flag):
        """After a raw fmi3DoStep of ``component``: its ``terminateSimulation`` output (``flag``) ends the run,
        as :meth:`_fmpy_step` does (the values at the end of that step are observed first)."""
        def check():
            if flag.value and self.terminated_by is None:
                self.terminated_by = component
            return 0
        return check

    def _op_failed(self, op, status, k):
        """A raw call returned ``status`` (non-zero) in the calls of macro step ``k``: raise its error.

        A warning (1) is not a failure: fmpy's bindings do not raise on it either.
        The errors are those of the fmpy calls: :class:`FMUCallError` for a
        step or a transfer, fmpy's ``FMICallException`` for a Jacobi read or write.
        """
        if status == 1:
            return
        info = self._info[id(op)]
        self._k = k + info.offset
        self.time = t = self.t0 + self._k * self.step_size
        self._failed = True
        if info.kind == "step":
            raise self.instances[info.name].step_failed(status, t)
        if info.transfer:
            lk = info.link
            src, dst = self.instances[lk.src], self.instances[lk.dst]
            raise FMUCallError(f"{lk.src} -> {lk.dst}", f"{src.fmi}GetXXX/{dst.fmi}SetXXX", f"status {status}", t,
                               src.log[-3:] + dst.log[-3:])
        raise FMICallException(function=info.name, status=status)
