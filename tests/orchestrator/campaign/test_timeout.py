"""--run-timeout: a run that hangs becomes a 'timed out' row and the campaign goes on; what killed
workers leave in the temporary folder is removed when the next campaign starts."""

import os
import subprocess
import sys
import textwrap
import time

import pytest

from orchestrator.campaign import run_campaign
from orchestrator.campaign.worker import _remove_dead_leftovers

HANGING_ACTUATOR = '''
    import time

    from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


    class HangingActuator(Fmi2Slave):
        """Passes tau_cmd through as tau, and hangs from t = hang_at on: in Python (a loop of short sleeps),
        or in native code (one long sleep) when native is true."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.hang_at = 1e9
            self.native = False
            self.vals = {f"{n}[{i}]": 0.0 for n in ("tau_cmd", "tau", "h_w") for i in (1, 2, 3)}
            for base, caus in (("tau_cmd", Fmi2Causality.input), ("tau", Fmi2Causality.output),
                               ("h_w", Fmi2Causality.output)):
                for i in (1, 2, 3):
                    n = f"{base}[{i}]"
                    kw = dict(start=0.0) if caus == Fmi2Causality.input else {}
                    self.register_variable(Real(n, causality=caus, variability=Fmi2Variability.continuous,
                                                getter=lambda n=n: self.vals[n],
                                                setter=lambda v, n=n: self.vals.__setitem__(n, v), **kw))
            self.register_variable(Boolean("saturated", causality=Fmi2Causality.output,
                                           variability=Fmi2Variability.discrete, getter=lambda: False))
            self.register_variable(Real("hang_at", causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable, start=1e9))
            self.register_variable(Boolean("native", causality=Fmi2Causality.parameter,
                                           variability=Fmi2Variability.fixed, start=False))

        def do_step(self, current_time, step_size):
            if current_time >= self.hang_at:
                if self.native:
                    time.sleep(3600)
                while True:
                    time.sleep(0.01)
            for i in (1, 2, 3):
                self.vals[f"tau[{i}]"] = self.vals[f"tau_cmd[{i}]"]
            return True
'''


@pytest.fixture(scope="module")
def hanging_fmu(tmp_path_factory):
    d = tmp_path_factory.mktemp("hang")
    script = d / "HangingActuator.py"
    script.write_text(textwrap.dedent(HANGING_ACTUATOR))
    pythonfmu = os.path.join(os.path.dirname(sys.executable), "pythonfmu")
    p = subprocess.run([pythonfmu, "build", "-f", str(script), "-d", str(d)], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    return d / "HangingActuator.fmu"


DISPERSION = '''
[[variable]]
name = "actuator.hang_at"
distribution = "uniform"
low = 0.0
high = 2.0
'''


def campaign(tmp_path, fmu_dir, hanging_fmu, native, runs=4, seed=3, **kw):
    disp = tmp_path / "hang.toml"
    disp.write_text(DISPERSION)
    sets = ["actuator.native=true"] if native else []
    t0 = time.monotonic()
    res = run_campaign("paper-attitude-thrusters", runs, seed, str(disp), str(tmp_path / "mc"), stop_time=1.0, sets=sets,
                       replaces=[f"actuator={hanging_fmu}"], fmu_dir=str(fmu_dir), progress=False, plots=False,
                       log=lambda m: None, run_timeout=2.0, algorithm="jacobi", **kw)
    return res, time.monotonic() - t0


def check(res, wall, limit):
    hang = {r["run"]: r["actuator.hang_at"] < 1.0 - 1e-9 for r in res.rows}  # hangs before the stop time
    assert 0 < sum(hang.values()) < len(hang), hang  # seed 3: some runs hang, some do not
    for r in res.rows:
        if hang[r["run"]]:
            assert r["status"] == "timed out" and "--run-timeout" in r["error"], (r["status"], r["error"])
            assert not r["success"]
        else:
            assert r["status"] == "completed", r
    assert res.complete and not res.interrupted
    assert res.summary["timed_out"] == sum(hang.values())
    assert wall < limit, wall


def test_a_hanging_run_in_python_code_times_out_in_this_process(tmp_path, fmu_dir, hanging_fmu):
    res, wall = campaign(tmp_path, fmu_dir, hanging_fmu, native=False, serial=True)
    check(res, wall, 4 * 2.0 + 30)


@pytest.mark.slow
def test_a_run_stuck_in_native_code_ends_its_worker_and_the_campaign_goes_on(tmp_path, fmu_dir, hanging_fmu):
    res, wall = campaign(tmp_path, fmu_dir, hanging_fmu, native=True, workers=2)
    check(res, wall, 4 * (2.0 + 10.0) + 60)


@pytest.mark.slow
def test_the_run_queued_behind_a_stuck_one_on_its_worker_is_not_a_victim(tmp_path, fmu_dir, hanging_fmu):
    """One worker: run 0 sticks in native code and its worker is killed with run 1 already sent to it; run 1 is
    done again on the new worker process and completes (seed 20: only run 0 hangs)."""
    res, wall = campaign(tmp_path, fmu_dir, hanging_fmu, native=True, runs=3, seed=20, workers=1)
    assert [r["status"] for r in res.rows] == ["timed out", "completed", "completed"], [r["error"] for r in res.rows]
    check(res, wall, 3 * (2.0 + 10.0) + 60)


def test_leftovers_of_dead_workers_are_removed_and_live_ones_kept(tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    mine, theirs = os.getpid(), dead.pid
    names = ["rdv_mc_run_{}_abc", "rdv_system_{}_x1", "rdv_ssp_{}_y2", "rdv_dask_{}_z3"]
    for pid in (mine, theirs):
        for n in names:
            (tmp_path / n.format(pid)).mkdir()
            (tmp_path / n.format(pid) / "results.csv").write_text("x")
        (tmp_path / f"rdv-montecarlo-0123456789abcdef0123-{pid}.ssp").write_bytes(b"PK")
    (tmp_path / "unrelated_1").mkdir()
    (tmp_path / f"rdv_other_{theirs}_q").mkdir()  # not a name of ours that carries a process id
    _remove_dead_leftovers()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [n.format(mine) for n in names] + [f"rdv-montecarlo-0123456789abcdef0123-{mine}.ssp", "unrelated_1",
                                           f"rdv_other_{theirs}_q"])
