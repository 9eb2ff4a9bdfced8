"""The bad-input catalogue: every case through the real CLI, and docs/errors.md generated from it.

Each case is a command a user might type, with the files it needs. Every one
must end with a non-zero exit status, a message that names the problem (the
file, component, variable or value), no Python traceback, no hang, and no
result files left that look like a finished run.

``python -m tests.orchestrator.test_errors_catalog`` rewrites docs/errors.md
from the messages the CLI prints; a test checks it is up to date.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "orchestrator" / "scenarios"
DOC = ROOT / "docs" / "errors.md"
NS_SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"


@dataclass
class Case:
    area: str
    what: str
    argv: list
    words: list  # every one must appear in the error output
    exit: int = 2
    files: dict = field(default_factory=dict)  # name -> text (str) or bytes, or a callable() giving either
    opts: bool = True  # add OPTS (a short stop time, no plots) to a run


def thrusters_ssd(**replace) -> str:
    text = (SCENARIOS / "paper-attitude-thrusters.ssd").read_text()
    for old, new in replace.items():
        old = old.replace("__", " ")
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def _sub(text, old, new):
    assert old in text, old
    return text.replace(old, new, 1)


def ssd_with(*pairs) -> str:
    text = (SCENARIOS / "paper-attitude-thrusters.ssd").read_text()
    for old, new in pairs:
        text = _sub(text, old, new)
    return text


def zip_bytes(members: dict) -> bytes:
    import io

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for k, v in members.items():
            z.writestr(k, v)
    return buf.getvalue()


RUN = ["run"]
OPTS = ["--stop-time", "0.4", "--quiet", "--no-plots"]
THR = "paper-attitude-thrusters"
CONN_W = 'startElement="plant" startConnector="w[1]" endElement="controller" endConnector="w[1]"'

CASES = {
    # -- the command line ------------------------------------------------------------------------
    "unknown scenario": Case("CLI", "a system that is neither a scenario nor a file", [*RUN, "no-such-scenario"],
                             ["no-such-scenario", "neither a scenario", "paper-position"]),
    "unknown subcommand option": Case("CLI", "an option the command does not have", [*RUN, THR, "--speed", "2"],
                                      ["unrecognized arguments", "--speed"]),
    "negative step": Case("CLI", "a negative communication step", [*RUN, THR, "--step", "-0.1"],
                          ["--step", "'-0.1'", "> 0"]),
    "stop time nan": Case("CLI", "a stop time that is not a number", [*RUN, THR, "--stop-time", "nan"],
                          ["--stop-time", "'nan'"]),
    "not a whole number of steps": Case("CLI", "a stop time that is not a whole number of steps",
                                        [*RUN, THR, "--step", "0.3", "--stop-time", "1"],
                                        ["whole number of steps", "0.3"], opts=False),
    "non-numeric --set": Case("CLI", "a parameter value that is not a number", [*RUN, THR, "--set",
                                                                                  "plant.chaser_mass=abc"],
                              ["--set plant.chaser_mass=abc", "'abc'", "not a number"]),
    "NaN --set": Case("CLI", "a NaN parameter", [*RUN, THR, "--set", "plant.chaser_mass=nan"],
                      ["--set plant.chaser_mass=nan", "not a finite number"]),
    "unknown variable": Case("CLI", "a variable the component does not have", [*RUN, THR, "--set",
                                                                                 "plant.nosuch=1"],
                             ["--set plant.nosuch=1", "component 'plant'", "no variable 'nosuch'"]),
    "setting an output": Case("CLI", "a value for an output", [*RUN, THR, "--set", "plant.range=1"],
                              ["--set plant.range=1", "is an output"]),
    "--replace missing FMU": Case("CLI", "a replacement FMU that does not exist",
                                  [*RUN, THR, "--replace", "controller=nosuch.fmu"],
                                  ["--replace", "'nosuch.fmu'", "neither an FMU file"]),
    "--replace lacking a port": Case("CLI", "a replacement FMU without a port the system connects",
                                     [*RUN, THR, "--replace", "actuator=RelativeMotionPlant"],
                                     ["--replace actuator=RelativeMotionPlant", "no port 'tau_cmd[1]'"]),
    "--out is a file": Case("CLI", "an output folder that is an existing file", [*RUN, THR, "--out", "{tmp}/f.txt"],
                            ["--out", "f.txt", "not a folder"], files={"f.txt": "x"}),
    # -- SSP files --------------------------------------------------------------------------------
    "malformed XML": Case("SSP", "an .ssd that is not well-formed XML", [*RUN, "{tmp}/bad.ssd"],
                          ["bad.ssd", "malformed XML"], files={"bad.ssd": "<ssd:SystemStructureDescription>\n"}),
    "wrong namespace": Case("SSP", "an .ssd in another XML namespace", [*RUN, "{tmp}/ns.ssd"],
                            ["ns.ssd", "not valid SSP 1.0", "not-ssp"],
                            files={"ns.ssd": lambda: ssd_with((NS_SSD, "http://example.com/not-ssp"))}),
    "schema violation": Case("SSP", "an attribute the SSP schema does not allow", [*RUN, "{tmp}/schema.ssd"],
                             ["schema.ssd", "not valid SSP 1.0", "bogus"],
                             files={"schema.ssd": lambda: ssd_with(('<ssd:Component name="plant"',
                                                                    '<ssd:Component bogus="1" name="plant"'))}),
    "stop before start": Case("SSP", "a DefaultExperiment that stops before it starts", [*RUN, "{tmp}/t.ssd"],
                              ["t.ssd", "stopTime 5.0", "startTime 10.0"], opts=False,
                              files={"t.ssd": lambda: ssd_with(('startTime="0.0" stopTime="150.0"',
                                                                'startTime="10.0" stopTime="5.0"'))}),
    "--stop-time before the start": Case("CLI", "a stop time before the system's start time",
                                         [*RUN, "{tmp}/t0.ssd", "--stop-time", "5"], opts=False,
                                         words=["t0.ssd", "--stop-time 5.0", "start time 10.0"],
                                         files={"t0.ssd": lambda: ssd_with(('startTime="0.0" stopTime="150.0"',
                                                                            'startTime="10.0" stopTime="150.0"'))}),
    "negative step in the SSD": Case("SSP", "a master annotation with a negative step", [*RUN, "{tmp}/s.ssd"],
                                     ["s.ssd", "step", "-0.04"],
                                     files={"s.ssd": lambda: ssd_with(('step="0.04"', 'step="-0.04"'))}),
    "missing FMU": Case("SSP", "a component whose FMU does not exist", [*RUN, "{tmp}/m.ssd"],
                        ["component 'actuator'", "NoSuchActuator.fmu"],
                        files={"m.ssd": lambda: ssd_with(("resources/ThrusterActuator.fmu",
                                                          "resources/NoSuchActuator.fmu"))}),
    "corrupted FMU": Case("SSP", "a component whose .fmu is not a zip archive", [*RUN, "{tmp}/c.ssd"],
                          ["component 'actuator'", "Broken.fmu"],
                          files={"c.ssd": lambda: ssd_with(("resources/ThrusterActuator.fmu", "Broken.fmu")),
                                 "Broken.fmu": b"this is not a zip archive"}),
    "FMU without model description": Case("SSP", "an .fmu zip without modelDescription.xml", [*RUN, "{tmp}/e.ssd"],
                                          ["component 'actuator'", "Empty.fmu"],
                                          files={"e.ssd": lambda: ssd_with(("resources/ThrusterActuator.fmu",
                                                                            "Empty.fmu")),
                                                 "Empty.fmu": lambda: zip_bytes({"readme.txt": "x"})}),
    "ssp not a zip": Case("SSP", "an .ssp archive that is not a zip", [*RUN, "{tmp}/x.ssp"],
                          ["x.ssp"], files={"x.ssp": b"PK? no"}),
    "ssp without ssd": Case("SSP", "an .ssp archive without SystemStructure.ssd", [*RUN, "{tmp}/n.ssp"],
                            ["n.ssp", "SystemStructure.ssd"], files={"n.ssp": lambda: zip_bytes({"a.txt": "x"})}),
    "unknown connector": Case("SSP", "a connection to a variable the FMU does not have", [*RUN, "{tmp}/u.ssd"],
                              ["u.ssd", "controller", "omega_X"],
                              files={"u.ssd": lambda: ssd_with(('endElement="controller" endConnector="omega_T"',
                                                                'endElement="controller" endConnector="omega_X"'))}),
    "unit mismatch": Case("SSP", "a connection between different units", [*RUN, "{tmp}/unit.ssd"],
                          ["unit.ssd", "unit", "rad/s", "m"],
                          files={"unit.ssd": lambda: ssd_with(
                              ('startElement="plant" startConnector="omega_T" endElement="controller"',
                               'startElement="plant" startConnector="r_T" endElement="controller"'),
                              ('startElement="plant" startConnector="r_T" endElement="controller" '
                               'endConnector="r_T"',
                               'startElement="plant" startConnector="omega_T" endElement="controller" '
                               'endConnector="r_T"'))}),
    "output to output": Case("SSP", "a connection from an output to an output", [*RUN, "{tmp}/oo.ssd"],
                             ["oo.ssd", "output"],
                             files={"oo.ssd": lambda: ssd_with((CONN_W, CONN_W.replace(
                                 'endElement="controller" endConnector="w[1]"',
                                 'endElement="controller" endConnector="tau[1]"')))}),
    "binding to a non-parameter": Case("SSP", "a parameter binding to an output", [*RUN, "{tmp}/b.ssd"],
                                       ["b.ssd", "controller", "tau[1]"],
                                       files={"b.ssd": lambda: ssd_with(('<ssv:Parameter name="control_position">',
                                                                         '<ssv:Parameter name="tau[1]">'))}),
    "binding of the wrong type": Case("SSP", "a Boolean parameter bound to a Real", [*RUN, "{tmp}/ty.ssd"],
                                      ["ty.ssd", "control_position"],
                                      files={"ty.ssd": lambda: ssd_with(('<ssv:Boolean value="false"/>',
                                                                         '<ssv:Real value="0.5"/>'))}),
    # -- dispersion files (rendezvous montecarlo) -------------------------------------------------------
    "dispersion: malformed TOML": Case("dispersion file", "a dispersion file that is not valid TOML",
                                       ["montecarlo", THR, "--runs", "2", "--seed", "1", "--serial", "--dispersion",
                                        "{tmp}/d.toml"], ["d.toml"], files={"d.toml": "[[variable]\nname = 1\n"}),
    "dispersion: unknown variable": Case("dispersion file", "a dispersed variable the system does not have",
                                         ["montecarlo", THR, "--runs", "2", "--seed", "1", "--serial",
                                          "--dispersion", "{tmp}/u.toml"], ["u.toml", "plant.nosuch"],
                                         files={"u.toml": '[[variable]]\nname = "plant.nosuch"\n'
                                                          'distribution = "uniform"\nrelative = 0.1\n'}),
    "dispersion: unknown distribution": Case("dispersion file", "a distribution that does not exist",
                                             ["montecarlo", THR, "--runs", "2", "--seed", "1", "--serial",
                                              "--dispersion", "{tmp}/k.toml"], ["k.toml", "cauchy"],
                                             files={"k.toml": '[[variable]]\nname = "plant.chaser_mass"\n'
                                                              'distribution = "cauchy"\nrelative = 0.1\n'}),
    "dispersion: negative spread": Case("dispersion file", "a negative relative spread",
                                        ["montecarlo", THR, "--runs", "2", "--seed", "1", "--serial", "--dispersion",
                                         "{tmp}/n.toml"], ["n.toml", "relative", "-0.1"],
                                        files={"n.toml": '[[variable]]\nname = "plant.chaser_mass"\n'
                                                         'distribution = "uniform"\nrelative = -0.1\n'}),
    # -- FMU parameters (validated by the FMUs themselves, before any step) --------------------------
    "negative mass": Case("FMU parameter", "a negative chaser mass", [*RUN, THR, "--set", "plant.chaser_mass=-5"],
                          ["component 'plant'", "chaser_mass", "-5", "must be > 0"]),
    "eccentricity out of range": Case("FMU parameter", "an apogee below the perigee (eccentricity < 0)",
                                      [*RUN, THR, "--set", "plant.apogee_altitude=100"],
                                      ["plant", "apogee_altitude", "100", "perigee_altitude"]),
    "non-positive R": Case("FMU parameter", "a torque weight R that is not positive definite",
                           [*RUN, THR, "--set", "controller.R_tau=-1"], ["controller", "R_tau", "-1", "must be > 0"]),
    "negative Q": Case("FMU parameter", "a negative state weight Q", [*RUN, THR, "--set", "controller.Q_q=-1"],
                       ["controller", "Q_q", "-1"]),
    "inertia not positive definite": Case("FMU parameter", "a chaser inertia that is not positive definite",
                                          [*RUN, THR, "--set", "plant.I_C[1,1]=-3"],
                                          ["plant", "I_C", "-3", "positive definite"]),
}


def materialise(case: Case, tmp: Path):
    for name, content in case.files.items():
        if callable(content):
            content = content()
        p = tmp / name
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content)
    return [a.replace("{tmp}", str(tmp)) for a in case.argv]


def run_case(case: Case, tmp: Path, fmu_dir) -> subprocess.CompletedProcess:
    tmp = Path(tmp)
    args = materialise(case, tmp)
    if "--out" not in args:
        args += ["--out", str(tmp / "out")]
    if args[0] == "montecarlo":
        args += ["--stop-time", "0.4"]
    if args[0] == "run":
        args += OPTS if case.opts else ["--quiet", "--no-plots"]
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args, "--fmu-dir", str(fmu_dir)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)


def message(p, tmp, fmu_dir) -> str:
    """The error lines, with the case's folder written as {tmp} and the FMU folder as {fmus}."""
    lines = [x.rstrip() for x in p.stderr.splitlines() if x.strip()]
    first = next((i for i, x in enumerate(lines) if "error:" in x), 0)  # argparse prints its usage first
    text = "\n".join(lines[first:])
    return text.replace(str(tmp), "{tmp}").replace(str(fmu_dir), "{fmus}").replace(str(ROOT), "{repo}")


@pytest.fixture(scope="module")
def outcomes(fmu_dir, tmp_path_factory):
    """Every case run once: ``{name: (completed process, its folder)}``."""
    out = {}
    for name, case in CASES.items():
        tmp = tmp_path_factory.mktemp(re.sub(r"\W+", "_", name))
        out[name] = (run_case(case, tmp, fmu_dir), tmp)
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_is_reported_clearly(name, outcomes):
    case = CASES[name]
    p, tmp = outcomes[name]
    text = p.stdout + p.stderr
    assert p.returncode == case.exit, (p.returncode, text)
    assert "Traceback" not in text
    for w in case.words:
        assert w in p.stderr, (w, p.stderr)
    out = tmp / "out"
    left = sorted(x.name for x in out.iterdir()) if out.is_dir() else []
    assert not {"results.csv", "metrics.json", "runs.csv", "summary.json"} & set(left), left


def test_the_catalogue_has_at_least_25_cases_across_areas():
    areas = {c.area for c in CASES.values()}
    assert len(CASES) >= 25 and {"CLI", "SSP", "FMU parameter", "dispersion file"} <= areas


def render(rows) -> str:
    out = ["# Bad input: what the tool says", "",
           "Every row is a case of `tests/orchestrator/test_errors_catalog.py`, run through the real CLI "
           "(`rendezvous ...`, with `--stop-time 0.4 --quiet --no-plots` added to `run`). Each one exits with a "
           "non-zero status (2: bad input), prints no Python traceback and leaves no result files. The messages "
           "below are the CLI's own output; `{tmp}` is the folder holding the case's files and `{repo}` the "
           "project's folder. Regenerate with "
           "`.venv/bin/python -m tests.orchestrator.test_errors_catalog`.", "",
           "| area | case | command | exit | message |", "| --- | --- | --- | --- | --- |"]
    for name, case, code, msg in rows:
        cmd = "rendezvous " + " ".join(a if re.fullmatch(r"[\w./={}\[\],:-]+", a) else repr(a) for a in case.argv)
        cell = msg.replace("|", "\\|").replace("\n", "<br>")
        out.append(f"| {case.area} | {case.what} | `{cmd}` | {code} | {cell} |")
    return "\n".join(out) + "\n"


def generate(fmu_dir, outcomes=None) -> str:
    import tempfile

    rows = []
    for name, case in CASES.items():
        if outcomes is not None:
            p, d = outcomes[name]
            rows.append((name, case, p.returncode, message(p, d, fmu_dir)))
            continue
        with tempfile.TemporaryDirectory() as d:
            p = run_case(case, Path(d), fmu_dir)
            rows.append((name, case, p.returncode, message(p, d, fmu_dir)))
    return render(rows)


def test_docs_errors_md_is_up_to_date(fmu_dir, outcomes):
    assert DOC.exists(), "run: .venv/bin/python -m tests.orchestrator.test_errors_catalog"
    assert DOC.read_text() == generate(fmu_dir, outcomes), \
        "docs/errors.md is stale: run .venv/bin/python -m tests.orchestrator.test_errors_catalog"


if __name__ == "__main__":  # pragma: no cover
    from fmus.build import build_all

    d = ROOT / "build" / "fmus"
    build_all(d)
    DOC.write_text(generate(d))
    print(f"wrote {DOC}")
