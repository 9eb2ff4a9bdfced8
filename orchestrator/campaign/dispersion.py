"""Dispersion files of ``rendezvous montecarlo``: which variables vary, how, within which bounds, and what success is.

A dispersion is data (TOML or JSON, or :data:`DEFAULT`, the paper's robustness
case: 10 % state and parameter uncertainty and 1e-4 disturbances, read from the
shipped ``orchestrator/scenarios/dispersion-paper.toml``, its only definition). Each
``[[variable]]`` entry names one FMU variable (``name``) or several
(``names``), as ``component.variable`` with FMI structured names
(``plant.r0[1]``, ``plant.I_C[2,2]``; a vector's name, ``plant.r0``, stands for all its
elements), and a distribution:

``uniform``
    ``relative = r``: nominal * (1 + U(-r, r)); or ``low``, ``high``: U(low, high).
``normal``
    ``std = s`` or ``relative = r`` (s = r * |nominal|); ``mean`` defaults to the nominal.
``direction``
    the variables together are a vector of length ``magnitude`` in a uniformly
    random direction (e.g. a constant disturbance force of 1e-4 N).
``fixed``
    ``value``: the same value in every run (failure injection, or a what-if).

``min`` and ``max`` bound ``uniform`` and ``normal`` draws (truncation: a draw
outside is drawn again). ``loop = "position"`` or ``"attitude"`` makes an entry
apply only to systems whose controller closes that loop (its
``control_position`` / ``control_attitude`` parameter), so one file serves
every scenario. The nominal value is the system's: its parameter binding, a
``--set`` value, or the FMU's start value.

``[[success]]`` entries are the success criteria: ``metric`` (a key of
:data:`models.metrics.METRIC_DOCS`) must not be null (the threshold was
reached) and must lie within the optional ``min`` and ``max``; ``loop`` as
above. Without any, :data:`DEFAULT` 's criteria apply. A run succeeds when it
completed and meets every criterion that applies.

Every draw of a run comes from its own generator, ``numpy.random.default_rng(
SeedSequence(seed, spawn_key=(run,)))``, in the order of the file: a run's
values depend only on the campaign seed and its index, never on the number of
runs, the workers, or the order in which runs finish.
"""

from __future__ import annotations

import copy
import json
import math
import os
from dataclasses import dataclass

from ..system.spec import SystemSpecError

DISTRIBUTIONS = ("uniform", "normal", "direction", "fixed")
LOOPS = ("position", "attitude")
#: Keys allowed in a ``[[variable]]`` entry, per distribution (besides name/names, distribution, loop, description).
_KEYS = {"uniform": {"relative", "low", "high", "min", "max"},
         "normal": {"relative", "std", "mean", "min", "max"},
         "direction": {"magnitude"},
         "fixed": {"value"}}
_COMMON = {"name", "names", "distribution", "loop", "description"}
_TOP = {"description", "variable", "success"}
_SUCCESS_KEYS = {"metric", "min", "max", "loop", "description"}
#: Draws outside ``min``/``max`` are repeated at most this many times.
MAX_DRAWS = 1000
#: Metrics the campaign adds to those of :data:`models.metrics.METRIC_DOCS`.
EXTRA_METRICS = {"riccati_fallback_steps": "communication points at which the controller reported riccati_ok = "
                                           "false (no stabilising Riccati solution; the last valid gain was held)"}

#: Where the paper's robustness case is defined, once: the shipped dispersion file (package data, relative to
#: the ``orchestrator`` package; ``pyproject.toml`` ships ``scenarios/*.toml``).
DEFAULT_FILE = "scenarios/dispersion-paper.toml"
#: The name :func:`default` gives as the dispersion's source (the path in the repository, the same on every
#: machine, so it can be recorded in ``summary.json`` and ``docs/results``).
DEFAULT_SOURCE = "orchestrator/" + DEFAULT_FILE


def _read_default() -> dict:
    import tomllib
    from importlib.resources import files

    return tomllib.loads(files("orchestrator").joinpath(DEFAULT_FILE).read_text(encoding="utf-8"))


#: The paper's robustness case (section 7), as read from :data:`DEFAULT_SOURCE`: plant mass, initial state
#: and inertia each within +-10 % of nominal (uniform), a constant 1e-4 N (position) or 1e-4 N.m (attitude)
#: disturbance in a random direction; the controller keeps its nominal model. The file is the only
#: definition: this dict is its parsed content (``rendezvous montecarlo`` without ``--dispersion`` and
#: ``rendezvous report`` use it).
DEFAULT = _read_default()


class DispersionError(SystemSpecError):
    """A dispersion file (or its use with a system) is invalid; ``problems`` names file, entry, key and value."""


@dataclass(frozen=True)
class Variable:
    """One ``[[variable]]`` entry."""

    names: tuple
    distribution: str
    params: dict
    loop: str | None
    where: str  # "FILE: variable[3]", for messages

    def bounds(self):
        return self.params.get("min", -math.inf), self.params.get("max", math.inf)


@dataclass(frozen=True)
class Criterion:
    """One ``[[success]]`` entry."""

    metric: str
    min: float | None
    max: float | None
    loop: str | None
    description: str = ""

    def passes(self, metrics: dict) -> bool:
        v = metrics.get(self.metric)
        if v is None or not math.isfinite(v):
            return False
        return (self.min is None or v >= self.min) and (self.max is None or v <= self.max)

    def text(self) -> str:
        if self.min is not None and self.max is not None:
            t = f"{self.metric} in [{self.min:g}, {self.max:g}]"
        elif self.min is not None:
            t = f"{self.metric} >= {self.min:g}"
        elif self.max is not None:
            t = f"{self.metric} <= {self.max:g}"
        else:
            t = f"{self.metric} reached (not null)"
        return t + (f" ({self.loop} loop)" if self.loop else "")


def _applies(loop, loops) -> bool:
    """An entry with ``loop`` applies unless the system is known not to close that loop."""
    return loop is None or loops is None or loops.get(loop) is not False


@dataclass(frozen=True)
class Dispersion:
    """A validated dispersion: variables, success criteria, and where it came from."""

    description: str
    variables: tuple
    success: tuple
    source: str
    data: dict  # the file's content, normalised (for campaign.json)

    def active(self, loops=None) -> list:
        """The variable entries that apply to a system closing ``loops`` (``{"position": bool, ...}``)."""
        return [v for v in self.variables if _applies(v.loop, loops)]

    def criteria(self, loops=None) -> list:
        return [c for c in self.success if _applies(c.loop, loops)]

    def with_vectors(self, elements) -> "Dispersion":
        """This dispersion with every vector's name (``plant.r0``) replaced by its elements' names
        (``plant.r0[1]``, ``[2]``, ``[3]``), as ``elements(name)`` gives them (``[]``: not a vector); each
        element is then dispersed as the entry says (a ``direction`` entry spans all of them)."""
        import dataclasses

        variables = []
        for v in self.variables:
            names = []
            for n in v.names:
                names += elements(n) or [n]
            variables.append(dataclasses.replace(v, names=tuple(names)))
        return dataclasses.replace(self, variables=tuple(variables))

    def columns(self, loops=None) -> list:
        """The dispersed variable names, in the order of the file."""
        return [n for v in self.active(loops) for n in v.names]

    def sample(self, rng, nominal: dict, loops=None) -> dict:
        """``{name: value}`` for one run, drawn from ``rng`` in the order of the file.

        ``nominal`` maps each name to its nominal value (float, or None when not a number).

        Raises
        ------
        DispersionError
            When no draw within ``min``/``max`` is found in :data:`MAX_DRAWS` tries.
        """
        out = {}
        for v in self.active(loops):
            p = v.params
            if v.distribution == "fixed":
                for n in v.names:
                    out[n] = p["value"]
                continue
            if v.distribution == "direction":
                d = rng.normal(size=len(v.names))
                norm = math.sqrt(float(d @ d))
                for n, x in zip(v.names, d):
                    out[n] = float(p["magnitude"] * x / norm)
                continue
            lo, hi = v.bounds()
            for n in v.names:
                for _ in range(MAX_DRAWS):
                    x = self._draw(v, rng, nominal[n])
                    if lo <= x <= hi:
                        break
                else:
                    raise DispersionError([f"{v.where}: {n}: no value within [{lo!r}, {hi!r}] in {MAX_DRAWS} draws "
                                           f"(nominal {nominal[n]!r})"])
                out[n] = x
        return out

    @staticmethod
    def _draw(v, rng, nom):
        p = v.params
        if v.distribution == "uniform":
            if "relative" in p:
                return float(nom * (1.0 + rng.uniform(-p["relative"], p["relative"])))
            return float(rng.uniform(p["low"], p["high"]))
        mean = p.get("mean", nom)
        std = p["std"] if "std" in p else p["relative"] * abs(nom)
        return float(rng.normal(mean, std))

    def needs_nominal(self, loops=None) -> set:
        """Names whose draws use the nominal value (relative widths, or a normal's default mean)."""
        out = set()
        for v in self.active(loops):
            if (v.distribution == "uniform" and "relative" in v.params) or (
                    v.distribution == "normal" and ("relative" in v.params or "mean" not in v.params)):
                out.update(v.names)
        return out


def run_rng(seed: int, run: int):
    """The generator of run ``run`` of the campaign seeded ``seed`` (independent of every other run)."""
    import numpy as np

    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(run),)))


def default() -> Dispersion:
    """The paper's robustness case (:data:`DEFAULT`, read from :data:`DEFAULT_SOURCE`)."""
    return from_dict(copy.deepcopy(DEFAULT), DEFAULT_SOURCE)


def load(path) -> Dispersion:
    """Read and validate a dispersion file (``.toml`` or ``.json``).

    Raises
    ------
    DispersionError
        Every problem found, each naming the file, the entry, the key and the value.
    """
    path = str(path)
    if not os.path.isfile(path):
        raise DispersionError([f"--dispersion {path}: no such file"])
    ext = os.path.splitext(path)[1].lower()
    try:
        if ext == ".toml":
            import tomllib

            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        elif ext == ".json":
            with open(path) as fh:
                data = json.load(fh)
        else:
            raise DispersionError([f"{path}: unknown format {ext!r}: use a .toml or .json file"])
    except DispersionError:
        raise
    except Exception as exc:  # tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError
        raise DispersionError([f"{path}: not valid {ext[1:].upper()}: {exc}"]) from None
    return from_dict(data, path)


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def from_dict(data, source: str) -> Dispersion:
    """Validate dispersion ``data`` (the parsed file); every problem is collected and reported together."""
    from models.metrics import METRIC_DOCS

    problems = []
    if not isinstance(data, dict):
        raise DispersionError([f"{source}: expected a table (object) at the top level, got {type(data).__name__}"])
    for k in sorted(set(data) - _TOP):
        problems.append(f"{source}: unknown top-level key {k!r} (known: {', '.join(sorted(_TOP))})")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        problems.append(f"{source}: description = {desc!r}: must be a string")
        desc = ""
    entries = data.get("variable")
    if entries is None:
        problems.append(f"{source}: no [[variable]] entries (key 'variable': a list of tables)")
        entries = []
    elif not isinstance(entries, list):
        problems.append(f"{source}: variable = {entries!r}: must be a list of tables ([[variable]])")
        entries = []
    variables, seen = [], {}
    for i, e in enumerate(entries):
        where = f"{source}: variable[{i}]"
        v = _variable(e, where, problems)
        if v is None:
            continue
        for n in v.names:
            if n in seen:
                problems.append(f"{where}: {n!r} is already dispersed by {seen[n]}")
            seen[n] = f"variable[{i}]"
        variables.append(v)
    success = []
    crit = data.get("success")
    if crit is None:
        crit = copy.deepcopy(DEFAULT["success"])
        src_crit = "<default>"
    else:
        src_crit = source
    if not isinstance(crit, list):
        problems.append(f"{source}: success = {crit!r}: must be a list of tables ([[success]])")
        crit = []
    known = set(METRIC_DOCS) | set(EXTRA_METRICS)
    for i, c in enumerate(crit):
        where = f"{src_crit}: success[{i}]"
        if not isinstance(c, dict):
            problems.append(f"{where}: must be a table, got {c!r}")
            continue
        for k in sorted(set(c) - _SUCCESS_KEYS):
            problems.append(f"{where}: unknown key {k!r} (known: {', '.join(sorted(_SUCCESS_KEYS))})")
        m = c.get("metric")
        if m not in known:
            problems.append(f"{where}: metric = {m!r}: not a metric (known: {', '.join(sorted(known))})")
            continue
        bounds = {}
        for k in ("min", "max"):
            x = c.get(k)
            if x is not None and not (_number(x) and math.isfinite(x)):
                problems.append(f"{where}: {k} = {x!r}: must be a finite number")
                x = None
            bounds[k] = None if x is None else float(x)
        if bounds["min"] is not None and bounds["max"] is not None and bounds["min"] > bounds["max"]:
            problems.append(f"{where}: min = {bounds['min']!r} > max = {bounds['max']!r}")
        loop = _loop(c, where, problems)
        success.append(Criterion(m, bounds["min"], bounds["max"], loop, str(c.get("description", ""))))
    if problems:
        raise DispersionError(problems)
    norm = {"description": desc, "variable": entries, "success": crit}
    return Dispersion(desc, tuple(variables), tuple(success), source, json.loads(json.dumps(norm, allow_nan=True)))


def _loop(e, where, problems):
    loop = e.get("loop")
    if loop is not None and loop not in LOOPS:
        problems.append(f"{where}: loop = {loop!r}: must be one of {', '.join(LOOPS)}")
        return None
    return loop


def _variable(e, where, problems):
    if not isinstance(e, dict):
        problems.append(f"{where}: must be a table, got {e!r}")
        return None
    n0 = len(problems)
    if ("name" in e) == ("names" in e):
        problems.append(f"{where}: give exactly one of 'name' (a string) or 'names' (a list of strings)")
        return None
    names = [e["name"]] if "name" in e else e["names"]
    key = "name" if "name" in e else "names"
    if not isinstance(names, list) or not names:
        problems.append(f"{where}: {key} = {names!r}: must be a non-empty list of strings")
        return None
    for n in names:
        if not isinstance(n, str) or "." not in n.strip(".") or n != n.strip():
            problems.append(f"{where}: {key} = {n!r}: expected 'component.variable' (e.g. 'plant.chaser_mass')")
    if len(set(names)) != len(names):
        problems.append(f"{where}: {key} = {names!r}: a name is listed twice")
    dist = e.get("distribution")
    if dist not in DISTRIBUTIONS:
        problems.append(f"{where}: distribution = {dist!r}: must be one of {', '.join(DISTRIBUTIONS)}")
        return None
    for k in sorted(set(e) - _COMMON - _KEYS[dist]):
        problems.append(f"{where}: key {k!r} does not apply to a {dist} distribution "
                        f"(its keys: {', '.join(sorted(_KEYS[dist]))})")
    p = {}
    for k in sorted(_KEYS[dist] & set(e)):
        x = e[k]
        if k == "value":
            if not (_number(x) or isinstance(x, (str, bool))):
                problems.append(f"{where}: value = {x!r}: must be a number, a Boolean or a string")
            p[k] = float(x) if _number(x) else x
            continue
        if not (_number(x) and math.isfinite(x)):
            problems.append(f"{where}: {k} = {x!r}: must be a finite number")
            continue
        p[k] = float(x)
    if dist == "uniform":
        if ("relative" in e) == ("low" in e or "high" in e):
            problems.append(f"{where}: a uniform distribution needs either 'relative' or both 'low' and 'high'")
        elif "relative" not in e and ("low" not in e or "high" not in e):
            problems.append(f"{where}: a uniform distribution needs both 'low' and 'high'")
        elif "low" in p and "high" in p and not p["low"] < p["high"]:
            problems.append(f"{where}: low = {p['low']!r} must be < high = {p['high']!r}")
        elif "low" in p and "high" in p and (p["high"] < p.get("min", -math.inf) or p["low"] > p.get("max", math.inf)):
            problems.append(f"{where}: [low, high] = [{p['low']!r}, {p['high']!r}] lies outside "
                            f"[min, max] = [{p.get('min', -math.inf)!r}, {p.get('max', math.inf)!r}]")
    if dist == "normal":
        if ("std" in e) == ("relative" in e):
            problems.append(f"{where}: a normal distribution needs exactly one of 'std' or 'relative'")
    for k in ("relative", "std"):
        if k in p and p[k] < 0:
            problems.append(f"{where}: {k} = {p[k]!r}: must be >= 0")
    if "min" in p and "max" in p and not p["min"] < p["max"]:
        problems.append(f"{where}: min = {p['min']!r} must be < max = {p['max']!r}")
    if dist == "direction":
        if "magnitude" not in e:
            problems.append(f"{where}: a direction distribution needs 'magnitude'")
        elif "magnitude" in p and p["magnitude"] < 0:
            problems.append(f"{where}: magnitude = {p['magnitude']!r}: must be >= 0")
        if len(names) < 2 and not (names and "[" not in names[0]):  # one name: a whole vector (plant.F_dist)
            problems.append(f"{where}: a direction distribution needs at least 2 names (the vector's components), "
                            "or one vector's name")
    if dist == "fixed" and "value" not in e:
        problems.append(f"{where}: a fixed distribution needs 'value'")
    loop = _loop(e, where, problems)
    if len(problems) > n0:
        return None
    return Variable(tuple(names), dist, p, loop, where)


__all__ = ["DEFAULT", "DEFAULT_FILE", "DEFAULT_SOURCE", "Dispersion", "DispersionError", "Variable", "Criterion", "default", "load", "from_dict",
           "run_rng", "EXTRA_METRICS"]
