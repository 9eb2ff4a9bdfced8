"""The FMI 3.0 FMUs (this project's native binary) in other hosts, against the FMI 2.0 FMUs of the same build.

* Ecos' native ``ecos`` program (C++, started by :func:`orchestrator.interop.run_ecos_cli` with an empty
  environment: no ``LD_PRELOAD``, no ``PYTHONPATH``): the FMI 3.0 plant alone, and a packed FMI 3.0 system
  (``rendezvous pack ... --fmi-version 3``), print the same CSV text as their FMI 2.0 builds, but for two
  things of Ecos' own:

  - the FMI 3.0 run has one more column per component, ``<component>::time[REAL]``: the FMI 3.0
    independent variable ``time`` (FMI 2.0 has none);
  - Ecos 0.7.2 prints (and ``ecospy``'s ``get_string`` returns) an FMI 3.0 String variable as an
    empty string: the actuator's ``preset`` is ``HR12`` with FMI 2.0 and empty with FMI 3.0. The FMU
    is not the cause: under gdb, every ``fmi3GetString`` call Ecos makes on it returns ``fmi3OK``
    with the string set (``HR0610`` or ``HR12``), and fmpy reads it back; Ecos loses it after the
    call. The binding ``preset = HR12`` itself is applied (the wheel torque is limited to 0.2 N.m in
    both runs, and every number is the same).

  The program also prints ``Function "fmi3GetVersion" is not provided by this FMU.`` on stdout for
  every FMI 3.0 FMU: Ecos fills its model description with fmi4c's ``fmi3_getVersion`` before fmi4c has
  loaded the FMU's library, so fmi4c's placeholder answers (the binary exports ``fmi3GetVersion``; the
  line comes before fmi4c's own ``Loading FMI version 3...``).
  With fewer than 10 steps the program dies of SIGFPE (exit 136), with either FMI version, before
  it steps: every run here has at least 10 steps. And it ends a run to 2.0 s in steps of 0.04 s after
  49 steps (the rounding of its time), with both versions.
* ``ecospy`` (Ecos in this process, :func:`orchestrator.interop.run_ecos`): the packed FMI 3.0 system gives
  bit for bit the values of the packed FMI 2.0 system.
* ``fmpy simulate`` (fmpy's command line; it prints every value with 17 significant digits): each FMI 3.0
  FMU alone writes a CSV byte-identical to its FMI 2.0 build's.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator import interop
from orchestrator.system import load_system, pack

from ..orchestrator.test_interop import needs

FMUS = ("RelativeMotionPlant", "SDREController", "ReactionWheelActuator", "LQRController", "ThrusterActuator")
#: the packed system: the HR12 wheels (a String binding, preset = HR12, and a 0.2 N.m torque limit), attitude
#: loop closed; 50 steps of 0.04 s (49 in the Ecos program)
SCENARIO, STOP = "paper-attitude-hr12", 2.0
QUIET = dict(log=lambda m: None)


def _csv(path):
    """Header fields and rows (lists of field texts) of a CSV Ecos wrote (fields separated by ", ")."""
    lines = [ln.rstrip("\n") for ln in Path(path).read_text().splitlines() if ln.strip()]
    return lines[0].split(", "), [ln.split(", ") for ln in lines[1:]]


def ecos_program_csv(path, stop, step, variables, workdir):
    """Run ``ecos simulate`` on ``path`` (an ``.fmu`` or ``.ssp``) with an empty environment; its CSV, parsed.

    Through :func:`orchestrator.interop.run_ecos_cli`, which fails on a non-zero exit (a crash) or an FMU's
    start-up failure; ``variables`` must be columns of the CSV.
    """
    os.makedirs(workdir)
    tr = interop.run_ecos_cli(str(path), stop, step, variables, workdir=str(workdir))
    # t = 0 and every step, but Ecos may stop one step early (2.0 s in steps of 0.04 s: 49 steps)
    assert len(tr.columns["time"]) >= int(round(stop / step))
    (csv,) = [f for f in os.listdir(workdir) if f.endswith(".csv")]
    return _csv(Path(workdir) / csv)


def without_fmi3_time(fmi2, fmi3, components):
    """The FMI 3.0 CSV without its ``<component>::time[REAL]`` columns, after checking they are its only extras."""
    (h2, _), (h3, rows3) = fmi2, fmi3
    extra = [h for h in h3 if h not in h2]
    assert sorted(extra) == sorted(f"{c}::time[REAL]" for c in components)
    keep = [i for i, h in enumerate(h3) if h not in extra]
    return [h3[i] for i in keep], [[r[i] for i in keep] for r in rows3]


@needs("ecos-cli")
def test_ecos_program_runs_the_fmi3_plant_alone_and_prints_the_fmi2_csv(fmu_dir, fmu3_dir, tmp_path):
    """The plant alone (zero forces and torques, its own start values), 10 steps of 10 s: the same text."""
    runs = {v: ecos_program_csv(d / "RelativeMotionPlant.fmu", 100.0, 10.0, ["instance.r[1]"], tmp_path / f"fmi{v}")
            for v, d in ((2, fmu_dir), (3, fmu3_dir))}
    header, rows = without_fmi3_time(runs[2], runs[3], ["instance"])
    assert header == runs[2][0]
    assert rows == runs[2][1]
    r1 = header.index("instance::r[1][REAL]")
    assert rows[-1][r1] != rows[0][r1]  # the plant moved (a frozen plant would also agree)


@pytest.fixture(scope="module")
def packed(fmu_dir, fmu3_dir, tmp_path_factory):
    """``{2: ssp, 3: ssp}``: the scenario packed with the FMI 2.0 and with the FMI 3.0 FMUs (as `rendezvous pack
    --fmi-version 2/3` writes it), and the Real outputs of its components."""
    root = tmp_path_factory.mktemp("fmi3_packed")
    ssp = {v: pack(SCENARIO, root / f"{SCENARIO}-fmi{v}.ssp", str(d), fmi_version=v, **QUIET)
           for v, d in ((2, fmu_dir), (3, fmu3_dir))}
    with load_system(ssp[3], fmu_dir=str(fmu3_dir), **QUIET) as system:
        mds = system.model_descriptions
        step = system.spec.step
        assert {md.fmiVersion for md in mds.values()} == {"3.0"}
    with load_system(ssp[2], fmu_dir=str(fmu_dir), **QUIET) as system:
        assert {md.fmiVersion for md in system.model_descriptions.values()} == {"2.0"}
    return ssp, step, interop.real_outputs(mds)


@needs("ecos-cli")
def test_packed_fmi3_system_in_the_ecos_program_prints_the_fmi2_csv(packed, tmp_path):
    """Every number printed the same; the only other difference is Ecos' empty FMI 3.0 String (module docstring)."""
    ssp, step, variables = packed
    runs = {v: ecos_program_csv(ssp[v], STOP, step, variables, tmp_path / f"fmi{v}") for v in (2, 3)}
    header, rows = without_fmi3_time(runs[2], runs[3], ["plant", "controller", "actuator"])
    h2, rows2 = runs[2]
    assert header == h2 and len(rows) == len(rows2) >= int(round(STOP / step))
    differ = {h2[i] for a, b in zip(rows2, rows) for i in range(len(h2)) if a[i] != b[i]}
    assert differ <= {"actuator::preset[STR]"}, differ
    preset = h2.index("actuator::preset[STR]")
    assert {r[preset] for r in rows2} == {"HR12"}  # the binding, as Ecos prints it for FMI 2.0
    assert {r[preset] for r in rows} <= {"HR12", ""}  # "": Ecos 0.7.2's FMI 3.0 String
    # the texts are equal but for that column
    assert [r[:preset] + r[preset + 1:] for r in rows] == [r[:preset] + r[preset + 1:] for r in rows2]
    tau = h2.index("actuator::tau[1][REAL]")
    assert max(abs(float(r[tau])) for r in rows2) == 0.2  # the HR12 limit: the bindings were applied
    w = h2.index("plant::w[1][REAL]")
    assert len({r[w] for r in rows2}) > 10  # the loop acts


@needs("ecos")
def test_packed_fmi3_system_in_ecospy_equals_fmi2_bit_for_bit(packed):
    ssp, step, variables = packed
    runs = {v: interop.run_ecos(ssp[v], STOP, step, variables).columns for v in (2, 3)}
    assert list(runs[3]) == list(runs[2]) and len(runs[2]) == len(variables) + 1
    differ = [k for k in runs[2] if not np.array_equal(np.asarray(runs[2][k]).view(np.uint64),
                                                         np.asarray(runs[3][k]).view(np.uint64))]
    assert differ == []
    assert len(runs[2]["time"]) == int(round(STOP / step)) + 1
    assert np.max(np.abs(runs[2]["actuator.tau[1]"])) == 0.2 and np.ptp(runs[2]["plant.w[1]"]) > 0


@needs("fmpy")
@pytest.mark.parametrize("name", FMUS)
def test_each_fmi3_fmu_alone_in_the_fmpy_command_writes_the_fmi2_csv(fmu_dir, fmu3_dir, tmp_path, name):
    """``fmpy simulate X.fmu --stop-time 2`` (each FMU with its start values): the same bytes for both versions."""
    fmpy = os.path.join(os.path.dirname(sys.executable), "fmpy")
    out = {v: tmp_path / f"{name}-fmi{v}.csv" for v in (2, 3)}
    procs = {v: subprocess.Popen([fmpy, "simulate", str(d / f"{name}.fmu"), "--stop-time", "2",
                                  "--output-file", str(out[v])], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 text=True)
             for v, d in ((2, fmu_dir), (3, fmu3_dir))}  # both at once: two cores
    for v, p in procs.items():
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, f"FMI {v}.0: {err}"
    text = out[3].read_text()
    lines = text.splitlines()
    assert len(lines) >= 3 and lines[0].startswith('"time"') and "nan" not in text.lower()
    assert out[3].read_bytes() == out[2].read_bytes()
