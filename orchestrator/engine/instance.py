"""One FMU instance on fmpy's FMI 2.0 or FMI 3.0 binding, with its log captured and values addressed by name.

Used by the master and by the tests. Value references are resolved once;
``get``/``set`` take variable names (``"r[1]"``), and the version-neutral
methods (:meth:`FMUInstance.get_real`, :meth:`FMUInstance.get_values`,
:meth:`FMUInstance.do_step`, ...) take precomputed reference lists for hot
loops. FMI 2.0 co-simulation FMUs run on fmpy's ``FMU2Slave``, FMI 3.0 ones on
its ``FMU3Slave``; for FMI 2.0 every call is the one the master always made.

Raw calls (FMI 2.0): :meth:`FMUInstance.raw_get`, :meth:`FMUInstance.raw_set`
and :meth:`FMUInstance.raw_do_step` return zero-argument callables bound to
preallocated ctypes arrays, which call the FMU's C functions directly (no
fmpy wrapper, no per-call allocation or argument conversion) and return the
FMI status. The master's compiled loop is made of them.

FMI 3.0, as mapped here: ``Float64`` is FMI 2.0's ``Real`` and ``Int32`` its
``Integer`` (:func:`orchestrator.system.base_type` gives the FMI 2.0/SSP type of any FMI type);
there is no ``fmi3SetupExperiment``: :meth:`FMUInstance.setup_experiment` keeps
the start time, stop time and tolerance for ``fmi3EnterInitializationMode``.
"""

from __future__ import annotations

import ctypes
import functools
import shutil

from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave

from ..system import archive, xmlsafe
from ..errors import RendezvousError
from ..system.spec import FMI3_BASE_TYPES, base_type, fmi_major

STATUS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}

#: Model-description type -> the fmpy accessor suffix (``get<X>``/``set<X>``), per FMI major version.
_ACCESSORS = {
    2: {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean", "String": "String"},
    3: {**{t: t for t in FMI3_BASE_TYPES}, "Enumeration": "Int64", "Boolean": "Boolean", "String": "String"},
}
_PYTHON = {"Real": float, "Integer": int, "Enumeration": int, "Boolean": bool, "String": str}
#: FMI 2.0 model-description type -> the C type of its values (fmi2Real, fmi2Integer, fmi2Boolean) for raw calls.
RAW_CTYPES = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Enumeration": ctypes.c_int, "Boolean": ctypes.c_int}
#: The same for FMI 3.0 (fmi3Float64, fmi3Int32, fmi3Boolean: a C99 bool, one byte).
RAW_CTYPES3 = {"Float64": ctypes.c_double, "Int32": ctypes.c_int32, "Boolean": ctypes.c_bool}


def fmi2_callbacks(logger) -> fmi2CallbackFunctions:
    """The FMI 2.0 callback functions for ``fmi2Instantiate``: ``logger`` (fmpy's logger signature) and
    fmpy's ``calloc``/``free``. Keep the structure alive as long as the instance."""
    from fmpy.fmi2 import calloc, free

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return cb


class FMUCallError(RendezvousError, RuntimeError):
    """An FMI call failed: names the instance, the call, the simulation time and the FMU's log."""

    def __init__(self, instance, call, status, time=None, log=()):
        self.instance, self.call, self.status, self.time, self.log = instance, call, status, time, list(log)
        where = f" at t = {time!r}" if time is not None else ""
        lines = "".join(f"\n  [{s}] {m}" for s, _, m in self.log)
        super().__init__(f"{instance}: {call} returned {status}{where}{lines}")


class FMUInstance:
    """An instantiated co-simulation FMU (FMI 2.0 or FMI 3.0).

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file (or an already extracted folder with ``unzipdir``).
    instance_name : str
    logging_on : bool
        Ask the FMU for debug logging (its log lines are kept in :attr:`log`).

    Attributes
    ----------
    fmi_major : int
        2 or 3.
    fmi : str
        ``"fmi2"`` or ``"fmi3"``: the prefix of the FMI function names in messages.
    fmu : fmpy.fmi2.FMU2Slave or fmpy.fmi3.FMU3Slave
        fmpy's binding (for calls this class does not wrap, e.g. the FMU state).
    get_real, set_real, get_integer, set_integer, get_boolean, set_boolean : callable
        ``get_x(vrs) -> list`` and ``set_x(vrs, values)``, version-neutral: Real = FMI 3.0 Float64,
        Integer = Int32. They are fmpy's own bound methods (``getReal``/``getFloat64``...), so the
        hot loop makes no extra call; a failure raises fmpy's ``FMICallException``. Other types:
        :meth:`get_values`/:meth:`set_values`.
    log : list of (status, category, message)
        Every line the FMU logged.
    call_log : list of (status, category, message)
        The lines logged since it was last cleared (at the start of every :meth:`call`; a caller of
        :meth:`raw_do_step` clears it before the call), for error messages.
    """

    def __init__(self, path, instance_name="instance", logging_on=True, unzipdir=None, model_description=None):
        self.path = str(path)
        self.name = instance_name
        self.md = model_description if model_description is not None else \
            xmlsafe.read_model_description(self.path, validate=False)
        self.fmi_major = fmi_major(self.md.fmiVersion)
        if self.fmi_major is None:
            raise ValueError(f"{instance_name}: {self.path} is FMI {self.md.fmiVersion}; FMI 2.0 or 3.0 is needed")
        self.fmi = f"fmi{self.fmi_major}"
        cs = self.md.coSimulation
        if cs is None:
            raise ValueError(f"{instance_name}: {self.path} does not support co-simulation")
        self._own_dir = unzipdir is None
        self.unzipdir = archive.extract(self.path, what=f"FMU of {instance_name!r}") if unzipdir is None else unzipdir
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.log: list[tuple[str, str, str]] = []
        self.call_log: list[tuple[str, str, str]] = []  # lines since call_log was last cleared (raw calls)
        self.time = None
        self.worst = "ok"  # worst status an FMI call returned: after error/fatal, FMI limits what may follow
        self._experiment = (None, 0.0, None)  # FMI 3.0: (tolerance, start, stop) for enterInitializationMode
        self._instantiated = False
        self._initialized = False  # exitInitializationMode succeeded: terminate is allowed (FMI's state machine)
        self._raw = None  # (instance pointer, {function name: C function}), made on first use
        self.raw_terminate = None  # FMI 3.0: raw_do_step's terminateSimulation output (a ctypes.c_bool)
        if self.fmi_major == 2:
            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                                 modelIdentifier=cs.modelIdentifier, instanceName=instance_name)
            self._callbacks = fmi2_callbacks(self._logger)
            try:
                self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
            except Exception:
                self._cleanup_dir()
                raise FMUCallError(instance_name, "fmi2Instantiate", "failed", None, self.log) from None
        else:
            self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                                 modelIdentifier=cs.modelIdentifier, instanceName=instance_name)
            try:
                self.fmu.instantiate(loggingOn=logging_on, logMessage=self._logger3)
            except Exception:
                self._cleanup_dir()
                raise FMUCallError(instance_name, "fmi3InstantiateCoSimulation", "failed", None, self.log) from None
        self._instantiated = True
        acc = _ACCESSORS[self.fmi_major]
        self._getters = {t: getattr(self.fmu, f"get{a}") for t, a in acc.items()}
        self._setters = {t: getattr(self.fmu, f"set{a}") for t, a in acc.items()}
        if self.fmi_major == 2:
            self.get_real, self.set_real = self.fmu.getReal, self.fmu.setReal
            self.get_integer, self.set_integer = self.fmu.getInteger, self.fmu.setInteger
        else:
            self.get_real, self.set_real = self.fmu.getFloat64, self.fmu.setFloat64
            self.get_integer, self.set_integer = self.fmu.getInt32, self.fmu.setInt32
        self.get_boolean, self.set_boolean = self.fmu.getBoolean, self.fmu.setBoolean

    def _logger(self, env, instance, status, category, message):
        line = (STATUS.get(status, str(status)), category.decode("utf-8", "replace") if category else "",
                message.decode("utf-8", "replace") if message else "")
        self.log.append(line)
        self.call_log.append(line)

    def _logger3(self, env, status, category, message):
        self._logger(env, None, status, category, message)

    # -- version-neutral value access (raw: fmpy's FMICallException on failure, as the master expects) ------

    def accessor(self, typ: str) -> str:
        """The FMI accessor suffix for a model-description type (``"Real"``, ``"Float64"``, ``"Int64"``...)."""
        try:
            return _ACCESSORS[self.fmi_major][typ]
        except KeyError:
            raise TypeError(f"{self.name}: values of type {typ} cannot be exchanged through FMI "
                            f"{self.fmi_major}.0 here (supported: {', '.join(_ACCESSORS[self.fmi_major])})") from None

    def get_values(self, typ: str, vrs) -> list:
        """Values of the variables ``vrs`` (all of model-description type ``typ``); strings as ``str``."""
        if typ not in self._getters:
            self.accessor(typ)  # raises the TypeError naming the type
        vals = self._getters[typ](vrs)
        if typ == "String":
            vals = [v.decode("utf-8") if isinstance(v, bytes) else v for v in vals]
        return vals

    def set_values(self, typ: str, vrs, values):
        """Set the variables ``vrs`` (all of model-description type ``typ``) to ``values``."""
        if typ not in self._setters:
            self.accessor(typ)  # raises the TypeError naming the type
        self._setters[typ](vrs, values)

    def _call_name(self, kind, typ):
        return f"{self.fmi}{kind}{self.accessor(typ)}"

    # -- raw FMI calls for hot loops ------------------------------------------------------------------
    def raw_supported(self, typ=None) -> bool:
        """Whether :meth:`raw_get`/:meth:`raw_set` (for type ``typ``) and :meth:`raw_do_step` apply.

        True for an instantiated FMU whose fmpy binding logs no FMI calls (fmpy's ``fmiCallLogger``
        is not set), and ``typ`` (if given) one of :meth:`raw_ctype`'s types: FMI 2.0 Real, Integer,
        Enumeration or Boolean; FMI 3.0 Float64, Int32 or Boolean.
        """
        return (self._instantiated and getattr(self.fmu, "fmiCallLogger", None) is None
                and (typ is None or typ in self._raw_ctypes()))

    def _raw_ctypes(self) -> dict:
        return RAW_CTYPES if self.fmi_major == 2 else RAW_CTYPES3

    def raw_ctype(self, typ):
        """The ctypes type of this FMU's values of model-description type ``typ`` in raw calls."""
        return self._raw_ctypes()[typ]

    def _raw_function(self, name):
        if self._raw is None:
            if not self.raw_supported():
                raise TypeError(f"{self.name}: raw calls need an instantiated FMU")
            self._raw = (ctypes.c_void_p(self.fmu.component), {})
        c, fns = self._raw
        if name not in fns:
            # a function object of our own (not fmpy's): no argtypes, so ctypes converts nothing; every
            # argument is passed as a ctypes object of the exact C type (c_void_p, arrays, c_size_t, c_double)
            f = self.fmu.dll[name]
            f.restype = ctypes.c_int
            fns[name] = f
        return c, fns[name]

    def raw_buffer(self, typ, n):
        """A zeroed ctypes array of ``n`` values of model-description type ``typ`` (for :meth:`raw_get`)."""
        return (self.raw_ctype(typ) * n)()

    def _raw_values(self, kind, typ, vrs, values):
        if not self.raw_supported(typ):
            raise TypeError(f"{self.name}: no raw {self.fmi}{kind} for type {typ}")
        c, f = self._raw_function(f"{self.fmi}{kind}{self.accessor(typ)}")
        n, ct = len(vrs), self.raw_ctype(typ)
        if len(values) != n or not isinstance(values, ctypes.Array) or values._type_ is not ct:
            raise TypeError(f"{self.name}: raw {kind}: expected a ctypes array of {n} {ct.__name__}")
        if self.fmi_major == 2:
            return functools.partial(f, c, (ctypes.c_uint * n)(*vrs), ctypes.c_size_t(n), values)
        # FMI 3.0: nValues after the values (every variable exchanged here is a scalar: one value each)
        return functools.partial(f, c, (ctypes.c_uint32 * n)(*vrs), ctypes.c_size_t(n), values, ctypes.c_size_t(n))

    def raw_get(self, typ, vrs, values):
        """A callable ``() -> status`` that runs ``fmi2Get<typ>`` of ``vrs`` into the ctypes array ``values``.

        ``values`` (from :meth:`raw_buffer`, or a view into a larger array) must stay alive while the
        callable is used; the callable holds a reference to it. The status is the FMI 2.0 status
        (0 ok, 1 warning, 2 discard, 3 error, 4 fatal); nothing is raised.
        """
        return self._raw_values("Get", typ, vrs, values)

    def raw_set(self, typ, vrs, values):
        """A callable ``() -> status`` that runs ``fmi2Set<typ>`` of ``vrs`` from the ctypes array ``values``."""
        return self._raw_values("Set", typ, vrs, values)

    def raw_do_step(self, time: ctypes.c_double, h: float):
        """A callable ``() -> status`` that runs ``fmi2DoStep(time.value, h, fmi2True)`` (FMI 3.0: ``fmi3DoStep``,
        its ``terminateSimulation`` output in :attr:`raw_terminate`, a ``ctypes.c_bool``, after each call).

        ``time`` is a ``ctypes.c_double`` the caller sets before each call (one
        object for every FMU of a loop). Unlike :meth:`do_step`, it neither
        updates :attr:`time` nor raises: the caller handles the status (see
        :meth:`step_failed`). Lines the FMU logs go to :attr:`log` and to
        :attr:`call_log`, which the caller clears before the call.
        """
        if self.fmi_major == 2:
            c, f = self._raw_function("fmi2DoStep")
            return functools.partial(f, c, time, ctypes.c_double(h), 1)
        # FMI 3.0: its four outputs; terminateSimulation is read by the caller (raw_terminate)
        c, f = self._raw_function("fmi3DoStep")
        self.raw_terminate = ctypes.c_bool(False)
        self._raw_outputs = (ctypes.c_bool(False), ctypes.c_bool(False), ctypes.c_double(0.0))
        event, early, last = self._raw_outputs
        return functools.partial(f, c, time, ctypes.c_double(h), ctypes.c_bool(True), ctypes.byref(event),
                                 ctypes.byref(self.raw_terminate), ctypes.byref(early), ctypes.byref(last))

    def step_failed(self, status, t):
        """The :class:`FMUCallError` for a raw ``fmi2DoStep`` from ``t`` that returned ``status`` (> 1).

        Made as :meth:`do_step` makes it: the worst status is kept, the time is
        ``t``, and the log lines are those of the failing call (:attr:`call_log`,
        cleared before the call), else the last five.
        """
        st = STATUS.get(status, str(status))
        if st in ("error", "fatal") and self.worst != "fatal":
            self.worst = st
        self.time = t
        lines = self.call_log
        return FMUCallError(self.name, f"{self.fmi}DoStep", st, t, list(lines) or self.log[-5:])

    # -- calls -----------------------------------------------------------------
    def call(self, fn, *args, name=None):
        """Call an fmpy method; raise :class:`FMUCallError` (with the log so far) on failure."""
        n0 = len(self.log)
        self.call_log.clear()
        try:
            return fn(*args)
        except FMICallException as exc:
            st = STATUS.get(exc.status, str(exc.status))
            if st in ("error", "fatal") and self.worst != "fatal":
                self.worst = st
            raise FMUCallError(self.name, name or fn.__name__, st, self.time, self.log[n0:] or self.log[-5:]) \
                from None

    def vr(self, names):
        """Value references of the named variables."""
        try:
            return [self.variables[n].valueReference for n in names]
        except KeyError as exc:
            raise KeyError(f"{self.name}: no variable {exc.args[0]!r}") from None

    def set(self, values: dict):
        """Set variables by name (type from the model description)."""
        groups = {}
        for n, v in values.items():
            var = self.variables.get(n)
            if var is None:
                raise KeyError(f"{self.name}: no variable {n!r}")
            groups.setdefault(var.type, ([], []))
            groups[var.type][0].append(var.valueReference)
            groups[var.type][1].append(v)
        for typ, (vrs, vals) in groups.items():
            conv = _PYTHON.get(base_type(typ))
            if conv is None:
                raise TypeError(f"{self.name}: cannot set variables of type {typ}")
            self.call(self.set_values, typ, vrs, [conv(x) for x in vals], name=self._call_name("Set", typ))

    def get(self, names) -> dict:
        """Get variables by name."""
        out = {}
        by_type = {}
        for n in names:
            var = self.variables.get(n)
            if var is None:
                raise KeyError(f"{self.name}: no variable {n!r}")
            by_type.setdefault(var.type, []).append(n)
        for typ, ns in by_type.items():
            vrs = [self.variables[n].valueReference for n in ns]
            vals = self.call(self.get_values, typ, vrs, name=self._call_name("Get", typ))
            out.update(zip(ns, vals))
        return out

    # -- version-neutral lifecycle (FMUCallError on failure) ---------------------------------------------
    def setup_experiment(self, start_time=0.0, stop_time=None, tolerance=None):
        """fmi2SetupExperiment; FMI 3.0: kept for :meth:`enter_initialization_mode` (there is no such call)."""
        self.time = start_time
        if self.fmi_major == 2:
            self.call(self.fmu.setupExperiment, tolerance, start_time, stop_time, name="fmi2SetupExperiment")
        else:
            self._experiment = (tolerance, start_time, stop_time)

    def enter_initialization_mode(self):
        """fmi2EnterInitializationMode; fmi3EnterInitializationMode with the experiment of :meth:`setup_experiment`."""
        if self.fmi_major == 2:
            self.call(self.fmu.enterInitializationMode, name="fmi2EnterInitializationMode")
        else:
            tol, start, stop = self._experiment
            self.call(self.fmu.enterInitializationMode, tol, start, stop, name="fmi3EnterInitializationMode")

    def exit_initialization_mode(self):
        """fmi2ExitInitializationMode / fmi3ExitInitializationMode."""
        self.call(self.fmu.exitInitializationMode, name=f"{self.fmi}ExitInitializationMode")
        self._initialized = True

    def initialize(self, start_time=0.0, stop_time=None, parameters=None):
        """Set up the experiment, set the parameters, enter and exit initialisation mode."""
        self.setup_experiment(start_time, stop_time)
        if parameters:
            self.set(parameters)
        self.enter_initialization_mode()
        self.exit_initialization_mode()

    def do_step(self, t, h) -> bool:
        """fmi2DoStep / fmi3DoStep from ``t`` over ``h``.

        Returns
        -------
        bool
            True when the FMU asks to end the simulation (FMI 3.0 ``terminateSimulation``); FMI 2.0: False.
        """
        self.time = t
        res = self.call(self.fmu.doStep, t, h, name=f"{self.fmi}DoStep")
        self.time = t + h
        return bool(res[1]) if self.fmi_major == 3 else False

    def outputs(self) -> list[str]:
        return [v.name for v in self.md.modelVariables if v.causality == "output"]

    def free(self):
        """Terminate and free the instance as FMI 2.0 and 3.0 allow, and remove the extracted files.

        Terminate only after initialisation, and not after a call returned an error (then only freeInstance
        is allowed); after a fatal error, no further call is: the instance is then abandoned, not freed.
        """
        if self._instantiated:
            if self.worst == "ok" and self._initialized:
                try:
                    self.fmu.terminate()
                except Exception:
                    pass
            if self.worst != "fatal":
                try:
                    self.fmu.freeInstance()
                except Exception:
                    pass
            self._instantiated = False
        if self.worst != "fatal":  # a fatal FMU's library stays loaded: keep its files too
            self._cleanup_dir()

    def _cleanup_dir(self):
        if self._own_dir and self.unzipdir:
            shutil.rmtree(self.unzipdir, ignore_errors=True)
            self.unzipdir = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.free()
