"""The ``rendezvous montecarlo`` arguments and handler."""

from __future__ import annotations

import argparse
import sys

from ..cliargs import ALGORITHM_CHOICES, integer as _int, positive as _positive
from .common import DEFAULT_RUN_TIMEOUT, DEFAULT_SEED, KEY_METRICS, RUNS_FILE, SUMMARY_JSON, SUMMARY_MD


def add_arguments(p: argparse.ArgumentParser):
    p.add_argument("system", help="scenario name (see 'rendezvous scenarios') or path to an .ssd or .ssp")
    p.add_argument("--runs", type=_int("--runs", 1), required=True, help="number of runs")
    p.add_argument("--seed", type=_int("--seed", 0), default=DEFAULT_SEED,
                   help=f"campaign seed: run i draws from SeedSequence(seed, spawn_key=(i,)) (default {DEFAULT_SEED}, "
                        "the seed of the report's robustness campaigns); printed and stored in campaign.json")
    p.add_argument("--dispersion", default=None, metavar="FILE",
                   help="dispersion file (.toml or .json; default: the paper's 10 %% / 1e-4 case)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=_int("--workers", 1), default=None, metavar="K",
                   help="worker processes of a local dask cluster (default: one per core)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing dask cluster (e.g. tcp://host:8786)")
    g.add_argument("--serial", action="store_true", help="run in this process, without dask")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default results/montecarlo/SYSTEM)")
    p.add_argument("--stop-time", type=_positive("--stop-time"), default=None, help="stop time of each run [s]")
    p.add_argument("--step", type=_positive("--step"), default=None, help="communication step [s]")
    p.add_argument("--algorithm", choices=ALGORITHM_CHOICES, default=None, help="master algorithm")
    p.add_argument("--set", action="append", default=[], metavar="[COMPONENT.]NAME=VALUE",
                   help="a value for every run (the nominal of a relative dispersion; repeatable): NAME=VALUE a "
                        "system parameter and every variable connected to it, COMPONENT.VARIABLE=VALUE one "
                        "component's")
    p.add_argument("--allow-mismatch", action="store_true",
                   help="say nothing when a --set gives one component's copy of a system parameter another value "
                        "than its partners' (the dispersion's own values never warn: the plant alone is "
                        "dispersed by design)")
    p.add_argument("--replace", action="append", default=[], metavar="COMPONENT=FMU",
                   help="replace a component's FMU (repeatable)")
    p.add_argument("--fmu-dir", default="build/fmus", help="where this project's FMUs are built")
    p.add_argument("--retry-failed", action="store_true", help="when resuming, run the failed runs again")
    p.add_argument("--run-timeout", type=_positive("--run-timeout"), default=DEFAULT_RUN_TIMEOUT, metavar="SECONDS",
                   help=f"a run still going after this many seconds of wall time is stopped and recorded as "
                        f"'timed out' (default {DEFAULT_RUN_TIMEOUT:g} s)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def add_parser(subparsers):
    """Add the ``montecarlo`` subcommand to the ``rendezvous`` parser's subparsers."""
    p = subparsers.add_parser(
        "montecarlo", help="dispersion campaign: many dispersed co-simulations on dask (results table, summary)",
        description="Run a Monte Carlo dispersion campaign of a system on dask.distributed; re-running the same "
                    "command resumes it.")
    return add_arguments(p)


def main_montecarlo(args) -> int:
    """The ``rendezvous montecarlo`` handler: 0 when the campaign is complete (failed runs are results),
    130 when interrupted, 1 when runs are missing; bad input raises (exit status 2 in the CLI)."""
    from .execute import run_campaign
    from .summary import _g, why_unsuccessful

    res = run_campaign(args.system, args.runs, args.seed, args.dispersion, args.out, args.workers, args.scheduler,
                       args.serial, args.stop_time, args.step, args.algorithm, args.set, args.replace, args.fmu_dir,
                       progress=not args.quiet, plots=not args.no_plots, retry_failed=args.retry_failed,
                       run_timeout=args.run_timeout, allow_mismatch=args.allow_mismatch,
                       command=["rendezvous", *sys.argv[1:]])
    summary = res.summary
    rate = "-" if summary["success_rate"] is None else f"{100 * summary['success_rate']:.1f} %"
    ci = summary["success_rate_ci95"]
    print(f"{summary['system']}: {summary['finished']} of {summary['runs']} runs (seed {summary['seed']}): "
          f"{summary['completed']} completed, {summary['failed']} failed"
          + (f" ({summary['timed_out']} timed out)" if summary.get("timed_out") else "") + "; "
          f"success {summary['successes']}/{summary['finished']} = {rate}"
          + (f" (95 % interval {100 * ci[0]:.1f}-{100 * ci[1]:.1f} %)" if ci else ""))
    why = why_unsuccessful(summary)
    if why:
        print(f"  {why}")
    for m in KEY_METRICS:
        s = summary["metrics"].get(m)
        if s:
            print(f"  {m:24s} p5 {_g(s['p5'])}  p50 {_g(s['p50'])}  p95 {_g(s['p95'])}  (n = {s['n']})")
    for kind, c in list(summary["failure_kinds"].items())[:5]:
        print(f"  failed x{c}: {kind}")
    execution = summary["execution"]
    if execution["mode"] == "none":
        print(f"nothing to run: all {summary['runs']} runs were already done; results in {res.out_dir}/ "
              f"({RUNS_FILE}, {SUMMARY_MD}, {SUMMARY_JSON})")
        return 0
    print(f"{execution['runs_this_session']} runs in {execution['wall_time_s']:.1f} s wall time "
          f"({execution['mode']}, {execution['workers']} worker(s)); "
          f"results in {res.out_dir}/ ({RUNS_FILE}, {SUMMARY_MD}, {SUMMARY_JSON}"
          + (f", {len(summary['figures'])} plots" if summary.get("figures") else "") + ")")
    if res.interrupted:
        from .. import interrupts

        return interrupts.exit_status()
    return 0 if res.complete else 1
