"""The FMUs in the layout of the FMI Cross-Check (https://github.com/modelica/fmi-cross-check).

:func:`write_cross_check` writes, per FMU, what the Cross-Check rules (version 4.1,
``FMI-CROSS-CHECK-RULES.md`` section 9.1.4-9.1.5, and the repository's README) ask of an
exporting tool::

    fmus/2.0/cs/linux64/rendezvous-fmu/<version>/<Model>/
        <Model>.fmu          the FMU
        <Model>_in.csv       the input signals (every input of the model description)
        <Model>_ref.csv      the reference results, computed by running the FMU itself
        <Model>_ref.opt      StartTime, StopTime, StepSize, RelTol (and OutputIntervalLength)
        README.txt           what the FMU is, the experiment, how the reference was made

Not written: ``notCompliantWithLatestRules`` (only for entries that do not comply),
``passed``/``failed``/``rejected`` and ``_out.csv`` (they belong to *importing* tools'
``results/`` folders), and the ``_cc.*`` Compliance Checker files of earlier rule versions.

The CSV files follow the rules' appendix: comma separated, the quoted variable names of the
model description in the first line (``"time"`` first), unquoted numbers (Booleans 0/1), times
increasing, a discontinuity of an input as two rows with the same time (before, then after),
well under 1 MB each. Every communication point is a row of ``_in.csv``, so that an importer
that interpolates linearly applies exactly the tabulated values.

The reference is the FMU's own run through fmpy: at every communication point ``t_k = t0 + k h``
the inputs of ``t_k`` (after a discontinuity, its right value) are set, the outputs read (row
``k``), and the FMU steps to ``t_k+1`` with the inputs held. For an output that depends on an
input directly (a controller's command) this is the value at ``t_k`` for the inputs at ``t_k``.
"""

from __future__ import annotations

import importlib.metadata
import math
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from models.components import COMPONENTS
from models.plant import PlantParams, RelativeMotionPlant

#: The Cross-Check tool ID of this project's exporter (the directory name under the platform).
TOOL = "rendezvous-fmu"
FMI_VERSION, FMI_TYPE = "2.0", "cs"
#: Platforms of the Cross-Check layout; the FMUs' reference runs are made on this machine's.
PLATFORMS = ("c-code", "darwin64", "linux32", "linux64", "win32", "win64")
#: The rules' limit on a CSV file [bytes], and on an FMU (fmpy's validate_vendor_repo).
CSV_LIMIT, FMU_LIMIT = 1_000_000, 10_000_000


@dataclass(frozen=True)
class Experiment:
    """One FMU's cross-check experiment.

    Attributes
    ----------
    start, stop, step : float
        Start and stop time and communication step [s].
    rel_tol : float
        ``RelTol`` of the ``_ref.opt``: the relative tolerance the FMU integrates with (its own;
        the FMUs do not take the importer's), or 1e-4 for the FMUs without a continuous state.
    outputs : tuple of str
        The reference variables (at most 10, as the rules recommend).
    inputs : str
        What the input signals are, for the README.
    """

    start: float
    stop: float
    step: float
    rel_tol: float
    outputs: tuple
    inputs: str

    @property
    def n(self) -> int:
        return int(round((self.stop - self.start) / self.step))

    def times(self) -> list:
        """The communication points ``t0 + k h`` (as a master computes them: no accumulated sum)."""
        return [self.start + k * self.step for k in range(self.n + 1)]


def _vec(name, n):
    return tuple(f"{name}[{i}]" for i in range(1, n + 1))


_CTRL_OUT = _vec("F", 3) + _vec("tau", 3) + ("riccati_ok",)
_ACT_OUT = _vec("tau", 3) + _vec("h_w", 3) + ("saturated",)
_FEED = ("the free (uncontrolled) motion of the plant from the paper's initial state (Tables 1 and 2), "
         "computed by this project's models every 10 s: r, v, q, w, r_T, omega_T, omegadot_T; h_w = 0")
_CMD = ("a torque command tau_cmd, piecewise constant: [0.5, -0.3, 0.2] N.m from 0 s, [6, 0, -2] N.m "
        "from 4 s (beyond the HR0610 wheels' 5 N.m), 0 from 7 s")
#: The experiment of every FMU written.
EXPERIMENTS = {
    "RelativeMotionPlant": Experiment(
        0.0, 1000.0, 10.0, 1e-11, _vec("r", 3) + _vec("v", 3) + _vec("q", 4),
        "a force burn F = [25, -10, 5] N (LVLH) from 0 to 500 s, then none; a constant torque "
        "tau = [0.05, 0, -0.02] N.m (chaser frame); h_w, F_dist, tau_dist = 0"),
    "SDREController": Experiment(0.0, 1000.0, 10.0, 1e-4, _CTRL_OUT, _FEED),
    "LQRController": Experiment(0.0, 1000.0, 10.0, 1e-4, _CTRL_OUT, _FEED),
    "ReactionWheelActuator": Experiment(0.0, 10.0, 0.1, 1e-11, _ACT_OUT, _CMD),
    "ThrusterActuator": Experiment(0.0, 10.0, 0.1, 1e-4, _ACT_OUT, _CMD),
}


def version() -> str:
    """This project's version (the installed distribution ``rendezvous-fmu``, else ``pyproject.toml``)."""
    try:
        return importlib.metadata.version("rendezvous-fmu")
    except importlib.metadata.PackageNotFoundError:
        import tomllib

        pyproject = Path(__file__).resolve().parent.parent / "pyproject.toml"
        return tomllib.loads(pyproject.read_text())["project"]["version"]


def _input_names(name) -> list:
    comp = COMPONENTS[name]
    return [n for v in comp.variables("input") for n in v.element_names()]


def _free_plant_trajectory(exp: Experiment) -> list:
    """The plant's free motion (default parameters, no input) at the experiment's points, as controller inputs."""
    plant = RelativeMotionPlant(PlantParams())
    rows = []
    times = exp.times()
    for k, t in enumerate(times):
        o = plant.outputs(t)
        row = {}
        for port, n in (("r", 3), ("v", 3), ("q", 4), ("w", 3)):
            row.update(zip(_vec(port, n), map(float, o[port])))
        row.update(zip(_vec("h_w", 3), (0.0, 0.0, 0.0)))
        row.update({"r_T": float(o["r_T"]), "omega_T": float(o["omega_T"]), "omegadot_T": float(o["omegadot_T"])})
        rows.append((t, row))
        if k < exp.n:
            plant.do_step(t, exp.step)
    return rows


def _piecewise(exp: Experiment, pieces) -> list:
    """Rows at every communication point of a piecewise-constant signal.

    ``pieces``: ``[(k_from, {name: value}), ...]`` with increasing step indices ``k_from``, the
    first 0. At each ``k_from > 0`` two rows of the same time: the value before, then after.
    """
    rows = []
    times = exp.times()
    j = 0
    for k, t in enumerate(times):
        if j + 1 < len(pieces) and k == pieces[j + 1][0]:
            rows.append((t, dict(pieces[j][1])))  # the left value at the discontinuity
            j += 1
        rows.append((t, dict(pieces[j][1])))
    return rows


def input_signals(name: str) -> list:
    """The input rows of FMU ``name``'s experiment: ``[(time, {input name: value}), ...]``.

    Every input of the model description has a value in every row; a time appears twice at a
    discontinuity (the left value, then the right one, which holds from that time on).
    """
    exp = EXPERIMENTS[name]
    names = _input_names(name)
    zero = dict.fromkeys(names, 0.0)
    if name == "RelativeMotionPlant":
        tau = dict(zip(_vec("tau", 3), (0.05, 0.0, -0.02)))
        burn = zero | tau | dict(zip(_vec("F", 3), (25.0, -10.0, 5.0)))
        rows = _piecewise(exp, [(0, burn), (exp.n // 2, zero | tau)])
    elif name in ("SDREController", "LQRController"):
        rows = [(t, zero | r) for t, r in _free_plant_trajectory(exp)]
    elif name in ("ReactionWheelActuator", "ThrusterActuator"):
        cmd = [(0.5, -0.3, 0.2), (6.0, 0.0, -2.0), (0.0, 0.0, 0.0)]
        k4, k7 = int(round(4.0 / exp.step)), int(round(7.0 / exp.step))
        rows = _piecewise(exp, [(k, zero | dict(zip(_vec("tau_cmd", 3), c))) for k, c in zip((0, k4, k7), cmd)])
    else:
        raise KeyError(f"no cross-check experiment for FMU {name!r}; known: {', '.join(EXPERIMENTS)}")
    for t, r in rows:
        if set(r) != set(names):
            raise AssertionError(f"{name}: input row at t = {t!r} has {sorted(r)}, the model {names}")
    return rows


def inputs_at_points(rows) -> list:
    """The input values that hold from each communication point: the last row of each time."""
    out = {}
    for t, r in rows:
        out[t] = r
    return [out[t] for t in sorted(out)]


def _literal(x) -> str:
    """A CSV number: a C floating-point literal that reads back to the same double; Booleans 0/1."""
    if isinstance(x, (bool, np.bool_)):
        return "1" if x else "0"
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"{x!r} cannot be written to a cross-check CSV file")
    return repr(x)


def write_csv(path: Path, names, rows) -> Path:
    """Write ``rows`` (``[(time, {name: value})]``) as a cross-check CSV file with columns ``names``."""
    lines = [",".join(f'"{n}"' for n in ("time", *names))]
    for t, r in rows:
        lines.append(",".join([_literal(t)] + [_literal(r[n]) for n in names]))
    path.write_text("\n".join(lines) + "\n")
    size = path.stat().st_size
    if size > CSV_LIMIT:
        raise ValueError(f"{path}: {size} bytes, beyond the cross-check rules' limit of {CSV_LIMIT} bytes")
    return path


def run_reference(fmu_path, name: str, rows) -> list:
    """Run FMU ``name`` (file ``fmu_path``) through fmpy with the input ``rows``; return the output rows.

    At every communication point ``t_k``: set the inputs that hold from ``t_k``, read the outputs
    (row ``k``), then ``fmi2DoStep(t_k, h)``. Booleans are read as 0/1.

    Raises
    ------
    RuntimeError
        If an FMI call fails (with the FMU's log lines).
    """
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    exp = EXPERIMENTS[name]
    md = read_model_description(str(fmu_path))
    var = {v.name: v for v in md.modelVariables}
    inputs = inputs_at_points(rows)
    in_names = _input_names(name)
    real_in = [var[n].valueReference for n in in_names]
    outs = [(n, var[n].type, var[n].valueReference) for n in exp.outputs]
    log = []

    def logger(env, instance, status, category, message):
        log.append(message.decode("utf-8", "replace") if message else "")

    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE, calloc, free)

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    unzipdir = extract(str(fmu_path), unzipdir=tempfile.mkdtemp(prefix="rdv_xc_"))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name)
    result = []
    try:
        fmu.instantiate(callbacks=callbacks)
        try:
            fmu.setupExperiment(tolerance=exp.rel_tol, startTime=exp.start, stopTime=exp.stop)
            fmu.enterInitializationMode()
            fmu.setReal(real_in, [inputs[0][n] for n in in_names])
            fmu.exitInitializationMode()
            for k, t in enumerate(exp.times()):
                fmu.setReal(real_in, [inputs[k][n] for n in in_names])
                row = {}
                for n, typ, vr in outs:
                    row[n] = bool(fmu.getBoolean([vr])[0]) if typ == "Boolean" else float(fmu.getReal([vr])[0])
                result.append((t, row))
                if k < exp.n:
                    fmu.doStep(currentCommunicationPoint=t, communicationStepSize=exp.step)
            fmu.terminate()
        finally:
            fmu.freeInstance()
    except Exception as exc:
        raise RuntimeError(f"{name}: the reference run failed at t = {result[-1][0] if result else exp.start!r}: "
                           f"{exc}" + ("".join(f"\n  {m}" for m in log))) from None
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)
    return result


def _readme(name: str, ver: str, platform: str) -> str:
    import fmpy

    comp = COMPONENTS[name]
    exp = EXPERIMENTS[name]
    return f"""{name} ({TOOL} {ver}), FMI {FMI_VERSION} co-simulation, {platform}

{comp.DESCRIPTION}

Files
  {name}.fmu       the FMU (its documentation/index.html lists every variable)
  {name}_in.csv    input signals: {exp.inputs}
  {name}_ref.csv   reference results: {', '.join(exp.outputs)}
  {name}_ref.opt   the experiment: {exp.start:g} s to {exp.stop:g} s, communication step {exp.step:g} s

Experiment
  Every communication point t_k = {exp.start:g} + k * {exp.step:g} s is a row of {name}_in.csv (a
  discontinuity is two rows of the same time, the value before and after; the value after holds
  from t_k on). The reference was computed by running this FMU with FMPy {fmpy.__version__}: at
  each t_k the inputs of t_k are set, the outputs read (the row of t_k), then fmi2DoStep(t_k,
  {exp.step:g}) with the inputs held. The parameters are the FMU's start values. The FMU
  integrates with its own tolerance (not the importer's); RelTol in {name}_ref.opt is the one
  it used{'' if exp.rel_tol != 1e-4 else ' (the FMU has no continuous state)'}.

Requirements
  The FMU's binary runs the model in CPython 3.11 with numpy and scipy: in a Python host
  (e.g. FMPy) the host's interpreter; in any other host the libpython recorded at build time
  in resources/python.txt. Build the FMUs on (or for) the machine that runs them
  ('rendezvous build'). Set OPENBLAS_NUM_THREADS=1 in a Python host.
"""


def _ref_opt(exp: Experiment) -> str:
    return (f"StartTime, {exp.start!r}\nStopTime, {exp.stop!r}\nStepSize, {exp.step!r}\nRelTol, {exp.rel_tol!r}\n"
            f"OutputIntervalLength, {exp.step!r}\n")


def write_cross_check(root, fmu_dir=None) -> Path:
    """Write this project's five FMUs with their reference results in the FMI Cross-Check layout.

    Parameters
    ----------
    root : str or os.PathLike
        The cross-check repository (or an empty folder): the files go to
        ``root/fmus/2.0/cs/<platform>/rendezvous-fmu/<version>/<Model>/``.
    fmu_dir : str or os.PathLike, optional
        A folder with the built FMUs (``<Model>.fmu``) to copy; by default each FMU is built
        (:func:`fmus.build.build`) into its folder.

    Returns
    -------
    pathlib.Path
        The folder ``root/fmus/2.0/cs/<platform>/rendezvous-fmu/<version>`` holding one folder per FMU.

    Raises
    ------
    FileNotFoundError
        If ``fmu_dir`` lacks one of the FMUs.
    RuntimeError
        If this machine's platform is not one of the cross-check's, or a reference run fails.
    ValueError
        If a file would exceed the rules' size limits.

    Notes
    -----
    ``<platform>`` is this machine's (fmpy's name: ``linux64`` here), the one the references are
    computed on; ``<version>`` is this project's version (distribution ``rendezvous-fmu``).
    """
    import fmpy

    platform = fmpy.platform
    if platform not in PLATFORMS:
        raise RuntimeError(f"platform {platform!r} has no cross-check folder (one of {', '.join(PLATFORMS)})")
    ver = version()
    base = Path(root) / "fmus" / FMI_VERSION / FMI_TYPE / platform / TOOL / ver
    if fmu_dir is not None:
        missing = [n for n in EXPERIMENTS if not (Path(fmu_dir) / f"{n}.fmu").is_file()]
        if missing:
            raise FileNotFoundError(f"fmu_dir {str(fmu_dir)!r} has no {', '.join(m + '.fmu' for m in missing)}")
    for name, exp in EXPERIMENTS.items():
        d = base / name
        d.mkdir(parents=True, exist_ok=True)
        fmu = d / f"{name}.fmu"
        if fmu_dir is not None:
            shutil.copyfile(Path(fmu_dir) / f"{name}.fmu", fmu)
        else:
            from .build import build

            build(name, d)
        if fmu.stat().st_size > FMU_LIMIT:
            raise ValueError(f"{fmu}: {fmu.stat().st_size} bytes, beyond the limit of {FMU_LIMIT} bytes")
        rows = input_signals(name)
        write_csv(d / f"{name}_in.csv", _input_names(name), rows)
        write_csv(d / f"{name}_ref.csv", exp.outputs, run_reference(fmu, name, rows))
        (d / f"{name}_ref.opt").write_text(_ref_opt(exp))
        (d / "README.txt").write_text(_readme(name, ver, platform))
    return base
