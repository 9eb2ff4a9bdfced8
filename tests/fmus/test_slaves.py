"""The FMU slave classes in-process (no build): registration, declaration, equivalence with models/."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from fmus.modeldescription import UNITS, model_description, variables_table
from models import paper
from models.components import ACTUATOR_PORTS, COMPONENTS, CONTROLLER_PORTS
from models.constants import MU_EARTH
from models.plant import PlantParams
from models.plant import RelativeMotionPlant as Plant
from models.sdre import SDREAttitudeController, SDREPositionController

from . import slave_class

LQRController = slave_class("LQRController")
ReactionWheelActuator = slave_class("ReactionWheelActuator")
RelativeMotionPlant = slave_class("RelativeMotionPlant")
SDREController = slave_class("SDREController")
ThrusterActuator = slave_class("ThrusterActuator")

SLAVES = [RelativeMotionPlant, SDREController, ReactionWheelActuator, LQRController, ThrusterActuator]


def make(cls):
    s = cls(instance_name="test")
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    return s


class Access:
    def __init__(self, slave):
        self.s = slave
        self.vr = {v.name: k for k, v in slave.vars.items()}

    def set(self, **kw):
        for name, val in kw.items():
            val = np.atleast_1d(np.asarray(val, dtype=float)).ravel()
            names = [name] if val.size == 1 and name in self.vr else [f"{name}[{i + 1}]" for i in range(val.size)]
            self.s.set_real([self.vr[n] for n in names], list(val))

    def get(self, name, n=None):
        names = [name] if n is None else [f"{name}[{i + 1}]" for i in range(n)]
        out = self.s.get_real([self.vr[x] for x in names])
        return out[0] if n is None else np.array(out)


@pytest.mark.parametrize("cls", SLAVES, ids=lambda c: c.__name__)
def test_registration_matches_the_generated_model_description(cls):
    slave = cls(instance_name="x")
    root = ET.fromstring(model_description(cls.component))
    svs = root.find("ModelVariables").findall("ScalarVariable")
    assert len(svs) == len(slave.vars)
    for vr, var in slave.vars.items():
        sv = svs[vr]
        assert sv.get("name") == var.name and int(sv.get("valueReference")) == vr
        assert sv.get("causality") == var.causality.name
        assert sv.get("variability") == var.variability.name
        assert sv.get("description")
        typ = sv[0]
        if typ.tag == "Real":
            assert typ.get("unit") in UNITS
        if sv.get("causality") != "output":
            # the declared start value is what the slave holds before anything is set
            start = typ.get("start")
            got = var.getter()
            if typ.tag == "Real":
                assert float(start) == got
            elif typ.tag == "Boolean":
                assert (start == "true") == got
            else:
                assert str(got) == start
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    used = {sv[0].get("unit") for sv in svs if sv[0].tag == "Real"}
    assert used <= units


def test_drop_in_alternatives_have_exactly_the_same_ports():
    def ports(comp):
        return [(v.name, v.causality, v.shape, v.unit) for v in comp.VARIABLES if v.causality != "parameter"]

    assert ports(COMPONENTS["SDREController"]) == ports(COMPONENTS["LQRController"]) == \
        [(v.name, v.causality, v.shape, v.unit) for v in CONTROLLER_PORTS]
    assert ports(COMPONENTS["ReactionWheelActuator"]) == ports(COMPONENTS["ThrusterActuator"]) == \
        [(v.name, v.causality, v.shape, v.unit) for v in ACTUATOR_PORTS]


def test_output_dependencies_declared():
    root = ET.fromstring(model_description(COMPONENTS["RelativeMotionPlant"]))
    outs = root.find("ModelStructure").find("Outputs")
    assert all(u.get("dependencies") == "" for u in outs)  # the plant's outputs depend on the state only
    root = ET.fromstring(model_description(COMPONENTS["SDREController"]))
    names = [sv.get("name") for sv in root.find("ModelVariables")]
    deps = {names[int(u.get("index")) - 1]: {names[int(i) - 1] for i in u.get("dependencies").split()}
            for u in root.find("ModelStructure").find("Outputs")}
    assert deps["F[1]"] == {"r[1]", "r[2]", "r[3]", "v[1]", "v[2]", "v[3]", "r_T", "omega_T", "omegadot_T"}
    assert "q[4]" in deps["tau[2]"] and "r[1]" not in deps["tau[2]"]


def test_docs_table_lists_every_variable():
    md = variables_table(COMPONENTS["RelativeMotionPlant"])
    for v in COMPONENTS["RelativeMotionPlant"].VARIABLES:
        assert f"| {v.name}" in md
    assert "| F[3] | input | Real | N |" in md


def test_plant_slave_equals_models_computation():
    a = Access(make(RelativeMotionPlant))
    a.s.exit_initialization_mode()
    p = Plant(PlantParams())
    F = np.array([30.0, -20.0, 10.0])
    tau = np.array([0.01, -0.02, 0.005])
    a.set(F=F, tau=tau)
    for k in range(20):
        assert a.s.do_step(k * 50.0, 50.0)
        p.do_step(k * 50.0, 50.0, F=F, tau=tau)
    o = p.outputs(1000.0)
    assert np.array_equal(a.get("r", 3), o["r"])
    assert np.array_equal(a.get("q", 4), o["q"])
    assert np.array_equal(a.get("vC_eci", 3), o["vC_eci"])
    assert a.get("omega_T") == o["omega_T"]


def test_controller_slave_equals_models_computation():
    a = Access(make(SDREController))
    a.s.exit_initialization_mode()
    st = PlantParams().orbit.state(0.0)
    x = np.array(paper.TABLE1_R0 + paper.TABLE1_V0)
    q = np.array([0.1, -0.05, 0.02, 0.0])
    q[3] = np.sqrt(1 - q @ q)
    w = np.array([0.01, -0.02, 0.005])
    a.set(r=x[:3], v=x[3:], r_T=st.r, omega_T=st.omega, omegadot_T=st.omegadot, q=q, w=w)
    F = SDREPositionController(1000.0, paper.Q_position(), paper.R_position()).command(
        x, st.r, st.omega, st.omegadot, MU_EARTH).u
    tau = SDREAttitudeController(520 * np.eye(3), paper.Q_attitude(), paper.R_attitude()).command(q, w).u
    assert np.array_equal(a.get("F", 3), F)
    assert np.array_equal(a.get("tau", 3), tau)
    # sample-and-hold: a new input is seen at the next read
    a.set(r=2 * x[:3])
    assert not np.array_equal(a.get("F", 3), F)


def test_wheel_slave_momentum_exchange():
    a = Access(make(ReactionWheelActuator))
    a.s.exit_initialization_mode()
    cmd = np.array([0.5, -1.0, 0.25])
    a.set(tau_cmd=cmd)
    assert np.array_equal(a.get("tau", 3), cmd)
    for k in range(10):
        a.s.do_step(k * 0.1, 0.1)
    assert np.allclose(a.get("h_w", 3), -cmd * 1.0, rtol=1e-12)


def test_docs_fmus_md_is_up_to_date():
    from tools.fmus_md import OUT, markdown

    assert OUT.read_text() == markdown(), "run: .venv/bin/python -m tools.generate"


def test_lqr_slave_matches_scipy_lqr_on_cw_and_linear_attitude():
    import scipy.linalg as sla

    from models.translation import cw_matrix

    a = Access(make(LQRController))
    a.s.exit_initialization_mode()
    n = 1.1e-3
    x = np.array([100.0, -50.0, 20.0, 0.1, -0.2, 0.05])
    q = np.array([0.05, 0.02, -0.03, 0.0])
    q[3] = np.sqrt(1 - q @ q)
    w = np.array([0.01, 0.0, -0.005])
    a.set(r=x[:3], v=x[3:], omega_T=n, q=q, w=w)
    B = np.zeros((6, 3))
    B[3:] = np.eye(3) / 1000.0
    P = sla.solve_continuous_are(cw_matrix(n), B, paper.Q_position(), paper.R_position())
    K = np.linalg.solve(paper.R_position(), B.T @ P)
    assert np.allclose(a.get("F", 3), -K @ x, rtol=1e-9)
    A = np.zeros((6, 6))
    A[0:3, 3:6] = 0.5 * np.eye(3)
    Ba = np.zeros((6, 3))
    Ba[3:] = np.eye(3) / 520.0
    Pa = sla.solve_continuous_are(A, Ba, paper.Q_attitude(), paper.R_attitude())
    Ka = np.linalg.solve(paper.R_attitude(), Ba.T @ Pa)
    assert np.allclose(a.get("tau", 3), -Ka @ np.concatenate((q[:3], w)), rtol=1e-9)
    # the gain is constant: a later orbit rate does not change it
    F0 = a.get("F", 3)
    a.set(omega_T=2 * n)
    assert np.array_equal(a.get("F", 3), F0)
