"""Faults mid-run: an FMU that starts returning NaN ends the run cleanly, with the results so far saved."""

import csv
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]

NAN_ACTUATOR = '''
    import math

    from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


    class NanActuator(Fmi2Slave):
        """Passes tau_cmd through as tau, and outputs NaN torques once the time reaches 1 s."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.t = 0.0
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

        def do_step(self, current_time, step_size):
            self.t = current_time + step_size
            for i in (1, 2, 3):
                self.vals[f"tau[{i}]"] = math.nan if self.t >= 1.0 - 1e-9 else self.vals[f"tau_cmd[{i}]"]
            return True
'''


@pytest.fixture(scope="module")
def nan_fmu(tmp_path_factory):
    d = tmp_path_factory.mktemp("nan")
    script = d / "NanActuator.py"
    script.write_text(textwrap.dedent(NAN_ACTUATOR))
    pythonfmu = os.path.join(os.path.dirname(sys.executable), "pythonfmu")
    p = subprocess.run([pythonfmu, "build", "-f", str(script), "-d", str(d)], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    return d / "NanActuator.fmu"


def test_nan_output_mid_run_ends_the_run_cleanly(fmu_dir, nan_fmu, tmp_path):
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", "paper-attitude-thrusters", "--stop-time", "2",
                        "--step", "0.1", "--algorithm", "jacobi", "--replace", f"actuator={nan_fmu}", "--out",
                        str(out), "--quiet", "--no-plots", "--fmu-dir", str(fmu_dir)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300, env=dict(os.environ, MPLBACKEND="Agg"))
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stdout + p.stderr
    # the plant refuses the NaN input: the message names the component, the call, the input and the time
    assert "plant" in p.stderr and "fmi2DoStep" in p.stderr and "tau[1]" in p.stderr and "nan" in p.stderr
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    t = [float(r["time"]) for r in rows]
    assert t[0] == 0.0 and 0.9 < t[-1] < 1.2  # the results up to the fault are kept
    assert np.isnan(float(rows[-1]["actuator.tau[1]"]))  # including the NaN that caused it
    assert all(np.isfinite(float(r["plant.w[1]"])) for r in rows)  # the plant's state was never corrupted
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["status"] == "failed" and "tau[1]" in doc["error"]
