"""The FMI 2.0 wrong-call battery of ``test_wrong_calls.py`` (the module docstring says what it checks) against the
same sources compiled with ``-fsanitize=address,undefined``, where any report of either sanitizer fails the case.

A file of its own so that ``pytest --dist loadfile`` can run it beside the other two batteries (the binary as
shipped, and out of process): each battery is a process per case, and together they were the suite's longest
file.
"""

import pytest

from tests.fmus.test_wrong_calls import CASES, check, fmus, run_all, sanitized  # noqa: F401 - two fixtures


@pytest.fixture(scope="module")
def sanitized_results(sanitized, fmus):
    env = {"PYTHONMALLOC": "malloc",
           "ASAN_OPTIONS": "detect_leaks=0:halt_on_error=1:abort_on_error=0:handle_segv=1",
           "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1",
           # instantiate_free_cycles: no memory bound (ASan's quarantine keeps freed memory), so its cycles check
           # for memory errors only, and 60 find what 300 would (each cycle runs the same code)
           "RSS_UNBOUNDED": "1", "CYCLES": "60"}
    return run_all(*sanitized, fmus, env)


@pytest.mark.parametrize("case", CASES)
def test_wrong_call_under_sanitizers(sanitized_results, case):
    check(sanitized_results[case], sanitizers=True)
