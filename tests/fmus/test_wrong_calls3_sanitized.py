"""The FMI 3.0 wrong-call battery of ``test_wrong_calls3.py`` (its module docstring says what it checks) against the same
sources compiled with ``-fsanitize=address,undefined`` (``test_wrong_calls.sanitized_battery``), in a file of
its own so that ``pytest --dist loadfile`` runs it beside the battery as shipped.
"""

from tests.fmus.test_wrong_calls3 import CASES, check, fmus, run_all, sanitized  # noqa: F401 - two fixtures
from tests.fmus.test_wrong_calls import sanitized_battery

sanitized_results, test_wrong_call3_under_sanitizers = sanitized_battery(CASES, check, run_all)
