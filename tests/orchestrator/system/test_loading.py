"""Loading a system: typed values made once, and a System that owns (and removes) every folder it makes."""

import os
import tempfile

import pytest

from models.plant import PlantParams
from orchestrator.engine import Execution
from orchestrator.results.recorder import Recorder
from orchestrator.results import loops
from orchestrator.system import ParameterValue, SystemSpecError, load_system, pack
from orchestrator.system import validation as validate_module


@pytest.fixture
def tmp_root(tmp_path, monkeypatch):
    """An empty temporary folder as the process's temporary folder."""
    d = tmp_path / "tmp"
    d.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(d))
    return d


def test_set_and_binding_values_are_typed_once_where_they_are_checked(fmu_dir, monkeypatch):
    calls = []
    real = validate_module.convert

    def counting(var, text, where):
        calls.append((where, text))
        return real(var, text, where)

    monkeypatch.setattr(validate_module, "convert", counting)
    sets = ["plant.chaser_mass=1100", "controller.wheels=TRUE", "plant.w0[1]=0.01", "plant.chaser_mass=1200"]
    with load_system("paper-attitude-thrusters", sets, fmu_dir=str(fmu_dir), allow_mismatch=True) as system:
        bindings = sum(len(c.parameters) for c in system.components.values())
        system_bindings = sum(p.value is not None for p in system.spec.parameters.values())
        assert system_bindings == 11  # chaser_mass, chaser_inertia[1,1..3,3], mu
        # each value once, when validated (a system parameter's once, however many variables it is connected to)
        assert len(calls) == bindings + system_bindings + len(sets)
        v = system.values["plant"]["chaser_mass"]
        assert v == ParameterValue("plant", "chaser_mass", 1200.0, "Real", "--set")  # the last --set wins
        assert system.values["controller"]["wheels"].value is True
        assert type(system.values["plant"]["w0[1]"].value) is float
        # every binding of the SSD, typed as its SSP type says
        python = {"Real": float, "Integer": int, "Enumeration": int, "Boolean": bool, "String": str}
        for comp in system.components.values():
            for name, par in comp.parameters.items():
                pv = system.values[comp.name][name]
                assert pv.origin.endswith((".ssd", ".ssv")) and type(pv.value) is python[par.type], (comp.name, name, pv)
        # and the system parameters' values, given to every variable connected to them
        for pc in system.spec.parameter_connections:
            pv = system.values[pc.component][pc.variable]
            if (pc.component, pc.variable) != ("plant", "chaser_mass"):
                assert pv.origin.endswith(f"system parameter {pc.parameter}") and type(pv.value) is float, pv
        # running makes no conversion at all: the engine sets the typed values
        calls.clear()
        res = Execution(system, stop_time=0.2, observers=[Recorder()]).run()
        assert res.status == "completed" and calls == []


def test_the_values_the_results_read_are_the_typed_ones(fmu_dir):
    with load_system("paper-position", ["plant.chaser_mass=1100"], fmu_dir=str(fmu_dir)) as system:
        closed = loops(system)
    assert closed["mass"] == 1100.0
    assert closed["position"] is True and closed["attitude"] is False
    # the orbit from the FMU's start values, against the model's own defaults
    orbit = PlantParams().orbit
    assert closed["orbit"]["mu"] == orbit.mu
    a = (closed["orbit"]["perigee_altitude"] + closed["orbit"]["apogee_altitude"]) / 2 + closed["orbit"]["earth_radius"]
    assert a == pytest.approx(orbit.a, rel=1e-15)


def test_a_system_removes_its_unpacked_archive_and_extracted_fmus(fmu_dir, tmp_path, tmp_root):
    ssp = pack("paper-attitude-hr12", tmp_path / "hr12.ssp", str(fmu_dir), log=lambda m: None)
    assert os.listdir(tmp_root) == []
    with load_system(str(ssp), fmu_dir=str(fmu_dir)) as system:
        assert os.listdir(tmp_root)  # the unpacked archive
        for _ in range(2):  # the FMUs are extracted once and reused by every execution
            res = Execution(system, stop_time=0.2, observers=[Recorder()]).run()
            assert res.status == "completed", res.error
        assert len(system._unzipped) == 3
    assert os.listdir(tmp_root) == []


def test_no_folder_is_left_when_loading_fails_or_the_block_raises(fmu_dir, tmp_path, tmp_root):
    ssp = pack("paper-attitude-hr12", tmp_path / "hr12.ssp", str(fmu_dir), log=lambda m: None)
    with pytest.raises(SystemSpecError, match="no variable 'nosuch'"):
        load_system(str(ssp), ["plant.nosuch=1"], fmu_dir=str(fmu_dir))
    assert os.listdir(tmp_root) == []
    with pytest.raises(RuntimeError, match="in the block"):
        with load_system(str(ssp), fmu_dir=str(fmu_dir)) as system:
            system.unzipdir("plant")
            raise RuntimeError("in the block")
    assert os.listdir(tmp_root) == []


def test_a_vector_is_set_whole_and_each_element_typed(fmu_dir):
    with load_system("paper-attitude-thrusters", ["plant.w0=[0.01, -0.02, 3e-3]",
                                                  "plant.I_C=[[500,0,0],[0,520,0],[0,0,540]]"],
                     fmu_dir=str(fmu_dir)) as system:
        v = system.values["plant"]
        assert [v[f"w0[{i}]"].value for i in (1, 2, 3)] == [0.01, -0.02, 3e-3]
        assert [v[f"I_C[{i},{j}]"].value for i in (1, 2, 3) for j in (1, 2, 3)] == [500, 0, 0, 0, 520, 0, 0, 0, 540]
        assert all(v[f"w0[{i}]"].origin == "--set" for i in (1, 2, 3))
