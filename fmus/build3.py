"""Build the FMI 3.0 co-simulation FMUs with pythonfmu3: self-contained, deterministic archives.

The FMI 3.0 twin of :mod:`fmus.build`. pythonfmu3's own builder
(:class:`pythonfmu3.FmuBuilder`) instantiates the FMU class of
``fmus/fmi3/<Name>.py`` and writes the model description
(:meth:`fmus.slave3.ComponentSlave3.to_xml` completes it: units, output
dependencies, exact start values), its Python package, its runtime binaries
(``binaries/x86_64-linux``, ``binaries/x86_64-windows``) and their sources.
Its archive is then made self-contained and deterministic:

* ``resources/`` gets this project's ``models`` package with
  :mod:`fmus.slave3` and what it shares with :mod:`fmus.slave`, bundled
  under a package name that carries a hash of the sources
  (``rdv3_<hash>``, never the FMI 2.0 FMUs' ``rdv_<hash>``), and the FMU
  script as ``<Name>_fmi3_<hash>.py`` (class ``<Name>Fmi3``), so that FMI 2.0
  and FMI 3.0 FMUs of any version can share one Python interpreter;
* the model description's ``generationDateAndTime`` is dropped and its
  ``instantiationToken`` is a hash of the content;
* the zip has fixed timestamps and file order (as :func:`fmus.build.write_zip`).

Same sources, same bytes.

The runtime binary is pythonfmu3's: it does not link libpython. In a Python
host (fmpy, this project's master) it uses the host's interpreter; a
non-Python host must preload libpython (``LD_PRELOAD``) and set
``PYTHONPATH`` to a site-packages with numpy and scipy.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pythonfmu
import pythonfmu3
from pythonfmu3 import FmuBuilder

from models.components import COMPONENTS

from .build import FMU_DIR, PYCACHE, bundle, bundled_script, documentation, with_bytecode, write_fmu
from .modeldescription import deterministic_guid

#: The FMI 3.0 FMUs: model name -> script in fmus/fmi3/.
FMUS3 = {name: FMU_DIR / "fmi3" / f"{name}.py" for name in COMPONENTS}
#: Files of fmus/ the FMI 3.0 slave needs at run time (besides fmus/__init__.py and fmus/slave.py).
_SLAVE3_FILES = ("slave3.py", "modeldescription.py")
#: The FMU's capabilities (pythonfmu3's builder options).
OPTIONS = dict(needsExecutionTool=True, canBeInstantiatedOnlyOncePerProcess=False, canGetAndSetFMUState=True,
               canSerializeFMUState=True, canHandleVariableCommunicationStepSize=True)
_TOKEN_PLACEHOLDER = "{00000000-0000-0000-0000-000000000000}"


class Build3Error(RuntimeError):
    """An FMI 3.0 FMU could not be built."""


def bundle3() -> tuple[str, dict]:
    """``(package_name, {arcname: bytes})`` of the shared Python code for the FMI 3.0 FMUs' ``resources/``.

    The FMI 2.0 bundle (``models``, ``fmus/__init__.py``, ``fmus/slave.py``
    and pythonfmu, with its check that ``models`` only imports relatively),
    plus :mod:`fmus.slave3` and :mod:`fmus.modeldescription`, under a
    package name hashed from all of it and from the pythonfmu and
    pythonfmu3 versions.
    """
    pkg2, shared = bundle()
    own, other = {}, {}
    for arc, data in shared.items():
        if arc.startswith(pkg2 + "/"):
            own[arc[len(pkg2) + 1:]] = data
        else:
            other[arc] = data  # pythonfmu's package (fmus/slave.py imports it)
    for name in _SLAVE3_FILES:
        own[f"fmus/{name}"] = (FMU_DIR / name).read_bytes()
    own["__init__.py"] = b'"""rendezvous-fmu models bundled into an FMI 3.0 FMU."""\n'
    h = hashlib.sha256(b"fmi3\0")
    for arc in sorted(own):
        h.update(arc.encode() + b"\0" + own[arc] + b"\0")
    h.update(pythonfmu.__version__.encode() + b"\0" + pythonfmu3.__version__.encode())
    pkg = f"rdv3_{h.hexdigest()[:12]}"
    out = {f"{pkg}/{arc}": data for arc, data in own.items()}
    out.update(other)
    return pkg, out


def _pythonfmu3_archive(name: str) -> dict:
    """Run pythonfmu3's builder on ``fmus/fmi3/<name>.py``; return its archive as ``{arcname: bytes}``."""
    script = FMUS3[name]
    with tempfile.TemporaryDirectory(prefix="rdv_build3_") as d:
        try:
            path = FmuBuilder.build_FMU(script, dest=d, **OPTIONS)
        except Exception as exc:
            raise Build3Error(f"pythonfmu3 could not build {script}: {type(exc).__name__}: {exc}") from exc
        with zipfile.ZipFile(path) as z:
            return {i.filename: z.read(i) for i in z.infolist() if not i.is_dir()}


def _model_description(xml: bytes, token: str) -> bytes:
    """pythonfmu3's description without its date, with ``token`` as the instantiation token (deterministic)."""
    root = ET.fromstring(xml)
    if root.get("fmiVersion") != "3.0":
        raise Build3Error(f"pythonfmu3 wrote fmiVersion={root.get('fmiVersion')!r}, expected 3.0")
    root.attrib.pop("generationDateAndTime", None)
    root.set("instantiationToken", token)
    root.set("generationTool", f"rendezvous-fmu (pythonfmu3 {pythonfmu3.__version__})")
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def fmu3_contents(name: str) -> dict:
    """Every file of the FMI 3.0 FMU ``name`` as ``{arcname: bytes}``."""
    if name not in FMUS3:
        raise KeyError(f"unknown FMU {name!r}; known: {', '.join(FMUS3)}")
    comp = COMPONENTS[name]
    built = _pythonfmu3_archive(name)
    script = FMUS3[name]
    pkg, shared = bundle3()
    module = f"{name}_fmi3_{pkg[5:]}"
    # pythonfmu3's archive, minus the script under its own name (it is renamed below) and its loader file
    files = {arc: data for arc, data in built.items()
             if arc not in ("modelDescription.xml", f"resources/{script.name}", "resources/slavemodule.txt")}
    files[f"resources/{module}.py"] = bundled_script(script, pkg)
    files["resources/slavemodule.txt"] = module.encode()
    for arc, data in shared.items():
        files[f"resources/{arc}"] = data
    files["documentation/index.html"] = documentation(comp, f"{name} (FMI 3.0)")
    files = with_bytecode(files)  # its own modules' bytecode, the FMI 2.0 bundle's dropped with it if unused
    draft = _model_description(built["modelDescription.xml"], _TOKEN_PLACEHOLDER)
    token = deterministic_guid(draft, *[files[k] for k in sorted(files) if PYCACHE not in k])
    files["modelDescription.xml"] = _model_description(built["modelDescription.xml"], token)
    return files


def build3(name: str, out_dir) -> Path:
    """Build the FMI 3.0 FMU ``name`` (a key of :data:`FMUS3`) into ``out_dir``; return its path."""
    if name not in FMUS3:
        raise KeyError(f"unknown FMU {name!r}; known: {', '.join(FMUS3)}")
    return write_fmu(Path(out_dir) / f"{name}.fmu", fmu3_contents(name))


def build3_all(out_dir="build/fmus3", names=None) -> list[Path]:
    """Build every FMI 3.0 FMU (or those in ``names``) into ``out_dir``."""
    return [build3(n, out_dir) for n in (names or FMUS3)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fmus.build3",
                                 description="Build the FMI 3.0 co-simulation FMUs (pythonfmu3).")
    ap.add_argument("--out", default="build/fmus3", help="output folder (default: build/fmus3)")
    ap.add_argument("names", nargs="*", metavar="NAME", help=f"FMUs to build (default: all: {', '.join(FMUS3)})")
    args = ap.parse_args(argv)
    unknown = [n for n in args.names if n not in FMUS3]
    if unknown:
        print(f"unknown FMU {', '.join(unknown)}; known: {', '.join(FMUS3)}", file=sys.stderr)
        return 2
    for p in build3_all(args.out, args.names or None):
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
