"""What the campaign modules share: the output file names, the table's fixed columns, :class:`CampaignError`
and the metric names. (One BLAS thread, in this process and, inherited, in the workers: :data:`orchestrator.BLAS_ENV`.)"""

from __future__ import annotations

from ..system.spec import SystemSpecError

RUNS_FILE = "runs.csv"
CAMPAIGN_FILE = "campaign.json"
SYSTEM_FILE = "system.ssp"
SUMMARY_JSON = "summary.json"
SUMMARY_MD = "summary.md"
FORMAT = 1
META_COLUMNS = ("run", "seed", "status", "success", "error")
TAIL_COLUMNS = ("end_time_s", "wall_time_s", "cpu_time_s", "worker")
#: Columns that differ between two executions of the same campaign (everything else is identical):
#: the run's wall time and CPU time [s] and the worker (host:pid) that ran it.
EXECUTION_COLUMNS = ("wall_time_s", "cpu_time_s", "worker")
#: Metrics plotted against the dispersed values (those that apply to the system).
KEY_METRICS = ("time_to_1m_s", "force_effort_kNs", "max_force_N", "settling_time_s", "torque_effort_Nms",
               "max_torque_Nm")
PERCENTILES = (5, 25, 50, 75, 95)
#: ``--run-timeout`` [s]: a run still going after this wall time is stopped and recorded as ``timed out``
#: (the shipped scenarios' runs take 3 to 60 s on one core).
DEFAULT_RUN_TIMEOUT = 3600.0
#: ``--seed`` when none is given: the seed of ``rendezvous report``'s robustness campaigns, so that
#: ``rendezvous montecarlo CASE --runs 50`` is the report's campaign of CASE.
DEFAULT_SEED = 20261213


class CampaignError(SystemSpecError):
    """Bad campaign input, or a DIR that holds a different campaign (the CLI's exit status 2)."""


def metric_names() -> list:
    from models.metrics import METRIC_DOCS

    from .dispersion import EXTRA_METRICS

    return list(METRIC_DOCS) + list(EXTRA_METRICS)
