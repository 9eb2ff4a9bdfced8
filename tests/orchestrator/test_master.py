"""The master: execution order, initialisation, recorder options, stop conditions."""

import numpy as np
import pytest

from models import paper
from models.constants import MU_EARTH
from models.plant import PlantParams
from models.sdre import SDREPositionController
from orchestrator.master import execution_order
from orchestrator.run import resolve_sources, run_system
from orchestrator.scenarios import ssd_path
from orchestrator.ssp import ConnectionSpec, SystemSpecError, read_system
from orchestrator.validate import validate


def spec_for(name, fmu_dir):
    spec = read_system(ssd_path(name))
    resolve_sources(spec, str(fmu_dir))
    return spec


def test_gauss_seidel_order_follows_the_feedthrough_graph(fmu_dir):
    spec = spec_for("paper-position", fmu_dir)
    mds = validate(spec)
    # the plant's outputs depend on its state only; the controller's and the actuator's on their inputs
    assert execution_order(spec, mds) == ["controller", "actuator", "plant"]


def test_algebraic_loop_is_reported(fmu_dir):
    spec = spec_for("paper-position", fmu_dir)
    mds = validate(spec)
    # a feedthrough cycle: controller.tau -> actuator.tau_cmd and actuator.tau -> controller
    spec.connections.append(ConnectionSpec("actuator", "tau[1]", "controller", "omegadot_T"))
    with pytest.raises(SystemSpecError, match="algebraic loop.*controller.*actuator"):
        execution_order(spec, mds)


def test_initialisation_propagates_start_values(fmu_dir, tmp_path):
    """The first recorded command is the SDRE command of the plant's initial state (not of the inputs' starts)."""
    out = run_system("paper-position", out_dir=str(tmp_path), stop_time=20.0, fmu_dir=str(fmu_dir),
                     progress=False, plots=False)
    c = out.columns
    st = PlantParams().orbit.state(0.0)
    x0 = np.array(paper.TABLE1_R0 + paper.TABLE1_V0)
    F0 = SDREPositionController(1000.0, paper.Q_position(), paper.R_position()).command(
        x0, st.r, st.omega, st.omegadot, MU_EARTH).u
    assert [c[f"controller.F[{i}]"][0] for i in (1, 2, 3)] == list(F0)
    assert c["time"][0] == 0.0 and c["plant.r[1]"][0] == paper.TABLE1_R0[0]


def test_recorder_selection_and_decimation(fmu_dir, tmp_path):
    out = run_system("paper-attitude-thrusters", out_dir=str(tmp_path), stop_time=3.0, step=0.1,
                     fmu_dir=str(fmu_dir), progress=False, plots=False, record=["plant.q[1]", "actuator.tau[2]"],
                     decimation=5)
    assert sorted(out.columns) == ["actuator.tau[2]", "plant.q[1]", "time"]
    assert np.allclose(out.columns["time"], np.arange(0, 3.01, 0.5))
    header = (tmp_path / "results.csv").read_text().splitlines()[0]
    assert header == "time,plant.q[1],actuator.tau[2]"
    with pytest.raises(SystemSpecError, match="no output 'plant.nope'"):
        run_system("paper-attitude-thrusters", out_dir=str(tmp_path / "x"), stop_time=1.0, fmu_dir=str(fmu_dir),
                   progress=False, plots=False, record=["plant.nope"])


def test_docked_stop_condition(fmu_dir, tmp_path):
    out = run_system("docking-6dof", out_dir=str(tmp_path), fmu_dir=str(fmu_dir), progress=False, plots=False,
                     stop_when_docked=True, record=["plant.range", "plant.v[1]", "plant.v[2]", "plant.v[3]"])
    assert out.result.status == "stopped"
    assert out.result.end_time < 600.0
    rng = out.columns["plant.range"]
    speed = np.linalg.norm([out.columns[f"plant.v[{i}]"] for i in (1, 2, 3)], axis=0)
    assert rng[-1] < 0.05 and speed[-1] < 1e-3                # docked at the end
    assert not (rng[-2] < 0.05 and speed[-2] < 1e-3)          # and not one step earlier
    import json

    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["status"] == "stopped" and doc["docked_at_s"] == out.result.end_time
