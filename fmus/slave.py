"""The one shared pythonfmu base class: registers a component's declared ports as FMI variables.

An FMU's script is then a few lines, generated from the declaration (``fmus.build.fmu_script``)::

    class RelativeMotionPlant(ComponentSlave):
        component = PlantComponent

Everything else (the variables, their units and start values, the model
description, the FMU state) comes from the component's declaration in
:mod:`models.components`. This module imports only pythonfmu and numpy, so
that it can be bundled into each FMU next to a copy of ``models``.

It holds three classes: :class:`ComponentMixin`, everything that does not
depend on pythonfmu (port registration from the declaration, the accessors
and the lazy output refresh, parameter validation and its log line, the
checks and the rollback of ``doStep``, the FMU state); :class:`ComponentSlave`,
the slave over pythonfmu's ``Fmi2Slave`` (its enumerations, the fast
``fmi2GetReal``/``fmi2SetReal`` paths, ``fmi2Reset`` and the bridge to this
project's FMU binary); and :class:`ComponentSlave3`, the FMI 3.0 slave: the
same, with the independent variable ``time``.

FMI 3.0
-------
Both standards run on this project's one FMU binary (``fmus/native/``:
``fmi2_python.c`` exports the FMI 2.0 functions; ``fmi3_python.c``, in the
same binary, the FMI 3.0 ones). The binary holds everything that differs
between them: the signatures, the state machine's FMI 3.0 form,
``fmi3EnterInitializationMode``'s experiment (passed on as
``setup_experiment`` then ``enter_initialization_mode``), the
``instantiationToken`` check, the ``fmi3DoStep`` outputs. It calls the same
slave methods for both, so an FMI 3.0 FMU behaves as its FMI 2.0 twin, bit for
bit, by construction: a failed step is ``fmi3Error`` with the model's message,
an invalid parameter too. :class:`ComponentSlave3` adds what FMI 3.0 requires,
the independent variable ``time`` (Float64, s), with the value reference after
every declared variable: every declared variable keeps its FMI 2.0 value
reference, name, unit and start value. The FMI 3.0 slave lives in this module,
not one of its own, because every FMU of a build shares one copy of the bundle
in a process: what the first FMU's script imported is what later ones find,
even after a host has deleted the first one's folder.

Behaviour, as FMI 2.0 co-simulation asks
----------------------------------------
* Outputs are computed at communication points from the state and the
  current inputs (sample-and-hold), lazily: setting an input marks them
  stale, getting an output recomputes them once. Outputs that depend on
  inputs declare it in the model description; plant outputs depend on the
  state only.
* A parameter value outside its declared ``min``/``max`` (or not one of a
  choice's values) is refused when it is set: the setter logs the parameter,
  the value and the valid range, and fails (``fmi2Error``); the value is not
  kept. The parameters are validated together (their relations, a strict
  ``> 0``) when the component is built (on leaving initialisation mode, or on
  the first output read in initialisation mode); an invalid value is logged
  with its name and the FMU call fails.
* ``doStep`` checks the communication point and the step, rejects NaN or
  infinite inputs, and on any model error logs the message and returns
  ``fmi2Discard`` (pythonfmu's status for a failed step); the instance keeps
  its state from before the step.
* The FMU state holds the values of every variable, the component's
  internal state (integrator state, step size, held outputs, gains) and
  the time: ``fmi2GetFMUstate``/``fmi2SetFMUstate`` and their serialised
  forms restore a run exactly.
"""

from __future__ import annotations

import json
import math
import traceback

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status


def fmi_attributes(var):
    """(causality, variability, initial) of a declared variable, as FMI 2.0 wants them."""
    if var.causality == "parameter":
        return "parameter", "fixed", "exact"
    discrete = var.type != "Real"
    if var.causality == "input":
        return "input", "discrete" if discrete else "continuous", None
    return "output", "discrete" if discrete else "continuous", "calculated"


class ComponentMixin:
    """What a slave over a :class:`models.components.Component` subclass does in any FMI version.

    Mixed in before the version's base class (pythonfmu's ``Fmi2Slave``,
    pythonfmu3's ``Fmi3Slave``: ``register_variable``, ``log``), whose
    variable classes and enumerations the version's class names in the class
    attributes below. It calls no FMI type of its own.
    """

    component = None  # the Component class, set by each FMU's script
    #: declared type -> the version's variable class
    _TYPES: dict = {}
    #: the version's causality, variability and initial enumerations (looked up by FMI name) and error status
    _CAUSALITY = _VARIABILITY = _INITIAL = _ERROR = None
    #: whether the variables carry their unit (pythonfmu3 writes the description from them; the FMI 2.0
    #: description is generated from the declaration, :mod:`fmus.modeldescription`)
    _VARIABLE_UNITS = False

    def _init_component(self):
        """The instance's own state: a new component, time 0, nothing built (after the base class's __init__)."""
        comp = self.component
        if comp is None:
            raise TypeError(f"{type(self).__name__}: set the class attribute 'component' to a Component class")
        self.modelName = comp.NAME
        self.description = comp.DESCRIPTION
        self.c = comp()
        self._t0 = 0.0
        self._time = 0.0
        self._stale = True
        self._built = False
        self._failed = None
        # inputs that some output depends on directly: only setting one of them makes the outputs stale
        self._feedthrough = {d for v in comp.VARIABLES if v.causality == "output" for d in v.depends}
        # whether doStep must check the inputs for NaN and infinity: a fast setter (fmi2SetReal's) checks every
        # value it writes and clears nothing; any other way of changing an input (the base class's setters, a
        # restored FMU state, reset) sets it
        self._check_inputs = True
        # whether a step can change the component's state (a component whose step is the base class's no-op
        # has nothing to roll back when it fails: no snapshot before each step)
        self._step_changes_state = bool(getattr(comp, "step_changes_state", lambda: True)())

    # -- registration ------------------------------------------------------------
    def _register_ports(self, var):
        """Register each scalar element of the declared ``var`` as an FMI variable; return ``[(index, variable)]``.

        In declaration order, so every FMI version gives a variable the same value reference.
        """
        caus, variab, initial = fmi_attributes(var)
        ports = []
        for i, (name, start) in enumerate(zip(var.element_names(), var.start_values())):
            getter, setter = self._accessors(var, i)
            kw = dict(causality=self._CAUSALITY[caus], variability=self._VARIABILITY[variab],
                      description=var.description, getter=getter, setter=setter)
            if initial is not None:
                kw["initial"] = self._INITIAL[initial]
            if start is not None and var.causality != "output":
                kw["start"] = start
            if self._VARIABLE_UNITS and var.type == "Real" and var.unit:
                kw["unit"] = var.unit
            v = self._TYPES[var.type](name, **kw)
            self.register_variable(v, nested=False)
            if setter is None:
                v.setter = None  # outputs are never set (the base class may attach a setter by name)
            ports.append((i, v))
        return ports

    def _accessors(self, var, i):
        get, set_ = self._plain_accessors(var, i)
        if set_ is None or (var.min is None and var.max is None and not var.items):
            return get, set_
        element, check, plain_set = var.element_names()[i], var.check, set_

        def set_checked(x):  # the model description's min/max (or items): a value outside is refused, not kept
            check(element, x)
            plain_set(x)
        return get, set_checked

    def _plain_accessors(self, var, i):
        c = self.c
        name = var.name
        out = var.causality == "output"
        scalar = not var.shape
        if var.type == "Real":
            if scalar:
                def get():
                    if out:
                        self._refresh()
                    return float(c.values[name])

                def set_(x):
                    c.values[name] = np.array(float(x))
                    self._touched(var)
            else:
                def get():
                    if out:
                        self._refresh()
                    return float(c.values[name].flat[i])

                def set_(x):
                    c.values[name].flat[i] = float(x)
                    self._touched(var)
        else:
            conv = {"Integer": int, "Boolean": bool, "String": str}[var.type]

            def get():
                if out:
                    self._refresh()
                return conv(c.values[name])

            def set_(x):
                c.values[name] = conv(x)
                self._touched(var)
        return get, (None if out else set_)

    def _touched(self, var):
        self._check_inputs = True
        if var.causality == "parameter":
            self._built = False
            self._stale = True
        elif var.causality != "input" or var.name in self._feedthrough:
            self._stale = True

    # -- lifecycle -------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._t0 = float(start_time)
        self._time = self._t0

    def _build(self):
        if not self._built:
            try:
                self.c.initialize(self._t0)
            except Exception as exc:  # report it through the FMI logger, then fail the call
                self._fail(f"invalid parameter: {exc}", "initialisation")
                raise
            self._built = True
            self._stale = True
            self._check_inputs = True

    def _refresh(self):
        self._build()
        if self._stale:
            self.c.compute_outputs(self._time)
            self._stale = False

    def exit_initialization_mode(self):
        self._build()

    def _fail(self, msg, where):
        self._failed = msg
        self.log(f"{self.instance_name} ({self.modelName}), {where}: {msg}", self._ERROR)


    def do_step(self, current_time, step_size):
        if not (math.isfinite(step_size) and step_size > 0):
            self._fail(f"communication step {step_size!r} must be > 0", f"doStep at t = {current_time!r}")
            return False
        if abs(current_time - self._time) > 1e-9 * max(1.0, abs(self._time)):
            self._fail(f"communication point {current_time!r} is not the FMU's time {self._time!r}",
                       "doStep")
            return False
        try:
            self._build()
            if self._check_inputs:
                self.c.check_inputs(current_time)  # raises NonFiniteError naming the input
                self._check_inputs = False
            c = self.c
            if self._step_changes_state:
                saved = c.snapshot()
                try:
                    c.step(current_time, step_size)
                except Exception:
                    c.restore(saved)
                    raise
            else:
                c.step(current_time, step_size)
        except Exception as exc:
            self._fail(f"{type(exc).__name__}: {exc}", f"doStep at t = {current_time!r}")
            return False
        self._time = current_time + step_size
        if not self.c.OUTPUTS_KEPT_OVER_STEP:
            self._stale = True
        return True


    # -- FMU state -------------------------------------------------------------
    def _get_fmu_state(self):
        self._build()
        vals = {}
        for k, v in self.c.values.items():
            vals[k] = v.tolist() if isinstance(v, np.ndarray) else v
        return {"model": self.component.NAME, "values": vals, "component": self.c.get_state(), "time": self._time,
                "t0": self._t0, "stale": self._stale}

    def _set_fmu_state(self, state):
        model = state.get("model") if isinstance(state, dict) else None
        if model != self.component.NAME:  # another model's state (any FMI version of the same model is fine)
            raise ValueError(f"the FMU state was taken from {model}, not {self.component.NAME}: it cannot be "
                             "restored here" if model else "not an FMU state of this FMU (it names no model)")
        self._check_inputs = True
        self._build()
        for k, v in state["values"].items():
            cur = self.c.values[k]
            self.c.values[k] = np.array(v, dtype=float).reshape(cur.shape) if isinstance(cur, np.ndarray) else v
        self.c.set_state(state["component"])
        self._time = state["time"]
        self._t0 = state["t0"]
        self._stale = state["stale"]

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return json.dumps(state, allow_nan=True).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        return json.loads(data.decode("utf-8"))


class ComponentSlave(ComponentMixin, Fmi2Slave):
    """pythonfmu slave over a :class:`models.components.Component` subclass (set ``component``)."""

    _TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
    _CAUSALITY, _VARIABILITY, _INITIAL, _ERROR = Fmi2Causality, Fmi2Variability, Fmi2Initial, Fmi2Status.error

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._init_component()
        self._real_where = {}  # Real variable's value reference -> (name, flat index or None): get_real's fast path
        self._get_plans = {}  # tuple of value references -> get_real's plan (_get_plan)
        self._set_plans = {}  # tuple of value references -> set_real's plan (_set_plan)
        self._bool_where = {}  # Boolean variable's value reference -> name: get_boolean's fast path
        self._real_set = {}  # Real input's value reference -> (name, flat index or None, feedthrough): set_real's
        self._output_vrs = set()
        for var in self.component.VARIABLES:
            self._register(var)
        self._initial_values = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in self.c.values.items()}

    def _register(self, var):
        for i, v in self._register_ports(var):
            vr = v.value_reference
            if var.causality == "output":
                self._output_vrs.add(vr)
            if var.type == "Boolean" and not var.shape:
                self._bool_where[vr] = var.name
            if var.type == "Real":
                self._real_where[vr] = (var.name, i if var.shape else None)
                if var.causality == "input":
                    self._real_set[vr] = (var.name, i if var.shape else None, var.name in self._feedthrough)


    def _get_plan(self, vrs):
        """``(reads an output, [(variable, start, stop)])`` for reading ``vrs``: runs of consecutive elements
        of one variable (``start`` None: a scalar), made once per tuple of value references."""
        key = tuple(vrs)
        plan = self._get_plans.get(key)
        if plan is None:
            runs = []
            for vr in key:
                name, i = self._real_where[vr]  # KeyError: not a Real variable
                if i is not None and runs and runs[-1][0] == name and runs[-1][2] == i:
                    runs[-1][2] = i + 1
                else:
                    runs.append([name, i, None if i is None else i + 1])
            # a run of every element of a 1-D variable is read with one tolist, without a slice
            full = {v.name: len(v.element_names()) for v in self.component.VARIABLES if len(v.shape) == 1}
            plan = (not self._output_vrs.isdisjoint(key),
                    [(n, a, b, a == 0 and b == full.get(n)) for n, a, b in runs])
            if len(self._get_plans) < 1024:
                self._get_plans[key] = plan
        return plan

    def get_real(self, vrs):
        """fmi2GetReal: outputs brought up to date once for the whole call, then read directly, a run of
        consecutive elements of one variable at a time."""
        try:
            outputs, runs = self._get_plan(vrs)
        except (KeyError, TypeError):
            return super().get_real(vrs)  # not Real, or no such variable: pythonfmu's own error
        if outputs:
            self._refresh()
        values = self.c.values
        out = []
        for name, a, b, whole in runs:
            v = values[name]
            if a is None:
                out.append(float(v))
            elif whole:
                out += v.tolist()
            else:
                out += v.ravel().tolist()[a:b]
        return out

    def _set_plan(self, vrs):
        """``(sets a feedthrough input, [(variable, start, stop, 1-D)])`` for setting the Real inputs ``vrs``
        (``start`` None: a scalar), made once per tuple of value references."""
        key = tuple(vrs)
        plan = self._set_plans.get(key)
        if plan is None:
            runs, feed = [], False
            for vr in key:
                name, i, ft = self._real_set[vr]  # KeyError: not a Real input
                feed = feed or ft
                if i is not None and runs and runs[-1][0] == name and runs[-1][2] == i:
                    runs[-1][2] = i + 1
                else:
                    runs.append([name, i, None if i is None else i + 1])
            sizes = {v.name: v.size for v in self.component.VARIABLES}
            one_d = {v.name for v in self.component.VARIABLES if len(v.shape) == 1}
            # (name, start, stop, how): 0 a scalar, 1 every element of a 1-D variable, 2 a slice, 3 through .flat
            plan = (feed, [(n, a, b, 0 if a is None else 1 if (n in one_d and a == 0 and b == sizes[n])
                            else 2 if n in one_d else 3) for n, a, b in runs])
            if len(self._set_plans) < 1024:
                self._set_plans[key] = plan
        return plan

    def set_real(self, vrs, values):
        """fmi2SetReal: inputs written straight into the component's arrays, a run of consecutive elements of
        one variable at a time (pythonfmu's loop for anything else)."""
        try:
            feedthrough, runs = self._set_plan(vrs)
        except (KeyError, TypeError):
            return super().set_real(vrs, values)  # parameters, outputs, unknown references: pythonfmu's path
        if len(values) != len(vrs):
            raise ValueError(f"set_real: {len(vrs)} value references and {len(values)} values")
        if not math.isfinite(sum(values)):
            self._check_inputs = True  # doStep names it (Component.check_inputs)
        store = self.c.values
        j = 0
        for name, a, b, how in runs:
            if how == 0:
                store[name] = np.array(float(values[j]))
                j += 1
                continue
            k = j + b - a
            if how == 1:
                store[name][...] = values[j:k]
            elif how == 2:
                store[name][a:b] = values[j:k]
            else:
                store[name].flat[a:b] = values[j:k]
            j = k
        if feedthrough:
            self._stale = True

    def get_boolean(self, vrs):
        """fmi2GetBoolean: outputs brought up to date once for the whole call (pythonfmu's loop for anything else)."""
        where = self._bool_where
        try:
            names = [where[vr] for vr in vrs]
        except (KeyError, TypeError):
            return super().get_boolean(vrs)
        if not self._output_vrs.isdisjoint(vrs):
            self._refresh()
        values = self.c.values
        return [bool(values[n]) for n in names]


    def reset(self):
        """fmi2Reset: back to the state after instantiation (start values, time 0)."""
        self._check_inputs = True
        for k, v in self._initial_values.items():
            self.c.values[k] = v.copy() if isinstance(v, np.ndarray) else v
        self.c.initialized = False
        self._built = False
        self._stale = True
        self._failed = None
        self._t0 = self._time = 0.0


    # -- the bridge to this project's FMU binary (fmus/native/fmi2_python.c) -----
    def _fmi(self, name, args):
        """Run FMI call ``name``; return ``(status, value)``, never raise (errors are logged)."""
        try:
            if name == "get_real":  # the calls of every step first
                return 0, self.get_real(*args)
            if name == "set_real":
                return 0, self.set_real(*args)
            if name == "get_boolean":
                return 0, self.get_boolean(*args)
            if name == "setup_experiment":
                tol_def, tol, start, stop_def, stop = args
                self.setup_experiment(start, stop if stop_def else None, tol if tol_def else None)
                return 0, None
            if name == "do_step":
                return (0 if self.do_step(*args) else 3), None
            if name == "get_state":
                return 0, self._fmu_state_to_bytes(self._get_fmu_state())
            if name == "set_state":
                self._set_fmu_state(self._fmu_state_from_bytes(args[0]))
                return 0, None
            if name == "free":
                return 0, None
            if name in ("enter_initialization_mode", "exit_initialization_mode", "terminate", "reset"):
                getattr(self, name)()
                return 0, None
            if name.startswith(("get_", "set_")):
                return 0, getattr(self, name)(*args)
            raise NotImplementedError(f"FMI call {name!r}")
        except (KeyboardInterrupt, Exception) as exc:
            return self._fmi_failed(name, exc)

    def _fmi_failed(self, name, exc):
        """``(fmi2Error, None)`` for FMI call ``name`` that raised ``exc``, which is logged."""
        if isinstance(exc, KeyboardInterrupt):  # the host's user interrupted this call: fail it quietly
            self.log(f"{self.instance_name} ({self.modelName}), {name}: interrupted", Fmi2Status.error)
            return 3, None
        # the FMU's error handling: log it, return fmi2Error
        if self._failed is None or name != "exit_initialization_mode":
            self.log(f"{self.instance_name} ({self.modelName}), {name}: {type(exc).__name__}: {exc}",
                     Fmi2Status.error)
        self.log("".join(traceback.format_exception(exc)), Fmi2Status.ok, "logAll")  # debug logging only
        return 3, None

    # the calls of every step, each reached by the binary directly (the same as _fmi(name, args))
    def _fmi_get_real(self, vrs):
        try:
            return 0, self.get_real(vrs)
        except (KeyboardInterrupt, Exception) as exc:
            return self._fmi_failed("get_real", exc)

    def _fmi_set_real(self, vrs, values):
        try:
            return 0, self.set_real(vrs, values)
        except (KeyboardInterrupt, Exception) as exc:
            return self._fmi_failed("set_real", exc)

    def _fmi_get_boolean(self, vrs):
        try:
            return 0, self.get_boolean(vrs)
        except (KeyboardInterrupt, Exception) as exc:
            return self._fmi_failed("get_boolean", exc)

    def _fmi_do_step(self, current_time, step_size):
        try:
            return (0 if self.do_step(current_time, step_size) else 3), None
        except (KeyboardInterrupt, Exception) as exc:
            return self._fmi_failed("do_step", exc)

    def _fmi_variables(self):
        """``[(value reference, type letter, causality, variability, name)]``: what the binary checks every
        fmi2GetXXX/fmi2SetXXX against before it calls the slave (the state machine's set rules)."""
        letter = {Real: "R", Integer: "I", Boolean: "B", String: "S"}
        return [(vr, letter.get(type(v), "?"), v.causality.name, v.variability.name, v.name)
                for vr, v in self.vars.items()]

    def _fmi_log(self, logging_on):
        """Take the queued log lines as ``(status, category, message)``; debug lines only when logging is on."""
        out = [(int(m.status), m.category, m.msg) for m in self.log_queue
               if logging_on or int(m.status) >= int(Fmi2Status.warning)]
        self.log_queue.clear()
        return out


class ComponentSlave3(ComponentSlave):
    """FMI 3.0 co-simulation slave over a :class:`models.components.Component` subclass (set ``component``)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        #: the value reference of the independent variable ``time``: after every declared variable
        self.time_vr = len(self.vars)

    def get_real(self, vrs):
        """fmi3GetFloat64: the FMI 2.0 slave's ``get_real``, and ``time`` (the FMU's current time, in s)."""
        t = self.time_vr
        if t not in vrs:
            return super().get_real(vrs)
        rest = iter(super().get_real([vr for vr in vrs if vr != t]))
        return [self._time if vr == t else next(rest) for vr in vrs]

    def _fmi_variables(self):
        """The FMI 2.0 slave's table and ``time``, the independent variable (read only)."""
        return super()._fmi_variables() + [(self.time_vr, "R", "independent", "continuous", "time")]
