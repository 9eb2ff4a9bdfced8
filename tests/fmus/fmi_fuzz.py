"""Random sequences of FMI 2.0 calls, with random arguments, on the FMU binary through ctypes: every returned
status is checked against a model of the binary's state machine (``fmus/native/fmi2_python.c``: the FMI
2.0.4 co-simulation states, the argument checks, the set rules by causality and variability, the FMU
states it handed out). Run by ``tests/fmus/test_fmi_fuzz.py`` in a child process, so that a crash of the
host is seen as one:

    python fmi_fuzz.py FMU_DIR EXAMPLES TRAIL

FMU_DIR is the extracted ThrusterActuator FMU (a fixed Real parameter ``tau_max``, three Real inputs,
Real and Boolean outputs). Each example is one instance and a sequence of up to 25 calls (hypothesis'
``RuleBasedStateMachine``, derandomized: the same sequences at every run). Every call is written to TRAIL
before it is made, so the last lines of TRAIL name the call in flight when the host died. The last line
printed is ``sequences=N calls=M``.

    python fmi_fuzz.py FMU_DIR EXAMPLES TRAIL 3

does the same over the FMI 3.0 API (:class:`FmiMachine3`) on the extracted FMI 3.0 ThrusterActuator FMU (the same
variables as Float64 and Boolean, and the independent variable ``time``): the FMI 3.0 co-simulation states of
``fmus/native/fmi3_python.c`` (event mode when the sequence's instance was created with eventModeUsed), nValues
checked against nValueReferences, fmi3DoStep's output arguments, the types without variables.
"""

import ctypes
import math
import sys
from ctypes import POINTER, byref, c_char, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, rule, run_state_machine_as_test

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
INST, INIT, SC, SF, TERM, ERR, FAT = "instantiated", "init", "stepComplete", "stepFailed", "terminated", "error", "fatal"
LIVE = {INST, INIT, SC, SF, TERM, ERR}
M_GET = {INIT, SC, SF, TERM, ERR}
M_SET = {INST, INIT, SC}
M_STATUS = {SC, SF, TERM}
BOGUS = 0x1234  # a made-up pointer: the binary must look it up, never dereference it

STATS = {"sequences": 0, "calls": 0}
TRAIL = None
LOG = []


def setup(fmu_dir, trail):
    global lib, GUID, URI, CB, VR, TRAIL
    fmu_dir = Path(fmu_dir).resolve()
    md = read_model_description(str(fmu_dir / "modelDescription.xml"))
    VR = {v.name: v.valueReference for v in md.modelVariables}
    VR["outputs_real"] = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    VR["real"] = [v.valueReference for v in md.modelVariables if v.type == "Real"]
    GUID = md.guid.encode()
    URI = (fmu_dir / "resources").as_uri().encode()
    lib = ctypes.CDLL(str(fmu_dir / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"))
    vp, vr_p, d_p = c_void_p, POINTER(c_uint), POINTER(c_double)
    sig = {
        "fmi2Instantiate": (vp, [ctypes.c_char_p, c_int, ctypes.c_char_p, ctypes.c_char_p, vp, c_int, c_int]),
        "fmi2FreeInstance": (None, [vp]),
        "fmi2SetupExperiment": (c_int, [vp, c_int, c_double, c_double, c_int, c_double]),
        "fmi2EnterInitializationMode": (c_int, [vp]), "fmi2ExitInitializationMode": (c_int, [vp]),
        "fmi2Terminate": (c_int, [vp]), "fmi2Reset": (c_int, [vp]),
        "fmi2SetDebugLogging": (c_int, [vp, c_int, c_size_t, POINTER(ctypes.c_char_p)]),
        "fmi2GetReal": (c_int, [vp, vr_p, c_size_t, d_p]), "fmi2SetReal": (c_int, [vp, vr_p, c_size_t, d_p]),
        "fmi2GetBoolean": (c_int, [vp, vr_p, c_size_t, POINTER(c_int)]),
        "fmi2DoStep": (c_int, [vp, c_double, c_double, c_int]),
        "fmi2GetFMUstate": (c_int, [vp, POINTER(vp)]), "fmi2SetFMUstate": (c_int, [vp, vp]),
        "fmi2FreeFMUstate": (c_int, [vp, POINTER(vp)]),
        "fmi2SerializedFMUstateSize": (c_int, [vp, vp, POINTER(c_size_t)]),
        "fmi2SerializeFMUstate": (c_int, [vp, vp, POINTER(c_char), c_size_t]),
        "fmi2DeSerializeFMUstate": (c_int, [vp, POINTER(c_char), c_size_t, POINTER(vp)]),
        "fmi2GetDirectionalDerivative": (c_int, [vp, vr_p, c_size_t, vr_p, c_size_t, d_p, d_p]),
        "fmi2GetBooleanStatus": (c_int, [vp, c_int, POINTER(c_int)]),
    }
    for name, (res, args) in sig.items():
        f = getattr(lib, name)
        f.restype, f.argtypes = res, args
    CB = fmi2CallbackFunctions()
    CB.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: LOG.append((status, msg.decode())))
    from fmpy.fmi2 import calloc, free

    CB.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    CB.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    TRAIL = open(trail, "w", buffering=1)


def vrs(values):
    return (c_uint * max(1, len(values)))(*values)


def reals(values):
    return (c_double * max(1, len(values)))(*values)


class Model:
    """What the binary's state machine should do next."""

    def __init__(self):
        self.state = INST
        self.reset()

    def reset(self):
        self.time = 0.0
        self.inputs = [0.0, 0.0, 0.0]
        self.params_valid = True


class FmiMachine(RuleBasedStateMachine):
    def __init__(self):
        super().__init__()
        STATS["sequences"] += 1
        TRAIL.write(f"-- sequence {STATS['sequences']}\n")
        self.c = lib.fmi2Instantiate(b"fuzz", 1, GUID, URI, byref(CB), 0, 0)
        assert self.c, LOG
        self.m = Model()
        self.states = {}  # handle -> (time, inputs, machine state) of a state the binary handed out
        self.freed = []  # handles the host freed

    def teardown(self):
        lib.fmi2FreeInstance(self.c)

    # -- the one way every call goes ---------------------------------------------------------------------
    def call(self, what, mask, fn, args, want_if_allowed=OK, on_ok=None, next_state=None):
        """Run ``fn(self.c, *args)``; the status must be ERROR when the state's mask refuses it, else
        ``want_if_allowed``; then the model moves as the binary must."""
        m = self.m
        want = ERROR if m.state not in mask else want_if_allowed
        STATS["calls"] += 1
        TRAIL.write(f"{what} in {m.state}\n")
        LOG.clear()
        got = fn(self.c, *args)
        assert got == want, f"{what} in state {m.state}: status {got}, the model says {want}; log: {LOG}"
        if want >= ERROR:
            assert LOG, f"{what}: fmi2Error without a log line"
        if want == ERROR:
            m.state = FAT if m.state == FAT else ERR
        elif want == FATAL:
            m.state = FAT
        elif want in (OK, WARNING):
            if on_ok:
                on_ok()
            if next_state:
                m.state = next_state
        return got

    # -- the lifecycle ------------------------------------------------------------------------------------
    @rule(start=st.sampled_from([0.0, 2.5]), stop_defined=st.booleans(), stop_after=st.sampled_from([10.0, -1.0]))
    def setup_experiment(self, start, stop_defined, stop_after):
        def done():
            self.m.time = start

        self.call("fmi2SetupExperiment", {INST}, lib.fmi2SetupExperiment,
                  (0, 0.0, start, int(stop_defined), start + stop_after),
                  ERROR if stop_defined and stop_after < 0 else OK, done)

    @rule()
    def enter_initialization_mode(self):
        self.call("fmi2EnterInitializationMode", {INST}, lib.fmi2EnterInitializationMode, (), next_state=INIT)

    @rule()
    def exit_initialization_mode(self):
        self.call("fmi2ExitInitializationMode", {INIT}, lib.fmi2ExitInitializationMode, (),
                  OK if self.m.params_valid else ERROR, next_state=SC)

    @rule()
    def terminate(self):
        self.call("fmi2Terminate", {SC, SF}, lib.fmi2Terminate, (), next_state=TERM)

    @rule()
    def reset(self):
        self.call("fmi2Reset", LIVE, lib.fmi2Reset, (), on_ok=self.m.reset, next_state=INST)

    @rule(categories=st.sampled_from([[], ["logAll"], ["logEvents"]]), on=st.booleans())
    def set_debug_logging(self, categories, on):
        arr = (ctypes.c_char_p * max(1, len(categories)))(*[c.encode() for c in categories])
        self.call("fmi2SetDebugLogging", LIVE, lib.fmi2SetDebugLogging, (int(on), len(categories), arr),
                  WARNING if "logEvents" in categories else OK)

    # -- values -------------------------------------------------------------------------------------------
    @rule(value=st.sampled_from([1.0, 0.0, -1.0, math.nan]))
    def set_parameter(self, value):
        def done():
            self.m.params_valid = math.isfinite(value) and value >= 0

        # tau_max is a fixed parameter: settable before fmi2ExitInitializationMode only, and refused outside its
        # declared min (0) or NaN
        self.call(f"fmi2SetReal(tau_max={value})", M_SET, lib.fmi2SetReal, (vrs([VR["tau_max"]]), 1, reals([value])),
                  ERROR if self.m.state == SC or not value >= 0 else OK, done)

    @rule(which=st.lists(st.integers(0, 2), min_size=1, max_size=3, unique=True),
          values=st.lists(st.sampled_from([0.5, -2.0, 1e3, math.nan]), min_size=3, max_size=3))
    def set_inputs(self, which, values):
        def done():
            for i in which:
                self.m.inputs[i] = values[i]

        refs = [VR[f"tau_cmd[{i + 1}]"] for i in which]
        self.call(f"fmi2SetReal(tau_cmd{which})", M_SET, lib.fmi2SetReal,
                  (vrs(refs), len(refs), reals([values[i] for i in which])), OK, done)

    @rule(kind=st.sampled_from(["output", "unknown", "null vr", "null value", "none"]))
    def set_wrongly(self, kind):
        vr = {"output": VR["tau[1]"], "unknown": 4242}.get(kind, VR["tau_cmd[1]"])
        a, v, n = vrs([vr]), reals([1.0]), 1
        if kind == "null vr":
            a = None
        elif kind == "null value":
            v = None
        elif kind == "none":
            a, v, n = None, None, 0
        self.call(f"fmi2SetReal {kind}", M_SET, lib.fmi2SetReal, (a, n, v), OK if kind == "none" else ERROR)

    @rule(refs=st.lists(st.sampled_from(["param", "input", "output", "unknown"]), min_size=0, max_size=4))
    def get_real(self, refs):
        pick = {"param": VR["tau_max"], "input": VR["tau_cmd[2]"], "output": VR["tau[3]"], "unknown": 777}
        want = OK
        if "unknown" in refs:
            want = ERROR
        elif "output" in refs and not self.m.params_valid:
            want = ERROR  # the outputs are computed from invalid parameters: the build fails
        out = reals([0.0] * len(refs))
        got = self.call(f"fmi2GetReal{refs}", M_GET, lib.fmi2GetReal, (vrs([pick[r] for r in refs]), len(refs), out),
                        want)
        if got == OK:
            for r, x in zip(refs, out):
                if r == "input":
                    y = self.m.inputs[1]
                    assert x == y or (math.isnan(x) and math.isnan(y)), (x, y)

    @rule(kind=st.sampled_from(["saturated", "real", "null vr", "none"]))
    def get_boolean(self, kind):
        vr = VR["tau[1]"] if kind == "real" else VR["saturated"]
        a, n = vrs([vr]), 1
        if kind == "null vr":
            a = None
        elif kind == "none":
            a, n = None, 0
        want = {"real": ERROR, "null vr": ERROR, "none": OK}.get(kind, OK if self.m.params_valid else ERROR)
        self.call(f"fmi2GetBoolean {kind}", M_GET, lib.fmi2GetBoolean, (a, n, (c_int * 1)()), want)

    # -- steps --------------------------------------------------------------------------------------------
    @rule(late=st.booleans(), h=st.sampled_from([0.1, 1.0, 0.1, 0.0, -1.0, math.nan, math.inf]))
    def do_step(self, late, h):
        m = self.m
        t = m.time + (1.0 if late else 0.0)
        if not (math.isfinite(h) and h > 0) or late or not all(math.isfinite(x) for x in m.inputs):
            want = ERROR
        else:
            want = OK

        def done():
            m.time = t + h

        self.call(f"fmi2DoStep({t!r}, {h!r})", {SC}, lib.fmi2DoStep, (t, h, 1), want, done, next_state=SC)

    # -- FMU states ---------------------------------------------------------------------------------------
    def _handle(self, kind, data):
        known = list(self.states)
        if kind == "known" and known:
            return data.draw(st.sampled_from(known))
        if kind == "freed" and self.freed:
            return data.draw(st.sampled_from(self.freed))
        return BOGUS

    @rule(reuse=st.sampled_from(["new", "known", "bogus"]), data=st.data())
    def get_state(self, reuse, data):
        h = None if reuse == "new" else self._handle(reuse, data)
        ptr = c_void_p(h)
        if h is not None and h not in self.states:
            want = ERROR
        else:
            want = OK if self.m.params_valid else ERROR

        def done():
            self.states[ptr.value] = (self.m.time, list(self.m.inputs), self.m.state)

        self.call(f"fmi2GetFMUstate({reuse})", LIVE, lib.fmi2GetFMUstate, (byref(ptr),), want, done)

    @rule(kind=st.sampled_from(["known", "freed", "bogus"]), data=st.data())
    def set_state(self, kind, data):
        self._set_state(self._handle(kind, data), kind)

    def _set_state(self, h, kind="known"):
        snap = self.states.get(h)
        want = ERROR if snap in (None, "broken") or not self.m.params_valid else OK

        def done():  # the values, and the state machine's state, of then (FMI 2.0.4, 2.1.3: also after an error)
            self.m.time, self.m.inputs, self.m.state = snap[0], list(snap[1]), snap[2]
            self.m.params_valid = True

        self.call(f"fmi2SetFMUstate({kind})", LIVE, lib.fmi2SetFMUstate, (c_void_p(h),), want, done)

    @rule(kind=st.sampled_from(["known", "freed", "bogus", "null", "pointer to null"]), data=st.data())
    def free_state(self, kind, data):
        if kind == "null":
            self.call("fmi2FreeFMUstate(NULL)", LIVE, lib.fmi2FreeFMUstate, (None,), ERROR)
            return
        h = None if kind == "pointer to null" else self._handle(kind, data)
        ptr = c_void_p(h)
        want = OK if h is None or h in self.states else ERROR

        def done():
            if h is not None:
                del self.states[h]
                self.freed.append(h)
                assert ptr.value is None

        self.call(f"fmi2FreeFMUstate({kind})", LIVE, lib.fmi2FreeFMUstate, (byref(ptr),), want, done)

    @rule(kind=st.sampled_from(["known", "bogus"]), small=st.booleans(), cut=st.booleans(), data=st.data())
    def serialize_round_trip(self, kind, small, cut, data):
        h = self._handle(kind, data)
        size = c_size_t(0)
        got = self.call("fmi2SerializedFMUstateSize", LIVE, lib.fmi2SerializedFMUstateSize,
                        (c_void_p(h), byref(size)), OK if h in self.states else ERROR)
        n = size.value if got == OK else 64
        cap = max(0, n - 1) if small and n > 0 else n
        buf = ctypes.create_string_buffer(max(cap, 1))
        got = self.call(f"fmi2SerializeFMUstate(size {cap} of {n})", LIVE, lib.fmi2SerializeFMUstate,
                        (c_void_p(h), buf, cap), OK if h in self.states and cap >= n else ERROR)
        if got != OK:
            return
        new = c_void_p(None)

        def done():  # half the bytes: the header holds, the slave's part does not (setting it fails)
            self.states[new.value] = "broken" if cut else self.states[h]

        self.call(f"fmi2DeSerializeFMUstate(cut={cut})", LIVE, lib.fmi2DeSerializeFMUstate,
                  (buf, n // 2 if cut else n, byref(new)), OK, done)

    @rule(junk=st.binary(max_size=64).filter(lambda b: not b.startswith(b"RDVS")))
    def deserialize_garbage(self, junk):
        new = c_void_p(None)
        buf = ctypes.create_string_buffer(junk, max(1, len(junk)))

        # without the header of a serialised state ("RDVS", version 1, a state of the machine): refused
        self.call("fmi2DeSerializeFMUstate(garbage)", LIVE, lib.fmi2DeSerializeFMUstate,
                  (buf, len(junk), byref(new)), ERROR)

    # -- the rest -----------------------------------------------------------------------------------------
    @rule()
    def unsupported(self):
        z = reals([0.0])
        self.call("fmi2GetDirectionalDerivative", LIVE, lib.fmi2GetDirectionalDerivative,
                  (vrs([VR["tau[1]"]]), 1, vrs([VR["tau_cmd[1]"]]), 1, z, z), ERROR)

    @rule()
    def terminated_status(self):
        b = c_int(7)
        self.call("fmi2GetBooleanStatus(fmi2Terminated)", M_STATUS, lib.fmi2GetBooleanStatus, (3, byref(b)), OK)

    @rule()
    def call_on_null(self):
        STATS["calls"] += 1
        TRAIL.write("fmi2DoStep(NULL)\n")
        assert lib.fmi2DoStep(None, 0.0, 1.0, 1) == ERROR  # no instance: nothing changes


# -- FMI 3.0 ------------------------------------------------------------------------------------------------
EV = "event"  # FMI 3.0 event mode (only for an instance created with eventModeUsed)
LIVE3 = {INST, INIT, SC, EV, TERM, ERR}
M_GET3 = {INIT, SC, EV, TERM, ERR}
M_SET3 = {INST, INIT, SC, EV}
LOG3_TYPE = ctypes.CFUNCTYPE(None, c_void_p, c_int, ctypes.c_char_p, ctypes.c_char_p)


def _proceed2(self, data):
    """FmiMachine's way on (as FmiMachine3.proceed): the right calls that take the instance to a state drawn at
    random (from an error: back to a stored state, or a reset; then initialization mode, step complete or
    terminated), maybe a good step there; without it the sequences hardly leave the error state."""
    m = self.m
    target = data.draw(st.sampled_from([INIT, SC, SC, TERM]))
    for _ in range(10):
        if m.state == target:
            break
        good = [h for h, snap in self.states.items() if snap != "broken" and snap[2] not in (ERR, FAT)]
        if m.state in (ERR, TERM):
            if m.state == ERR and good and m.params_valid and data.draw(st.booleans()):
                self._set_state(data.draw(st.sampled_from(good)))
            else:
                self.reset()
        elif m.state == INST:
            if data.draw(st.booleans()):
                self.setup_experiment(data.draw(st.sampled_from([0.0, 2.5])), False, 10.0)
            self.enter_initialization_mode()
        elif m.state == INIT:
            if m.params_valid:
                self.exit_initialization_mode()
            else:
                self.set_parameter(1.0)
        elif m.state in (SC, SF):
            if target == TERM:
                self.terminate()
            else:
                self.reset()
        else:
            break
    if m.state == SC and data.draw(st.booleans()):
        if not all(math.isfinite(x) for x in m.inputs):
            self.set_inputs([0, 1, 2], [0.5, -2.0, 1e3])
        self.do_step(False, data.draw(st.sampled_from([0.1, 1.0])))


# the way on, as a few rules: hypothesis chooses among the rules evenly
for _k in range(15):
    setattr(FmiMachine, f"proceed_{_k}", rule(data=st.data())(_proceed2))


def setup3(fmu_dir, trail):
    """The FMI 3.0 functions of the FMI 3.0 FMU's binary (``binaries/x86_64-linux``), with their signatures."""
    global lib, TOKEN, RES, LOG3, VR, TRAIL
    fmu_dir = Path(fmu_dir).resolve()
    md = read_model_description(str(fmu_dir / "modelDescription.xml"))
    VR = {v.name: v.valueReference for v in md.modelVariables}
    TOKEN = md.guid.encode()  # fmpy reads the instantiationToken into guid
    RES = (str(fmu_dir / "resources") + "/").encode()
    lib = ctypes.CDLL(str(fmu_dir / "binaries" / "x86_64-linux" / f"{md.coSimulation.modelIdentifier}.so"))
    vp, vr_p, d_p, b_p, n = c_void_p, POINTER(c_uint), POINTER(c_double), POINTER(ctypes.c_bool), c_size_t
    b = ctypes.c_bool
    sig = {
        "fmi3InstantiateCoSimulation": (vp, [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, b, b, b, b, vr_p, n,
                                             vp, LOG3_TYPE, vp]),
        "fmi3FreeInstance": (None, [vp]),
        "fmi3EnterInitializationMode": (c_int, [vp, b, c_double, c_double, b, c_double]),
        "fmi3ExitInitializationMode": (c_int, [vp]), "fmi3EnterEventMode": (c_int, [vp]),
        "fmi3EnterStepMode": (c_int, [vp]), "fmi3Terminate": (c_int, [vp]), "fmi3Reset": (c_int, [vp]),
        "fmi3UpdateDiscreteStates": (c_int, [vp, b_p, b_p, b_p, b_p, b_p, d_p]),
        "fmi3SetDebugLogging": (c_int, [vp, b, n, POINTER(ctypes.c_char_p)]),
        "fmi3GetFloat64": (c_int, [vp, vr_p, n, d_p, n]), "fmi3SetFloat64": (c_int, [vp, vr_p, n, d_p, n]),
        "fmi3GetBoolean": (c_int, [vp, vr_p, n, b_p, n]),
        "fmi3GetFloat32": (c_int, [vp, vr_p, n, POINTER(ctypes.c_float), n]),
        "fmi3DoStep": (c_int, [vp, c_double, c_double, b, b_p, b_p, b_p, d_p]),
        "fmi3GetFMUState": (c_int, [vp, POINTER(vp)]), "fmi3SetFMUState": (c_int, [vp, vp]),
        "fmi3FreeFMUState": (c_int, [vp, POINTER(vp)]),
        "fmi3SerializedFMUStateSize": (c_int, [vp, vp, POINTER(n)]),
        "fmi3SerializeFMUState": (c_int, [vp, vp, POINTER(c_char), n]),
        "fmi3DeserializeFMUState": (c_int, [vp, POINTER(c_char), n, POINTER(vp)]),
        "fmi3GetDirectionalDerivative": (c_int, [vp, vr_p, n, vr_p, n, d_p, n, d_p, n]),
        "fmi2DoStep": (c_int, [vp, c_double, c_double, c_int]),
    }
    for name, (res, args) in sig.items():
        f = getattr(lib, name)
        f.restype, f.argtypes = res, args
    LOG3 = LOG3_TYPE(lambda env, status, cat, msg: LOG.append((status, msg.decode())))
    TRAIL = open(trail, "w", buffering=1)


class FmiMachine3(RuleBasedStateMachine):
    """The FMI 3.0 twin of :class:`FmiMachine`: one instance per sequence, created by the first rule with or
    without eventModeUsed and earlyReturnAllowed."""

    def __init__(self):
        super().__init__()
        STATS["sequences"] += 1
        TRAIL.write(f"-- sequence {STATS['sequences']}\n")
        self.c = None
        self.m = Model()
        self.event_mode = False
        self.states = {}  # handle -> (time, inputs, machine state) of a state the binary handed out
        self.freed = []  # handles the host freed

    @initialize(event_mode=st.booleans(), early=st.booleans(), logging=st.booleans())
    def instantiate(self, event_mode, early, logging):
        TRAIL.write(f"fmi3InstantiateCoSimulation(eventModeUsed={event_mode}, earlyReturnAllowed={early})\n")
        self.c = lib.fmi3InstantiateCoSimulation(b"fuzz3", TOKEN, RES, False, logging, event_mode, early, None, 0,
                                                 None, LOG3, None)
        assert self.c, LOG
        self.event_mode = event_mode

    def teardown(self):
        if self.c:
            lib.fmi3FreeInstance(self.c)

    def call(self, what, mask, fn, args, want_if_allowed=OK, on_ok=None, next_state=None):
        """As :meth:`FmiMachine.call`: ERROR when the state's mask refuses the call, else ``want_if_allowed``."""
        m = self.m
        want = ERROR if m.state not in mask else want_if_allowed
        STATS["calls"] += 1
        TRAIL.write(f"{what} in {m.state}\n")
        LOG.clear()
        got = fn(self.c, *args)
        assert got == want, f"{what} in state {m.state}: status {got}, the model says {want}; log: {LOG}"
        if want >= ERROR:
            assert LOG, f"{what}: fmi3Error without a log line"
        if want == ERROR:
            m.state = FAT if m.state == FAT else ERR
        elif want == FATAL:
            m.state = FAT
        elif want in (OK, WARNING):
            if on_ok:
                on_ok()
            if next_state:
                m.state = next_state
        return got

    # -- the lifecycle ------------------------------------------------------------------------------------
    @rule(start=st.sampled_from([0.0, 2.5]), stop_defined=st.booleans(), stop_after=st.sampled_from([10.0, -1.0]))
    def enter_initialization_mode(self, start, stop_defined, stop_after):
        def done():
            self.m.time = start

        self.call("fmi3EnterInitializationMode", {INST}, lib.fmi3EnterInitializationMode,
                  (False, 0.0, start, stop_defined, start + stop_after),
                  ERROR if stop_defined and stop_after < 0 else OK, done, next_state=INIT)

    @rule()
    def exit_initialization_mode(self):
        self.call("fmi3ExitInitializationMode", {INIT}, lib.fmi3ExitInitializationMode, (),
                  OK if self.m.params_valid else ERROR, next_state=EV if self.event_mode else SC)

    @rule()
    def enter_event_mode(self):
        self.call("fmi3EnterEventMode", {SC}, lib.fmi3EnterEventMode, (), OK if self.event_mode else ERROR,
                  next_state=EV)

    @rule(null=st.booleans())
    def update_discrete_states(self, null):
        out = [ctypes.c_bool(True) for _ in range(5)]
        nxt = c_double(-1.0)
        got = self.call(f"fmi3UpdateDiscreteStates(null={null})", {EV}, lib.fmi3UpdateDiscreteStates,
                        (*[byref(x) for x in out], None if null else byref(nxt)), ERROR if null else OK)
        if got == OK:
            assert not any(x.value for x in out) and nxt.value == 0.0, [x.value for x in out]

    @rule()
    def enter_step_mode(self):
        self.call("fmi3EnterStepMode", {EV}, lib.fmi3EnterStepMode, (), next_state=SC)

    @rule()
    def terminate(self):
        self.call("fmi3Terminate", {SC, SF, EV}, lib.fmi3Terminate, (), next_state=TERM)

    @rule()
    def reset(self):
        self.call("fmi3Reset", LIVE3, lib.fmi3Reset, (), on_ok=self.m.reset, next_state=INST)

    @rule(categories=st.sampled_from([[], ["logAll"], ["logEvents"]]), on=st.booleans())
    def set_debug_logging(self, categories, on):
        arr = (ctypes.c_char_p * max(1, len(categories)))(*[c.encode() for c in categories])
        self.call("fmi3SetDebugLogging", LIVE3, lib.fmi3SetDebugLogging, (on, len(categories), arr),
                  WARNING if "logEvents" in categories else OK)

    # -- values -------------------------------------------------------------------------------------------
    @rule(value=st.sampled_from([1.0, 0.0, -1.0, math.nan]))
    def set_parameter(self, value):
        def done():
            self.m.params_valid = math.isfinite(value) and value >= 0

        # tau_max is a fixed parameter: settable before fmi3ExitInitializationMode only, and refused outside its
        # declared min (0) or NaN
        self.call(f"fmi3SetFloat64(tau_max={value})", M_SET3, lib.fmi3SetFloat64,
                  (vrs([VR["tau_max"]]), 1, reals([value]), 1),
                  ERROR if self.m.state in (SC, EV) or not value >= 0 else OK, done)

    @rule(which=st.lists(st.integers(0, 2), min_size=1, max_size=3, unique=True),
          values=st.lists(st.sampled_from([0.5, -2.0, 1e3, math.nan]), min_size=3, max_size=3),
          extra=st.sampled_from([0, 0, 1]))
    def set_inputs(self, which, values, extra):
        def done():
            for i in which:
                self.m.inputs[i] = values[i]

        refs = [VR[f"tau_cmd[{i + 1}]"] for i in which]
        # nValues must be nValueReferences (every variable is a scalar)
        self.call(f"fmi3SetFloat64(tau_cmd{which}, nValues + {extra})", M_SET3, lib.fmi3SetFloat64,
                  (vrs(refs), len(refs), reals([values[i] for i in which] + [0.0]), len(refs) + extra),
                  ERROR if extra else OK, done)

    @rule(kind=st.sampled_from(["output", "unknown", "time", "null vr", "null value", "none"]))
    def set_wrongly(self, kind):
        vr = {"output": VR["tau[1]"], "unknown": 4242, "time": VR["time"]}.get(kind, VR["tau_cmd[1]"])
        a, v, n = vrs([vr]), reals([1.0]), 1
        if kind == "null vr":
            a = None
        elif kind == "null value":
            v = None
        elif kind == "none":
            a, v, n = None, None, 0
        self.call(f"fmi3SetFloat64 {kind}", M_SET3, lib.fmi3SetFloat64, (a, n, v, n), OK if kind == "none" else ERROR)

    @rule(refs=st.lists(st.sampled_from(["param", "input", "output", "time", "unknown"]), min_size=0, max_size=4),
          extra=st.sampled_from([0, 0, 0, 1]))
    def get_float64(self, refs, extra):
        pick = {"param": VR["tau_max"], "input": VR["tau_cmd[2]"], "output": VR["tau[3]"], "time": VR["time"],
                "unknown": 777}
        want = OK
        if extra or "unknown" in refs:
            want = ERROR
        elif "output" in refs and not self.m.params_valid:
            want = ERROR  # the outputs are computed from invalid parameters: the build fails
        out = reals([0.0] * (len(refs) + 1))
        got = self.call(f"fmi3GetFloat64{refs} nValues + {extra}", M_GET3, lib.fmi3GetFloat64,
                        (vrs([pick[r] for r in refs]), len(refs), out, len(refs) + extra), want)
        if got == OK:
            for r, x in zip(refs, out):
                if r == "input":
                    y = self.m.inputs[1]
                    assert x == y or (math.isnan(x) and math.isnan(y)), (x, y)
                elif r == "time":
                    assert x == self.m.time, (x, self.m.time)

    @rule(kind=st.sampled_from(["saturated", "real", "null vr", "none"]))
    def get_boolean(self, kind):
        vr = VR["tau[1]"] if kind == "real" else VR["saturated"]
        a, n = vrs([vr]), 1
        if kind == "null vr":
            a = None
        elif kind == "none":
            a, n = None, 0
        want = {"real": ERROR, "null vr": ERROR, "none": OK}.get(kind, OK if self.m.params_valid else ERROR)
        self.call(f"fmi3GetBoolean {kind}", M_GET3, lib.fmi3GetBoolean, (a, n, (ctypes.c_bool * 1)(), n), want)

    @rule(none=st.booleans())
    def get_float32(self, none):
        # no variable is a Float32: no value reference is fmi3OK, any is refused
        a, n = (None, 0) if none else (vrs([VR["tau[1]"]]), 1)
        self.call(f"fmi3GetFloat32(n={n})", M_GET3, lib.fmi3GetFloat32, (a, n, (ctypes.c_float * 1)(), n),
                  OK if none else ERROR)

    # -- steps --------------------------------------------------------------------------------------------
    @rule(late=st.booleans(), h=st.sampled_from([0.1, 1.0, 0.1, 0.0, -1.0, math.nan, math.inf]),
          null=st.sampled_from([None, None, None, 0, 1, 2, 3]))
    def do_step(self, late, h, null):
        m = self.m
        t = m.time + (1.0 if late else 0.0)
        if null is not None or not (math.isfinite(h) and h > 0) or late or not all(math.isfinite(x) for x in m.inputs):
            want = ERROR
        else:
            want = OK
        outs = [ctypes.c_bool(True) for _ in range(3)]
        last = c_double(-1.0)
        ptrs = [byref(x) for x in outs] + [byref(last)]
        if null is not None:
            ptrs[null] = None

        def done():
            m.time = t + h

        got = self.call(f"fmi3DoStep({t!r}, {h!r}, null output {null})", {SC}, lib.fmi3DoStep, (t, h, True, *ptrs),
                        want, done, next_state=SC)
        if got == OK:  # no event, no early return; lastSuccessfulTime is the end of the step
            assert not any(x.value for x in outs) and last.value == t + h, ([x.value for x in outs], last.value)

    # -- FMU states ---------------------------------------------------------------------------------------
    def _handle(self, kind, data):
        known = list(self.states)
        if kind == "known" and known:
            return data.draw(st.sampled_from(known))
        if kind == "freed" and self.freed:
            return data.draw(st.sampled_from(self.freed))
        return BOGUS

    @rule(reuse=st.sampled_from(["new", "known", "bogus"]), data=st.data())
    def get_state(self, reuse, data):
        h = None if reuse == "new" else self._handle(reuse, data)
        ptr = c_void_p(h)
        if h is not None and h not in self.states:
            want = ERROR
        else:
            want = OK if self.m.params_valid else ERROR

        def done():
            self.states[ptr.value] = (self.m.time, list(self.m.inputs), self.m.state)

        self.call(f"fmi3GetFMUState({reuse})", LIVE3, lib.fmi3GetFMUState, (byref(ptr),), want, done)

    @rule(kind=st.sampled_from(["known", "freed", "bogus"]), data=st.data())
    def set_fmu_state(self, kind, data):
        self.set_state(self._handle(kind, data), kind)

    def set_state(self, h, kind="known"):
        snap = self.states.get(h)
        want = ERROR if snap in (None, "broken") or not self.m.params_valid else OK

        def done():  # the values, and the state machine's state, of then (also after an error)
            self.m.time, self.m.inputs, self.m.state = snap[0], list(snap[1]), snap[2]
            self.m.params_valid = True

        self.call(f"fmi3SetFMUState({kind})", LIVE3, lib.fmi3SetFMUState, (c_void_p(h),), want, done)

    @rule(kind=st.sampled_from(["known", "freed", "bogus", "null", "pointer to null"]), data=st.data())
    def free_state(self, kind, data):
        if kind == "null":
            self.call("fmi3FreeFMUState(NULL)", LIVE3, lib.fmi3FreeFMUState, (None,), ERROR)
            return
        h = None if kind == "pointer to null" else self._handle(kind, data)
        ptr = c_void_p(h)
        want = OK if h is None or h in self.states else ERROR

        def done():
            if h is not None:
                del self.states[h]
                self.freed.append(h)
                assert ptr.value is None

        self.call(f"fmi3FreeFMUState({kind})", LIVE3, lib.fmi3FreeFMUState, (byref(ptr),), want, done)

    @rule(kind=st.sampled_from(["known", "bogus"]), small=st.booleans(), cut=st.booleans(), data=st.data())
    def serialize_round_trip(self, kind, small, cut, data):
        h = self._handle(kind, data)
        size = c_size_t(0)
        got = self.call("fmi3SerializedFMUStateSize", LIVE3, lib.fmi3SerializedFMUStateSize,
                        (c_void_p(h), byref(size)), OK if h in self.states else ERROR)
        n = size.value if got == OK else 64
        cap = max(0, n - 1) if small and n > 0 else n
        buf = ctypes.create_string_buffer(max(cap, 1))
        got = self.call(f"fmi3SerializeFMUState(size {cap} of {n})", LIVE3, lib.fmi3SerializeFMUState,
                        (c_void_p(h), buf, cap), OK if h in self.states and cap >= n else ERROR)
        if got != OK:
            return
        new = c_void_p(None)

        def done():  # half the bytes: the header holds, the slave's part does not (setting it fails)
            self.states[new.value] = "broken" if cut else self.states[h]

        self.call(f"fmi3DeserializeFMUState(cut={cut})", LIVE3, lib.fmi3DeserializeFMUState,
                  (buf, n // 2 if cut else n, byref(new)), OK, done)

    @rule(junk=st.binary(max_size=64).filter(lambda b: not b.startswith(b"RDVS")))
    def deserialize_garbage(self, junk):
        new = c_void_p(None)
        buf = ctypes.create_string_buffer(junk, max(1, len(junk)))
        self.call("fmi3DeserializeFMUState(garbage)", LIVE3, lib.fmi3DeserializeFMUState,
                  (buf, len(junk), byref(new)), ERROR)

    # -- the rest -----------------------------------------------------------------------------------------
    @rule()
    def unsupported(self):
        z = reals([0.0])
        self.call("fmi3GetDirectionalDerivative", LIVE3, lib.fmi3GetDirectionalDerivative,
                  (vrs([VR["tau[1]"]]), 1, vrs([VR["tau_cmd[1]"]]), 1, z, 1, z, 1), ERROR)

    @rule()
    def call_on_null(self):
        STATS["calls"] += 1
        TRAIL.write("fmi3DoStep(NULL)\n")
        b, d = ctypes.c_bool(), c_double()
        assert lib.fmi3DoStep(None, 0.0, 1.0, True, byref(b), byref(b), byref(b), byref(d)) == ERROR

    @rule()
    def fmi2_call_on_this_instance(self):
        STATS["calls"] += 1
        TRAIL.write(f"fmi2DoStep(an FMI 3.0 instance) in {self.m.state}\n")
        # not an FMI 2.0 instance: refused without touching it (its state stays)
        assert lib.fmi2DoStep(self.c, self.m.time, 1.0, 1) == ERROR

    # -- the way on ---------------------------------------------------------------------------------------
    def proceed(self, data):
        """The right calls that take the instance to a state drawn at random (from an error: back to a stored
        state, or a reset; then initialization, step or event mode, or terminated), maybe a good step there:
        most calls above are wrong in most states, and the sequences would otherwise hardly leave the error
        state."""
        m = self.m
        target = data.draw(st.sampled_from([INIT, SC, SC, EV if self.event_mode else SC, TERM]))
        for _ in range(10):
            if m.state == target:
                break
            good = [h for h, snap in self.states.items() if snap != "broken" and snap[2] != ERR]
            if m.state in (ERR, TERM):
                if m.state == ERR and good and m.params_valid and data.draw(st.booleans()):
                    self.set_state(data.draw(st.sampled_from(good)))
                else:
                    self.reset()
            elif m.state == INST:
                self.enter_initialization_mode(data.draw(st.sampled_from([0.0, 2.5])), False, 10.0)
            elif m.state == INIT:
                if m.params_valid:
                    self.exit_initialization_mode()
                else:
                    self.set_parameter(1.0)
            elif m.state == EV:
                if data.draw(st.booleans()):
                    self.update_discrete_states(False)
                if target == TERM:
                    self.terminate()
                else:
                    self.enter_step_mode()
            elif m.state == SC:
                if target == TERM:
                    self.terminate()
                elif target == EV:
                    self.enter_event_mode()
                elif target == INIT:
                    self.reset()
            else:
                break
        if m.state == SC and data.draw(st.booleans()):
            if not all(math.isfinite(x) for x in m.inputs):
                self.set_inputs([0, 1, 2], [0.5, -2.0, 1e3], 0)
            self.do_step(False, data.draw(st.sampled_from([0.1, 1.0])), None)


# the way on, as a few rules: hypothesis chooses among the rules evenly
for _k in range(15):
    setattr(FmiMachine3, f"proceed_{_k}", rule(data=st.data())(lambda self, data: self.proceed(data)))


if __name__ == "__main__":
    fmi3 = len(sys.argv) > 4 and sys.argv[4] == "3"
    (setup3 if fmi3 else setup)(sys.argv[1], sys.argv[3])
    run_state_machine_as_test(FmiMachine3 if fmi3 else FmiMachine, settings=settings(
        max_examples=int(sys.argv[2]), stateful_step_count=25, deadline=None, derandomize=True, database=None,
        suppress_health_check=list(HealthCheck), print_blob=False))
    print(f"sequences={STATS['sequences']} calls={STATS['calls']}")
