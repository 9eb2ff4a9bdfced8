"""The bench's trivial FMUs and the systems made of them (bench items 2 and 4).

Two FMI 2.0 co-simulation FMUs, compiled from ``orchestrator/bench/trivial_fmu.c`` with the
machine's C compiler (the one :func:`c_compiler` finds) against the
FMI 2.0 headers fmpy ships:

``BenchIntegrator``
    ``x += h u`` over each step; ``x`` does not depend on ``u`` directly.
``BenchGain``
    ``y = c - u`` (``c = 1``); ``y`` depends on ``u`` (direct feedthrough).

They are C, not Python (pythonfmu), on purpose: each FMI call costs a few
nanoseconds, so a loop over them measures the master's own cost per macro
step. (With a Python FMU every call would also run the FMU's Python code,
the same for every master, which would hide the differences being measured.)

Connected in a loop (``integrator.x -> gain.u``, ``gain.y -> integrator.u``),
the pair integrates ``x' = 1 - x``. :func:`pair_ssd` writes that system as an
SSD (:func:`orchestrator.system.write_ssd`), :func:`pairs_ssd` writes several
independent pairs in one system, and :func:`orchestrator.system.pack` turns
either into the ``.ssp`` archive the other tools read.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from orchestrator.system.ssd import write_ssd
from ..errors import RendezvousError
from ..files import replacing

SOURCE = Path(__file__).resolve().parent / "trivial_fmu.c"

_FAIL = (("fail_step_at", 3, "parameter", -1.0), ("fail_get_at", 4, "parameter", -1.0))
#: model name -> (compile-time macro, GUID in the C source, variables)
#: variables: (name, value reference, causality, start or None). ``fail_step_at`` and ``fail_get_at``
#: (for tests of error handling): from that time on (>= 0), fmi2DoStep or fmi2GetReal fails.
MODELS = {
    "BenchIntegrator": ("BENCH_INTEGRATOR", "{b3e1c0de-0000-4000-8000-000000000001}",
                        (("u", 0, "input", 0.0), ("x", 1, "output", None), ("x0", 2, "parameter", 0.0)) + _FAIL),
    "BenchGain": ("BENCH_GAIN", "{b3e1c0de-0000-4000-8000-000000000002}",
                  (("u", 0, "input", 0.0), ("y", 1, "output", None), ("c", 2, "parameter", 1.0)) + _FAIL),
}
#: The communication step of the trivial systems [s] (1 ms: a whole number of nanoseconds, as libcosim wants).
STEP = 1e-3


class TrivialBuildError(RendezvousError, RuntimeError):
    """The trivial FMUs could not be compiled (the message has the compiler's output)."""


def model_description(name: str) -> str:
    """The ``modelDescription.xml`` of trivial FMU ``name`` (a key of :data:`MODELS`)."""
    _, guid, variables = MODELS[name]
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{guid}" '
             'generationTool="rendezvous-fmu bench" variableNamingConvention="flat" numberOfEventIndicators="0">',
             f'  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true" '
             'canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" '
             'canGetAndSetFMUstate="false" canSerializeFMUstate="false"/>',
             f'  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="{STEP!r}"/>',
             "  <ModelVariables>"]
    for vname, vr, caus, start in variables:
        if caus == "output":
            attrs, real = 'causality="output" variability="continuous" initial="calculated"', "<Real/>"
        elif caus == "input":
            attrs, real = 'causality="input" variability="continuous"', f'<Real start="{start!r}"/>'
        else:
            attrs, real = 'causality="parameter" variability="fixed" initial="exact"', f'<Real start="{start!r}"/>'
        lines.append(f'    <ScalarVariable name="{vname}" valueReference="{vr}" {attrs}>{real}</ScalarVariable>')
    lines.append("  </ModelVariables>")
    # indices are 1-based positions in ModelVariables: u = 1, output = 2, parameter = 3
    feedthrough = "1" if name == "BenchGain" else ""
    initial = "1 3" if name == "BenchGain" else "3"
    lines += ["  <ModelStructure>", f'    <Outputs><Unknown index="2" dependencies="{feedthrough}"/></Outputs>',
              f'    <InitialUnknowns><Unknown index="2" dependencies="{initial}"/></InitialUnknowns>',
              "  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def c_compiler() -> list[str]:
    """The machine's C compiler: ``$CC``, ``cc``, ``gcc`` or ``clang``, else ziglang's (``python -m ziglang cc``)."""
    if os.environ.get("CC"):
        return os.environ["CC"].split()
    for c in ("cc", "gcc", "clang"):
        p = shutil.which(c)
        if p:
            return [p]
    if importlib.util.find_spec("ziglang") is not None:
        return [sys.executable, "-m", "ziglang", "cc"]
    raise TrivialBuildError("no C compiler found for the bench's trivial FMUs: install one (Debian: apt-get install "
                            "gcc) or run 'pip install ziglang', or set CC")


def _compile(name: str, out: Path):
    import fmpy

    macro = MODELS[name][0]
    headers = Path(fmpy.__file__).resolve().parent / "c-code"
    cmd = c_compiler() + ["-std=c99", "-O2", "-fPIC", "-shared", "-Wall", f"-D{macro}", "-I", str(headers),
                          str(SOURCE), "-o", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise TrivialBuildError(f"compiling {name} failed ({' '.join(cmd)}):\n{r.stderr}")


def build_trivial(out_dir) -> dict:
    """Build both trivial FMUs into ``out_dir``; return ``{model name: path of the .fmu}``.

    An FMU already there from the same C source and description is kept (the
    archive's comment carries their hash).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name in MODELS:
        md = model_description(name)
        key = hashlib.sha256(SOURCE.read_bytes() + md.encode()).hexdigest().encode()
        path = out_dir / f"{name}.fmu"
        if path.exists():
            try:
                with zipfile.ZipFile(path) as z:
                    if z.comment == key:
                        paths[name] = str(path)
                        continue
            except zipfile.BadZipFile:
                pass
        with tempfile.TemporaryDirectory(prefix="rdv_trivial_") as d:
            so = Path(d) / f"{name}.so"
            _compile(name, so)
            with replacing(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
                z.writestr("modelDescription.xml", md)
                info = zipfile.ZipInfo(f"binaries/linux64/{name}.so", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o755 << 16
                z.writestr(info, so.read_bytes())
                z.comment = key
        paths[name] = str(path)
    return paths


def pairs_ssd(path, fmus: dict, n_pairs: int = 1, stop_time: float = 1.0, algorithm="gauss-seidel") -> str:
    """Write an SSD of ``n_pairs`` independent integrator-gain loops; return its path.

    Components are ``integrator`` and ``gain`` for one pair, ``integrator_i``
    and ``gain_i`` (i = 1..n) for several. ``fmus`` is what
    :func:`build_trivial` returns.
    """
    if n_pairs < 1:
        raise ValueError(f"n_pairs = {n_pairs!r}: must be >= 1")
    comps, conns, kinds = [], [], {}
    for i in range(1, n_pairs + 1):
        sfx = "" if n_pairs == 1 else f"_{i}"
        a, b = f"integrator{sfx}", f"gain{sfx}"
        comps += [(a, os.path.abspath(fmus["BenchIntegrator"]), {}, 1),
                  (b, os.path.abspath(fmus["BenchGain"]), {}, 1)]
        conns += [(a, "x", b, "u"), (b, "y", a, "u")]
        kinds.update({(a, "x"): ("output", "Real"), (b, "u"): ("input", "Real"),
                      (b, "y"): ("output", "Real"), (a, "u"): ("input", "Real")})
    name = "trivial-pair" if n_pairs == 1 else f"trivial-{n_pairs}-pairs"
    write_ssd(path, name, comps, conns, f"{n_pairs} integrator-gain loop(s) of trivial C FMUs (bench)", 0.0,
              stop_time, STEP, algorithm, kinds)
    return str(path)


def pair_ssd(path, fmus: dict, stop_time: float = 1.0, algorithm="gauss-seidel") -> str:
    """Write the two-FMU loop (components ``integrator`` and ``gain``) as an SSD; return its path."""
    return pairs_ssd(path, fmus, 1, stop_time, algorithm)
