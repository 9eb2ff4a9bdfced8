"""The bench's outputs: the JSON document and its Markdown tables.

Rows are dicts with at least ``item``, ``case`` and ``impl``; any other key is
a column. :func:`markdown` renders every item's rows as tables (one per run of
rows with the same columns), then the goals with their measured values.
"""

from __future__ import annotations

import json
import math
import os


def fmt(v) -> str:
    """A table cell: 4 significant digits for floats, ``-`` for None, ``yes``/``no`` for booleans."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        if v == 0.0:
            return "0"
        a = abs(v)
        if a >= 1e5 or a < 1e-3:
            return f"{v:.3e}"
        if a >= 1000:
            return f"{v:.0f}"
        s = f"{v:.4g}"
        return f"{v:.6g}" if a < 10 and float(s) == round(v) != v else s  # 0.99996 is not shown as 1
    return str(v).replace("|", "\\|").replace("\n", " ")


def table(rows, skip=("item",)) -> str:
    """A Markdown table of ``rows`` (dicts); columns in order of first appearance, minus ``skip``."""
    cols = []
    for r in rows:
        for k in r:
            if k not in skip and k not in cols:
                cols.append(k)
    lines = ["| " + " | ".join(cols) + " |", "| " + " | ".join("---" for _ in cols) + " |"]
    for r in rows:
        lines.append("| " + " | ".join(fmt(r.get(c)) for c in cols) + " |")
    return "\n".join(lines)


def tables(rows) -> str:
    """One table per run of consecutive rows with the same columns."""
    groups = []
    for r in rows:
        keys = tuple(r)
        if groups and groups[-1][0] == keys:
            groups[-1][1].append(r)
        else:
            groups.append((keys, [r]))
    return "\n\n".join(table(g) for _, g in groups)


TITLES = {
    "sdre": "1. SDRE solve (Riccati equation per call)",
    "master-overhead": "2. Master overhead per macro step (two trivial C FMUs)",
    "end-to-end": "3. End to end: co-simulation against the monolithic run",
    "growth": "4. Growth with simulated duration and with the number of FMUs",
    "profile": "5. Profile: where a shipped run spends each macro step",
    "baseline": "6. Baseline: rendezvous run against commit 54d4b7d",
    "campaign": "7. Monte Carlo throughput: runs per hour on 1 and 2 workers",
    "isolation": "8. In process against a model process of its own (RENDEZVOUS_FMU_ISOLATE=1)",
}


def markdown(doc: dict) -> str:
    """The Markdown report of a bench document (see :func:`orchestrator.bench.runner.run_bench`)."""
    m = doc["machine"]
    out = [f"# Bench results{' (quick)' if doc['quick'] else ''}", "",
           f"Run {doc['started']} on {m['cpu']} ({m['cpus']} CPUs, load average {m['load_start']} at the start, "
           f"{m['load_end']} at the end), Python {m['python']}, "
           f"OPENBLAS_NUM_THREADS={m.get('blas_threads', {}).get('OPENBLAS_NUM_THREADS')}; "
           + ", ".join(f"{k} {v}" for k, v in doc["versions"].items() if v) + f". Took {doc['duration_s']:.0f} s.",
           "", "Every figure is measured in this one run; compare ratios, not absolute times (a shared machine).", ""]
    for item, rows in doc["items"].items():
        out += [f"## {TITLES.get(item, item)}", ""]
        if item in doc.get("errors", {}):
            out += [f"Not measured: {doc['errors'][item]}", ""]
        if rows:
            out += [tables(rows), ""]
    goals = [(item, name, g) for item, gs in doc.get("goals", {}).items() for name, g in gs.items()]
    if goals:
        out += ["## Goals", "", "| item | goal | measured | target | met |", "| --- | --- | --- | --- | --- |"]
        for item, name, g in goals:
            out.append(f"| {item} | {fmt(name)} | {fmt(g['value'])} | {fmt(g['goal'])} | {fmt(g['met'])} |")
        out.append("")
    return "\n".join(out)


def write(doc: dict, out_dir, stem="bench") -> tuple[str, str]:
    """Write ``stem.json`` and ``stem.md`` into ``out_dir``; return their paths."""
    os.makedirs(out_dir, exist_ok=True)
    jp, mp = os.path.join(out_dir, f"{stem}.json"), os.path.join(out_dir, f"{stem}.md")
    with open(jp, "w") as fh:
        json.dump(doc, fh, indent=2)
        fh.write("\n")
    with open(mp, "w") as fh:
        fh.write(markdown(doc))
    return jp, mp
