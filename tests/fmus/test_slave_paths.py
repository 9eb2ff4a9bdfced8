"""The FMU slave's fast value paths (issue 18) give what pythonfmu's per-variable accessors give."""

import math

import numpy as np
import pytest

from pythonfmu import Boolean, Real

from . import slave_class

RelativeMotionPlant = slave_class("RelativeMotionPlant")
SDREController = slave_class("SDREController")
ReactionWheelActuator = slave_class("ReactionWheelActuator")

SLAVES = [RelativeMotionPlant, SDREController, ReactionWheelActuator]


def make(cls):
    s = cls(instance_name="paths")
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


def slow_get(s, vrs):
    """What pythonfmu's loop gives: each variable's own getter (which refreshes the outputs)."""
    return [float(s.vars[vr].getter()) for vr in vrs]


@pytest.mark.parametrize("cls", SLAVES, ids=lambda c: c.__name__)
def test_get_real_plans_read_what_the_getters_read(cls):
    s = make(cls)
    reals = [vr for vr, v in s.vars.items() if isinstance(v, Real)]
    rng = np.random.default_rng(3)
    orders = [reals, reals[::-1], [reals[0]] * 3, list(rng.permutation(reals)), reals[2:9], []]
    for vrs in orders:
        vrs = [int(v) for v in vrs]
        assert s.get_real(vrs) == slow_get(s, vrs)
        assert s.get_real(vrs) == slow_get(s, vrs)  # from the remembered plan
    with pytest.raises(TypeError):
        s.get_real([next(vr for vr, v in s.vars.items() if not isinstance(v, Real))])


def test_set_real_plans_write_runs_and_flag_non_finite_values():
    s = make(RelativeMotionPlant)
    vr = {v.name: k for k, v in s.vars.items()}
    F = [vr[f"F[{i}]"] for i in (1, 2, 3)]
    tau = [vr[f"tau[{i}]"] for i in (1, 2, 3)]
    s.set_real(F + tau[::-1], [1.0, 2.0, 3.0, 6.0, 5.0, 4.0])
    assert s.c.values["F"].tolist() == [1.0, 2.0, 3.0] and s.c.values["tau"].tolist() == [4.0, 5.0, 6.0]
    s.set_real([F[1]], [-7])  # an int is a number too
    assert s.c.values["F"].tolist() == [1.0, -7.0, 3.0]
    s._check_inputs = False
    s.set_real(F, [0.0, math.nan, 0.0])
    assert s._check_inputs  # doStep names it
    assert not s.do_step(0.0, 1.0)
    assert "F[2] = nan" in s._failed
    with pytest.raises(ValueError, match="3 value references and 2 values"):
        s.set_real(F, [1.0, 2.0])
    # a parameter goes through pythonfmu's path, as before
    s2 = RelativeMotionPlant(instance_name="p")
    s2.set_real([vr["chaser_mass"]], [123.0])
    assert float(s2.c.values["chaser_mass"]) == 123.0


def test_set_real_of_a_feedthrough_input_makes_the_outputs_stale():
    s = make(SDREController)
    vr = {v.name: k for k, v in s.vars.items()}
    F = [vr[f"F[{i}]"] for i in (1, 2, 3)]
    s.get_real(F)
    assert not s._stale
    s.set_real([vr["r[1]"], vr["r[2]"], vr["r[3]"]], [30.0, -50.0, 10.0])
    assert s._stale
    got = s.get_real(F)
    assert got == slow_get(s, F) and any(g != 0.0 for g in got)


def test_get_boolean_fast_path_refreshes_and_reads():
    s = make(SDREController)
    bools = [vr for vr, v in s.vars.items() if isinstance(v, Boolean)]
    assert s.get_boolean(bools) == [bool(s.vars[vr].getter()) for vr in bools]
    with pytest.raises(TypeError):
        s.get_boolean([next(vr for vr, v in s.vars.items() if isinstance(v, Real))])


def test_no_snapshot_for_a_no_op_step_and_rollback_for_the_plant():
    assert not make(SDREController)._step_changes_state
    p = make(RelativeMotionPlant)
    assert p._step_changes_state
    vr = {v.name: k for k, v in p.vars.items()}
    before = p.c.plant.get_state()
    p.set_real([vr["F[1]"]], [1e30])  # diverges within the step: the step fails
    assert not p.do_step(0.0, 10.0)
    after = p.c.plant.get_state()
    assert all(np.array_equal(a, b) for a, b in zip(before, after))
