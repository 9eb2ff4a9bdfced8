"""Re-plotting a run from its files, its MATLAB file, and the examples of docs/results.md run as written."""

import importlib.util
import os
import re

import numpy as np
import pytest

from orchestrator.results.matfile import VALID_NAME, mat_variables, write_mat
from orchestrator.results.replot import ResultsFileError, plot_results, read_loops, read_results
from orchestrator.run import run_system

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
DOC = os.path.join(ROOT, "docs", "results.md")
NAME = "paper-attitude-thrusters"


@pytest.fixture(scope="module")
def results(fmu_dir, tmp_path_factory):
    """A short run's folder, as ``rendezvous run`` writes it: ``<tmp>/results/paper-attitude-thrusters``."""
    root = tmp_path_factory.mktemp("replot")
    out = run_system(NAME, out_dir=str(root / "results" / NAME), stop_time=2.0, fmu_dir=fmu_dir, progress=False,
                     log=lambda m: None)
    return out


def pngs(files):
    return sorted(os.path.basename(f) for f in files if f.endswith(".png"))


def test_plot_results_draws_what_the_run_drew(results, tmp_path):
    drawn = pngs(results.files)
    assert drawn == ["angular_velocity.png", "control_torque.png", "quaternions.png"]
    assert read_loops(results.out_dir) == {"position": False, "attitude": True}
    files = plot_results(results.out_dir, out_dir=str(tmp_path / "a"))
    assert pngs(files) == drawn and all(os.path.dirname(f) == str(tmp_path / "a") for f in files)
    csv = os.path.join(results.out_dir, "results.csv")
    files = plot_results(csv, out_dir=tmp_path / "b")  # the file itself; no metrics.json needed
    assert pngs(files) == drawn
    lone = tmp_path / "lone"
    lone.mkdir()
    (lone / "results.csv").write_bytes(open(csv, "rb").read())
    files = plot_results(str(lone / "results.csv"))  # default: beside the results, loops from the columns
    assert pngs(files) == drawn and all(os.path.dirname(f) == str(lone) for f in files)


def test_the_plots_are_named_as_the_results_were_whatever_names_them(results, tmp_path, monkeypatch):
    """A folder or its results.csv, relative or absolute, with or without --out: the files written are named from
    the folder as given (``rendezvous plot`` prints them)."""
    import shutil

    shutil.copytree(results.out_dir, tmp_path / "run")
    monkeypatch.chdir(tmp_path)
    for source, out, folder in [("run", None, "run"), ("run/", None, "run"), ("run/results.csv", None, "run"),
                                ("run", "figs", "figs"), ("run/results.csv", "figs", "figs"),
                                (str(tmp_path / "run"), None, str(tmp_path / "run")),
                                (str(tmp_path / "run" / "results.csv"), None, str(tmp_path / "run"))]:
        files = plot_results(source, out)
        assert files and all(os.path.dirname(f) == folder for f in files), (source, out, files)
    monkeypatch.chdir(tmp_path / "run")
    files = plot_results("results.csv")
    assert files and all(os.path.dirname(f) == os.curdir for f in files), files


def test_read_results_gives_the_recorded_values_bit_for_bit(results):
    cols = read_results(os.path.join(results.out_dir, "results.csv"))
    assert list(cols) == list(results.columns) and list(cols)[0] == "time"
    for k, v in results.columns.items():
        assert cols[k].dtype == np.float64
        assert np.array_equal(cols[k].view(np.int64), np.asarray(v, float).view(np.int64)), k


@pytest.mark.parametrize("content, problem", [
    (None, "no such file or folder"),
    ("", "the file is empty"),
    ('{"system": "x"}\n', "no time column"),
    ("a,b\n1,2\n", "no time column"),
    ("x,time\n1,2\n", "the time column is column 2"),
    ("time,plant.r[1]\n0.0,1.0\n0.1,oops\n", "not a results.csv"),
    ("time,plant.r[1]\n0.0,1.0\n0.1\n", "not a results.csv"),
    ("time,plant.r[1]\n0.0,1.0\n", "1 sample(s)"),
    ("time,thing.x\n0.0,1.0\n1.0,2.0\n", "no plottable signals"),
])
def test_errors_name_the_file_and_say_what_is_wrong(tmp_path, content, problem):
    path = tmp_path / "results.csv"
    if content is not None:
        path.write_text(content)
    with pytest.raises(ResultsFileError) as exc:
        plot_results(str(path))
    assert str(exc.value).startswith(f"{path}: ") and problem in str(exc.value), str(exc.value)
    assert exc.value.path == str(path)


def test_a_folder_without_results_and_a_binary_file(tmp_path):
    with pytest.raises(ResultsFileError, match=r"results\.csv: no such file"):
        plot_results(str(tmp_path))
    png = tmp_path / "x.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe" * 20)
    with pytest.raises(ResultsFileError, match=re.escape(str(png)) + ": not a results.csv"):
        plot_results(str(png))


def test_mat_file_round_trip_is_bitwise_with_valid_unique_names(results, tmp_path):
    from scipy.io import loadmat

    cols = read_results(os.path.join(results.out_dir, "results.csv"))
    names = write_mat(cols, tmp_path)  # a folder: tmp/results.mat
    mat = loadmat(str(tmp_path / "results.mat"), simplify_cells=True)
    assert mat["fmi_names"] == names
    assert len(set(names)) == len(names) and all(VALID_NAME.match(n) for n in names)
    assert names["plant_r_1"] == "plant.r[1]" and names["time"] == "time"
    for m, fmi in names.items():
        if fmi in cols:  # a column
            a = loadmat(str(tmp_path / "results.mat"))[m]
            assert a.shape == (len(cols["time"]), 1) and a.dtype == np.float64
            assert np.array_equal(a[:, 0].view(np.int64), cols[fmi].view(np.int64)), m
    assert set(cols) <= set(names.values())
    q = mat["plant_q"]
    assert names["plant_q"] == "plant.q" and q.shape == (len(cols["time"]), 4)
    assert all(np.array_equal(q[:, i], cols[f"plant.q[{i + 1}]"]) for i in range(4))


def test_mat_names_of_awkward_fmi_names_are_valid_and_unique():
    long = "component_with_a_rather_long_name.variable_with_an_even_longer_name_indeed"
    cols = {"time": [0.0], "a.b_c": [1.0], "a_b.c": [2.0], "1st.x[2]": [3.0], long + "[1]": [4.0],
            long + "[2]": [5.0], "p.I_C[1,2]": [6.0], "p.v[1]": [7.0], "p.v[3]": [8.0], "fmi_names": [9.0]}
    variables, names = mat_variables(cols)
    assert len(set(names)) == len(names) and all(VALID_NAME.match(n) for n in names), names
    assert names["a_b_c"] == "a.b_c" and names["a_b_c_2"] == "a_b.c"
    assert names["v_1st_x_2"] == "1st.x[2]" and names["p_I_C_1_2"] == "p.I_C[1,2]"
    assert "fmi_names" not in names  # the mapping's own name is taken
    assert [v for v in names.values() if v == long] == [long]  # the whole vector, once
    assert "p.v" not in names.values()  # not whole (no p.v[2])
    assert set(variables) == set(names) and set(cols) <= set(names.values())
    assert variables[[k for k, v in names.items() if v == long][0]].tolist() == [[4.0, 5.0]]


def _python_blocks():
    text = open(DOC).read()
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


BLOCKS = _python_blocks()


def test_the_doc_has_the_numpy_pandas_mat_metrics_record_and_replot_examples():
    assert len(BLOCKS) == 6
    assert "np.loadtxt" in BLOCKS[0] and "pd.read_csv" in BLOCKS[1] and "write_mat" in BLOCKS[2]
    assert "metrics.json" in BLOCKS[3] and "run.json" in BLOCKS[4] and "plot_results" in BLOCKS[5]
    assert "```matlab" in open(DOC).read()


@pytest.mark.parametrize("i", range(len(BLOCKS)))
def test_doc_examples_run_as_written(results, monkeypatch, capsys, i):
    code = BLOCKS[i]
    if "import pandas" in code and importlib.util.find_spec("pandas") is None:
        pytest.skip("pandas is not installed in this environment")
    monkeypatch.chdir(os.path.dirname(os.path.dirname(results.out_dir)))  # where results/<name>/ is
    exec(compile(code, f"{DOC} python block {i + 1}", "exec"), {"__name__": "__doc_example__"})
    assert capsys.readouterr().out.strip()  # each example prints what it read


def test_an_out_that_is_a_file_is_refused_as_every_command_refuses_it(results, tmp_path):
    from orchestrator.errors import UsageError

    (tmp_path / "f").write_text("mine")
    with pytest.raises(UsageError, match=r"^--out .*/f: exists and is not a folder$"):
        plot_results(results.out_dir, tmp_path / "f")
    assert (tmp_path / "f").read_text() == "mine"
