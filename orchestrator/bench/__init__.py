"""Benchmarks of this project (issue 7): ``rendezvous bench [--quick] [--out DIR]``.

:mod:`orchestrator.bench.runner` runs the items and writes the reports
(:mod:`orchestrator.bench.report`); :mod:`orchestrator.bench.master_overhead`,
:mod:`orchestrator.bench.endtoend` and :mod:`orchestrator.bench.growth` are
items 2 to 4, :mod:`orchestrator.bench.sdre` item 1; :mod:`orchestrator.bench.trivial`
builds the trivial FMUs of items 2 and 4. ``docs/performance.md`` shows the latest results.

The bench uses the product (the master, the run pipeline, the models); nothing in
the product imports it, except the ``rendezvous bench`` handler when that command runs.
"""
