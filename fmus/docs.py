"""Generate docs/fmus.md, the FMUs' reference, from the component declarations.

Run ``python -m fmus.docs`` after changing a declaration; a test checks the
committed file is up to date.
"""

from __future__ import annotations

import sys
from pathlib import Path

from models.components import COMPONENTS

from .modeldescription import variables_table

OUT = Path(__file__).resolve().parent.parent / "docs" / "fmus.md"

HEADER = """# The FMUs

Generated from the declarations in `models/components.py` by `python -m fmus.docs`; do not edit.

All five are FMI 2.0 co-simulation FMUs built by `rendezvous build` (default `build/fmus/`). Units are
SI; vectors use FMI structured names (`r[1]`, `I_C[1,2]`, row-major). `tau` is the control torque
on the chaser body in the chaser frame; a wheel assembly produces it as -d(h_w)/dt. Outputs
marked "state only" do not depend on the inputs at the same communication point (no algebraic
loop through them); the others are computed from the inputs at the communication point
(sample-and-hold).

Drop-in alternatives have exactly the same ports: `LQRController` for `SDREController`,
`ThrusterActuator` for `ReactionWheelActuator`.
"""


def markdown() -> str:
    parts = [HEADER]
    for name, comp in COMPONENTS.items():
        parts.append(f"## {name}\n\n{comp.DESCRIPTION}\n\n{variables_table(comp)}\n")
    return "\n".join(parts)


def main(argv=None) -> int:
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(markdown())
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
