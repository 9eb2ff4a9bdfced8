"""Long runs and determinism: ten target orbits through the FMUs, and the same command twice.

* The plant FMU alone, uncontrolled, over ten orbits of the elliptic Table 1
  target orbit (124 200 s in 600 s communication steps), against both
  spacecraft propagated inertially (two-body, DOP853 at rtol 1e-13): metres,
  on a separation of thousands of kilometres.
* The docked state held for ten orbits of a low circular orbit by the full
  6-DOF loop (plant, SDRE controller, HR0610 wheels), starting docked.
* ``rendezvous run`` twice: bitwise-identical ``results.csv``.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from models.plant import PlantParams
from orchestrator.engine import FMUInstance
from orchestrator.run import run_system
from tests.models.test_relative_truth import inertial_truth, table1

ROOT = Path(__file__).resolve().parents[2]


def test_plant_fmu_over_ten_orbits_matches_inertial_truth(fmu_dir):
    orbit = PlantParams().orbit
    H = 600.0
    n = int(10 * orbit.period // H)
    times = np.arange(n + 1) * H
    rho0, v0 = table1()
    truth = inertial_truth(orbit, rho0, v0, times)
    names = [f"r[{i}]" for i in (1, 2, 3)] + [f"v[{i}]" for i in (1, 2, 3)]
    got = []
    with FMUInstance(fmu_dir / "RelativeMotionPlant.fmu", "plant", logging_on=False) as inst:
        inst.initialize(0.0, times[-1])
        for k in range(n + 1):
            x = inst.get(names)
            got.append([x[nm] for nm in names])
            if k < n:
                inst.do_step(k * H, H)  # raises FMUCallError if the step fails
    got = np.array(got)
    err = np.linalg.norm(got[:, 0:3] - truth[:, 0:3], axis=1)
    sep = np.linalg.norm(truth[:, 0:3], axis=1)
    print(f"\nplant FMU, 10 orbits ({times[-1]:.0f} s, {n} steps of {H:g} s): max position error {err.max():.3f} m "
          f"on separations up to {sep.max() / 1e3:.0f} km; final {err[-1]:.3f} m")
    assert err.max() < 5.0  # metres over ten orbits


@pytest.mark.slow
def test_docked_state_is_held_for_ten_orbits(fmu_dir, tmp_path):
    """Start docked on a 500 km circular orbit (1 cm off, at rest) under the paper's 1e-4 disturbances
    (N on every axis, N.m on every axis): the loop keeps it docked for 10 orbits."""
    sets = ["plant.apogee_altitude=500e3", "plant.theta0=0", "plant.r0[1]=0.01", "plant.r0[2]=-0.01",
            "plant.r0[3]=0.005", "plant.v0[1]=0", "plant.v0[2]=0", "plant.v0[3]=0"]
    sets += [f"plant.{d}[{i}]=1e-4" for d in ("F_dist", "tau_dist") for i in (1, 2, 3)]
    period = PlantParams(apogee_altitude=500e3).orbit.period
    step = 2.0
    stop = step * int(10 * period // step)
    out = run_system("docking-6dof", out_dir=str(tmp_path / "docked"), stop_time=stop, step=step, sets=sets,
                     fmu_dir=str(fmu_dir), progress=False, plots=False, decimation=50)
    assert out.result.status == "completed", out.result.error
    c = out.columns
    rng = np.sqrt(sum(c[f"plant.r[{i}]"] ** 2 for i in (1, 2, 3)))
    spd = np.sqrt(sum(c[f"plant.v[{i}]"] ** 2 for i in (1, 2, 3)))
    q_err = np.sqrt(sum(c[f"plant.q[{i}]"] ** 2 for i in (1, 2, 3)))
    print(f"\ndocked for 10 orbits ({stop:.0f} s): max range {rng.max():.2e} m, max speed {spd.max():.2e} m/s, "
          f"max attitude error {2 * np.degrees(q_err.max()):.2e} deg")
    assert c["time"][-1] == stop
    assert rng.max() < 0.05 and spd.max() < 1e-3  # the docking criterion, all the way
    assert q_err.max() < 1e-3
    assert rng[len(rng) // 2:].max() > 0  # (the disturbance does act)


def test_same_command_twice_gives_identical_results(fmu_dir, tmp_path):
    outs = []
    for tag in ("a", "b"):
        out = tmp_path / tag
        p = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", "docking-6dof", "--stop-time", "20",
                            "--out", str(out), "--quiet", "--no-plots", "--fmu-dir", str(fmu_dir)],
                           cwd=ROOT, capture_output=True, text=True, timeout=600,
                           env=dict(os.environ, MPLBACKEND="Agg"))
        assert p.returncode == 0, p.stderr
        outs.append((out / "results.csv").read_bytes())
    assert len(outs[0]) > 10000 and outs[0] == outs[1]
