"""Benchmarks of this project (issue 7): ``rendezvous bench [--quick] [--out DIR]``.

:mod:`bench.runner` runs the items and writes the reports (:mod:`bench.report`);
:mod:`bench.master_overhead`, :mod:`bench.endtoend` and :mod:`bench.growth` are
items 2 to 4, :mod:`bench.sdre` item 1; :mod:`bench.trivial` builds the trivial
FMUs of items 2 and 4. ``docs/performance.md`` shows the latest results.
"""
