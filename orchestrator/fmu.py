"""One FMU instance on fmpy's FMI 2.0 binding, with its log captured and values addressed by name.

Used by the master and by the tests. Value references are resolved once;
``get``/``set`` take variable names (``"r[1]"``) or precomputed reference
lists for hot loops.
"""

from __future__ import annotations

import shutil
from ctypes import byref

from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi1 import FMICallException

STATUS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}


class FMUCallError(RuntimeError):
    """An FMI call failed: names the instance, the call, the simulation time and the FMU's log."""

    def __init__(self, instance, call, status, time=None, log=()):
        self.instance, self.call, self.status, self.time, self.log = instance, call, status, time, list(log)
        where = f" at t = {time!r}" if time is not None else ""
        lines = "".join(f"\n  [{s}] {m}" for s, _, m in self.log)
        super().__init__(f"{instance}: {call} returned {status}{where}{lines}")


class FMUInstance:
    """An instantiated co-simulation FMU.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file (or an already extracted folder with ``unzipdir``).
    instance_name : str
    logging_on : bool
        Ask the FMU for debug logging (its log lines are kept in :attr:`log`).
    """

    def __init__(self, path, instance_name="instance", logging_on=True, unzipdir=None):
        self.path = str(path)
        self.name = instance_name
        self.md = read_model_description(self.path, validate=False)
        self._own_dir = unzipdir is None
        self.unzipdir = extract(self.path) if unzipdir is None else unzipdir
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.log: list[tuple[str, str, str]] = []
        self.time = None
        self.worst = "ok"  # worst status an FMI call returned: after error/fatal, FMI 2.0 limits what may follow
        cs = self.md.coSimulation
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=cs.modelIdentifier, instanceName=instance_name)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._logger)
        from fmpy.fmi2 import calloc, free

        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._instantiated = False
        try:
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except Exception:
            self._cleanup_dir()
            raise FMUCallError(instance_name, "fmi2Instantiate", "failed", None, self.log) from None
        self._instantiated = True

    def _logger(self, env, instance, status, category, message):
        self.log.append((STATUS.get(status, str(status)),
                         category.decode("utf-8", "replace") if category else "",
                         message.decode("utf-8", "replace") if message else ""))

    # -- calls -----------------------------------------------------------------
    def call(self, fn, *args, name=None):
        """Call an fmpy method; raise :class:`FMUCallError` (with the log so far) on failure."""
        n0 = len(self.log)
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
            if typ == "Real":
                self.call(self.fmu.setReal, vrs, [float(x) for x in vals], name="fmi2SetReal")
            elif typ in ("Integer", "Enumeration"):
                self.call(self.fmu.setInteger, vrs, [int(x) for x in vals], name="fmi2SetInteger")
            elif typ == "Boolean":
                self.call(self.fmu.setBoolean, vrs, [bool(x) for x in vals], name="fmi2SetBoolean")
            else:
                self.call(self.fmu.setString, vrs, [str(x) for x in vals], name="fmi2SetString")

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
            if typ == "Real":
                vals = self.call(self.fmu.getReal, vrs, name="fmi2GetReal")
            elif typ in ("Integer", "Enumeration"):
                vals = self.call(self.fmu.getInteger, vrs, name="fmi2GetInteger")
            elif typ == "Boolean":
                vals = self.call(self.fmu.getBoolean, vrs, name="fmi2GetBoolean")
            else:
                vals = [s.decode() if isinstance(s, bytes) else s
                        for s in self.call(self.fmu.getString, vrs, name="fmi2GetString")]
            out.update(zip(ns, vals))
        return out

    def initialize(self, start_time=0.0, stop_time=None, parameters=None):
        """setupExperiment, parameters, enter and exit initialisation mode."""
        self.time = start_time
        self.call(self.fmu.setupExperiment, None, start_time, stop_time, name="fmi2SetupExperiment")
        if parameters:
            self.set(parameters)
        self.call(self.fmu.enterInitializationMode, name="fmi2EnterInitializationMode")
        self.call(self.fmu.exitInitializationMode, name="fmi2ExitInitializationMode")

    def do_step(self, t, h):
        """fmi2DoStep from ``t`` over ``h``."""
        self.time = t
        self.call(self.fmu.doStep, t, h, name="fmi2DoStep")
        self.time = t + h

    def outputs(self) -> list[str]:
        return [v.name for v in self.md.modelVariables if v.causality == "output"]

    def free(self):
        """Terminate and free the instance as FMI 2.0 allows, and remove the extracted files.

        After a call returned fmi2Error, fmi2Terminate is not allowed (only fmi2FreeInstance);
        after fmi2Fatal, no further call is: the instance is then abandoned, not freed.
        """
        if self._instantiated:
            if self.worst == "ok":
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
