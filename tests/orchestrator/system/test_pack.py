"""`rendezvous pack`: a standard SSP archive that this master, and fmpy, run."""

import zipfile

import numpy as np

from orchestrator.run import run_system
from orchestrator.system import pack


def test_packed_ssp_runs_like_the_scenario(fmu_dir, tmp_path):
    ssp = pack("paper-attitude-hr12", tmp_path / "hr12.ssp", str(fmu_dir), log=lambda m: None)
    names = zipfile.ZipFile(ssp).namelist()
    assert names[0] == "SystemStructure.ssd"
    assert sorted(names[1:]) == ["resources/ReactionWheelActuator.fmu", "resources/RelativeMotionPlant.fmu",
                                 "resources/SDREController.fmu"]
    a = run_system(ssp, out_dir=str(tmp_path / "a"), stop_time=2.0, fmu_dir=str(fmu_dir), progress=False,
                   plots=False)
    b = run_system("paper-attitude-hr12", out_dir=str(tmp_path / "b"), stop_time=2.0, fmu_dir=str(fmu_dir),
                   progress=False, plots=False)
    assert (tmp_path / "a" / "results.csv").read_bytes() == (tmp_path / "b" / "results.csv").read_bytes()
    # the bindings are in the archive: the packed actuator is the HR12 (0.2 N.m)
    assert np.abs(a.columns["actuator.tau[1]"]).max() == 0.2


def test_packed_ssp_runs_in_fmpy(fmu_dir, tmp_path):
    """fmpy's own SSP runner takes the archive (it ignores parameter bindings and adds up its time)."""
    from fmpy.ssp.simulation import simulate_ssp

    ssp = pack("paper-attitude-thrusters", tmp_path / "thr.ssp", str(fmu_dir), log=lambda m: None)
    r = simulate_ssp(ssp, stop_time=1.0, step_size=0.04)
    assert len(r) > 20 and np.all(np.isfinite(r["plant.w[1]"]))
    assert abs(r["plant.w[2]"][0] - np.radians(0.5)) < 1e-12  # Table 2 start
    assert abs(r["plant.w[2]"][-1]) < abs(r["plant.w[2]"][0])  # and the controller acts
