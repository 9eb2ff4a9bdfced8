"""The `models` package as documented: the README's module table, the names the docs cite, and no FMI.

`models` is the pure numpy/scipy core: importing all of it must not pull in the FMU wrappers, the
master or any FMI library. This is checked in a fresh interpreter (the test session itself has
imported everything).
"""

import json
import re
import subprocess
import sys
from pathlib import Path

import models

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()
FORBIDDEN = ("fmus", "orchestrator", "fmpy", "pythonfmu", "libcosimpy", "ecospy")


def readme_modules():
    """The module column of the README's "`models/`, module by module" table."""
    block = README.split("`models/`, module by module", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^\| `(\w+)` \|", block, flags=re.M)


def init_docstring_modules():
    block = models.__doc__.split("-------\n", 1)[1]
    return [line.split()[0] for line in block.splitlines() if line.strip()]


def cited_names():
    """Every `models.<module>.<name>` the README and docs/ cite in backquotes."""
    texts = [README] + [p.read_text() for p in sorted((ROOT / "docs").glob("*.md"))]
    return sorted({m for t in texts for m in re.findall(r"`(models(?:\.\w+)+)`", t)})


def test_readme_table_and_package_docstring_list_the_same_modules_and_they_exist():
    table = readme_modules()
    assert len(table) >= 14, table  # the table was found and parsed
    assert table == init_docstring_modules()
    for name in table:
        assert (ROOT / "models" / f"{name}.py").is_file(), name


def test_every_documented_module_and_cited_name_imports_without_fmi_or_the_master():
    cited = cited_names()
    assert "models.riccati.solve_care" in cited and "models.sdc.position_A" in cited  # the scan works
    code = f"""
import importlib, json, sys
mods = {readme_modules()!r}
cited = {cited!r}
missing = []
for m in mods:
    importlib.import_module("models." + m)
import models
for n in models.__all__:
    if not hasattr(models, n):
        missing.append("models." + n)
for c in cited:
    parts = c.split(".")
    for i in range(len(parts), 0, -1):      # longest importable prefix, then attributes
        try:
            obj = importlib.import_module(".".join(parts[:i]))
            break
        except ModuleNotFoundError:
            continue
    for a in parts[i:]:
        if not hasattr(obj, a):
            missing.append(c)
            break
        obj = getattr(obj, a)
loaded = sorted({{k.split(".")[0] for k in sys.modules}} & set({FORBIDDEN!r}))
print(json.dumps({{"missing": missing, "loaded": loaded, "n": len(mods)}}))
"""
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout.splitlines()[-1])
    assert got["n"] == len(readme_modules())
    assert got["missing"] == [], got["missing"]
    assert got["loaded"] == [], f"importing models pulled in {got['loaded']}"


def test_the_forbidden_check_would_see_an_fmi_import():
    """The check above can fail: importing the FMU wrappers does show up in sys.modules."""
    code = "import sys, fmus.build; print(sorted({k.split('.')[0] for k in sys.modules} & {'fmus', 'pythonfmu'}))"
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "fmus" in p.stdout.splitlines()[-1]


def test_element_names_and_their_parser_are_inverse():
    from hypothesis import given, strategies as st

    from models.elements import element_names, split_element

    @given(st.from_regex(r"[A-Za-z_][A-Za-z0-9_.]{0,12}", fullmatch=True),
           st.lists(st.integers(1, 4), min_size=0, max_size=3))
    def check(base, shape):
        names = element_names(base, tuple(shape))
        assert len(names) == (1 if not shape else __import__("math").prod(shape))
        idx = [split_element(n) for n in names]
        assert all(b == base for b, _ in idx)
        assert [i for _, i in idx] == (sorted(i for _, i in idx) if shape else [()])

    check()
    assert split_element("a[1].b[2]") == ("a[1].b", (2,))
    for scalar in ("mu", "x[]", "x[0]", "x[1,]", "x[a]", "[1]", "x[١]"):
        assert split_element(scalar) == (scalar, ()), scalar
