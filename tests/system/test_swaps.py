"""Component swaps: drop-in alternatives through --replace and --set, and what they change."""

import numpy as np
import pytest

from orchestrator.run import run_system


def run(tmp_path, name, tag, **kw):
    out = run_system(name, out_dir=str(tmp_path / tag), fmu_dir=kw.pop("fmu_dir"), progress=False, plots=False,
                     **kw)
    assert out.result.status == "completed", out.result.error
    return out


def rvec(out):
    return np.column_stack([out.columns[f"plant.r[{i}]"] for i in (1, 2, 3)])


SMALL_CIRCULAR = ["plant.apogee_altitude=500e3", "plant.theta0=0", "plant.r0[1]=100", "plant.r0[2]=-50",
                  "plant.r0[3]=20", "plant.v0[2]=0"]


def test_lqr_differs_from_sdre_on_table1_and_agrees_on_a_small_circular_case(fmu_dir, tmp_path):
    d = str(fmu_dir)
    sdre = run(tmp_path, "paper-position", "sdre", fmu_dir=d)
    lqr = run(tmp_path, "paper-position", "lqr", fmu_dir=d, replaces=["controller=LQRController"])
    big = np.abs(rvec(sdre) - rvec(lqr)).max()
    print(f"\nTable 1: SDRE {sdre.metrics['force_effort_kNs']:.1f} kN.s, LQR {lqr.metrics['force_effort_kNs']:.1f} "
          f"kN.s; max |dr| {big:.3g} m")
    assert big > 1e4  # thousands of km on an ellipse: the linear design is measurably different
    assert abs(lqr.metrics["force_effort_kNs"] - sdre.metrics["force_effort_kNs"]) > 10.0
    s2 = run(tmp_path, "paper-position", "sdre-small", fmu_dir=d, sets=SMALL_CIRCULAR, stop_time=3000.0)
    l2 = run(tmp_path, "paper-position", "lqr-small", fmu_dir=d, sets=SMALL_CIRCULAR, stop_time=3000.0,
             replaces=["controller=LQRController"])
    small = np.abs(rvec(s2) - rvec(l2)).max()
    print(f"100 m on a circle: max |dr| {small:.3g} m")
    assert small < 1e-3 * 112.0  # agree closely: SDRE at small states is the LQR of the CW model


def test_thrusters_and_wheels(fmu_dir, tmp_path):
    d = str(fmu_dir)
    thr = run(tmp_path, "paper-attitude-hr0610", "thr", fmu_dir=d, replaces=["actuator=ThrusterActuator"])
    hr0610 = run(tmp_path, "paper-attitude-hr0610", "hr0610", fmu_dir=d)
    hr12 = run(tmp_path, "paper-attitude-hr0610", "hr12", fmu_dir=d, sets=["actuator.preset=HR12"])
    w = lambda o: np.column_stack([o.columns[f"plant.w[{i}]"] for i in (1, 2, 3)])  # noqa: E731
    assert np.abs(w(thr) - w(hr0610)).max() < 1e-9            # agree closely (identical here)
    assert np.abs(hr12.columns["actuator.tau[1]"]).max() == pytest.approx(0.2)  # HR12 saturates
    print(f"\nthrusters vs HR0610: max |dw| {np.abs(w(thr) - w(hr0610)).max():.3g} rad/s; settling: thrusters "
          f"{thr.metrics['settling_time_s']:.2f} s, HR0610 {hr0610.metrics['settling_time_s']:.2f} s, "
          f"HR12 {hr12.metrics['settling_time_s']:.2f} s")
    assert hr12.metrics["settling_time_s"] > 1.5 * hr0610.metrics["settling_time_s"]


def test_cw_and_nonlinear_translation(fmu_dir, tmp_path):
    d = str(fmu_dir)
    small = SMALL_CIRCULAR + ["controller.control_position=false"]
    nl = run(tmp_path, "paper-position", "nl", fmu_dir=d, sets=small, stop_time=3000.0)
    cw = run(tmp_path, "paper-position", "cw", fmu_dir=d, sets=small + ["plant.translation_model=1"],
             stop_time=3000.0)
    scale = np.abs(rvec(nl)).max()                             # (the free motion drifts to about 2 km)
    small_d = np.abs(rvec(nl) - rvec(cw)).max()
    print(f"\nCW vs nonlinear, 100 m on a circle, 3000 s: max |dr| {small_d:.3g} m of {scale:.4g} m")
    assert small_d < 1e-3 * scale                              # 100 m, circular: CW holds
    nl = run(tmp_path, "paper-position", "nl1", fmu_dir=d, sets=["controller.control_position=false"],
             stop_time=3000.0)
    cw = run(tmp_path, "paper-position", "cw1", fmu_dir=d,
             sets=["controller.control_position=false", "plant.translation_model=1"], stop_time=3000.0)
    big_d = np.abs(rvec(nl) - rvec(cw)).max()
    print(f"CW vs nonlinear, Table 1, 3000 s: max |dr| {big_d:.3g} m")
    assert big_d > 1e5                                         # Table 1: they diverge


def test_a_users_own_fmu_replaces_our_controller(fmu_dir, tmp_path):
    """A third-party-style FMU (a plain pythonfmu script, no code of ours) swapped in for the SDRE controller."""
    import os
    import subprocess
    import sys

    script = os.path.join(os.path.dirname(__file__), "third_party", "PDAttitudeController.py")
    out = tmp_path / "user"
    out.mkdir()
    pythonfmu = os.path.join(os.path.dirname(sys.executable), "pythonfmu")
    p = subprocess.run([pythonfmu, "build", "-f", script, "-d", str(out)], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    fmu = out / "PDAttitudeController.fmu"
    warnings = []
    pd = run_system("paper-attitude-thrusters", out_dir=str(tmp_path / "pd"), fmu_dir=str(fmu_dir), progress=False,
                    plots=False, replaces=[f"controller={fmu}"], log=warnings.append)
    assert pd.result.status == "completed", pd.result.error
    # the SDRE controller's bindings the user's FMU lacks are named and dropped, and so are the connections
    # from the system parameters to the variables it lacks (its own model of the chaser)
    assert len(warnings) == 3, warnings
    assert "control_position" in warnings[0] and "control_attitude" in warnings[0]
    assert "no parameter mass, I_C[1,1..3,3], mu for the system parameters chaser_mass, chaser_inertia, mu" \
        in warnings[1]
    # and it closes the force loop, which the SDRE controller had off in this attitude-only scenario: said
    assert warnings[2] == ("warning: controller is now PDAttitudeController.fmu; its output F[1..3] drives "
                           "plant.F[1..3], its output tau[1..3] drives actuator.tau_cmd[1..3] (the shipped "
                           "controller's position loop was off in this scenario: control_position = false, which "
                           "the new FMU does not take)"), warnings[2]
    sdre = run(tmp_path, "paper-attitude-thrusters", "sdre", fmu_dir=str(fmu_dir))
    w = np.column_stack([pd.columns[f"plant.w[{i}]"] for i in (1, 2, 3)])
    q = np.column_stack([pd.columns[f"plant.q[{i}]"] for i in (1, 2, 3)])
    assert np.abs(w[-1]).max() < 1e-4 and np.abs(q[-1]).max() < 1e-3       # the PD law brings it to rest
    assert np.abs(pd.columns["controller.tau[1]"]).max() > 0.1               # ... by its own torque
    print(f"\nsettling: PD {pd.metrics['settling_time_s']:.2f} s, SDRE {sdre.metrics['settling_time_s']:.2f} s")
    assert pd.metrics["settling_time_s"] > 1.2 * sdre.metrics["settling_time_s"]  # and measurably unlike SDRE
