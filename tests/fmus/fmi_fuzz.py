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
from hypothesis.stateful import RuleBasedStateMachine, rule, run_state_machine_as_test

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

        # tau_max is a fixed parameter: settable before fmi2ExitInitializationMode only
        self.call(f"fmi2SetReal(tau_max={value})", M_SET, lib.fmi2SetReal, (vrs([VR["tau_max"]]), 1, reals([value])),
                  ERROR if self.m.state == SC else OK, done)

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
        h = self._handle(kind, data)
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


if __name__ == "__main__":
    setup(sys.argv[1], sys.argv[3])
    run_state_machine_as_test(FmiMachine, settings=settings(
        max_examples=int(sys.argv[2]), stateful_step_count=25, deadline=None, derandomize=True, database=None,
        suppress_health_check=list(HealthCheck), print_blob=False))
    print(f"sequences={STATS['sequences']} calls={STATS['calls']}")
