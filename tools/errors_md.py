"""docs/errors.md: the bad-input catalogue, every case run through the real CLI.

Each case is a command a user might type, with the files it needs. Every one
must end with a non-zero exit status, a message that names the problem (the
file, component, variable or value), no Python traceback, no hang, and no
result files left that look like a finished run
(``tests/orchestrator/test_errors_catalog.py`` checks each of these).

``python -m tools.generate`` rewrites docs/errors.md from the messages the CLI
prints (:func:`generate`); a test checks it is up to date.
"""
from __future__ import annotations

import functools
import io
import json
import os
import re
import subprocess
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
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
    max_written: int | None = None  # archives: the most bytes the command may write (all files, stderr too)
    max_message: int = 4000  # the most characters of error output (a huge user value is quoted in part)
    env: dict = field(default_factory=dict)  # environment variables of the command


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


@functools.lru_cache(maxsize=None)
def bomb_bytes() -> bytes:
    """A 2.0 MB zip holding one member that unpacks to 2 GiB of zeros (``resources/big.bin``; a valid archive:
    its CRC and sizes are those of the 2 GiB).

    Written by hand in 0.6 s rather than by zipfile in 10 s: its deflate stream is one 1 MiB block of zeros, which
    compresses to the same bytes after every full flush (the history reset), repeated 2048 times."""
    import struct
    import zlib

    chunk = bytes(1 << 20)
    co = zlib.compressobj(9, zlib.DEFLATED, -15)
    first = co.compress(chunk) + co.flush(zlib.Z_FULL_FLUSH)
    again = co.compress(chunk) + co.flush(zlib.Z_FULL_FLUSH)
    assert first == again, "zlib's output after a full flush differs: build the bomb with zipfile instead"
    data = first * 2048 + co.flush(zlib.Z_FINISH)
    crc = 0
    for _ in range(2048):
        crc = zlib.crc32(chunk, crc)
    name, size = b"resources/big.bin", 2048 << 20
    # local header, data, central directory entry (version 2.0, deflate, 1980-01-01), end of central directory
    local = struct.pack("<4sHHHHHIIIHH", b"PK\x03\x04", 20, 0, 8, 0, 0x21, crc, len(data), size, len(name), 0)
    central = struct.pack("<4sHHHHHHIIIHHHHHII", b"PK\x01\x02", 20, 20, 0, 8, 0, 0x21, crc, len(data), size,
                          len(name), 0, 0, 0, 0, 0, 0)
    end = struct.pack("<4sHHHHIIH", b"PK\x05\x06", 0, 0, 1, 1, len(central) + len(name),
                      len(local) + len(name) + len(data), 0)
    return local + name + data + central + name + end


def with_members(base: bytes, members: dict) -> bytes:
    """``base`` (a zip) with ``members`` added (``name: bytes``, or ``name: (bytes, unix mode)``)."""
    buf = io.BytesIO(base)
    with zipfile.ZipFile(buf, "a", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            if isinstance(data, tuple):
                data, mode = data
                info = zipfile.ZipInfo(name)
                info.external_attr = mode << 16
                z.writestr(info, data)
            else:
                z.writestr(name, data)
    return buf.getvalue()


def ssp_of(ssd_text: str, **members) -> bytes:
    """An .ssp of the thrusters scenario's SSD (its FMUs taken from the FMU folder) plus ``members``."""
    return with_members(zip_bytes({}), {"SystemStructure.ssd": ssd_text.encode(), **members})


MD = ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="{v}" modelName="X" guid="{{x}}"'
      ' instantiationToken="{{x}}">{cs}<ModelVariables>{vars}</ModelVariables><ModelStructure/>'
      '</fmiModelDescription>\n')


def md_fmu(version="2.0", cs='<CoSimulation modelIdentifier="X"/>', vars="", binaries=("win64",), prolog=""):
    """A small FMU archive: its modelDescription.xml and dummy binaries for the named platforms."""
    text = prolog + MD.format(v=version, cs=cs, vars=vars)
    members = {"modelDescription.xml": text.encode()}
    for b in binaries:
        members[f"binaries/{b}/X{'.dll' if b.startswith('win') else '.so'}"] = b"MZ not a library"
    return zip_bytes(members)


LAUGHS = ('<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol">'
          + "".join(f'<!ENTITY lol{i} "{("&lol%s;" % (i - 1 if i > 1 else "")) * 10}">' for i in range(1, 10))
          + ']>\n')
EXTERNAL = '<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY ext SYSTEM "file:///etc/passwd">]>\n'
SSV = ('<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/'
       'SystemStructureParameterValues" version="1.0" name="p"><ssv:Parameters><ssv:Parameter name="Q_q">'
       '<ssv:Real value="{v}"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>\n')


def with_doctype(text: str, doctype: str) -> str:
    """``text`` (an XML document with a declaration on its first line) with ``doctype`` in place of it."""
    return doctype + text.split("\n", 1)[1]


def ssd_with_ssv(ssv_name="p.ssv", *more) -> str:
    """The thrusters SSD with the controller's parameters also bound from the file ``ssv_name``."""
    text = ssd_with(*more)
    head, sep, tail = text.partition('<ssd:Component name="controller"')
    assert sep, "the thrusters SSD has no controller"
    tail = _sub(tail, "<ssd:ParameterBindings>",
                f'<ssd:ParameterBindings><ssd:ParameterBinding source="{ssv_name}"/>')
    return head + sep + tail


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
    "--replace lacking an output": Case("CLI", "a replacement FMU without an output the system connects",
                                        [*RUN, THR, "--replace", "controller=ThrusterActuator"],
                                        ["--replace controller=ThrusterActuator", "no output 'F[1..3]'",
                                         "would keep its start value"]),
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
    # -- FMU parameters (checked against the model description's min/max before anything is instantiated;
    #    their relations by the FMUs themselves, when initialised, before any step) ----------------------
    "negative mass": Case("FMU parameter", "a negative chaser mass", [*RUN, THR, "--set", "plant.chaser_mass=-5"],
                          ["--set plant.chaser_mass=-5", "component 'plant'", "chaser_mass", "-5", "must be >= 0"]),
    "zero mass": Case("FMU parameter", "a zero chaser mass (the model's own check: > 0)",
                      [*RUN, THR, "--set", "plant.chaser_mass=0"],
                      ["--set plant.chaser_mass=0", "component 'plant'", "chaser_mass", "must be > 0"]),
    "choice out of range": Case("FMU parameter", "a translation model that is neither of its two",
                                [*RUN, "docking-6dof", "--set", "plant.translation_model=2"],
                                ["--set plant.translation_model=2", "component 'plant'", "translation_model = 2",
                                 "must be 0 or 1", "0 = exact nonlinear", "1 = Clohessy-Wiltshire"]),
    "binding out of range": Case("FMU parameter", "an SSD's binding below its variables' min",
                                 [*RUN, "{tmp}/neg.ssd"], ["neg.ssd", "parameter binding chaser_mass",
                                                           "component 'plant'", "component 'controller'",
                                                           "chaser_mass = -5.0", "mass = -5.0", "must be >= 0"],
                                 files={"neg.ssd": lambda: ssd_with(
                                     ('<ssv:Parameter name="chaser_mass">\n                <ssv:Real value="1000.0"/>',
                                      '<ssv:Parameter name="chaser_mass">\n                <ssv:Real value="-5"/>'))}),
    "eccentricity out of range": Case("FMU parameter", "an apogee below the perigee (eccentricity < 0)",
                                      [*RUN, THR, "--set", "plant.apogee_altitude=100"],
                                      ["--set plant.apogee_altitude=100", "plant", "apogee_altitude", "100",
                                       "perigee_altitude"]),
    "validate: a relation between parameters": Case("FMU parameter", "an apogee below the perigee, validated",
                                                    ["validate", THR, "--set", "plant.apogee_altitude=100"],
                                                    ["--set plant.apogee_altitude=100", "component 'plant'",
                                                     "refused its parameters when initialised", "perigee_altitude"]),
    "non-positive R": Case("FMU parameter", "a torque weight R that is not positive definite",
                           [*RUN, THR, "--set", "controller.R_tau=-1"], ["controller", "R_tau", "-1", "must be >= 0"]),
    "negative Q": Case("FMU parameter", "a negative state weight Q", [*RUN, THR, "--set", "controller.Q_q=-1"],
                       ["controller", "Q_q", "-1"]),
    "integrator tolerance too small": Case("FMU parameter", "a relative tolerance double precision cannot honour",
                                           [*RUN, THR, "--set", "plant.rtol=1e-20"],
                                           ["plant", "rtol", "1e-20", "[1e-13, 0.001]", "double precision"]),
    "integrator tolerance too large": Case("FMU parameter", "a relative tolerance above 1e-3",
                                           [*RUN, THR, "--set", "plant.rtol=0.5"],
                                           ["plant", "rtol", "0.5", "[1e-13, 0.001]"]),
    "inertia not positive definite": Case("FMU parameter", "a chaser inertia that is not positive definite",
                                          [*RUN, THR, "--set", "plant.I_C[1,1]=-3"],
                                          ["plant", "I_C", "-3", "positive definite"]),
    # -- hostile archives (.ssp, and FMUs given to --replace) --------------------------------------------
    "ssp bomb": Case("archive", "a 2 MB .ssp declaring a 2 GiB member", [*RUN, "{tmp}/bomb.ssp"],
                     ["bomb.ssp", "resources/big.bin", "2.0 GiB", "RENDEZVOUS_MAX_MEMBER_BYTES"],
                     files={"bomb.ssp": lambda: with_members(bomb_bytes(), {"SystemStructure.ssd":
                                                                            ssd_with().encode()})},
                     max_written=1 << 20),
    "FMU bomb": Case("archive", "a 2 MB FMU declaring a 2 GiB member, given to --replace",
                     [*RUN, THR, "--replace", "actuator={tmp}/Bomb.fmu"],
                     ["--replace actuator=", "Bomb.fmu", "resources/big.bin", "2.0 GiB", "RENDEZVOUS_MAX_MEMBER_BYTES"],
                     files={"Bomb.fmu": lambda: with_members(bomb_bytes(), {"modelDescription.xml": MD.format(
                         v="2.0", cs='<CoSimulation modelIdentifier="X"/>', vars="").encode()})},
                     max_written=1 << 20),
    "ratio bomb": Case("archive", "an .ssp member that compresses more than 100:1 (64 MiB of zeros)",
                       [*RUN, "{tmp}/ratio.ssp"], ["ratio.ssp", "zeros.bin", "ratio", "RENDEZVOUS_MAX_RATIO"],
                       files={"ratio.ssp": lambda: ssp_of(ssd_with(), **{"resources/zeros.bin": bytes(64 << 20)})},
                       max_written=1 << 20),
    "bad limit variable": Case("archive", "an archive limit variable that is not a size",
                               [*RUN, "{tmp}/ok.ssp"], ["RENDEZVOUS_MAX_MEMBER_BYTES", "lots"],
                               env={"RENDEZVOUS_MAX_MEMBER_BYTES": "lots"},
                               files={"ok.ssp": lambda: ssp_of(ssd_with())}),
    "too many members": Case("archive", "an .ssp with 20 001 members", [*RUN, "{tmp}/many.ssp"],
                             ["many.ssp", "20001", "RENDEZVOUS_MAX_MEMBERS"],
                             files={"many.ssp": lambda: ssp_of(ssd_with(), **{f"m/{i}": b"" for i in range(20000)})},
                             max_written=1 << 20),
    "member outside the archive": Case("archive", "an .ssp member named ../escape.txt", [*RUN, "{tmp}/up.ssp"],
                                       ["up.ssp", "../escape.txt"],
                                       files={"up.ssp": lambda: ssp_of(ssd_with(), **{"../escape.txt": b"x"})},
                                       max_written=1 << 20),
    "absolute member": Case("archive", "an .ssp member with an absolute name", [*RUN, "{tmp}/abs.ssp"],
                            ["abs.ssp", "/tmp/rdv-absolute.txt"],
                            files={"abs.ssp": lambda: ssp_of(ssd_with(), **{"/tmp/rdv-absolute.txt": b"x"})},
                            max_written=1 << 20),
    "backslash member": Case("archive", "an .ssp member with a backslash in its name", [*RUN, "{tmp}/bs.ssp"],
                             ["bs.ssp", "backslash"],
                             files={"bs.ssp": lambda: ssp_of(ssd_with(), **{"resources\\..\\..\\x.txt": b"x"})},
                             max_written=1 << 20),
    "drive letter member": Case("archive", "an .ssp member named C:/x.txt", [*RUN, "{tmp}/drive.ssp"],
                                ["drive.ssp", "C:/x.txt"],
                                files={"drive.ssp": lambda: ssp_of(ssd_with(), **{"C:/x.txt": b"x"})},
                                max_written=1 << 20),
    "symlink member": Case("archive", "an .ssp holding a symbolic link to a folder", [*RUN, "{tmp}/link.ssp"],
                           ["link.ssp", "resources/etc", "link"],
                           files={"link.ssp": lambda: ssp_of(ssd_with(), **{"resources/etc": (b"/etc", 0o120777)})},
                           max_written=1 << 20),
    "device member": Case("archive", "an .ssp holding a character device", [*RUN, "{tmp}/dev.ssp"],
                          ["dev.ssp", "resources/null"],
                          files={"dev.ssp": lambda: ssp_of(ssd_with(), **{"resources/null": (b"", 0o020666)})},
                          max_written=1 << 20),
    "FMU member outside": Case("archive", "an FMU member named ../../x, given to --replace",
                               [*RUN, THR, "--replace", "actuator={tmp}/Up.fmu"], ["Up.fmu", "../../x"],
                               files={"Up.fmu": lambda: with_members(md_fmu(), {"../../x": b"x"})},
                               max_written=1 << 20),
    # -- hostile XML ------------------------------------------------------------------------------------------
    "entity expansion in an SSD": Case("XML", "an .ssd with a DOCTYPE of nested entities (billion laughs)",
                                       [*RUN, "{tmp}/lol.ssd"], ["lol.ssd", "DOCTYPE"],
                                       files={"lol.ssd": lambda: with_doctype(ssd_with(), LAUGHS)}),
    "external entity in an SSD": Case("XML", "an .ssd with an external entity (file:///etc/passwd)",
                                      [*RUN, "{tmp}/ext.ssd"], ["ext.ssd", "DOCTYPE"],
                                      files={"ext.ssd": lambda: with_doctype(ssd_with(), EXTERNAL)}),
    "XInclude in an SSD": Case("XML", "an .ssd that XIncludes /etc/passwd (not processed: an unknown element)",
                               [*RUN, "{tmp}/xi.ssd"], ["xi.ssd", "not valid SSP 1.0", "include"],
                               files={"xi.ssd": lambda: ssd_with(("<ssd:Elements>", '<ssd:Elements><xi:include '
                                                                  'xmlns:xi="http://www.w3.org/2001/XInclude" '
                                                                  'href="/etc/passwd" parse="text"/>'))}),
    "entity in an SSV": Case("XML", "an .ssv with a DOCTYPE of nested entities", [*RUN, "{tmp}/s.ssd"],
                             ["lol.ssv", "DOCTYPE"],
                             files={"s.ssd": lambda: ssd_with_ssv("lol.ssv"),
                                    "lol.ssv": lambda: with_doctype(SSV.format(v="1"), LAUGHS)}),
    "entity in a modelDescription": Case("XML", "an FMU whose modelDescription.xml has an external entity",
                                         [*RUN, THR, "--replace", "actuator={tmp}/Ent.fmu"],
                                         ["Ent.fmu", "modelDescription.xml", "DOCTYPE"],
                                         files={"Ent.fmu": lambda: md_fmu(prolog=EXTERNAL.split("\n", 1)[1])}),
    # -- FMUs that are not what they say ----------------------------------------------------------------------
    "no binary for this platform": Case("FMU", "an FMU with a Windows binary only, given to --replace",
                                        [*RUN, THR, "--replace", "actuator={tmp}/WinOnly.fmu"],
                                        ["WinOnly.fmu", "no binary for this platform", "binaries/linux64/X.so",
                                         "win64"], files={"WinOnly.fmu": lambda: md_fmu()}),
    "FMI 3.0 declared, FMI 2.0 body": Case("FMU", "a modelDescription.xml that says FMI 3.0 but is FMI 2.0",
                                           [*RUN, THR, "--replace", "actuator={tmp}/V3.fmu"],
                                           ["V3.fmu", "not a valid FMI 3.0 model description"],
                                           files={"V3.fmu": lambda: md_fmu("3.0", vars='<ScalarVariable name="a" '
                                                                           'valueReference="1"><Real/>'
                                                                           '</ScalarVariable>')}),
    "FMI 1.0": Case("FMU", "an FMI 1.0 FMU", [*RUN, THR, "--replace", "actuator={tmp}/V1.fmu"],
                    ["V1.fmu", "FMI 1.0", "FMI 2.0 or 3.0"], files={"V1.fmu": lambda: md_fmu("1.0")}),
    "model exchange only": Case("FMU", "an FMU without co-simulation", [*RUN, THR, "--replace", "actuator={tmp}/Me.fmu"],
                                ["Me.fmu", "does not support co-simulation"],
                                files={"Me.fmu": lambda: md_fmu(cs='<ModelExchange modelIdentifier="X"/>')}),
    # -- every problem together -------------------------------------------------------------------------------
    "missing .ssv and missing FMU": Case("SSP", "an .ssd whose .ssv and one FMU are both missing",
                                         [*RUN, "{tmp}/two.ssd"], ["2 problems", "missing.ssv", "NoSuch.fmu"],
                                         files={"two.ssd": lambda: ssd_with_ssv(
                                             "missing.ssv", ("resources/ThrusterActuator.fmu", "resources/NoSuch.fmu"))}),
    "ssp missing its .ssv": Case("SSP", "an .ssp whose SSD binds an .ssv the archive lacks", [*RUN, "{tmp}/nossv.ssp"],
                                 ["nossv.ssp", "gone.ssv"],
                                 files={"nossv.ssp": lambda: ssp_of(ssd_with_ssv("gone.ssv"))}),
    "bad SSV value": Case("SSP", "an .ssv whose Real value is not a number", [*RUN, "{tmp}/v.ssd"],
                          ["p.ssv", "'abc'", "xs:double"], files={"v.ssd": lambda: ssd_with_ssv("p.ssv"),
                                                          "p.ssv": lambda: SSV.format(v="abc")}),
    "duplicate component": Case("SSP", "two components of the same name", [*RUN, "{tmp}/dup.ssd"],
                                ["dup.ssd", "'actuator' is defined twice"], max_message=30000,
                                files={"dup.ssd": lambda: ssd_with(('<ssd:Component name="controller"',
                                                                    '<ssd:Component name="actuator"'))}),
    "rate for an unknown component": Case("SSP", "a master rate for a component that does not exist",
                                          [*RUN, "{tmp}/r.ssd"], ["r.ssd", "unknown component 'nosuch'"],
                                          files={"r.ssd": lambda: ssd_with(('algorithm="gauss-seidel"/>',
                                                                            'algorithm="gauss-seidel"><rdv:Rate '
                                                                            'component="nosuch" multiple="2"/>'
                                                                            '</rdv:Master>'))}),
    # -- output paths (OS errors) -----------------------------------------------------------------------------
    "--out under a file": Case("output", "an output folder inside an existing file", [*RUN, THR, "--out",
                                                                                      "{tmp}/f.txt/sub"],
                               ["f.txt/sub", "Not a directory"], files={"f.txt": "x"}),
    "pack --out is a folder": Case("output", "pack into an existing folder", ["pack", THR, "--out", "{tmp}/d.ssp"],
                                   ["--out", "d.ssp", "is a folder"], files={"d.ssp/keep": "x"}),
    "pack --out under a file": Case("output", "pack into a path under an existing file",
                                    ["pack", THR, "--out", "{tmp}/f.txt/x.ssp"], ["f.txt", "not a folder"],
                                    files={"f.txt": "x"}),
    "pack --out not .ssp": Case("output", "pack into a file name without .ssp", ["pack", THR, "--out", "{tmp}/x.zip"],
                                ["--out", "x.zip", ".ssp"]),
    # -- values ----------------------------------------------------------------------------------------------
    "a 100 kB value": Case("CLI", "a 100 kB parameter value (a command line takes at most 128 kB per argument)",
                           [*RUN, THR, "--set", "plant.chaser_mass=x" + "9" * 100_000],
                           ["plant.chaser_mass", "100001 characters"], max_message=2000),
    "a 1 MB value in an .ssv": Case("SSP", "a 1 MB Real value in an .ssv (quoted in part)", [*RUN, "{tmp}/big.ssd"],
                                    ["p.ssv", "characters"], max_message=2000,
                                    files={"big.ssd": lambda: ssd_with_ssv("p.ssv"),
                                           "p.ssv": lambda: SSV.format(v="x" + "9" * (1 << 20))}),
    "a vector set to one value": Case("CLI", "a vector's name set to a single value", [*RUN, THR, "--set",
                                                                                    "plant.w0=0.01"],
                                      ["--set plant.w0=0.01", "vector w0[1..3]", "plant.w0=[...]", "plant.w0[1]="]),
    "a vector of the wrong length": Case("CLI", "two values for a 3-vector", [*RUN, THR, "--set", "plant.w0=[0.01,0]"],
                                         ["--set plant.w0=[0.01,0]", "2 values for the 3 elements of w0[1..3]"]),
    "a malformed vector": Case("CLI", "a vector literal with an empty element", [*RUN, THR, "--set", "plant.w0=[1,,2]"],
                               ["--set plant.w0=[1,,2]", "'[1,,2]' is not a vector", "[x, y, z]"]),
    "mistyped scenario": Case("CLI", "a scenario name with a typo", [*RUN, "docking-6dfo"],
                              ["docking-6dfo", "did you mean docking-6dof?"]),
    "mistyped variable": Case("CLI", "a --set of a component variable with a typo",
                              [*RUN, THR, "--set", "plant.chaser_mas=1100"],
                              ["--set plant.chaser_mas=1100", "no variable 'chaser_mas'", "did you mean chaser_mass?"]),
    "--set without =": Case("CLI", "a --set without '='", [*RUN, THR, "--set", "plant.chaser_mass"],
                            ["--set 'plant.chaser_mass'", "COMPONENT.VARIABLE=VALUE"]),
    "unknown system parameter": Case("CLI", "a --set of a system parameter the system does not have",
                                     [*RUN, THR, "--set", "chaser_mas=1100"],
                                     ["--set chaser_mas=1100", "no parameter 'chaser_mas'", "chaser_mass, chaser_inertia",
                                      "COMPONENT.VARIABLE=VALUE"]),
    "system matrix set to one value": Case("CLI", "a system parameter matrix set to a single value",
                                           [*RUN, THR, "--set", "chaser_inertia=520"],
                                           ["chaser_inertia[1,1..3,3]", "(9 values)", "chaser_inertia=[...]"]),
    "parameter connection to an output": Case("SSP", "a system parameter connected to an output",
                                              [*RUN, "{tmp}/pc.ssd"],
                                              ["pc.ssd", "chaser_mass -> plant.range", "not a parameter (causality output)"],
                                              files={"pc.ssd": lambda: ssd_with(
                                                  ('endElement="plant" endConnector="chaser_mass"',
                                                   'endElement="plant" endConnector="range"'))}),
    "--replace without =": Case("CLI", "a --replace without '='", [*RUN, THR, "--replace", "actuator"],
                                ["--replace 'actuator'", "COMPONENT=FMU"]),
    "--replace of an unknown component": Case("CLI", "a --replace of a component the system lacks",
                                              [*RUN, THR, "--replace", "nosuch=ThrusterActuator"],
                                              ["--replace nosuch=ThrusterActuator", "no component 'nosuch'"]),
    "--decimation 0": Case("CLI", "recording every 0th step", [*RUN, THR, "--decimation", "0"],
                           ["--decimation 0", ">= 1"]),
    "zero step": Case("CLI", "a zero communication step", [*RUN, THR, "--step", "0"], ["--step", "'0'", "> 0"]),
    "integer out of range": Case("CLI", "an Integer value beyond its type", [*RUN, THR, "--set",
                                                                            "controller.riccati_method=1e30"],
                                 ["controller.riccati_method", "1e30", "out of the range of Integer"]),
    "montecarlo --runs 0": Case("CLI", "a campaign of no runs", ["montecarlo", THR, "--runs", "0", "--seed", "1"],
                                ["--runs", ">= 1"]),
    "montecarlo --run-timeout 0": Case("CLI", "a run time limit of zero", ["montecarlo", THR, "--runs", "2", "--seed",
                                                                          "1", "--run-timeout", "0"],
                                       ["--run-timeout", "> 0"]),
    "validate with a bad --set": Case("CLI", "validate a system with a bad value",
                                      ["validate", THR, "--set", "plant.chaser_mass=heavy"],
                                      ["--set plant.chaser_mass=heavy", "not a number"]),
}


def materialise(case: Case, tmp: Path):
    for name, content in case.files.items():
        if callable(content):
            content = content()
        p = tmp / name
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content)
    return [a.replace("{tmp}", str(tmp)) for a in case.argv]


#: The process that runs the cases: it imports the CLI and the heavy modules once, then forks a child per case
#: (two at a time), so each case is still a process of its own (its own exit status, environment, temporary
#: folder, working folder and file descriptors), without the 1-2 s of interpreter start and imports each. A
#: child runs ``main(argv)`` as the ``rendezvous`` script does, with its stdout and stderr sent to files, runs
#: the exit handlers as an interpreter that ends would, and prints the bytes it wrote (all files and streams;
#: Linux /proc/self/io, counted from the fork) as a last stderr line, which :func:`message` leaves out. It reads
#: the jobs a line each on its stdin (as the tests make each case's files) and
#: reports ``[index, exit status]`` per case on its stdout. ``test_a_case_through_the_real_script`` checks that a
#: few cases give the same in a process of their own, started from nothing.
SERVER = r"""
import atexit, importlib, json, os, signal, sys, tempfile, traceback

os.environ["MPLBACKEND"] = "Agg"
import numpy, scipy.linalg, lxml.etree, fmpy, fmpy.fmi2, fmpy.fmi3  # noqa: E401,F401 - the heavy imports, once
import orchestrator.cli, orchestrator.run, orchestrator.system, fmus.build, models.components  # noqa: E401,F401

base_env = dict(os.environ)


def child(job):
    os.setsid()
    signal.alarm(300)  # a hang ends the case (SIGALRM: a negative exit status), not the catalogue
    for fd, name in ((1, job["stdout"]), (2, job["stderr"])):
        f = os.open(name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(f, fd)
        os.close(f)
    os.environ.clear()
    os.environ.update(base_env, **job["env"])
    tempfile.tempdir = None  # read TMPDIR again
    os.chdir(job["cwd"])
    code = 1
    try:
        module, _, function = job["entry"].partition(":")
        code = getattr(importlib.import_module(module), function)(job["argv"])
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    except BaseException:
        traceback.print_exc()
    try:
        atexit._run_exitfuncs()
        sys.stdout.flush()
        sys.stderr.flush()
        try:
            wchar = [l for l in open("/proc/self/io") if l.startswith("wchar:")][0].split()[1]
        except OSError:
            wchar = "-1"
        print(f"RDV_BYTES_WRITTEN={wchar}", file=sys.stderr, flush=True)
    finally:
        os._exit(code)


running = {}


def reap():
    pid, status = os.wait()
    print(json.dumps([running.pop(pid), os.waitstatus_to_exitcode(status)]), flush=True)


for i, line in enumerate(sys.stdin):  # one job a line, as the tests write them (their files made meanwhile)
    while len(running) >= 2:  # the machine's two cores
        reap()
    pid = os.fork()
    if pid == 0:
        child(json.loads(line))
    running[pid] = i
while running:
    reap()
"""


def run_cases(cases: dict, folders: dict, fmu_dir, entry="orchestrator.cli:main") -> dict:
    """Every case's command through the real CLI (``entry``), each in a process of its own with its temporary
    folder an empty ``folder/systmp`` (which the tests then expect empty again): ``{name: CompletedProcess}``."""
    import shutil
    import tempfile

    names = list(cases)
    jobs = []
    streams_dir = Path(tempfile.mkdtemp(prefix="rdv_catalogue_"))
    env = dict(os.environ, MPLBACKEND="Agg")
    server = subprocess.Popen([sys.executable, "-c", SERVER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, cwd=ROOT, env=env, text=True)
    try:
        for name in names:  # each case's files made while the runner starts and runs the cases before it
            case, tmp = cases[name], Path(folders[name])
            args = materialise(case, tmp)
            if "--out" not in args and args[0] in ("run", "montecarlo"):
                args += ["--out", str(tmp / "out")]
            if args[0] == "montecarlo":
                args += ["--stop-time", "0.4"] + ([] if "--serial" in args else ["--serial"])
            if args[0] == "run":
                args += OPTS if case.opts else ["--quiet", "--no-plots"]
            args += ["--fmu-dir", str(fmu_dir)]
            systmp = tmp / "systmp"
            systmp.mkdir(exist_ok=True)
            streams = streams_dir / str(len(jobs))
            streams.mkdir()
            jobs.append({"argv": args, "env": dict(case.env, TMPDIR=str(systmp)), "cwd": str(ROOT),
                         "entry": entry, "stdout": str(streams / "stdout"), "stderr": str(streams / "stderr")})
            server.stdin.write(json.dumps(jobs[-1]) + "\n")
            server.stdin.flush()
        stdout, stderr = server.communicate(timeout=1800)
        assert server.returncode == 0, f"the catalogue's runner failed (exit {server.returncode}):\n{stderr[-4000:]}"
        codes = dict(json.loads(line) for line in stdout.splitlines() if line.startswith("["))
        assert sorted(codes) == list(range(len(jobs))), stdout + stderr[-4000:]
        return {name: subprocess.CompletedProcess(job["argv"], codes[i], Path(job["stdout"]).read_text(),
                                                  Path(job["stderr"]).read_text())
                for i, (name, job) in enumerate(zip(names, jobs))}
    finally:
        if server.poll() is None:
            server.kill()
            server.wait()
        shutil.rmtree(streams_dir, ignore_errors=True)


def bytes_written(p) -> int:
    m = re.search(r"^RDV_BYTES_WRITTEN=(-?\d+)$", p.stderr, flags=re.M)
    return int(m.group(1)) if m else -1


def message(p, tmp, fmu_dir) -> str:
    """The error lines, with the case's folder written as {tmp} and the FMU folder as {fmus}."""
    lines = [x.rstrip() for x in p.stderr.splitlines() if x.strip() and not x.startswith("RDV_BYTES_WRITTEN=")]
    first = next((i for i, x in enumerate(lines) if "error:" in x), 0)  # argparse prints its usage first
    text = "\n".join(lines[first:])
    text = text.replace(str(tmp), "{tmp}").replace(str(fmu_dir), "{fmus}").replace(str(ROOT), "{repo}")
    # a huge value, quoted in part: where the cut falls depends on the folder's name, so shown as its start
    text = re.sub(r"(.)\1{19,}", lambda m: m.group(1) * 8, text)
    return re.sub(r"\.\.\. \((\d+) characters\)", "... (cut; N characters)", text)


def render(rows) -> str:
    out = ["# Bad input: what the tool says", "",
           "Every row is a case of `tools/errors_md.py`, run through the real CLI "
           "(`rendezvous ...`, with `--stop-time 0.4 --quiet --no-plots` added to `run`). Each one exits with a "
           "non-zero status (2: bad input), prints no Python traceback and leaves no result files. The messages "
           "below are the CLI's own output; `{tmp}` is the folder holding the case's files and `{repo}` the "
           "project's folder. Regenerate with "
           "`.venv/bin/python -m tools.generate` (`tests/orchestrator/test_errors_catalog.py` checks every case "
           "and that this file is up to date).", "",
           "Every case also runs with the process's temporary folder (`TMPDIR`) an empty folder of its own, which "
           "must be empty again afterwards; nothing may be written beside the case's files; and a case with a "
           "hostile archive must write less than 1 MiB in all (counted by the kernel, `/proc/self/io`).", "",
           "## Archive limits", "",
           "Every `.ssp` and `.fmu` is vetted before anything is unpacked (`orchestrator/system/archive.py`): "
           "absolute names, `..`, drive letters, backslashes, links and other special members are refused, and "
           "these limits apply (the declared sizes are checked first; the bytes are counted again while they are "
           "written). An archive you trust may need more: raise a limit with its environment variable, e.g. "
           "`RENDEZVOUS_MAX_MEMBER_BYTES=4G rendezvous run big.ssp`.", "",
           "| limit | default | environment variable |", "| --- | --- | --- |"]
    from orchestrator.system import archive

    d = archive.Limits()
    for what, value, var in (("total unpacked size", archive.format_bytes(d.max_unpacked_bytes),
                              archive.ENV_MAX_UNPACKED_BYTES),
                             ("size of one member", archive.format_bytes(d.max_member_bytes),
                              archive.ENV_MAX_MEMBER_BYTES),
                             (f"compression ratio (members and archives over "
                              f"{archive.format_bytes(d.ratio_min_bytes)})", f"{d.max_ratio:g}", archive.ENV_MAX_RATIO),
                             ("number of members", f"{d.max_members}", archive.ENV_MAX_MEMBERS),
                             ("size of an XML file (SSD, SSV, modelDescription.xml)",
                              archive.format_bytes(d.max_xml_bytes), archive.ENV_MAX_XML_BYTES)):
        out.append(f"| {what} | {value} | `{var}` |")
    out += ["", "XML files are parsed without DTDs: a DOCTYPE (and so any entity) is refused "
            "(`orchestrator/system/xmlsafe.py`).", "",
            "An FMU run by another tool (not Python) that finds no usable Python fails `fmi2Instantiate` with one "
            "log line listing every interpreter it tried and why each was refused, and the fix "
            "(`RENDEZVOUS_FMU_PYTHON`, or a `--standalone` build): see [export.md](export.md).", "",
            "## The cases", "",
            "| area | case | command | exit | message |", "| --- | --- | --- | --- | --- |"]
    for name, case, code, msg in rows:
        env = "".join(f"{k}={v} " for k, v in case.env.items())
        args = [a if len(a) <= 80 else f"{a[:40]}...({len(a)} characters)" for a in case.argv]
        cmd = "rendezvous " + " ".join(a if re.fullmatch(r"[\w./={}\[\],:-]+", a) else repr(a) for a in args)
        cell = msg.replace("|", "\\|").replace("\n", "<br>")
        out.append(f"| {case.area} | {case.what} | `{env}{cmd}` | {code} | {cell} |")
    return "\n".join(out) + "\n"


def generate(fmu_dir, outcomes=None) -> str:
    import tempfile

    if outcomes is None:
        with tempfile.TemporaryDirectory() as top:
            folders = {name: Path(top) / str(i) for i, name in enumerate(CASES)}
            for d in folders.values():
                d.mkdir()
            done = run_cases(CASES, folders, fmu_dir)
            outcomes = {name: (done[name], folders[name]) for name in CASES}
            return generate(fmu_dir, outcomes)
    rows = []
    for name, case in CASES.items():
        p, d = outcomes[name]
        rows.append((name, case, p.returncode, message(p, d, fmu_dir)))
    return render(rows)
