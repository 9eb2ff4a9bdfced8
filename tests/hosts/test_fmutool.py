"""This project's FMUs in fmu-manipulation-toolbox (PyPI ``fmu-manipulation-toolbox``, version 2.0).

* ``fmutool -input X.fmu -check``: every FMU is reported compliant with FMI 2.0, with no semantic error; every
  FMI 3.0 build (``rendezvous build --fmi-version 3``) compliant with FMI 3.0, with no semantic error.
* ``fmucontainer -container position.csv:10 -sequential``: the closed position loop of
  paper-position.ssd (SDREController, ThrusterActuator, RelativeMotionPlant, the scenario's
  connections and parameter bindings) as one container FMU, simulated with ``fmpy.simulate_fmu`` and
  compared with this project's master running the same system: the outputs agree to 1e-12 of each
  variable's largest magnitude (bit for bit before the controller's Riccati solves were warm-started:
  the container evaluates the controller in another pattern, so its warm starts differ in the last
  bits). The container steps its FMUs in the order of the FMU rules, each with the outputs just
  computed by the ones before (the master's Gauss-Seidel order controller -> actuator -> plant), and
  exposes an embedded FMU's outputs as they were after its own step: the controller's and actuator's
  outputs it reports at t_k+1 are the ones the master reports at t_k (computed from the plant at t_k).

About the toolbox's ERROR lines "Cannot expose FMI-2 array aggregate 'r' in an FMI-2 container": the
toolbox groups FMI 2.0 structured names ``r[1]``, ``r[2]``, ``r[3]`` into a virtual array port ``r``
(to link it to an FMI 3.0 array), and auto-input (its default) then tries to expose those virtual
ports as FMI 2.0 container variables, which FMI 2.0 cannot have; it skips them and keeps the scalar
elements. It is not a problem of our model descriptions (``variableNamingConvention="structured"``,
``name[i]`` and ``name[i,j]`` elements, as FMI 2.0 section 2.2.9 specifies): with every input wired by an
explicit rule (no auto-input) the toolbox logs no error at all, and with auto-input every error names
such a virtual port.
"""

import csv
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fmu_manipulation_toolbox")

from .test_fmi4j import SCENARIOS, master_rows  # noqa: E402

FMUS = ("RelativeMotionPlant", "SDREController", "ReactionWheelActuator", "LQRController", "ThrusterActuator")


def tool(name, *args, cwd=None, timeout=300):
    """Run a toolbox command (its console script beside this Python, else its entry point)."""
    exe = Path(sys.executable).parent / name
    module = {"fmutool": "fmu_manipulation_toolbox.cli.fmutool", 
              "fmucontainer": "fmu_manipulation_toolbox.cli.fmucontainer"}
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-c", f"from {module[name]} import {name}; {name}()"]
    return subprocess.run(cmd + [str(a) for a in args], capture_output=True, text=True, cwd=cwd, timeout=timeout)


def error_lines(p):
    return [ln for ln in (p.stdout + p.stderr).splitlines() if ln.startswith(("ERROR", "FATAL", "CRITICAL"))]


@pytest.mark.parametrize("name", FMUS)
def test_fmutool_check(fmu_dir, name):
    p = tool("fmutool", "-input", Path(fmu_dir) / f"{name}.fmu", "-check")
    out = p.stdout + p.stderr
    assert p.returncode == 0, out
    assert error_lines(p) == [], out
    assert "This FMU seems to be compliant with FMI-2.0." in out
    assert "No semantic error against the FMI-2 standard." in out


@pytest.mark.parametrize("name", FMUS)
def test_fmutool_check_fmi3(fmu3_dir, name):
    """The toolbox checks FMI 3.0 too: its fmi3ModelDescription.xsd, and FMI 3.0's own rules (unique value
    references, the independent variable without a start value, ``<Output>`` and ``<InitialUnknown>`` by
    value reference)."""
    p = tool("fmutool", "-input", Path(fmu3_dir) / f"{name}.fmu", "-check")
    out = p.stdout + p.stderr
    assert p.returncode == 0, out
    assert error_lines(p) == [], out
    assert "This FMU seems to be compliant with FMI-3.0." in out
    assert "No semantic error against the FMI-3 standard." in out


def test_fmutool_check_fmi3_finds_a_broken_fmi3_description(fmu3_dir, tmp_path):
    """The check above can fail: the same FMU with two variables of one value reference is reported."""
    import zipfile

    src, bad = Path(fmu3_dir) / "ThrusterActuator.fmu", tmp_path / "ThrusterActuator.fmu"
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(bad, "w", zipfile.ZIP_DEFLATED) as w:
        for info in z.infolist():
            data = z.read(info)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                assert text.count('valueReference="1" ') == 1
                data = text.replace('valueReference="1" ', 'valueReference="0" ').encode()
            w.writestr(info, data)
    p = tool("fmutool", "-input", bad, "-check")
    errors = error_lines(p)
    assert any("valueReference 0 is used by 'tau_max' and 'tau_cmd[1]'" in ln for ln in errors), p.stdout + p.stderr
    assert "No semantic error" not in p.stdout + p.stderr


# ----------------------------------------------------------------------------------------------------
# The closed position loop as a container
# ----------------------------------------------------------------------------------------------------
H, N = 10.0, 100


def container_rules(fmu_dir, auto_input: bool):
    """The rules of paper-position.ssd for fmucontainer: ``[rule, from_fmu, from_port, to_fmu, to_port]``."""
    from fmpy import read_model_description

    from orchestrator.system import read_system

    spec = read_system(SCENARIOS / "paper-position.ssd")
    fmu = {n: Path(c.source).name for n, c in spec.components.items()}
    order = ["controller", "actuator", "plant"]  # the master's Gauss-Seidel order (test_fmi4j checks it)
    rows = [["FMU", fmu[n], "", "", ""] for n in order]
    for n in order:
        for pname, p in spec.components[n].parameters.items():
            rows.append(["START", fmu[n], pname, str(p.value).lower(), ""])
    connected = set()
    for c in spec.connections:
        rows.append(["LINK", fmu[c.start_element], c.start_connector, fmu[c.end_element], c.end_connector])
        connected.add((c.end_element, c.end_connector))
    for n in ("plant", "controller", "actuator"):
        md = read_model_description(str(Path(fmu_dir) / fmu[n]))
        for v in md.modelVariables:
            if v.causality == "output":
                rows.append(["OUTPUT", fmu[n], v.name, "", f"{n}.{v.name}"])
            elif v.causality == "input" and (n, v.name) not in connected and not auto_input:
                rows.append(["INPUT", "", f"{n}.{v.name}", fmu[n], v.name])  # F_dist, tau_dist: their start, 0
    return rows


def build_container(fmu_dir, folder, auto_input=False):
    for n in ("RelativeMotionPlant", "SDREController", "ThrusterActuator"):
        shutil.copy(Path(fmu_dir) / f"{n}.fmu", folder / f"{n}.fmu")
    with open(folder / "position.csv", "w", newline="") as fh:
        w = csv.writer(fh, delimiter=";", lineterminator="\n")
        w.writerow(["rule", "from_fmu", "from_port", "to_fmu", "to_port"])
        w.writerows(container_rules(fmu_dir, auto_input))
    flags = ["-no-auto-link", "-no-auto-output"] + ([] if auto_input else ["-no-auto-input"])
    p = tool("fmucontainer", "-container", f"position.csv:{H}", "-sequential", *flags, cwd=folder)
    assert p.returncode == 0, p.stdout + p.stderr
    assert (folder / "position.fmu").exists(), p.stdout + p.stderr
    return p


def test_fmucontainer_aggregate_errors_are_only_virtual_ports(fmu_dir, tmp_path):
    p = build_container(fmu_dir, tmp_path, auto_input=True)
    errors = error_lines(p)
    assert errors, "the toolbox no longer logs the aggregate errors: update this test's docstring"
    from fmpy import read_model_description

    names = {v.name for f in ("RelativeMotionPlant", "SDREController", "ThrusterActuator")
             for v in read_model_description(str(tmp_path / f"{f}.fmu")).modelVariables}
    for ln in errors:
        assert "Cannot expose FMI-2 array aggregate" in ln, ln
        base = ln.split("'")[1].split(".")[-1]  # 'r', or 'relativemotionplant.h_w' (its id-prefixed name)
        assert f"{base}[1]" in names, ln  # a virtual port over our scalar elements, none of our own variables
    md = read_model_description(str(tmp_path / "position.fmu"))
    inputs = sorted(v.name for v in md.modelVariables if v.causality == "input")
    assert inputs == sorted(f"{b}[{i}]" for b in ("F_dist", "tau_dist") for i in (1, 2, 3))


def test_fmucontainer_position_loop_matches_master(fmu_dir, tmp_path):
    import fmpy

    p = build_container(fmu_dir, tmp_path)
    assert error_lines(p) == [], p.stdout + p.stderr
    res = fmpy.simulate_fmu(str(tmp_path / "position.fmu"), stop_time=N * H, output_interval=H,
                            fmi_type="CoSimulation")
    names, rows = master_rows(SCENARIOS / "paper-position.ssd", fmu_dir, H, N)
    m = {n: rows[:, i] for i, n in enumerate(names)}
    assert np.array_equal(res["time"], m["time"])
    assert set(res.dtype.names) == set(names)
    diffs = {}
    for name in res.dtype.names[1:]:
        a = np.asarray(res[name], dtype=float)
        b = m[name]
        if name.startswith("plant."):  # states: the same communication point
            same = np.array_equal(a.view(np.uint64), b.view(np.uint64))
            d = np.abs(a - b)
        else:  # controller and actuator outputs: the container's at t_k+1 are the master's at t_k
            same = np.array_equal(a[1:].view(np.uint64), b[:-1].view(np.uint64))
            d = np.abs(a[1:] - b[:-1])
        # to round-off: the SDRE controller's warm-started Riccati solves (models.riccati.WarmRiccati) start
        # from the solutions of the previous communication points, so a host that evaluates the controller
        # in another pattern than this master ends in other last bits (each solution within the cold
        # solver's relative residual bound, 1e-14)
        scale = float(np.nanmax(np.abs(b))) if np.any(b) else 1.0
        if not same and float(np.nanmax(d)) > 1e-12 * scale:
            diffs[name] = float(np.nanmax(d)) / scale
    assert diffs == {}, f"max difference per variable, relative to its largest magnitude: {diffs}"
    assert np.any(m["controller.F[1]"] != 0.0)
