"""Co-simulation algorithms: fixed-step Gauss-Seidel and Jacobi, each describing a macro step as events.

At macro step k, from ``t_k = t0 + k H`` (never accumulated):

``gauss-seidel`` (:class:`GaussSeidel`)
    Components in an order derived from the connections and the declared
    output dependencies (a component whose outputs feed another directly,
    through outputs that depend on its inputs, comes first). Each component,
    in turn, takes its inputs from the current outputs of its sources (the
    ones already stepped give their values at ``t_k+1``) and steps.
``jacobi`` (:class:`Jacobi`)
    All outputs are read at ``t_k``, all inputs set, then every component
    steps: what libcosim and Ecos do.

Multi-rate: a component with rate multiple m steps every m-th macro step,
over ``m H``, and holds its outputs in between (a component that is not due
keeps its inputs).

An algorithm only says which FMI calls make a macro step, as events of
:mod:`.links`; the execution (:mod:`.execution`) makes the calls.
"""

from __future__ import annotations

from .links import Read, Step, Transfer, Write
from ..errors import InputError


class AlgebraicLoopError(InputError, ValueError):
    """Gauss-Seidel found a cycle of direct-feedthrough connections; ``components`` are those on it."""

    def __init__(self, components):
        self.components = list(components)
        super().__init__(f"algebraic loop through direct-feedthrough outputs among {', '.join(self.components)}")


def execution_order(spec, mds) -> list[str]:
    """Gauss-Seidel order: sources of direct-feedthrough connections before their destinations.

    An edge A -> B exists when A's output feeding B depends directly on A's
    inputs (declared in its model description; no declaration means it
    depends on all of them). Ties keep the SSD order.

    Raises
    ------
    AlgebraicLoopError
        A cycle of such edges.
    """
    names = list(spec.components)
    feedthrough = {}
    for n, md in mds.items():
        ft = set()
        for u in md.outputs:
            if u.dependencies is None or len(u.dependencies) > 0:
                ft.add(u.variable.name)
        feedthrough[n] = ft
    edges = {n: set() for n in names}
    for c in spec.connections:
        if c.start_element != c.end_element and c.start_connector in feedthrough.get(c.start_element, ()):
            edges[c.start_element].add(c.end_element)
    indeg = {n: 0 for n in names}
    for a in names:
        for b in edges[a]:
            indeg[b] += 1
    order, ready = [], [n for n in names if indeg[n] == 0]
    while ready:
        n = ready.pop(0)
        order.append(n)
        for b in sorted(edges[n], key=names.index):
            indeg[b] -= 1
            if indeg[b] == 0:
                ready.append(b)
        ready.sort(key=names.index)
    if len(order) < len(names):
        raise AlgebraicLoopError([n for n in names if n not in order])
    return order


class Algorithm:
    """A fixed-step algorithm over the components ``order`` with rate multiples ``multiples``.

    Parameters
    ----------
    order : list of str
        The components, in the order the algorithm visits them.
    multiples : dict
        ``{component: rate multiple}``.
    links : dict
        ``{destination component: [Link, ...]}`` (:func:`~.links.make_links`).
    """

    name = ""

    def __init__(self, order, multiples, links):
        self.order, self.multiples, self.links = list(order), dict(multiples), links

    def due(self, k) -> dict:
        """``{component: whether it steps at macro step k}``."""
        return {c: k % self.multiples[c] == 0 for c in self.order}

    def first(self) -> list:
        """The events before the first communication point (the consistent values at t0)."""
        return []

    def cycle(self, k) -> list:
        """The events from the values at t_k (after the observers) to the values at t_k+1."""
        raise NotImplementedError


class GaussSeidel(Algorithm):
    name = "gauss-seidel"

    def first(self):
        return self._consistent(0, 0)

    def _consistent(self, k, offset):
        """The consistent values at t_k: a :class:`Transfer` into every component due at k, in order.

        A connection is left out when the macro step sets it again before its
        destination steps (its source is due and comes first) and no output of
        the destination depends on it: nothing can read the value set here.
        """
        due = self.due(k)
        pos = {c: i for i, c in enumerate(self.order)}
        ev = []
        for c in self.order:
            if not due[c]:
                continue
            for lk in self.links[c]:
                again = due[lk.src] and pos[lk.src] < pos[c]
                if again and not lk.feeds_outputs:
                    continue
                ev.append(Transfer(lk, offset))
        return ev

    def cycle(self, k):
        due = self.due(k)
        ev, stepped = [], set()
        for c in self.order:
            if not due[c]:
                continue
            ev += [Transfer(lk) for lk in self.links[c] if lk.src in stepped]
            ev.append(Step(c))
            stepped.add(c)
        return ev + self._consistent(k + 1, 1)


class Jacobi(Algorithm):
    name = "jacobi"

    def cycle(self, k):
        due = self.due(k)
        comps = [c for c in self.order if due[c]]
        links = [lk for c in comps for lk in self.links[c]]
        ev = [Read(lk) for lk in links if lk.real]
        ev += [Write(lk) if lk.real else Transfer(lk) for lk in links]
        return ev + [Step(c) for c in comps]


#: The algorithms by name (``--algorithm``, the SSD's master annotation).
ALGORITHMS = {cls.name: cls for cls in (GaussSeidel, Jacobi)}
