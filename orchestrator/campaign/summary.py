"""The campaign's summary: statistics (success rate with its Wilson interval, percentiles), ``summary.json``,
``summary.md`` and the plots (``histograms.png``, ``scatter_<metric>.png``)."""

from __future__ import annotations

import json
import math
import os
import re

from .common import KEY_METRICS, PERCENTILES, SUMMARY_JSON, SUMMARY_MD, SYSTEM_FILE, metric_names
from .table import _cell
from ..files import write_replacing


def wilson(k: int, n: int, z: float = 1.959963984540054):
    """95 % Wilson score interval of a success rate k / n (scipy's; ``z`` sets the confidence level,
    2 Phi(z) - 1: 0.95 by default). ``None`` when there are no runs."""
    if n == 0:
        return None
    from scipy.stats import binomtest, norm

    level = 0.95 if z == 1.959963984540054 else float(2.0 * norm.cdf(z) - 1.0)
    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method="wilson")
    return [float(ci.low), float(ci.high)]


def _stats(vals) -> dict:
    import numpy as np

    a = np.asarray(vals, float)
    out = {"n": int(a.size), "mean": float(a.mean()), "std": float(a.std(ddof=1)) if a.size > 1 else 0.0,
           "min": float(a.min())}
    for p in PERCENTILES:
        out[f"p{p}"] = float(np.percentile(a, p))
    out["max"] = float(a.max())
    return out


def _kind(error: str) -> str:
    """An error with its numbers blanked (failures grouped by kind)."""
    e = error or ""
    m = re.search(r"\[error\] ([^|]*)", e)
    if m:
        e = m.group(1)
    return re.sub(r"[-+]?\d+(\.\d*)?([eE][-+]?\d+)?", "#", e).strip()[:160]


def why_unsuccessful(summary) -> str | None:
    """One line: why runs were not successes (criteria not met, runs failed), or None at 100 %."""
    if summary["finished"] == 0 or summary["successes"] == summary["finished"]:
        return None
    n = summary["finished"]
    parts = [f"{why} in {c} of {n} runs" for why, c in summary.get("unmet_criteria", {}).items()]
    if summary["failed"]:
        parts.append(f"{summary['failed']} of {n} runs failed")
    return "not successful: " + "; ".join(parts) if parts else None


def summarize(plan, rows, execution, wall, n_new, n_resumed, complete) -> dict:
    finished = len(rows)
    completed = [r for r in rows if r["status"] == "completed"]
    failed = [r for r in rows if r["status"] != "completed"]
    k = sum(1 for r in rows if r["success"])
    metrics = {}
    for m in metric_names():
        vals = [r[m] for r in completed if isinstance(r.get(m), (int, float))]
        if vals:
            metrics[m] = _stats(vals)
    dispersed = {}
    for n in plan.dispersion.columns(plan.loops):
        vals = [r[n] for r in rows if isinstance(r.get(n), float) and math.isfinite(r[n])]
        if vals:
            s = _stats(vals)
            dispersed[n] = {"nominal": plan.nominal.get(n), "min": s["min"], "mean": s["mean"], "max": s["max"]}
    kinds = {}
    for r in failed:
        kinds[_kind(r["error"])] = kinds.get(_kind(r["error"]), 0) + 1
    unmet = {}  # why completed runs were not successes: each criterion they missed, and how often
    for r in completed:
        if r["success"]:
            continue
        for c in plan.criteria:
            v = r.get(c.metric)
            if not c.passes({c.metric: v}):
                why = f"{c.metric} not reached" if v is None or (isinstance(v, float) and not math.isfinite(v)) \
                    else f"{c.text()} not met"
                unmet[why] = unmet.get(why, 0) + 1
    walls = [r["wall_time_s"] for r in rows if isinstance(r.get("wall_time_s"), float)]
    cpus = [r["cpu_time_s"] for r in rows if isinstance(r.get("cpu_time_s"), float)]
    return {
        "system": plan.name, "system_file": SYSTEM_FILE, "system_sha256": plan.sha256, "seed": plan.seed,
        "runs": plan.runs, "finished": finished, "complete": complete, "completed": len(completed),
        "failed": len(failed), "timed_out": sum(1 for r in rows if r["status"] == "timed out"), "successes": k, "success_rate": k / finished if finished else None,
        "success_rate_ci95": wilson(k, finished), "criteria": [c.text() for c in plan.criteria],
        "stop_time_s": plan.stop_time, "step_s": plan.step, "algorithm": plan.algorithm, "sets": plan.user_sets,
        "dispersion": {"source": plan.dispersion.source, "description": plan.dispersion.description,
                       "variables": [{"names": list(v.names), "distribution": v.distribution, **v.params,
                                      **({"loop": v.loop} if v.loop else {})}
                                     for v in plan.dispersion.active(plan.loops)]},
        "metrics": metrics, "dispersed": dispersed,
        "failure_kinds": dict(sorted(kinds.items(), key=lambda x: -x[1])),
        "unmet_criteria": dict(sorted(unmet.items(), key=lambda x: -x[1])),
        "failures": [{"run": r["run"], "status": r["status"], "error": r["error"]} for r in failed[:20]],
        "execution": {"mode": execution.mode, "workers": execution.workers, "address": execution.address,
                      "runs_this_session": n_new, "runs_resumed": n_resumed, "wall_time_s": wall,
                      "startup_s": _startup(execution),
                      "run_wall_time_s": _stats(walls) if walls else None,
                      "run_cpu_time_s": _stats(cpus) if cpus else None,
                      "runs_per_minute": 60.0 * n_new / wall if n_new and wall > 0 else None},
    }


def _startup(execution):
    """``{"planning_s", "executor_s"}``: packing and checking the system; starting or connecting to the
    cluster, probing the workers and sending them the system (None when no executor ran)."""
    t = getattr(execution, "times", {}) or {}
    if "ready" not in t:
        return None
    return {"planning_s": t["planned"] - t["start"], "executor_s": t["ready"] - t["planned"]}


def _g(x, nd=5):
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{nd}g}"
    return str(x)


def reproduce_command(plan, row) -> str:
    sets = [s for s in plan.user_sets]
    sets += [f"{n}={_cell(row[n])}" for n in plan.dispersion.columns(plan.loops) if n in row]
    # --allow-mismatch: the dispersed values are the plant's alone, by design (the controller keeps its model)
    return (f"rendezvous run {os.path.join(plan.out_dir, SYSTEM_FILE)} --stop-time {plan.stop_time:g} "
            f"--step {plan.step:g} --algorithm {plan.algorithm} --allow-mismatch "
            + " ".join(f"--set '{s}'" for s in sets))


def markdown(plan, summary, rows, figures) -> str:
    execution = summary["execution"]
    rate = "-" if summary["success_rate"] is None else f"{100 * summary['success_rate']:.1f} %"
    ci = summary["success_rate_ci95"]
    lines = [f"# Monte Carlo campaign: {summary['system']}", "",
             f"{summary['finished']} of {summary['runs']} runs"
             + ("" if summary["complete"] else " (incomplete: re-run to resume)")
             + f", seed {summary['seed']}, dispersion {summary['dispersion']['source']}"
             + (f" ({summary['dispersion']['description']})" if summary["dispersion"]["description"] else "") + ".",
             f"Each run: {summary['stop_time_s']:g} s at a {summary['step_s']:g} s communication step, "
             f"{summary['algorithm']}" + (f", with {', '.join(summary['sets'])}" if summary["sets"] else "") + ".", "",
             "| | |", "| --- | --- |",
             f"| completed | {summary['completed']} |", f"| failed | {summary['failed']} |",
             f"| successes | {summary['successes']} ({rate}"
             + (f"; 95 % interval {100 * ci[0]:.1f}-{100 * ci[1]:.1f} %" if ci else "") + ") |",
             f"| success criteria | {'; '.join(summary['criteria']) or 'completed'} |",
             f"| execution | {execution['mode']}, {execution['workers']} worker(s), "
             f"{execution['runs_this_session']} runs in this session ({execution['runs_resumed']} resumed) in "
             f"{execution['wall_time_s']:.1f} s wall time |"]
    if execution["run_wall_time_s"]:
        w = execution["run_wall_time_s"]
        lines.append(f"| wall time per run | median {w['p50']:.2f} s (min {w['min']:.2f}, max {w['max']:.2f}) |")
    if execution.get("run_cpu_time_s"):
        c = execution["run_cpu_time_s"]
        lines.append(f"| CPU time per run | median {c['p50']:.2f} s (min {c['min']:.2f}, max {c['max']:.2f}) |")
    if len(summary.get("sessions", [])) > 1:
        lines += ["", "Sessions (a campaign resumes where it stopped):", "",
                  "| started | execution | workers | runs | wall time [s] | ended |",
                  "| --- | --- | --- | --- | --- | --- |"]
        lines += [f"| {x['started']} | {x['mode']} | {x['workers']} | {x['runs']} | {x['wall_time_s']:.1f} | "
                  f"{x['ended']} |" for x in summary["sessions"]]
    lines += ["", "## Metrics (completed runs)", "",
              "| metric | n | mean | std | min | p5 | p50 | p95 | max |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for m, s in summary["metrics"].items():
        lines.append(f"| {m} | {s['n']} | {_g(s['mean'])} | {_g(s['std'], 3)} | {_g(s['min'])} | {_g(s['p5'])} | "
                     f"{_g(s['p50'])} | {_g(s['p95'])} | {_g(s['max'])} |")
    lines += ["", "## Dispersed values", "", "| variable | nominal | min | mean | max |",
              "| --- | --- | --- | --- | --- |"]
    for n, s in summary["dispersed"].items():
        lines.append(f"| {n} | {_g(s['nominal'], 7)} | {_g(s['min'], 7)} | {_g(s['mean'], 7)} | {_g(s['max'], 7)} |")
    if summary["failed"]:
        lines += ["", "## Failures", "", "| count | error (numbers as #) |", "| --- | --- |"]
        for kind, c in summary["failure_kinds"].items():
            lines.append(f"| {c} | {kind.replace('|', '/')} |")
        lines += ["", "To reproduce a failed run alone:", ""]
        by_run = {r["run"]: r for r in rows}
        for f in summary["failures"][:3]:
            lines += [f"* run {f['run']}: `{reproduce_command(plan, by_run[f['run']])}`"]
    if figures:
        lines += ["", "## Figures", ""] + [f"![{os.path.splitext(f)[0]}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def plot_campaign(plan, rows, out_dir) -> list:
    """``histograms.png`` (each metric that varies) and ``scatter_<metric>.png`` (key metrics vs dispersed values)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.ticker import MaxNLocator
    from models.metrics import METRIC_DOCS

    from .dispersion import EXTRA_METRICS

    docs = {**METRIC_DOCS, **EXTRA_METRICS}  # "... [unit]": the histograms' x unit
    files = []
    done = [r for r in rows if r["status"] == "completed"]
    ok = [r for r in done if r["success"]]
    miss = [r for r in done if not r["success"]]
    failed = [r for r in rows if r["status"] != "completed"]

    def vals(rs, k):
        return np.array([r[k] for r in rs if isinstance(r.get(k), (int, float)) and r[k] is not None], float)

    varying = [m for m in metric_names() if len(set(vals(done, m))) > 1]
    if varying:
        nc = min(3, len(varying))
        nr = math.ceil(len(varying) / nc)
        fig, axes = plt.subplots(nr, nc, figsize=(4.2 * nc, 3.2 * nr), squeeze=False)
        for ax, m in zip(axes.flat, varying):
            a, b = vals(ok, m), vals(miss, m)
            bins = np.histogram_bin_edges(np.concatenate([a, b]), bins=min(30, max(5, len(done) // 3)))
            ax.hist([a, b], bins=bins, stacked=True, label=["success", "completed, criteria not met"],
                    color=["tab:blue", "tab:orange"])
            ax.set_title(m, fontsize=9)
            unit = re.findall(r"\[([^\]]+)\]", docs.get(m, ""))
            ax.set_xlabel(f"value [{unit[-1]}]" if unit else "value", fontsize=8)
            ax.set_ylabel("runs", fontsize=8)
            ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts: no 0.25 of a run
            ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4), useOffset=False)
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
        for ax in list(axes.flat)[len(varying):]:
            ax.axis("off")
        fig.suptitle(f"{plan.name}: {len(rows)} runs, {len(ok)} successes, {len(failed)} failed (no metrics)"
                     if failed else f"{plan.name}: {len(rows)} runs, {len(ok)} successes, none failed")
        height = fig.get_figheight()
        fig.tight_layout(rect=(0, 0, 1, 1 - 0.3 / height))  # room for the legend under the title
        handles, labels = axes.flat[0].get_legend_handles_labels()  # one legend, above the panels: hides no bar
        fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 1 - 0.38 / height), ncol=2,
                   fontsize=8)
        p = os.path.join(out_dir, "histograms.png")
        fig.savefig(p, dpi=100)
        plt.close(fig)
        files.append(p)
    names = [n for n in plan.dispersion.columns(plan.loops) if len(set(vals(rows, n))) > 1]
    for m in [k for k in KEY_METRICS if k in varying][:4]:
        if not names:
            break
        nc = min(4, len(names))
        nr = math.ceil(len(names) / nc)
        fig, axes = plt.subplots(nr, nc, figsize=(3.6 * nc, 2.9 * nr), squeeze=False)
        for ax, n in zip(axes.flat, names):
            for rs, st, lab in ((ok, dict(color="tab:blue", marker="o", s=12), "success"),
                                (miss, dict(color="tab:orange", marker="o", s=12), "criteria not met")):
                pts = [(r[n], r[m]) for r in rs if isinstance(r.get(n), float) and isinstance(r.get(m), float)]
                if pts:
                    x, y = zip(*pts)
                    ax.scatter(x, y, label=lab, **st)
            xf = [r[n] for r in failed if isinstance(r.get(n), float) and math.isfinite(r[n])]
            if xf:  # failed runs have no metrics: marked along the bottom edge at their dispersed value
                ax.plot(xf, [0.02] * len(xf), "x", color="tab:red", transform=ax.get_xaxis_transform(),
                        label="failed")
            ax.set_xlabel(n, fontsize=8)
            ax.set_ylabel(m, fontsize=8)
            ax.ticklabel_format(style="sci", scilimits=(-3, 4), useOffset=False)
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
        for ax in list(axes.flat)[len(names):]:
            ax.axis("off")
        fig.suptitle(f"{plan.name}: {m} against the dispersed values")
        height = fig.get_figheight()
        fig.tight_layout(rect=(0, 0, 1, 1 - 0.3 / height))  # room for the legend under the title
        seen = {}  # one legend above the panels (it hides no point), each kind of run once
        for ax in axes.flat:
            for h, lab in zip(*ax.get_legend_handles_labels()):
                seen.setdefault(lab, h)
        if seen:
            fig.legend(list(seen.values()), list(seen), loc="upper center", bbox_to_anchor=(0.5, 1 - 0.38 / height),
                       ncol=len(seen), fontsize=8)
        p = os.path.join(out_dir, f"scatter_{m}.png")
        fig.savefig(p, dpi=100)
        plt.close(fig)
        files.append(p)
    return files


def write_outputs(plan, rows, summary, plots=True) -> list:
    out = plan.out_dir
    figs = plot_campaign(plan, rows, out) if plots and rows else []
    summary["figures"] = [os.path.basename(f) for f in figs]
    files = []
    for name, text in ((SUMMARY_JSON, json.dumps(summary, indent=2, allow_nan=True)),
                       (SUMMARY_MD, markdown(plan, summary, rows, summary["figures"]))):
        files.append(write_replacing(os.path.join(out, name), text))
    return files + figs
