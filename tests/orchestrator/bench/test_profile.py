"""The bench's profile item (tiny runs, no timing assertions): every part is found, the parts add up, the
timers change nothing and are removed afterwards."""

import math

import pytest

from orchestrator.bench import profile


@pytest.fixture(scope="module")
def rows(fmu_dir):
    return profile.bench_profile(fmu_dir=str(fmu_dir), scenarios={"docking-6dof": 0.2, "paper-position": 50.0})


@pytest.mark.parametrize("case", ["docking-6dof", "paper-position"])
def test_every_part_of_a_shipped_run_is_timed(rows, case):
    parts = {r["impl"]: r for r in rows if r["case"] == case}
    for p in ("master", "FMI crossing", "FMU slave layer", "RelativeMotionPlant: integrator",
              "RelativeMotionPlant: rhs", "RelativeMotionPlant: outputs", "SDREController: SDC build",
              "SDREController: Riccati solve", "recorder", "recorder: CSV", "metrics", "set-up", "total", "untimed"):
        assert p in parts, p
        assert parts[p]["us_per_step"] > 0.0 or p == "untimed", p  # a part found is a part timed
    assert parts["total"]["steps"] == 5
    # at least one right-hand side per integrator call (7 per Dormand-Prince substep, the FSAL stage reused)
    assert parts["RelativeMotionPlant: rhs"]["calls_per_step"] >= 7 * parts["RelativeMotionPlant: integrator"][
        "calls_per_step"] / 2
    assert parts["FMI crossing"]["calls_per_step"] > 10  # the connections and the recorder's reads
    assert parts["FMI crossing"]["us_per_step"] > 0.0
    total = sum(r["us_per_step"] for p, r in parts.items() if p not in ("total", "untimed"))
    assert math.isclose(total, parts["total"]["us_per_step"], rel_tol=1e-6)


def test_the_timers_are_removed_and_change_nothing(fmu_dir, tmp_path):
    from fmus import slave
    from models import integrate
    from orchestrator.engine import execution

    originals = (slave.ComponentSlave._fmi, integrate.DormandPrince.integrate, execution.Execution._loop)
    profile._run("docking-6dof", 0.2, str(fmu_dir), str(tmp_path / "a"))
    timers = profile.Timers()
    with profile.patched(timers):
        assert execution.Execution._loop is not originals[2]
        profile._run("docking-6dof", 0.2, str(fmu_dir), str(tmp_path / "b"))
    assert (slave.ComponentSlave._fmi, integrate.DormandPrince.integrate, execution.Execution._loop) == originals
    assert (tmp_path / "a" / "results.csv").read_bytes() == (tmp_path / "b" / "results.csv").read_bytes()
    assert timers.count["RelativeMotionPlant: rhs"] > 0  # the FMUs' own copy of models was timed
    assert sum(timers.calls.values()) > 0


def test_timer_calibration_is_a_small_positive_cost():
    t = profile.Timers()
    assert 0.0 < t.calibrate(2000) < 1e-4
