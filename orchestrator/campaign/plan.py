"""Planning a campaign: pack the system, check the dispersion against it (nominal values), and fix the
campaign's identity (``campaign.json``: a different campaign in the same folder is refused)."""

from __future__ import annotations

import hashlib
import json
import os
import sys
from dataclasses import dataclass, field

from ..system.spec import SystemSpecError
from .common import (CAMPAIGN_FILE, FORMAT, META_COLUMNS, SYSTEM_FILE, TAIL_COLUMNS, CampaignError,
                     metric_names)
from .table import _cell
from ..files import output_folder, replacing


@dataclass
class Plan:
    system: str
    name: str
    out_dir: str
    ssp_path: str
    sha256: str
    dispersion: object
    loops: dict
    nominal: dict
    user_sets: list
    columns: list
    stop_time: float
    step: float
    algorithm: str
    seed: int
    runs: int
    criteria: list = field(default_factory=list)
    identity: dict = field(default_factory=dict)
    #: The components as every run ran them (FMU file name, sha256, GUID, FMI version, build; ``replaced``),
    #: for ``campaign.json`` (:func:`orchestrator.results.record.components`).
    components: list = field(default_factory=list)

    def task(self, run: int) -> tuple:
        """``(row, task)``: the run's dispersed values (the start of its row) and what a worker needs."""
        from .dispersion import DispersionError, run_rng

        row = {"run": run, "seed": self.seed}
        try:
            values = self.dispersion.sample(run_rng(self.seed, run), self.nominal, self.loops)
        except DispersionError as exc:
            return dict(row, status="failed", success=False, error="; ".join(exc.problems)), None
        row.update(values)
        sets = [s for s in self.user_sets if s.split("=", 1)[0].strip() not in values]
        sets += [f"{n}={_cell(v)}" for n, v in values.items()]
        return row, {"run": run, "sets": sets, "stop_time": self.stop_time, "step": self.step,
                     "algorithm": self.algorithm, "sha256": self.sha256}

    def tasks(self, skip=()):
        """The runs to do, lazily: ``(row, task)`` of every run ``0 .. runs-1`` not in ``skip`` (a set of
        run indices), in run order, each planned only when it is pulled (``task`` is ``None`` for a run
        whose draw failed: its row is final). Memory does not grow with ``runs``; run ``i``'s values are
        drawn from its own generator (:func:`~.dispersion.run_rng`), so they do not depend on which
        runs are skipped or in what order runs are pulled."""
        for run in range(self.runs):
            if run not in skip:
                yield self.task(run)

    def finish_row(self, row: dict, result: dict) -> dict:
        m = {k: result["metrics"].get(k) for k in metric_names()}
        m["riccati_fallback_steps"] = result.get("riccati_fallback_steps")
        success = result["status"] == "completed" and all(c.passes(m) for c in self.criteria)
        return dict(row, status=result["status"], success=success, error=result["error"], **m,
                    end_time_s=result["end_time_s"], wall_time_s=result["wall_time_s"],
                    cpu_time_s=result.get("cpu_time_s"), worker=result.get("worker"))


def _vector_elements(system):
    """``name -> [element names]`` for the loaded system: ``"plant.r0"`` -> ``["plant.r0[1]", ...]``, or ``[]``."""
    from ..system.parameters import vector_elements

    def elements(name):
        comp, _, var = name.partition(".")
        md = system.model_descriptions.get(comp)
        if md is None or any(v.name == var for v in md.modelVariables):
            return []
        return [f"{comp}.{e}" for e in vector_elements([v.name for v in md.modelVariables], var)]

    return elements


def _nominals(disp, loops, system, problems):
    """Nominal value of every dispersed name (binding, ``--set`` or start value), checking each name."""
    from ..system.spec import base_type, did_you_mean

    spec, mds = system.spec, system.model_descriptions
    connected = {(c.end_element, c.end_connector): f"{c.start_element}.{c.start_connector}"
                 for c in spec.connections}
    needs = disp.needs_nominal(loops)
    nominal = {}
    for v in disp.active(loops):
        for name in v.names:
            comp, var = name.split(".", 1)
            where = f"{v.where}: {name!r}"
            if comp not in spec.components:
                problems.append(f"{where}: no component {comp!r} (components: {', '.join(spec.components)})")
                continue
            vs = {x.name: x for x in mds[comp].modelVariables}
            if var not in vs:
                problems.append(f"{where}: {comp} ({mds[comp].modelName}) has no variable {var!r}"
                                + did_you_mean(var, vs))
                continue
            mv = vs[var]
            if mv.causality not in ("parameter", "input"):
                problems.append(f"{where}: is an {mv.causality}: only parameters and inputs can be dispersed")
                continue
            if (comp, var) in connected:
                problems.append(f"{where}: is connected (its value comes from {connected[(comp, var)]}): it cannot "
                                "be dispersed")
                continue
            if v.distribution != "fixed" and base_type(mv.type) != "Real":
                problems.append(f"{where}: is {mv.type}: a {v.distribution} distribution needs a Real variable "
                                "(use 'fixed')")
                continue
            value = system.value(comp, var)
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                nominal[name] = float(value)
            else:
                nominal[name] = None
                if name in needs:
                    problems.append(f"{where}: nominal value {value!r} is not a number, but the {v.distribution} "
                                    "distribution is relative to it")
    return nominal


def plan_campaign(system, runs, seed, dispersion=None, out_dir=None, stop_time=None, step=None, algorithm=None,
                  sets=(), replaces=(), fmu_dir="build/fmus", log=None, allow_mismatch=False) -> Plan:
    """Pack the system into ``DIR/system.ssp``, check the dispersion against it, and fix the campaign's identity.

    Raises
    ------
    CampaignError, DispersionError, SystemSpecError
        Bad input (every problem together), or DIR holding a different campaign.
    """
    from . import dispersion as dsp
    from ..engine import Execution
    from ..results import loops as closed_loops
    from ..system import load_system, pack

    log = log or (lambda m: print(m, file=sys.stderr))
    problems = []
    if not isinstance(runs, int) or isinstance(runs, bool) or runs < 1:
        problems.append(f"--runs {runs!r}: must be an integer >= 1")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        problems.append(f"--seed {seed!r}: must be an integer >= 0")
    if problems:
        raise CampaignError(problems)
    disp = dispersion if isinstance(dispersion, dsp.Dispersion) else (
        dsp.default() if dispersion is None else dsp.load(dispersion))
    out_dir = out_dir or os.path.join("results", "montecarlo", os.path.splitext(os.path.basename(str(system)))[0])
    output_folder(out_dir)
    ssp_path = os.path.join(out_dir, SYSTEM_FILE)
    with replacing(ssp_path, keep_extension=True) as tmp:  # moved into place once the campaign is checked
        pack(system, tmp, fmu_dir, (), replaces, log)
        with open(tmp, "rb") as fh:
            sha = hashlib.sha256(fh.read()).hexdigest()
        # a user's --set of one copy of a system parameter warns here, once (--allow-mismatch: meant); the runs'
        # dispersed values are the plant's alone by design (a model-error study) and warn nowhere
        with load_system(tmp, sets, (), fmu_dir, log, allow_mismatch=allow_mismatch) as loaded:
            spec = loaded.spec
            disp = disp.with_vectors(_vector_elements(loaded))  # plant.r0 -> plant.r0[1..3]
            problems += [f"{v.where}: {v.names[0]!r}: a direction distribution needs a vector (or 2 names or more)"
                         for v in disp.variables if v.distribution == "direction" and len(v.names) < 2]
            from ..results.record import components as recorded_components

            replaced = {r.split("=", 1)[0].strip(): r.split("=", 1)[1].strip() for r in replaces if "=" in r}
            comps = [dict(c, fmu=os.path.basename(c["fmu"])) for c in recorded_components(loaded, replaced)]
            loops = closed_loops(loaded)
            loops = {k: loops.get(k) for k in dsp.LOOPS}
            nominal = _nominals(disp, loops, loaded, problems)
            H = step if step is not None else spec.step
            T = stop_time if stop_time is not None else spec.stop_time
            algo = algorithm or spec.algorithm or "gauss-seidel"
            if H is None:
                problems.append(f"{system}: no communication step: give --step")
            if T is None:
                problems.append(f"{system}: no stop time: give --stop-time")
            if H is not None and T is not None:
                try:
                    Execution(loaded, H, T, algo)  # checks step, stop time, rates, algorithm
                except SystemSpecError as exc:
                    problems += exc.problems
            name = spec.name
        if problems:
            raise CampaignError(problems)
        columns = list(META_COLUMNS) + disp.columns(loops) + metric_names() + list(TAIL_COLUMNS)
        identity = {"format": FORMAT, "system_name": name, "system_sha256": sha, "seed": seed,
                    "dispersion": disp.data, "stop_time_s": float(T), "step_s": float(H), "algorithm": algo,
                    "sets": list(sets), "replaces": list(replaces), "columns": columns}
        cfile = os.path.join(out_dir, CAMPAIGN_FILE)
        if os.path.exists(cfile):
            with open(cfile) as fh:
                old = json.load(fh)
            diff = [k for k in identity if _canon(old.get("identity", {}).get(k)) != _canon(identity[k])]
            if diff:
                what = {"system_sha256": "the system or its FMUs changed (sha256 of the packed system)"}
                raise CampaignError([f"{out_dir} holds a different campaign: "
                                     + "; ".join(what.get(k, f"{k}: {_short(old.get('identity', {}).get(k))} -> "
                                                             f"{_short(identity[k])}") for k in diff)
                                     + ". Use another --out, or delete the folder to start again."])
    zero = sorted(n for n in disp.needs_nominal(loops) if nominal.get(n) == 0.0)
    if zero:
        log(f"montecarlo: note: relative dispersion of a zero nominal leaves {', '.join(zero)} at 0")
    plan = Plan(str(system), name, out_dir, ssp_path, sha, disp, loops, nominal, list(sets), columns, float(T),
                float(H), algo, seed, runs, disp.criteria(loops), identity, comps)
    return plan


def _canon(x) -> str:
    return json.dumps(x, sort_keys=True, allow_nan=True)


def _short(x) -> str:
    s = _canon(x)
    return s if len(s) <= 80 else s[:77] + "..."
