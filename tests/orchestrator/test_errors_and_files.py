"""The orchestrator's one root error type, the shared CLI argument types, and its whole-or-nothing writes."""

import argparse
import importlib
import inspect
import os
import pkgutil

import pytest

import orchestrator
from orchestrator.errors import EXIT_BAD_INPUT, EXIT_FAILED, InputError, RendezvousError, UsageError
from orchestrator.files import output_folder, replacing, write_replacing

#: Never raised to a caller: internal signals (a DOCTYPE found while parsing; a run's timeout, a
#: KeyboardInterrupt in its thread), and the CSV writer's error (that file is also the writer process's
#: script, standard library only; CsvSink catches it and says it as an output that could not be written).
INTERNAL = {"orchestrator.system.xmlsafe._Doctype", "orchestrator.campaign.worker.RunTimeout",
            "orchestrator.results.csvwriter.CsvWriterError"}


def _modules():
    for m in pkgutil.walk_packages(orchestrator.__path__, "orchestrator."):
        yield importlib.import_module(m.name)


def test_every_error_class_of_the_orchestrator_is_a_rendezvous_error():
    seen, stray = set(), []
    for mod in _modules():
        for name, cls in vars(mod).items():
            if (inspect.isclass(cls) and issubclass(cls, BaseException) and cls.__module__ == mod.__name__
                    and f"{mod.__name__}.{name}" not in INTERNAL):
                seen.add(f"{mod.__name__}.{name}")
                if not issubclass(cls, RendezvousError):
                    stray.append(f"{mod.__name__}.{name}")
    assert not stray, f"not a RendezvousError: {stray}"
    assert {"orchestrator.system.spec.SystemSpecError", "orchestrator.engine.instance.FMUCallError",
            "orchestrator.campaign.dispersion.DispersionError"} <= seen


def test_exit_status_and_context():
    from orchestrator.campaign.common import CampaignError
    from orchestrator.engine.instance import FMUCallError
    from orchestrator.results.replot import ResultsFileError
    from orchestrator.system import SystemSpecError
    from orchestrator.system.archive import ArchiveError

    assert SystemSpecError(["a", "b"]).exit_status == CampaignError(["x"]).exit_status == EXIT_BAD_INPUT
    assert UsageError("--out x: bad").problems == ["--out x: bad"]
    assert issubclass(UsageError, InputError) and not issubclass(FMUCallError, InputError)
    assert RendezvousError("a run failed").exit_status == EXIT_FAILED
    e = ResultsFileError("/tmp/r.csv", "no column time")
    assert (e.file, e.exit_status, str(e)) == ("/tmp/r.csv", EXIT_BAD_INPUT, "/tmp/r.csv: no column time")
    assert ArchiveError("corrupt", archive="x.ssp").file == "x.ssp"
    long = SystemSpecError(["v" * 5000])
    assert len(long.problems[0]) < 700 and long.problems[0].endswith("(5000 characters)")


def test_the_cli_prints_a_rendezvous_error_with_its_exit_status(monkeypatch, capsys):
    from orchestrator import cli

    def fails(args):
        raise RendezvousError("the tool stopped", component="plant")

    monkeypatch.setattr(cli, "_cmd_scenarios", fails)
    assert cli.main(["scenarios"]) == EXIT_FAILED
    assert capsys.readouterr().err == "rendezvous: error: the tool stopped\n"


def test_algorithm_choices_are_the_engines():
    from orchestrator.cliargs import ALGORITHM_CHOICES
    from orchestrator.engine.algorithms import ALGORITHMS

    assert tuple(ALGORITHMS) == ALGORITHM_CHOICES


def test_argument_types_name_the_option_and_the_value():
    from orchestrator.cliargs import integer, positive

    assert positive("--step")("0.5") == 0.5
    for bad, why in (("x", "must be a number, got 'x'"), ("0", "must be a finite number > 0, got '0'"),
                     ("inf", "must be a finite number > 0")):
        with pytest.raises(argparse.ArgumentTypeError, match=f"--step {why}"):
            positive("--step")(bad)
    assert integer("--runs", 1)("3") == 3
    with pytest.raises(argparse.ArgumentTypeError, match="--runs must be >= 1, got '0'"):
        integer("--runs", 1)("0")


def test_replacing_is_whole_or_nothing(tmp_path):
    p = tmp_path / "summary.json"
    p.write_text("old")
    with pytest.raises(ZeroDivisionError):
        with replacing(p) as tmp:
            with open(tmp, "w") as fh:
                fh.write("half")
            1 / 0
    assert p.read_text() == "old" and os.listdir(tmp_path) == ["summary.json"]  # no .tmp left behind
    write_replacing(p, "new", fsync=True)
    assert p.read_text() == "new" and os.listdir(tmp_path) == ["summary.json"]
    write_replacing(p, b"\x00\x01")
    assert p.read_bytes() == b"\x00\x01"
    os.chmod(p, 0o644)


def test_output_folder(tmp_path):
    assert output_folder(tmp_path / "a" / "b") == str(tmp_path / "a" / "b") and (tmp_path / "a" / "b").is_dir()
    (tmp_path / "f").write_text("x")
    with pytest.raises(UsageError, match=r"--out .*/f: exists and is not a folder"):
        output_folder(tmp_path / "f")
    with pytest.raises(UsageError, match=r"--out-dir .*/f/sub: cannot make the folder: Not a directory"):
        output_folder(tmp_path / "f" / "sub", "--out-dir")


def test_replacing_can_keep_the_extension_for_readers_that_go_by_it(tmp_path):
    with replacing(tmp_path / "system.ssp", keep_extension=True) as tmp:
        assert tmp.endswith(".tmp.ssp") and os.path.basename(tmp).startswith(".system.")
        open(tmp, "wb").close()
    assert os.listdir(tmp_path) == ["system.ssp"]
