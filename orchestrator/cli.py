"""The ``rendezvous`` command line.

Subcommands
-----------
``rendezvous scenarios``
    List the shipped scenarios.
``rendezvous run SYSTEM [--out DIR] [--stop-time T] [--step H] [--algorithm A] [--set C.V=X ...] [--replace C=FMU ...]``
    Co-simulate a system (a scenario name or an ``.ssd``/``.ssp``): results.csv, metrics.json, plots.
``rendezvous validate SYSTEM``
    Only validate the system against its FMUs.
``rendezvous pack SYSTEM --out FILE.ssp``
    Write a standard SSP archive (SSD with the bindings, FMUs in ``resources/``).
``rendezvous crosscheck SYSTEM [--tool T ...] [--stop-time T] [--step H] [--out DIR]``
    Run the packed system in other FMI tools (libcosim, Ecos in process, Ecos'
    native ``ecos`` program, fmpy) and print their largest differences from
    this master's Jacobi and Gauss-Seidel runs.
``rendezvous montecarlo SYSTEM --runs N --seed S [--dispersion FILE] [--workers K | --scheduler ADDRESS | --serial] [--out DIR]``
    A dispersion campaign on dask.distributed (docs/montecarlo.md); re-running resumes.
``rendezvous build [--out DIR] [--standalone] [--cross-check DIR] [NAME ...]``
    Build every FMU (default DIR ``build/fmus``; ``--standalone``: each FMU carries its own
    Python runtime, default DIR ``build/fmus-standalone``; ``--cross-check DIR``: the default
    FMUs with reference results in the FMI Cross-Check layout). See docs/export.md.
``rendezvous monolithic SCENARIO [--out DIR] [--stop-time T] [--step H]``
    Run a scenario as one process (plant + SDRE + actuator from ``models/``,
    no FMI): the baseline. Writes ``results.csv``, ``metrics.json`` and PNG
    plots into DIR and prints the metrics.
``rendezvous bench [--quick] [--out DIR] [--item NAME ...]``
    Measure: the SDRE solve, the master's overhead per step against raw ctypes,
    fmpy, libcosim and Ecos, co-simulation against monolithic, and growth with
    duration and FMU count. Writes ``bench.json`` and ``bench.md`` (``--quick``:
    ``bench-quick.*``) into DIR (default ``bench/results``); see docs/performance.md.

Exit status: 0 on success, 2 on bad input (with a one-line message per
problem), 1 when a run fails. ``--debug`` shows the Python traceback.
Imports are lazy per subcommand so ``--help`` is instant.
"""

from __future__ import annotations

import argparse
import os
import sys

# one BLAS thread: the package sets it (orchestrator/__init__.py) before numpy is imported
from .cliargs import ALGORITHM_CHOICES, integer, positive as _positive
from .errors import RendezvousError, UsageError
from .files import output_folder


FMU_DIR_HELP = ("an existing folder where this project's FMUs are built, and rebuilt when older than their sources, "
                "with this machine's binary only (default build/fmus, made when missing)")
SET_HELP = ("set a parameter or an input's start value (repeatable): NAME=VALUE sets a system parameter and "
            "every component variable connected to it (e.g. chaser_mass=1100: the plant's and the controller's), "
            "COMPONENT.VARIABLE=VALUE one component's only; a vector at once as NAME=[x,y,z]; values are "
            "checked against the FMUs before anything runs")
MISMATCH_HELP = ("say nothing when a --set gives one component's copy of a system parameter another value than "
                 "its partners' (a model-error study); by default that is a warning")
REPLACE_HELP = "replace a component's FMU: a path to an .fmu, or one of this project's FMU names (repeatable)"
FMI_VERSION_HELP = ("this project's FMUs as FMI 2.0 (2, the default) or FMI 3.0 (3) co-simulation units: built "
                    "into --fmu-dir when missing or older than their sources (a system's FMUs of its own are used "
                    "as they are)")
SYSTEM_HELP = ("scenario name (see 'rendezvous scenarios'), path to an .ssd or .ssp, or a results folder that "
               "rendezvous run wrote (its run.json: the system as run, its FMUs found by sha256)")


def _system_options(p, system_help=SYSTEM_HELP):
    """The arguments every command that loads a system takes: the system, --set, --replace, --fmu-dir."""
    p.add_argument("system", help=system_help)
    p.add_argument("--set", action="append", default=[], metavar="[COMPONENT.]NAME=VALUE", help=SET_HELP)
    p.add_argument("--allow-mismatch", action="store_true", help=MISMATCH_HELP)
    p.add_argument("--replace", action="append", default=[], metavar="COMPONENT=FMU", help=REPLACE_HELP)
    p.add_argument("--fmu-dir", default=None, help=FMU_DIR_HELP + "; build/fmus3 with --fmi-version 3")
    p.add_argument("--fmi-version", choices=["2", "3"], default=None, help=FMI_VERSION_HELP)


def default_fmu_dir(fmi_version, standalone=False) -> str:
    """Where ``rendezvous build`` writes and the commands find this project's FMUs of an FMI version."""
    if standalone:
        return "build/fmus-standalone" if int(fmi_version or 2) == 2 else "build/fmus3-standalone"
    return "build/fmus3" if int(fmi_version or 2) == 3 else "build/fmus"


def _system_args(args):
    """``(fmu_dir, fmi_version)`` of a command that loads a system (``--fmu-dir``, ``--fmi-version``)."""
    version = int(args.fmi_version) if args.fmi_version else None
    return _checked_fmu_dir(args.fmu_dir or default_fmu_dir(version)), version


def _checked_fmu_dir(fmu_dir: str) -> str:
    """``--fmu-dir``: an existing folder, or a default one (:func:`default_fmu_dir`), which is made when FMUs are
    first built into it (:func:`_build_fmus` says so); any other folder that does not exist is a typo."""
    if os.path.isdir(fmu_dir):
        return fmu_dir
    if os.path.exists(fmu_dir):
        raise UsageError(f"--fmu-dir {fmu_dir}: not a folder")
    defaults = {os.path.normpath(default_fmu_dir(v, s)) for v in (2, 3) for s in (False, True)}
    if os.path.normpath(fmu_dir) not in defaults:
        raise UsageError(f"--fmu-dir {fmu_dir}: no such folder (only the default one, {default_fmu_dir(2)}, is "
                         "made when missing: create it, or correct the name)")
    return fmu_dir


def _build_fmus(system, replaces, fmu_dir, fmi_version=None, export=False, log=None):
    """Build this project's FMUs that ``system`` (and ``--replace``) take from ``fmu_dir``, those missing or stale:
    the command's decision, made once before the system is loaded, with one message (``fmus.build.ensure_built``).

    A command that runs the system here needs this machine's binary only (the cold start of zig's Windows C
    runtime, minutes, stays off a first run); ``export`` (``pack``): every platform's, so an FMU built for this
    machine only is built again with all of them.
    """
    from fmus.build import ensure_built

    from .results.reproduce import is_results_folder
    from .system import project_fmus, read_spec

    log = log or (lambda m: print(f"rendezvous: {m}", file=sys.stderr))
    # a results folder's FMUs are found by their recorded sha256: only its --replace can name ours
    spec = None if is_results_folder(system) else read_spec(system, strict=False)
    try:
        names = project_fmus(spec, replaces)
    finally:
        if spec is not None:
            spec.cleanup()
    if names:
        ensure_built(names, fmu_dir, fmi_version, export, log)


#: Stands in a help text for the names of this project's FMUs (:class:`_Parser`).
FMU_NAMES = "{FMU names}"


class _Parser(argparse.ArgumentParser):
    """argparse's parser, with :data:`FMU_NAMES` in a help text replaced by the FMUs' names when the help is
    shown: the names come from their declaration (``models.components``), which ``rendezvous --help`` and every
    command that does not show that help never import."""

    def format_help(self):
        texts = [self] + [a for a in self._actions if a.help]
        if any(FMU_NAMES in ((t.description if t is self else t.help) or "") for t in texts):
            from fmus.build import FMUS

            names = ", ".join(FMUS)
            self.description = (self.description or "").replace(FMU_NAMES, names)
            for a in texts[1:]:
                a.help = a.help.replace(FMU_NAMES, names)
        return super().format_help()


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="rendezvous",
        description="Spacecraft rendezvous and docking (SDRE control, elliptic orbit) as FMI co-simulation units.")
    p.add_argument("--debug", action="store_true", help="show Python tracebacks on errors")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    sub.add_parser("scenarios", help="list the shipped scenarios, with their description",
                   description="List the shipped scenarios (SSD systems in orchestrator/scenarios/).")
    r = sub.add_parser("run", help="co-simulate a system (scenario name or .ssd/.ssp file)",
                       description="Co-simulate a system with this project's master and write results.csv, "
                                   "metrics.json and plots.")
    _system_options(r)
    r.add_argument("--out", default=None, help="output folder (default results/SYSTEM); a run there before is "
                   "replaced: the files its run.json lists are removed first, and a folder holding other files is "
                   "refused (see --force)")
    r.add_argument("--force", action="store_true",
                   help="run into an --out folder that holds files no earlier run there wrote (they are kept)")
    r.add_argument("--copy-fmus", action="store_true",
                   help="copy the FMUs into OUT/fmus: the folder reproduces itself anywhere (rendezvous run OUT); "
                        "this project's FMUs are then built with every platform's binary first, as for pack")
    r.add_argument("--stop-time", type=_positive("--stop-time"), default=None, help="stop time [s]")
    r.add_argument("--step", type=_positive("--step"), default=None, help="communication step [s]")
    r.add_argument("--algorithm", choices=ALGORITHM_CHOICES, default=None,
                   help="master algorithm (default: the system's, else gauss-seidel)")
    r.add_argument("--stop-when-docked", action="store_true",
                   help="stop once range < 0.05 m and relative speed < 1 mm/s")
    r.add_argument("--decimation", type=int, default=1, help="record every N-th macro step")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots (draw them later: rendezvous plot)")
    r.add_argument("--format", default="csv", metavar="FORMATS",
                   help="result files, comma-separated: csv (results.csv, always), mat (also results.mat for "
                        "MATLAB, with the FMI names); e.g. --format csv,mat")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    pl = sub.add_parser("plot", help="draw a run's plots again from its results (e.g. after --no-plots)",
                        description="Draw the plots of a run from its results.csv (and metrics.json), as "
                                    "rendezvous run draws them.")
    pl.add_argument("results", help="a run's folder, or its results.csv")
    pl.add_argument("--out", default=None, help="where to write the PNG files (default: the results' folder)")
    v = sub.add_parser("validate", help="validate a system against its FMUs, without running it",
                       description="Check a system against its FMUs' model descriptions (every problem "
                                   "reported together: types, units, connections, min/max), then initialise "
                                   "its FMUs with its values (what only an FMU can check, such as a relation "
                                   "between its parameters), without a step.")
    _system_options(v, SYSTEM_HELP + ", to check")
    pk = sub.add_parser("pack", help="write a system as a standard .ssp archive (SSD + FMUs in resources/)",
                        description="Write a system as a self-contained SSP archive that libcosim, Ecos and "
                                    "fmpy run: SystemStructure.ssd, the FMUs under resources/.")
    _system_options(pk)
    pk.add_argument("--out", required=True, help="the .ssp file to write")
    x = sub.add_parser("crosscheck", help="run a system in other FMI tools (libcosim, Ecos, fmpy) and compare "
                                          "with this master")
    x.add_argument("system", help="scenario name or .ssd/.ssp path")
    x.add_argument("--tool", action="append", default=None, choices=["libcosim", "ecos", "ecos-cli", "fmpy"],
                   help="a tool to run (repeatable; default: every one installed but fmpy, which ignores the "
                        "parameter bindings)")
    x.add_argument("--stop-time", type=_positive("--stop-time"), default=None, help="stop time [s]")
    x.add_argument("--step", type=_positive("--step"), default=None, help="communication step [s]")
    x.add_argument("--out", default=None, help="keep the archive and crosscheck.json in this folder")
    x.add_argument("--fmu-dir", default="build/fmus", help=FMU_DIR_HELP)
    rp = sub.add_parser("report", help="reproduce the paper: run its cases and write the report",
                        description="Reproduce the paper: its four cases and the 6-DOF docking, convergence, "
                                    "sensitivity and robustness; write README.md, summary.json and figures. "
                                    "The committed report is regenerated with --out docs/results.")
    rp.add_argument("--out", default=os.path.join("results", "report"),
                    help="output folder (default results/report; --out docs/results regenerates the committed "
                         "report)")
    rp.add_argument("--runs", type=integer("--runs", 1), default=50, help="robustness runs per case (default 50)")
    rp.add_argument("--workers", type=integer("--workers", 1), default=2, help="worker processes (default 2)")
    rp.add_argument("--quick", action="store_true", help="fewer robustness runs, no sensitivity sweeps")
    rp.add_argument("--fmu-dir", default="build/fmus", help=FMU_DIR_HELP)
    b = sub.add_parser("build", help="build the FMUs (FMI 2.0 co-simulation; --fmi-version 3 for FMI 3.0)",
                       description="Build the FMUs: " + FMU_NAMES + ", each with every platform's binary (Linux "
                       "x86_64 and 64-bit Windows; the FMUs the other commands build for themselves carry this "
                       "machine's only). See docs/export.md for which build to hand to a colleague.")
    b.add_argument("--out", default=None, help="output folder (default build/fmus, build/fmus-standalone with "
                   "--standalone; FMI 3.0: build/fmus3, build/fmus3-standalone)")
    b.add_argument("--fmi-version", choices=["2", "3"], default="2",
                   help="2: FMI 2.0 (default); 3: FMI 3.0 co-simulation (the same binary and Python code)")
    b.add_argument("--standalone", action="store_true",
                   help="each FMU carries a relocatable CPython runtime with numpy and scipy (Linux x86_64): "
                   "it runs in hosts on machines with no Python installed")
    b.add_argument("--cross-check", metavar="DIR", default=None,
                   help="write the default FMUs with reference results in the FMI Cross-Check layout under DIR")
    b.add_argument("names", nargs="*", metavar="NAME", help="FMUs to build (default: all): " + FMU_NAMES)
    m = sub.add_parser("monolithic", help="run a scenario in one process (no FMI), the baseline")
    m.add_argument("scenario", help="scenario name (see 'rendezvous scenarios')")
    m.add_argument("--out", default=None, help="output folder (default results/monolithic/SCENARIO)")
    m.add_argument("--stop-time", type=_positive("--stop-time"), default=None, help="run length [s]")
    m.add_argument("--step", type=_positive("--step"), default=None, help="communication step [s]")
    m.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    m.add_argument("--quiet", action="store_true", help="no progress bar")
    bn = sub.add_parser("bench", help="measure the SDRE solve, the master's overhead, co-simulation against "
                                      "monolithic and growth; write bench.json and bench.md")
    bn.add_argument("--quick", action="store_true", help="shorter runs, fewer repeats (a minute or two)")
    bn.add_argument("--out", default=os.path.join("bench", "results"), help="output folder (default bench/results)")
    bn.add_argument("--item", action="append", default=None,
                    choices=["sdre", "master-overhead", "end-to-end", "growth", "profile", "baseline", "campaign",
                             "isolation"],
                    help="run only this item (repeatable; default: all)")
    bn.add_argument("--fmu-dir", default="build/fmus", help=FMU_DIR_HELP)
    from .campaign import add_parser as _montecarlo_parser

    _montecarlo_parser(sub)
    return p


def _cmd_scenarios(args) -> int:
    from .scenarios import SCENARIOS

    for name, sc in SCENARIOS.items():
        print(f"{name:26s} {sc.description}")
    return 0


def _print_metrics(metrics):
    from .results.metrics import metric_lines

    for k, text in metric_lines(metrics):
        print(f"  {k:28s} {text}")


def _cmd_run(args) -> int:
    from .run import run_system

    if args.decimation < 1:
        raise UsageError(f"--decimation {args.decimation}: must be an integer >= 1")
    formats = [f.strip() for f in args.format.split(",") if f.strip()]
    unknown = sorted(set(formats) - {"csv", "mat"})
    if unknown or not formats:
        raise UsageError(f"--format {args.format!r}: use csv, mat or csv,mat")
    fmu_dir, version = _system_args(args)
    # --copy-fmus: the folder reproduces itself on other machines too, so its FMUs carry every platform's binary
    _build_fmus(args.system, args.replace, fmu_dir, version, export=args.copy_fmus)
    out = run_system(args.system, args.out, args.stop_time, args.step, args.algorithm, args.set, args.replace,
                     fmu_dir, progress=not args.quiet, plots=not args.no_plots, allow_mismatch=args.allow_mismatch,
                     stop_when_docked=args.stop_when_docked, decimation=args.decimation, logging_on=args.debug,
                     fmi_version=version, formats=["csv"] + [f for f in formats if f != "csv"],
                     command=["rendezvous", *sys.argv[1:]], replace_previous=True, force=args.force,
                     copy_fmus=args.copy_fmus)
    res = out.result
    print(f"{out.spec.name}: {out.spec.description}")
    rec = out.record or {}
    m = rec.get("master", {})
    if rec and (any(c.get("replaced") for c in rec["components"]) or any(p["origin"] == "--set" for p in
                rec["parameters"]) or (m.get("step_s"), m.get("stop_time_s")) != (out.spec.step, out.spec.stop_time)
                or rec.get("reproduces")):
        from .results.record import label

        print(f"as run: {label(rec)}")  # the description says what the system was made as
    print(f"{res.status}: {res.steps} macro steps to t = {res.end_time:g} s in {res.wall_time_s:.2f} s wall time "
          f"({'order ' + ' -> '.join(res.order)})")
    _print_metrics(out.metrics)
    if out.docked_at_s is not None:
        print(f"docked at t = {out.docked_at_s:g} s (range < 0.05 m and relative speed < 1 mm/s)"
              + ("; the run stopped there" if args.stop_when_docked else ""))
    elif args.stop_when_docked:
        print("not docked by the end of the run (range < 0.05 m and relative speed < 1 mm/s never held)")
    pngs = [f for f in out.files if f.endswith(".png")]
    described = [f for f in out.files if os.path.basename(f) in ("system.ssd", "parameters.ssv", "run.json")]
    print("results: " + ", ".join(f for f in out.files if f not in pngs and f not in described)
          + (f", {len(pngs)} plots" if pngs else ""))
    if described:
        print(f"record: {', '.join(os.path.basename(f) for f in described)} in {out.out_dir} "
              f"(rendezvous run {out.out_dir} runs it again)")
    for e in res.observer_errors:
        print(f"rendezvous: error: {e}", file=sys.stderr)
    if res.status == "failed":
        print(f"rendezvous: error: the run failed: {res.error}", file=sys.stderr)
        if os.path.exists(out.files[0]):
            print(f"rendezvous: results up to t = {res.end_time:g} s are in {out.files[0]}", file=sys.stderr)
        return 1
    if res.status == "interrupted":
        from . import interrupts

        rows = os.path.exists(out.files[0]) and len(out.columns["time"]) > 0
        print(f"rendezvous: {res.error}; " + (f"results so far in {out.out_dir}" if rows else "nothing recorded yet"),
              file=sys.stderr)
        return interrupts.exit_status()
    if out.errors:  # an output could not be written (each said as it happened): the run is complete, not its files
        return 1
    return 0


def _cmd_plot(args) -> int:
    from .results.replot import plot_results

    files = plot_results(args.results, args.out)  # a ResultsFileError is bad input (exit status 2)
    print(f"wrote {len(files)} plots: " + ", ".join(files))
    return 0


def _cmd_validate(args) -> int:
    from .system import load_system
    from .system.spec import summarise_names

    from .results.reproduce import load_arguments

    fmu_dir, version = _system_args(args)
    _build_fmus(args.system, args.replace, fmu_dir, version)
    path, sources = load_arguments(args.system, fmu_dir)
    with load_system(path, args.set, args.replace, fmu_dir, allow_mismatch=args.allow_mismatch,
                     fmi_version=version, sources=sources) as system:
        from .engine import Execution

        Execution.check_initialisation(system)  # what only the FMUs can check: their parameters' relations
        spec = system.spec
        params = (f", {len(summarise_names(spec.parameters))} system parameters connected {len(spec.parameter_connections)} "
                  "times" if spec.parameters else "")
        print(f"{system.file}: valid ({len(system.components)} components, {len(system.connections)} connections"
              f"{params})")
    return 0


def _cmd_pack(args) -> int:
    from .system import pack

    if not args.out.endswith(".ssp"):
        raise UsageError(f"--out {args.out!r}: the file name must end in .ssp")
    from .results.reproduce import load_arguments

    fmu_dir, version = _system_args(args)
    _build_fmus(args.system, args.replace, fmu_dir, version, export=True)  # an archive for other machines
    path, sources = load_arguments(args.system, fmu_dir)
    print(f"wrote {pack(path, args.out, fmu_dir, args.set, args.replace, allow_mismatch=args.allow_mismatch, fmi_version=version, sources=sources)}")
    return 0


def _cmd_crosscheck(args) -> int:
    from .interop import crosscheck

    _build_fmus(args.system, (), _checked_fmu_dir(args.fmu_dir))
    doc = crosscheck(args.system, args.tool, args.stop_time, args.step, args.fmu_dir, args.out,
                     log=lambda m: print(m, file=sys.stderr))
    print(f"{doc['system']}: {doc['variables']} Real outputs, step {doc['step_s']:g} s, to {doc['stop_time_s']:g} s")
    print("largest difference (variable, |diff|, |diff| / max|value|):")
    g = doc["gauss_seidel_vs_jacobi"]
    print(f"  {'this master gauss-seidel vs jacobi':42s} {g['worst']:22s} {g['max_abs']:.3e} {g['max_rel']:.2e}")
    failed = 0
    for tool, r in doc["tools"].items():
        if "error" in r:
            failed += 1
            print(f"  {tool:10s} error: {r['error']}")
            continue
        for ref in ("jacobi", "gauss_seidel"):
            d = r[f"vs_{ref}"]
            label = f"{tool} {r['version']} vs {ref.replace('_', '-')}"
            print(f"  {label:42s} {d['worst']:22s} {d['max_abs']:.3e} {d['max_rel']:.2e}")
        if r.get("resolution"):
            d = r["vs_jacobi"]
            print(f"  {'':42s} largest absolute difference from jacobi: {d['largest_abs']:.3e} "
                  f"({d['largest_abs_variable']}; resolution {r['resolution']:g})")
        if r.get("note"):
            print(f"  {'':42s} ({r['note']}; {r['samples']} samples, {r['wall_time_s']:.2f} s)")
    if args.out:
        print(f"wrote {os.path.join(args.out, 'crosscheck.json')}")
    return 1 if failed else 0


def _cmd_montecarlo(args) -> int:
    from .campaign import main_montecarlo

    _build_fmus(args.system, args.replace, _checked_fmu_dir(args.fmu_dir))
    return main_montecarlo(args)


def _cmd_report(args) -> int:
    from .report import generate

    _checked_fmu_dir(args.fmu_dir)
    generate(args.out, args.fmu_dir, args.runs, args.workers, args.quick,
             log=lambda m: print(m, file=sys.stderr))
    print(f"wrote {os.path.join(args.out, 'README.md')} and {os.path.join(args.out, 'summary.json')}")
    return 0


def _cmd_build(args) -> int:
    from fmus.build import FMUS, BuildError, build

    version = int(args.fmi_version)
    if args.cross_check and (args.standalone or args.fmi_version == "3" or args.names or args.out):
        raise UsageError("--cross-check writes the five default FMI 2.0 FMUs: give it alone")
    unknown = [n for n in args.names if n not in FMUS]
    if unknown:
        raise UsageError(f"unknown FMU {', '.join(map(repr, unknown))}; known: {', '.join(FMUS)}")
    try:
        if args.cross_check:
            from fmus.crosscheck import write_cross_check

            print(f"wrote the FMI Cross-Check tree {write_cross_check(args.cross_check)}")
            return 0
        args.out = output_folder(args.out or default_fmu_dir(version, args.standalone))
        for name in args.names or FMUS:
            p = build(name, args.out, standalone=args.standalone, fmi_version=version)
            size = f" ({os.path.getsize(p) / 1e6:.1f} MB)" if args.standalone else ""
            print(f"built {p}{size}")
    except BuildError as exc:
        print(f"rendezvous: error: building the FMUs failed: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # the output folder: a file, not writable, a full disk
        print(f"rendezvous: error: cannot write {exc.filename or args.out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


def _fmt(v):
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _cmd_monolithic(args) -> int:
    from models.closedloop import scenarios, simulate

    from .progress import ProgressBar

    scenarios = scenarios()
    if args.scenario not in scenarios:
        from .system.spec import did_you_mean

        raise UsageError(f"unknown scenario {args.scenario!r}{did_you_mean(args.scenario, scenarios)}; known: "
                         f"{', '.join(scenarios)}")
    sc = scenarios[args.scenario]
    changes = {}
    if args.stop_time is not None:
        changes["stop_time"] = args.stop_time
    if args.step is not None:
        changes["step"] = args.step
    sc = sc.with_(**changes)
    from models.errors import ParameterError

    from models.timegrid import number_of_steps

    try:
        number_of_steps(sc.stop_time, sc.step)
    except ParameterError as exc:
        opt = {"step": "--step", "stop_time": "--stop-time"}[exc.name]
        raise UsageError(f"{opt} {exc.value!r} {exc.reason}") from None
    out = args.out or os.path.join("results", "monolithic", sc.name)
    output_folder(out)
    from .results.record import monolithic_record, now_utc
    from .run import write_results

    bar = None if args.quiet else ProgressBar(sc.name)
    started = now_utc()
    res = simulate(sc, progress=bar)

    columns = res.columns()
    n = len(res.t) - 1
    summary = {"system": sc.name, "file": None, "status": "completed", "error": None, "algorithm": "monolithic",
               "step_s": sc.step, "stop_time_s": sc.stop_time, "end_time_s": float(res.t[-1]), "macro_steps": n,
               "order": None, "wall_time_s": res.wall_time_s, "docked_at_s": None, "observer_errors": []}
    written = write_results(out, columns, summary, res.metrics,
                            {"position": sc.control_position, "attitude": sc.control_attitude},
                            plots=not args.no_plots, label=f"{sc.name} | monolithic (no FMI), step {sc.step:g} s, "
                                                          f"stop time {sc.stop_time:g} s",
                            record=lambda files: monolithic_record(
                                sc, summary, out, files, started, ["rendezvous", *sys.argv[1:]],
                                {k: f"--{k.replace('_', '-')}" for k in changes}))
    files = [f for f in written if f.endswith(".png")]
    print(f"{sc.name}: {sc.description}")
    print(f"step {sc.step:g} s, {sc.stop_time:g} s simulated in {res.wall_time_s:.2f} s wall time")
    for k, v in res.metrics.items():
        if v is not None:
            print(f"  {k:28s} {_fmt(v)}")
    print(f"results: {os.path.join(out, 'results.csv')}, {os.path.join(out, 'metrics.json')}, "
          f"{os.path.join(out, 'run.json')}"
          + (f", {len(files)} plots" if files else ""))
    return 0


def _cmd_bench(args) -> int:
    output_folder(args.out)
    _checked_fmu_dir(args.fmu_dir)
    from .bench import runner  # only here: nothing else in the product imports the bench

    doc = runner.run_bench(args.quick, args.out, args.fmu_dir, args.item, log=lambda m: print(m, file=sys.stderr))
    for item, gs in doc["goals"].items():
        for name, g in gs.items():
            print(f"{item}: {name}: {_fmt(g['value'])} ({g['goal']}): {'met' if g['met'] else 'NOT met'}")
    for item, err in doc["errors"].items():
        print(f"rendezvous: error: bench item {item} failed: {err}", file=sys.stderr)
    print(f"wrote {doc['files'][0]} and {doc['files'][1]}")
    return 1 if doc["errors"] else 0


def main(argv=None) -> int:
    from . import interrupts

    with interrupts.Interrupts():  # from the start: SIGINT and SIGTERM end every command cleanly
        try:
            status = _main(argv)
        except KeyboardInterrupt:
            print("rendezvous: interrupted", file=sys.stderr)
            status = interrupts.exit_status()
        if interrupts.requested() is not None:  # handled: the process ends with this status
            interrupts.forget_handled_interrupt()
        return status


def _main(argv) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    handlers = {"scenarios": _cmd_scenarios, "run": _cmd_run, "validate": _cmd_validate, "build": _cmd_build,
                "monolithic": _cmd_monolithic, "report": _cmd_report, "pack": _cmd_pack,
                "crosscheck": _cmd_crosscheck, "montecarlo": _cmd_montecarlo, "bench": _cmd_bench,
                "plot": _cmd_plot}
    try:
        return handlers[args.command](args)
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # noqa: BLE001 - the CLI's last line of defence: one line per problem
        if args.debug:
            raise
        from models.errors import ParameterError

        from .system import SystemSpecError
        from .errors import shorten

        if isinstance(exc, RendezvousError):  # ours: its problems, and its exit status
            if isinstance(exc, SystemSpecError) or len(exc.problems) > 1:
                n = len(exc.problems)
                print(f"rendezvous: error: {n} problem{'s' if n > 1 else ''}:", file=sys.stderr)
                for p in exc.problems:
                    print(f"  {p}", file=sys.stderr)
            else:
                print(f"rendezvous: error: {exc}", file=sys.stderr)
            return exc.exit_status
        build = sys.modules.get("fmus.build")  # loaded by whatever raised one of its errors
        if build is not None and isinstance(exc, build.BuildError):  # building the FMUs failed (e.g. no zig)
            print(f"rendezvous: error: building the FMUs failed: {shorten(str(exc), 2000)}", file=sys.stderr)
            return 1
        if isinstance(exc, OSError) and exc.filename:  # a path the user gave: which, and why
            where = f"{exc.filename} -> {exc.filename2}" if exc.filename2 else str(exc.filename)
            print(f"rendezvous: error: {shorten(where)}: {exc.strerror or exc}", file=sys.stderr)
            return 2
        code = 2 if isinstance(exc, ParameterError) else 1
        print(f"rendezvous: error: {type(exc).__name__}: {shorten(str(exc), 2000)}", file=sys.stderr)
        return code


if __name__ == "__main__":
    sys.exit(main())
