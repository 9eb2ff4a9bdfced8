"""What moves between components, and the FMI calls of a macro step as named events.

A :class:`Link` carries the values of every connection from one source
component to one destination component (of one pair of types). An algorithm
(:mod:`.algorithms`) describes a macro step as a list of events:

:class:`Transfer`
    read the link's source outputs and set its destination's inputs (a failure
    is reported as a transfer failure, naming both components);
:class:`Read` and :class:`Write`
    the two halves of a Jacobi exchange, apart: every read of the step comes
    before any write;
:class:`Step`
    a ``doStep`` of one component from t_k.

``offset`` is 1 for the calls that already belong to the values at t_k+1 (the
consistent values set at the end of a Gauss-Seidel macro step), so that a
failure is reported at the right time. The execution (:mod:`.execution`)
turns the events into calls, either raw FMI 2.0 calls bound to preallocated
buffers or calls through fmpy's bindings.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass, field

import numpy as np

from ..system.spec import base_type


@dataclass(eq=False)
class Link:
    """Values passed from one source component to one destination component.

    ``typ`` and ``dst_typ`` are the model-description types at the two ends
    (the same in FMI 2.0; ``Real`` and ``Float64`` between FMI 2.0 and 3.0).
    ``factor`` and ``offset`` are the SSP linear transformations of the
    connections (Real links only); ``identity`` when every one is 1 and 0.
    """

    src: str
    dst: str
    typ: str
    dst_typ: str
    src_vr: list = field(default_factory=list)
    dst_vr: list = field(default_factory=list)
    factor: np.ndarray | list = field(default_factory=list)
    offset: np.ndarray | list = field(default_factory=list)
    identity: bool = True
    feeds_outputs: bool = True  # an output of ``dst`` depends on one of these inputs (or says nothing)

    @property
    def real(self) -> bool:
        return base_type(self.typ) == "Real"

    def transform(self, values):
        """The values to set: ``values * factor + offset`` (as a list) unless the link is the identity."""
        if self.real and not self.identity:
            return list(np.asarray(values) * self.factor + self.offset)
        return values


def make_links(spec, mds) -> dict:
    """``{destination component: [Link, ...]}``: the system's connections grouped by source, destination
    and types, with the destination's output dependencies on them (from the model description)."""
    links = {}
    for c in spec.connections:
        vs = {v.name: v for v in mds[c.start_element].modelVariables}
        vd = {v.name: v for v in mds[c.end_element].modelVariables}
        a, b = vs[c.start_connector], vd[c.end_connector]
        key = (c.start_element, c.end_element, a.type, b.type)
        if key not in links:
            links[key] = Link(c.start_element, c.end_element, a.type, b.type)
        lk = links[key]
        lk.src_vr.append(a.valueReference)
        lk.dst_vr.append(b.valueReference)
        lk.factor.append(c.factor)
        lk.offset.append(c.offset)
    for lk in links.values():
        lk.factor = np.array(lk.factor)
        lk.offset = np.array(lk.offset)
        lk.identity = bool(np.all(lk.factor == 1.0) and np.all(lk.offset == 0.0))
        fed = set(lk.dst_vr)
        lk.feeds_outputs = any(u.dependencies is None or any(d.valueReference in fed and d.type == lk.dst_typ
                                                              for d in u.dependencies)
                               for u in mds[lk.dst].outputs)
    by_dst = {n: [] for n in spec.components}
    for lk in links.values():
        by_dst[lk.dst].append(lk)
    return by_dst


@dataclass(frozen=True)
class Transfer:
    link: Link
    offset: int = 0


@dataclass(frozen=True)
class Read:
    link: Link
    offset: int = 0


@dataclass(frozen=True)
class Write:
    link: Link
    offset: int = 0


@dataclass(frozen=True)
class Step:
    component: str
    offset: int = 0


@dataclass(eq=False)
class ReadGroup:
    """Reads of one source component and FMI accessor merged into one raw call.

    The raw execution merges the reads of a source while nothing can change
    its outputs (no input of it set, no step of it); each write then takes its
    values from a view into :attr:`buffer` at its slot.
    """

    source: str
    typ: str
    first: Link  # the link of the first read (for a failure's message)
    transfer: bool  # a Transfer (failure: a transfer failure) or a Jacobi Read
    offset: int
    vrs: list = field(default_factory=list)
    buffer: ctypes.Array | None = None

    def add(self, link: Link) -> "Slot":
        slot = Slot(self, len(self.vrs), len(link.src_vr))
        self.vrs += link.src_vr
        return slot


@dataclass(frozen=True)
class Slot:
    """Where one link's values are in a :class:`ReadGroup`'s buffer."""

    group: ReadGroup
    start: int
    size: int


class Affine:
    """A raw step: ``out[i] = values[i] * factor[i] + offset[i]`` (an SSP linear transformation)."""

    def __init__(self, values, out, factor, offset):
        self.values, self.out = values, out
        self.factor, self.offset = [float(x) for x in factor], [float(x) for x in offset]

    def __call__(self):
        out, f, o = self.out, self.factor, self.offset
        for i, x in enumerate(self.values):
            out[i] = x * f[i] + o[i]
        return 0
