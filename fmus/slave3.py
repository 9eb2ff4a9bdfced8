"""The one shared pythonfmu3 base class: a component's declared ports as FMI 3.0 co-simulation variables.

The FMI 3.0 twin of :mod:`fmus.slave`. An FMU file (``fmus/fmi3/<Name>.py``)
is a few lines::

    class RelativeMotionPlantFmi3(ComponentSlave3, Fmi3Slave):
        component = PlantComponent

(``Fmi3Slave`` is named among the bases because pythonfmu3's runtime finds
the FMU's class by searching the script's text for it.)

Everything comes from the component's declaration in
:mod:`models.components`, exactly as for FMI 2.0: the same variables in the
same order, so the same value references and names (vector elements
``r[1]``..., matrix elements ``I_C[1,2]``..., as scalars), with FMI 3.0
types (Real -> Float64, Integer -> Int32, Boolean, String) and the same
units. The behaviour is the FMI 2.0 slave's: the registration, the accessors,
the lazy output evaluation, parameter validation, the checks of ``doStep``
and the FMU state are :class:`fmus.slave.ComponentMixin`'s, shared with
:class:`fmus.slave.ComponentSlave`, not copies; only what differs between
pythonfmu and pythonfmu3 (variable classes, enumerations, the independent
variable, the step result, the model description) is written here.

What differs with pythonfmu3's runtime (0.3.4)
----------------------------------------------
* Its ``fmi3EnterInitializationMode`` does not pass ``startTime`` on to
  Python. FMI 3.0 requires the first communication point to be the start
  time, so the first ``doStep`` defines it: if it differs from the time the
  instance assumed (0), the component is rebuilt at that start time (no step
  has been taken, so nothing is lost).
* A failed step returns ``fmi3Error`` (as the FMI 2.0 FMUs return
  ``fmi2Error``), with the message logged and the state left as before the
  step. Any Python exception escaping another FMI call (an invalid
  parameter at ``fmi3ExitInitializationMode``, a failing output evaluation
  in a getter) is turned into ``fmi3Fatal`` by pythonfmu3's runtime, after
  the log line naming the variable has been passed to the host.
* The FMU state is the Python object itself (pythonfmu3 keeps a reference);
  it is made an independent copy, in the same JSON form as the serialised
  state, so a restore is exact and never aliases the running instance.
"""

from __future__ import annotations

import json
import math

from pythonfmu3 import (Boolean, DefaultExperiment, Float64, Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Status,
                        Fmi3StepResult, Fmi3Variability, Int32, String, Unit)

from .modeldescription import UNITS, scalar_variables
from .slave import ComponentMixin

__all__ = ["ComponentSlave3", "Fmi3Slave"]


class ComponentSlave3(ComponentMixin, Fmi3Slave):
    """pythonfmu3 co-simulation slave over a :class:`models.components.Component` subclass (set ``component``)."""

    _TYPES = {"Real": Float64, "Integer": Int32, "Boolean": Boolean, "String": String}
    _CAUSALITY, _VARIABILITY, _INITIAL, _ERROR = Fmi3Causality, Fmi3Variability, Fmi3Initial, Fmi3Status.error
    _VARIABLE_UNITS = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._init_component()
        self.default_experiment = DefaultExperiment(*map(float, self.component.DEFAULT_EXPERIMENT))
        self._stepped = False  # no step taken and no state restored yet: the start time may still be set
        for var in self.component.VARIABLES:
            self._register_ports(var)
        # FMI 3.0 requires the independent variable; registered last, so that every declared variable has
        # the value reference it has in the FMI 2.0 FMU
        t = Float64("time", causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous, unit="s",
                    description="simulation time", getter=lambda: self._time)
        self.register_variable(t, nested=False)
        t.setter = None

    # -- lifecycle -------------------------------------------------------------
    def do_step(self, current_time, step_size):
        """fmi3DoStep: the FMI 2.0 slave's step; ``fmi3Error`` (message logged, state kept) when it fails."""
        if not self._stepped and math.isfinite(current_time) and current_time != self._time:
            # the runtime does not pass fmi3EnterInitializationMode's startTime on: FMI 3.0 requires the
            # first communication point to be the start time
            self._t0 = self._time = float(current_time)
            self._built = False
            self._stale = True
        if super().do_step(current_time, step_size):
            self._stepped = True
            return Fmi3StepResult(status=Fmi3Status.ok)
        return Fmi3StepResult(status=Fmi3Status.error)

    # -- FMU state -------------------------------------------------------------
    def _get_fmu_state(self):
        # an independent copy, in the serialised form (what an FMI 2.0 restore receives)
        return json.loads(json.dumps(super()._get_fmu_state(), allow_nan=True))

    def _set_fmu_state(self, state):
        super()._set_fmu_state(json.loads(json.dumps(state, allow_nan=True)))
        self._stepped = True

    # -- model description -----------------------------------------------------
    def to_xml(self, model_options=None):
        """pythonfmu3's model description, completed from the declaration.

        pythonfmu3 writes no output dependencies (read as "depends on every
        input": false algebraic loops for a master), declares units only when
        registered, and writes Float64 start values with 16 digits. Here every
        unit used is declared with its SI base-unit exponents, every
        ``ModelStructure/Output`` carries its direct dependencies (value
        references of inputs; empty when it depends on the state only), and
        Float64 start values are written exactly (shortest round-trip form).
        """
        comp = self.component
        used = sorted({v.unit for v in comp.VARIABLES if v.type == "Real" and v.unit} | {"s"})
        unknown = [u for u in used if u not in UNITS]
        if unknown:
            raise ValueError(f"{comp.NAME}: no unit definition for {unknown}")
        self.units = {}
        self.register_units([Unit(u, **UNITS[u]) for u in used])
        root = super().to_xml(model_options or {})

        rows = scalar_variables(comp)  # the FMI 2.0 description's variables: value reference = index - 1
        vrs = {}  # declared name -> value references of its elements
        for idx, _, var, _ in rows:
            vrs.setdefault(var.name, []).append(idx - 1)
        for el in root.find("ModelVariables"):
            if el.tag == "Float64" and el.get("start") is not None:
                el.set("start", repr(float(self.get_float64([int(el.get("valueReference"))])[0])))
        for el in root.find("ModelStructure"):
            if el.tag == "Output":
                var = rows[int(el.get("valueReference"))][2]
                deps = sorted(j for d in var.depends for j in vrs[d])
                el.set("dependencies", " ".join(map(str, deps)))
        return root
