"""A run's results: the signals found by meaning in recorded columns, the loops a run closed, its metrics."""

import numpy as np

from models.closedloop import scenarios, simulate
from models.metrics import compute_metrics as metrics_of_models
from orchestrator.results import SIGNALS, compute_metrics, signals, vector
from orchestrator.results.signals import closes


def columns_of(result):
    """The columns a co-simulation records for a monolithic run's series (same names, same samples)."""
    cols = {"time": result.t}
    for key, (prefix, n) in SIGNALS.items():
        if key in result.series:
            a = np.asarray(result.series[key]).reshape(len(result.t), -1)
            for i in range(n):
                cols[f"{prefix}[{i + 1}]"] = a[:, i]
    return cols


def test_vector_and_signals_find_the_recorded_vectors_or_say_none():
    cols = {"time": np.arange(3.0), "plant.r[1]": np.ones(3), "plant.r[2]": 2 * np.ones(3), "plant.r[3]": np.zeros(3)}
    assert vector(cols, "plant.r", 3).tolist() == [[1.0, 2.0, 0.0]] * 3
    assert vector(cols, "plant.v", 3) is None
    s = signals(cols)
    assert set(s) == set(SIGNALS) and s["r"].shape == (3, 3) and s["F"] is None


def test_a_loop_is_closed_as_the_controller_says_else_when_its_command_acts():
    s = {"F": np.zeros((4, 3)), "tau": np.array([[0.0, 0, 0], [0, 0.1, 0], [0, 0, 0], [0, 0, 0]])}
    assert closes("position", {"position": True}, s) is True
    assert closes("position", None, s) is False  # the force never acts
    assert closes("attitude", {"attitude": None}, s) is True  # unknown: the torque acted
    assert closes("attitude", {}, {"F": None, "tau": None}) is False


def test_metrics_from_columns_are_the_models_metrics_of_the_same_samples():
    """The results' metrics of a monolithic run's series, laid out as recorded columns, are the models'
    metrics of the same arrays (the co-simulation adds nothing of its own)."""
    r = simulate(scenarios()["paper-attitude-thrusters"].with_(stop_time=20.0))
    ours = compute_metrics(columns_of(r), {"position": False, "attitude": True, "mass": None, "orbit": None})
    theirs = metrics_of_models(r.t, q=r.series["q"], w=r.series["w"], tau=r.series["tau"])
    assert ours == theirs
    assert ours["max_torque_Nm"] == np.linalg.norm(r.series["tau"], axis=1).max()
