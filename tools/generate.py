"""Regenerate every committed file that is made from the code: ``python -m tools.generate``.

=====================================  ==========================================================
``orchestrator/scenarios/*.ssd``       the shipped systems, from their one definition
                                       (:mod:`tools.scenario_ssds`)
``docs/fmus.md``                       every FMU's variables and limits, the scenarios' wiring,
                                       a tested fmpy master loop (:mod:`tools.fmus_md`)
``docs/errors.md``                     every bad input and the CLI's message for it, each case run
                                       through the real CLI (:mod:`tools.errors_md`; about a minute)
=====================================  ==========================================================

``python -m tools.generate --check`` writes nothing and exits 1 naming the stale files; ``--only NAME``
(repeatable: ``scenarios``, ``fmus``, ``errors``) does one. The tests check that each committed file is
what its generator makes. The generators run from the repository's root (``.venv/bin/python -m
tools.generate``); ``docs/fmus.md`` and ``docs/errors.md`` need the FMUs, built into ``build/fmus`` first
when stale.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _scenarios() -> dict:
    from .scenario_ssds import generated

    return generated()


def _fmus() -> dict:
    from .fmus_md import OUT, markdown

    return {OUT: markdown()}


def _errors() -> dict:
    from fmus.build import FMUS, ensure_built

    from .errors_md import DOC, generate

    d = ROOT / "build" / "fmus"
    ensure_built(FMUS, d, log=print)
    return {DOC: generate(d)}


#: name -> a function returning ``{path: text}`` of the files it makes (the scenarios first: the docs read them).
GENERATORS = {"scenarios": _scenarios, "fmus": _fmus, "errors": _errors}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.generate", description=__doc__.split("\n")[0])
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 naming the stale files")
    p.add_argument("--only", action="append", choices=list(GENERATORS), help="only this generator (repeatable)")
    args = p.parse_args(argv)
    stale = []
    for name in args.only or GENERATORS:
        for path, text in GENERATORS[name]().items():
            path = Path(path)
            old = path.read_text(encoding="utf-8") if path.exists() else None
            rel = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
            if old == text:
                print(f"up to date: {rel}")
                continue
            stale.append(rel)
            if args.check:
                print(f"stale: {rel}")
            else:
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(text, encoding="utf-8")
                print(f"wrote {rel}")
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
