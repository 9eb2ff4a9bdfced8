"""docs/fmus.md: its fmpy example runs and gives the master's numbers; its scenario data is the SSDs'."""

import re
from dataclasses import replace

import pytest

from tools import fmus_md as docs
from models.components import COMPONENTS

EXAMPLE_HEADING = "## A complete fmpy master loop"
STOP_TIME = docs.EXAMPLE_TEST_STOP_TIME


def example_block(text) -> str:
    """The fenced python block of the fmpy example section of ``text`` (the only one there)."""
    section = text.split(EXAMPLE_HEADING, 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"^```python\n(.*?)^```$", section, re.M | re.S)
    assert len(blocks) == 1, "one python block in the example section"
    return blocks[0]


def load_example() -> dict:
    """The example's namespace, as docs/fmus.md has it (not run as __main__)."""
    ns = {"__name__": "fmus_md_example"}
    exec(compile(example_block(docs.OUT.read_text()), "docs/fmus.md (fmpy example)", "exec"), ns)
    return ns


@pytest.fixture(scope="module")
def example():
    return load_example()


def final_differences(got, out) -> dict:
    """``{output: (example's, master's)}`` for every output whose final value differs (any bit)."""
    recorded = {k for k in out.columns if k != "time"}
    assert set(got) == recorded  # every output of every component
    return {k: (got[k], out.columns[k][-1]) for k in sorted(recorded) if float(got[k]) != out.columns[k][-1]}


def test_the_fmpy_example_gives_the_masters_outputs_bit_for_bit(example, fmu_dir, tmp_path):
    from orchestrator.run import run_system

    got = example["simulate"](fmu_dir=str(fmu_dir), stop_time=STOP_TIME)
    out = run_system(docs.EXAMPLE_SCENARIO, out_dir=str(tmp_path / "run"), stop_time=STOP_TIME, fmu_dir=fmu_dir,
                     progress=False, plots=False)
    assert out.result.status == "completed", out.result.error
    assert out.columns["time"][-1] == STOP_TIME
    differ = final_differences(got, out)
    assert not differ, differ
    # and the run went somewhere: the attitude moved, the controller commanded a torque
    assert out.columns["plant.q[1]"][-1] != out.columns["plant.q[1]"][0]
    assert any(got[f"controller.tau[{i}]"] != 0.0 for i in (1, 2, 3))


@pytest.mark.parametrize("name", [n for n in docs.same_loop(docs.scenario_systems()) if n != docs.EXAMPLE_SCENARIO])
def test_the_same_loop_runs_the_other_scenarios(name, fmu_dir, tmp_path):
    """What the document says: FMUS, BINDINGS and the times of another scenario, and the loop runs it."""
    from orchestrator.run import run_system

    s = docs.scenario_systems()[name]
    ns = load_example()
    ns["FMUS"], ns["BINDINGS"], ns["T0"] = docs.scenario_fmus(s), docs.scenario_bindings(s), s.start_time
    stop = s.start_time + 10 * s.step
    got = ns["simulate"](fmu_dir=str(fmu_dir), stop_time=stop, h=s.step)
    out = run_system(name, out_dir=str(tmp_path / "run"), stop_time=stop, fmu_dir=fmu_dir, progress=False,
                     plots=False)
    assert out.result.status == "completed", out.result.error
    differ = final_differences(got, out)
    assert not differ, differ


def test_the_example_loop_is_written_for_the_computed_order_and_wiring():
    systems = docs.scenario_systems()
    s = systems[docs.EXAMPLE_SCENARIO]
    assert tuple(docs.gauss_seidel_order(s)) == docs.EXAMPLE_ORDER == ("controller", "actuator", "plant")
    code = docs.example_code(systems)
    pairs = set(re.findall(r'transfer\("(\w+)", "(\w+)"\)', code))
    assert pairs == docs.EXAMPLE_PAIRS == {(c.start_element, c.end_element) for c in s.connections}


def test_wires_cover_every_connection_of_every_scenario_once():
    for name, s in docs.scenario_systems().items():
        expanded = [(a, x, c, y) for a, b, c, d, f, o in docs.wires(s.connections)
                    for x, y in zip(docs.elements(b), docs.elements(d), strict=True)]
        assert expanded == [(c.start_element, c.start_connector, c.end_element, c.end_connector)
                            for c in s.connections], name


def test_wires_group_only_consecutive_elements():
    from orchestrator.system import ConnectionSpec

    cs = [ConnectionSpec("a", "x[1]", "b", "y[1]"), ConnectionSpec("a", "x[2]", "b", "y[2]"),
          ConnectionSpec("a", "x[4]", "b", "y[4]"), ConnectionSpec("a", "x[5]", "b", "z[5]"),
          ConnectionSpec("a", "s", "b", "s"), ConnectionSpec("a", "x[6]", "b", "z[7]"),
          ConnectionSpec("a", "x[7]", "b", "z[8]", factor=2.0)]
    assert [w[:4] for w in docs.wires(cs)] == [("a", "x[1..2]", "b", "y[1..2]"), ("a", "x[4]", "b", "y[4]"),
                                               ("a", "x[5]", "b", "z[5]"), ("a", "s", "b", "s"),
                                               ("a", "x[6]", "b", "z[7]"), ("a", "x[7]", "b", "z[8]")]
    assert docs.elements("x[4..6]") == ["x[4]", "x[5]", "x[6]"]
    assert docs.elements("x[4]") == ["x[4]"] and docs.elements("r_T") == ["r_T"]


def test_every_binding_and_master_setting_is_in_the_document():
    text = docs.OUT.read_text()
    overview = text.split("## The shipped scenarios", 1)[1].split("### Wiring", 1)[0]
    bound = text.split("### Parameter bindings", 1)[1].split("\n## ", 1)[0]
    for name, s in docs.scenario_systems().items():
        row = next(line for line in bound.splitlines() if line.startswith(f"| `{name}` |"))
        for cs in s.components.values():
            for pname, p in cs.parameters.items():
                base, _, idx = pname.partition("[")
                assert (f"`{pname} = {p.value}`" in row if not idx else f"`{base}[" in row), (name, pname)
        row = next(line for line in overview.splitlines() if line.startswith(f"| `{name}` |"))
        assert f"| {s.start_time!r} | {s.step!r} | {s.stop_time!r} | {s.algorithm} |" in row
        for cs in s.components.values():
            assert f"`{docs.fmu_name(cs)}`" in row
    assert "`r0[1..3] = 30.0, -50.0, 10.0`" in bound  # docking-6dof's start, grouped


def test_the_lqr_describes_its_own_wheels_and_riccati_ok():
    lqr = {v.name: v for v in COMPONENTS["LQRController"].VARIABLES}
    sdre = {v.name: v for v in COMPONENTS["SDREController"].VARIABLES}
    for name in ("wheels", "riccati_ok"):
        assert lqr[name].description != sdre[name].description
        # nothing but the description differs from the SDRE's declaration
        assert replace(lqr[name], description=sdre[name].description) == sdre[name]
    assert "always true" in lqr["riccati_ok"].description
    assert "not used" in lqr["wheels"].description
