"""Property tests (hypothesis): the SSP reader, value conversion and parameter validation never fail badly.

Whatever the input, each either succeeds or raises its own specific error
(SystemSpecError, ValueError naming the variable, ParameterError naming the
parameter): never another exception, never a NaN accepted silently.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from models.components import COMPONENTS
from models.errors import ParameterError, RiccatiError
from orchestrator.system import SystemSpecError, parse_binding, read_system

from pathlib import Path

SCENARIOS = Path(__file__).resolve().parents[3] / "orchestrator" / "scenarios"
SSD = (SCENARIOS / "paper-attitude-hr12.ssd").read_text()

PROPS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@PROPS
@given(cut=st.integers(0, len(SSD)))
def test_truncated_ssd_is_a_spec_error(tmp_path, cut):
    p = tmp_path / "t.ssd"
    p.write_text(SSD[:cut])
    try:
        read_system(p)
    except SystemSpecError as exc:
        assert exc.problems and all(str(p) in x or "t.ssd" in x for x in exc.problems)


ATTRS = ["startTime", "stopTime", "step", "name", "source", "startConnector", "endElement", "value", "algorithm"]


@PROPS
@given(attr=st.sampled_from(ATTRS), which=st.integers(0, 40), text=st.text(max_size=12))
def test_any_attribute_value_is_read_or_reported(tmp_path, attr, which, text):
    import re

    hits = [m for m in re.finditer(rf'\b{attr}="[^"]*"', SSD)]
    assume(hits)
    m = hits[which % len(hits)]
    value = text.replace("&", "&amp;").replace("<", "&lt;").replace('"', "&quot;")
    p = tmp_path / "a.ssd"
    p.write_text(SSD[:m.start()] + f'{attr}="{value}"' + SSD[m.end():])
    try:
        spec = read_system(p)
    except SystemSpecError as exc:
        assert exc.problems
        return
    for x in (spec.start_time, spec.stop_time, spec.step):
        assert x is None or math.isfinite(x)


@PROPS
@given(st.text(max_size=30))
def test_parse_binding_gives_three_parts_or_a_clear_error(text):
    try:
        s = parse_binding(text)
        c, v, val = s.component, s.variable, s.text
    except ValueError as exc:
        assert "COMPONENT.VARIABLE=VALUE" in str(exc)
        return
    assert v and val and "=" in text
    assert c or "." not in text.split("=", 1)[0]  # no component: a system parameter's name, which has no '.'


def _params(cls):
    return [v for v in cls.VARIABLES if v.causality == "parameter" and v.type == "Real"]


NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -1.0, 1e-300, 1e300]))


@pytest.mark.parametrize("name", list(COMPONENTS))
@settings(max_examples=120, deadline=None)
@given(data=st.data())
def test_parameter_validation_names_the_parameter(name, data):
    """Any value in any Real parameter element: the component initialises, or says which parameter is wrong."""
    cls = COMPONENTS[name]
    var = data.draw(st.sampled_from(_params(cls)))
    c = cls()
    x = data.draw(NUMBERS)
    a = np.array(c.values[var.name], dtype=float)
    i = data.draw(st.integers(0, max(a.size - 1, 0)))
    a.reshape(-1)[i] = x
    c.values[var.name] = a
    try:
        c.initialize(0.0)
    except ParameterError as exc:
        assert exc.name, exc
        return
    except RiccatiError:
        return  # a valid set of weights and gains with no stabilising solution: reported as such
    assert math.isfinite(x), f"{name}.{var.name} accepted {x!r}"  # a NaN or an infinity is never accepted


@pytest.mark.parametrize("text, problem", [
    ("[1,,2]", "'[1,,2]' is not a vector"),
    ("[,1]", "'[,1]' is not a vector"),
    ("[1 2 3]", "'[1 2 3]' is not a vector"),
    ("[1,2", "'[1,2' is not a vector"),
    ("[1,[2,3]]", "'[1,[2,3]]' is not a vector"),
    ("[[[1]]]", "'[[[1]]]' is not a vector"),
    ("(1,2)", "'(1,2)' is not a vector"),
    ("[1,2]]", "'[1,2]]' is not a vector"),
    ("[[1,2],[3]]", "'[[1,2],[3]]' is not a matrix: its rows have 2, 1 values"),
    ("[]", "'[]': an empty vector"),
    ("[[]]", "'[[]]': an empty vector"),
])
def test_a_malformed_vector_literal_is_an_error_that_quotes_it(text, problem):
    from orchestrator.system.parameters import parse_vector

    with pytest.raises(ValueError) as exc:
        parse_vector(text)
    assert str(exc.value).startswith(problem)


@PROPS
@given(values=st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=1, max_size=12),
       cols=st.integers(1, 4), spaces=st.sampled_from(["", " ", "\t", "\n "]))
def test_a_vector_or_matrix_literal_gives_its_element_texts_row_by_row(values, cols, spaces):
    from orchestrator.system.parameters import parse_vector

    texts = [repr(v) for v in values]
    sep = "," + spaces
    assert parse_vector("[" + sep.join(texts) + "]") == texts
    rows = [texts[i:i + cols] for i in range(0, len(texts) - len(texts) % cols, cols)]
    if rows:
        matrix = "[" + sep.join("[" + sep.join(r) + "]" for r in rows) + "]"
        assert parse_vector(f"{spaces}{matrix}{spaces}") == [t for r in rows for t in r]
