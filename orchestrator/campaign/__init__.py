"""``rendezvous montecarlo``: dispersion campaigns of a system, run on dask.distributed.

Each run is a full co-simulation of the system's FMUs under this project's
master, with values drawn from a dispersion (:mod:`orchestrator.campaign.dispersion`;
default: the paper's 10 % state and parameter uncertainty with 1e-4
disturbances, plant dispersed, controller nominal). Run ``i`` draws from its
own generator, ``SeedSequence(seed, spawn_key=(i,))``: the same seed gives the
same campaign whatever the number of workers and the order in which runs
finish.

Execution
---------
* ``--workers K`` (default: one per core): a dask ``LocalCluster`` of K worker
  processes, one thread each (pythonfmu FMUs share their process's
  interpreter; each run instantiates fresh FMUs). ``OPENBLAS_NUM_THREADS=1``
  (and OMP/MKL) in every worker: the matrices are tiny, BLAS threads only
  contend.
* ``--scheduler ADDRESS``: an existing dask cluster, same code. The system is
  packed once into a self-contained SSP archive (``DIR/system.ssp``: SSD and
  FMUs) and registered with the scheduler as a worker plugin (:mod:`.upload`),
  which every worker, present or joining later, writes into its temporary
  folder; so the workers (and the scheduler) need this project installed, the
  same version (checked), but no shared file system and no FMU build.
* ``--serial``: every run in this process, no dask (debugging; the reference
  the tests compare the clusters with).

Outputs in ``DIR``
------------------
``runs.csv``
    One row per run: ``run``, ``seed``, ``status`` (the master's: completed,
    failed, ...), ``success``, ``error``, the dispersed values (one column
    per variable), every metric, ``riccati_fallback_steps``, ``end_time_s``,
    ``wall_time_s``, ``cpu_time_s``, ``worker`` (host:pid). Rows are appended (flushed and fsynced) as runs finish,
    so a crash or an interrupt loses only the runs in flight; when the
    campaign is complete the file is rewritten sorted by run. Floats are
    written with ``repr`` (exact).
``campaign.json``, ``system.ssp``
    What the campaign is (system hash, seed, dispersion, step, stop time, ...)
    and the exact system it runs. Re-running the same command resumes: the
    finished runs are skipped; a different campaign in the same DIR is refused.
``summary.json``, ``summary.md``, ``histograms.png``, ``scatter_<metric>.png``
    Success rate (with a 95 % Wilson interval), percentiles of each metric
    over the completed runs, the failures with their errors, timings.

A run that fails (an FMU error, a diverged state, no stabilising Riccati
solution, an invalid dispersed value) is a row with ``status = failed`` and its
error; the campaign goes on.

Modules
-------
``common`` (file names, columns, :class:`CampaignError`), ``worker`` (one run, on a dask worker),
``table`` (``runs.csv``), ``plan`` (the system, its nominal values, the campaign's identity),
``execute`` (serial or dask, lock, signals, :func:`run_campaign`), ``upload`` (the system to dask workers),
``summary`` (statistics, Markdown, plots), ``dispersion`` (dispersion files), ``cli`` (``rendezvous montecarlo``).
"""

from __future__ import annotations

from .. import BLAS_ENV
from .common import (CAMPAIGN_FILE, EXECUTION_COLUMNS, KEY_METRICS, RUNS_FILE, SUMMARY_JSON,
                     SUMMARY_MD, SYSTEM_FILE, CampaignError, metric_names)

# The rest is imported when first used (PEP 562): every `rendezvous` command builds its parser with
# this package's add_parser, and only `montecarlo` needs dask and the campaign's machinery.
_LAZY = {"dispersion": ".dispersion",
         **dict.fromkeys(("add_arguments", "add_parser", "main_montecarlo"), ".cli"),
         **dict.fromkeys(("CampaignResult", "Execution", "run_campaign"), ".execute"),
         **dict.fromkeys(("Plan", "plan_campaign"), ".plan"),
         **dict.fromkeys(("markdown", "plot_campaign", "reproduce_command", "summarize", "wilson", "write_outputs"),
                         ".summary"),
         **dict.fromkeys(("RunTable", "parse_cell", "read_table"), ".table"),
         "run_one": ".worker"}


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    m = importlib.import_module(module, __name__)
    value = m if name == "dispersion" else getattr(m, name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))

__all__ = ["BLAS_ENV", "CAMPAIGN_FILE", "EXECUTION_COLUMNS", "KEY_METRICS", "RUNS_FILE", "SUMMARY_JSON", "SUMMARY_MD",
           "SYSTEM_FILE", "CampaignError", "CampaignResult", "Execution", "Plan", "RunTable", "add_arguments",
           "add_parser", "dispersion", "main_montecarlo", "markdown", "metric_names", "parse_cell", "plan_campaign",
           "plot_campaign", "read_table", "reproduce_command", "run_campaign", "run_one", "summarize", "wilson",
           "write_outputs"]
