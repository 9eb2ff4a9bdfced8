"""The FMU binary's direct calls of every step (fmi2GetReal, fmi2SetReal, fmi2GetBoolean, fmi2DoStep straight to
the slave's methods, the value references' tuples remembered): the values of single-variable reads, whatever the
order and however many distinct reference arrays; failures as before."""

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from orchestrator.engine import FMUCallError, FMUInstance


@pytest.fixture
def plant(fmu_dir):
    inst = FMUInstance(fmu_dir / "RelativeMotionPlant.fmu", "plant")
    inst.initialize(0.0, 100.0)
    yield inst
    inst.free()


def test_reads_of_many_distinct_reference_arrays_give_each_variable_its_own_value(plant):
    outs = [v.valueReference for v in plant.md.modelVariables if v.causality == "output"]
    single = {vr: plant.get_real([vr])[0] for vr in outs}
    rng = np.random.default_rng(11)
    orders = [list(map(int, rng.permutation(outs)[: 3 + i % 5])) for i in range(40)]  # more than the binary keeps
    for _ in range(3):
        for vrs in orders:
            assert plant.get_real(vrs) == [single[vr] for vr in vrs]
    assert plant.get_real([]) == []


def test_sets_steps_and_boolean_reads_through_the_direct_calls(fmu_dir, plant):
    F = [plant.variables[f"F[{i}]"].valueReference for i in (1, 2, 3)]
    v = [plant.variables[f"v[{i}]"].valueReference for i in (1, 2, 3)]
    plant.set_real(F, [10.0, 0.0, 0.0])
    plant.set_real(F[::-1], [0.0, 0.0, 10.0])  # the same length, other references: F[1] = 10 still
    plant.do_step(0.0, 1.0)
    free = FMUInstance(fmu_dir / "RelativeMotionPlant.fmu", "free")  # the same plant without the force
    try:
        free.initialize(0.0, 100.0)
        free.do_step(0.0, 1.0)
        dv = plant.get_real(v)[0] - free.get_real(v)[0]
    finally:
        free.free()
    assert dv == pytest.approx(10.0 / 1000.0, rel=1e-3)  # 10 N on 1000 kg for 1 s
    plant.set_real([F[0]], [float("nan")])
    with pytest.raises(FMUCallError, match=r"fmi2DoStep returned error at t = 1.0\n.*input F\[1\] = nan is not finite"):
        plant.do_step(1.0, 1.0)
    act = FMUInstance(fmu_dir / "ReactionWheelActuator.fmu", "actuator")
    try:
        act.initialize(0.0, 10.0)
        sat = act.variables["saturated"].valueReference
        cmd = [act.variables[f"tau_cmd[{i}]"].valueReference for i in (1, 2, 3)]
        assert act.get_boolean([sat]) == [False]
        act.set_real(cmd, [100.0, 0.0, 0.0])  # beyond the wheels' torque: saturated
        assert act.get_boolean([sat, sat]) == [True, True]
    finally:
        act.free()


def test_a_failing_read_is_an_fmi_error_with_its_message(plant):
    with pytest.raises(FMICallException):
        plant.get_real([987654])
    # refused by the binary before the slave is called: the call and the reference named
    assert any("fmi2GetReal: value reference 987654 is not a variable of this FMU" in m for _, _, m in plant.log)
