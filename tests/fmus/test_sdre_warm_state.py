"""The SDRE controller's warm-start memory is part of its FMU state (issue 18): rollback stays bitwise.

Through the built FMU with fmpy (get/set, serialise/deserialise into another instance), and in process
(the state holds the memory, and the memory changes what the FMU computes).
"""

import json

import numpy as np
import pytest

from models.riccati import WarmRiccati
from orchestrator.engine import FMUInstance

from . import slave_class

SDREController = slave_class("SDREController")

H = 0.04
NAMES = ["F[1]", "F[2]", "F[3]", "tau[1]", "tau[2]", "tau[3]", "riccati_ok"]


def inputs(k):
    """A slowly moving state (a docking approach: both loops), step k."""
    s = k * H
    q = np.array([0.05 - 1e-4 * s, -0.03 + 5e-5 * s, 0.02, 0.0])
    q[3] = np.sqrt(1.0 - q @ q)
    v = {"r_T": 6.878e6 + 0.5 * s, "omega_T": 1.1e-3, "omegadot_T": 1e-9 * s}
    for i, (r, dr, w) in enumerate(zip((30.0, -50.0, 10.0), (-0.01, 0.02, -0.005), (0.004, -0.002, 0.001)), 1):
        v[f"r[{i}]"] = r + dr * s
        v[f"v[{i}]"] = dr
        v[f"q[{i}]"] = q[i - 1]
        v[f"w[{i}]"] = w * (1 - 0.01 * s)
        v[f"h_w[{i}]"] = 0.1 * i * (1 + 0.001 * s)
    v["q[4]"] = q[3]
    return v


def run(f, k0, n):
    out = []
    for k in range(k0, k0 + n):
        f.set(inputs(k))
        out.append(list(f.get(NAMES).values()))
        f.do_step(k * H, H)
    return out


PARAMS = {"wheels": True, "tau_max": 5.0, "Q_r": 1.0, "Q_v": 10.0, "R_F": 10.0}


def test_fmu_state_restores_the_warm_start_memory_bitwise(fmu_dir):
    path = str(fmu_dir / "SDREController.fmu")
    with FMUInstance(path, "a") as f:
        f.initialize(0.0, parameters=PARAMS)
        run(f, 0, 20)
        s = f.fmu.getFMUstate()
        first = run(f, 20, 15)
        f.fmu.setFMUstate(s)
        again = run(f, 20, 15)
        assert again == first  # bitwise
        blob = f.fmu.serializeFMUstate(s)
        f.fmu.freeFMUstate(s)
        with FMUInstance(path, "b") as g:
            g.initialize(0.0, parameters=PARAMS)
            s2 = g.fmu.deSerializeFMUstate(blob)
            g.fmu.setFMUstate(s2)
            g.fmu.freeFMUstate(s2)
            assert run(g, 20, 15) == first
        # and the run without a rollback, from t = 0 in one go, computes the same bits (deterministic)
        with FMUInstance(path, "c") as h:
            h.initialize(0.0, parameters=PARAMS)
            assert run(h, 0, 35)[20:] == first


def slave():
    s = SDREController(instance_name="t")
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    vr = {v.name: k for k, v in s.vars.items()}
    s.set_boolean([vr["wheels"]], [True])
    s.set_real([vr[k] for k in ("tau_max", "Q_r", "Q_v", "R_F")], [5.0, 1.0, 10.0, 10.0])
    s.exit_initialization_mode()
    return s, vr


def slave_run(s, vr, k0, n):
    out = []
    for k in range(k0, k0 + n):
        v = inputs(k)
        s.set_real([vr[name] for name in v], list(v.values()))
        out.append(s.get_real([vr[n_] for n_ in NAMES[:6]]))
        s.do_step(k * H, H)
    return out


def test_the_state_holds_the_memory_and_the_memory_changes_the_bits():
    s, vr = slave()
    slave_run(s, vr, 0, 20)
    state = json.loads(s._fmu_state_to_bytes(s._get_fmu_state()))
    for key in ("pos", "att"):
        K, n10, nfb, warm = state["component"][key]
        (history, K_inv, n_warm, n_cold, n_fallback, n_chord, cool), point, before = warm
        assert isinstance(cool, bool)
        assert point == 19 * H and len(before[0]) == WarmRiccati.HISTORY  # the memory from before that point
        assert len(history) == WarmRiccati.HISTORY and n_cold == 1 and n_warm == 19 and n_fallback == 0
        assert np.shape(history[-1]) == (6, 6) and np.shape(K) == (3, 6)
    first = slave_run(s, vr, 20, 10)
    # the same state without the warm memory: the FMU still restores, its next solve is cold, and the
    # commands agree to round-off but not to the bit (the memory is part of what determines the outputs)
    for key in ("pos", "att"):
        state["component"][key][3] = None
    t, vr_t = slave()
    t._set_fmu_state(state)
    other = slave_run(t, vr_t, 20, 10)
    assert t.c.pos.riccati.n_cold == 1 and t.c.att.riccati.n_cold == 1
    np.testing.assert_allclose(other, first, rtol=1e-9, atol=1e-12)
    assert other != first


@pytest.mark.parametrize("key", ["pos", "att"])
def test_warm_counters_survive_the_round_trip(key):
    s, vr = slave()
    slave_run(s, vr, 0, 8)
    c = getattr(s.c, key)
    before = (c.riccati.n_warm, c.riccati.n_cold, c.riccati.n_fallback, c.riccati.n_chord)
    blob = s._fmu_state_to_bytes(s._get_fmu_state())
    t, _ = slave()
    t._set_fmu_state(s._fmu_state_from_bytes(blob))
    d = getattr(t.c, key).riccati
    assert (d.n_warm, d.n_cold, d.n_fallback, d.n_chord) == before
    np.testing.assert_array_equal(d.P, c.riccati.P)
