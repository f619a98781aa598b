"""Zig-zag diagrams M_0 <- N_0 -> M_1 <- N_1 -> ... -> M_n (the paper's section 4.1).

Each N_i -> M_i is a subprocess (N_i "models the completion of a task"); N_i -> M_{i+1}
is any morphism.  The composite C_n = C_{n-1} cup_{N_{n-1}} M_n is computed both as one
colimit of the whole diagram (``composite``) and as the paper's iterated pushouts
(``composite_iterated``); ``canonical_iso`` is the isomorphism between the two,
computed from the universal property.  The diagram is forward-moving when every
N_i -> M_i is full; ``punctured`` makes it so (the paper's remark).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import networkx as nx

from .colimit import Colimit, colimit, pushout
from .errors import FactorizationError, MorphismError, ZigZagError
from .mdp import ATOL, MDP
from .morphism import Morphism, _same_object, identity
from .subprocess import factor, puncture


@dataclass(frozen=True, eq=False)
class ZigZag:
    """``ZigZag(components=[M0..Mn], interfaces=[(N0->M0, N0->M1), ...])``, checked on creation."""

    components: Sequence[MDP]
    interfaces: Sequence[tuple[Morphism, Morphism]]
    atol: float = ATOL

    def __post_init__(self):
        comps, ifs = tuple(self.components), tuple(tuple(p) for p in self.interfaces)
        object.__setattr__(self, "components", comps)
        object.__setattr__(self, "interfaces", ifs)
        if not comps:
            raise ZigZagError("a zig-zag needs at least one component")
        if len(ifs) != len(comps) - 1:
            raise ZigZagError(f"{len(comps)} components need {len(comps) - 1} interfaces, got {len(ifs)}")
        for i, pair in enumerate(ifs):
            if len(pair) != 2:
                raise ZigZagError(f"interface {i} must be a pair (N_{i} -> M_{i}, N_{i} -> M_{i + 1})")
            left, right = pair
            if not _same_object(left.source, right.source):
                raise ZigZagError(f"interface {i}: both morphisms must start at the same N_{i}")
            if not _same_object(left.target, comps[i]):
                raise ZigZagError(f"interface {i}: the left morphism must end at M_{i}")
            if not _same_object(right.target, comps[i + 1]):
                raise ZigZagError(f"interface {i}: the right morphism must end at M_{i + 1}")
            for side, m in (("left", left), ("right", right)):
                try:
                    m.check(self.atol)
                except MorphismError as exc:
                    raise ZigZagError(f"interface {i}, {side} morphism: {exc}") from exc
            if not left.is_injective():
                raise ZigZagError(f"interface {i}: N_{i} -> M_{i} must be a subprocess (injective)")

    @property
    def n(self) -> int:
        """The index of the last component (the paper's n)."""
        return len(self.components) - 1

    def diagram(self) -> nx.MultiDiGraph:
        """The zig-zag as a networkx diagram: nodes ("M", i), ("N", i) carrying ``mdp``."""
        G = nx.MultiDiGraph()
        for i, M in enumerate(self.components):
            G.add_node(("M", i), mdp=M)
        for i, (left, right) in enumerate(self.interfaces):
            G.add_node(("N", i), mdp=left.source)
            G.add_edge(("N", i), ("M", i), morphism=left)
            G.add_edge(("N", i), ("M", i + 1), morphism=right)
        return G

    @cached_property
    def _composite(self) -> Colimit:
        return colimit(self.diagram(), visible=[("M", i) for i in range(len(self.components))],
                       atol=self.atol)

    def composite(self) -> Colimit:
        """C_n as one colimit of the whole diagram; ``legs[i]`` is M_i -> C_n."""
        return self._composite

    def composite_iterated(self) -> tuple[MDP, tuple[Morphism, ...]]:
        """The paper's inductive rule C_i = C_{i-1} cup_{N_{i-1}} M_i: C_n and legs M_i -> C_n."""
        C = self.components[0]
        legs: list[Morphism] = [identity(C)]
        for i, (left, right) in enumerate(self.interfaces):
            po = pushout(left.then(legs[i]), right)
            to_new, from_Mi = po.legs
            legs = [leg.then(to_new) for leg in legs] + [from_Mi]
            C = po.apex
        return C, tuple(legs)

    def canonical_iso(self) -> Morphism:
        """The isomorphism composite().apex -> composite_iterated() apex that commutes with
        the legs (from the universal property); checked to be bijective."""
        _, legs = self.composite_iterated()
        w = self.composite().universal(*legs, atol=self.atol)
        if not (w.is_injective() and w.is_surjective()):
            raise ZigZagError("the colimit and the iterated pushouts are not isomorphic")
        return w

    # ------------------------------------------------------------ structure
    def not_full(self) -> list[int]:
        """The indices i for which N_i -> M_i is not a full subprocess."""
        return [i for i, (left, _) in enumerate(self.interfaces) if not left.is_full()]

    def is_forward_moving(self) -> bool:
        """Every N_i is a full subprocess of M_i (the paper's forward-moving condition)."""
        return not self.not_full()

    def truncate(self, i: int) -> ZigZag:
        """The truncated diagram M_i <- N_i -> ... -> M_n whose composite is C_[i,n]."""
        if not 0 <= i <= self.n:
            raise ZigZagError(f"truncate({i}): index out of range 0..{self.n}")
        return ZigZag(self.components[i:], self.interfaces[i:], self.atol)

    def punctured(self) -> ZigZag:
        """A forward-moving zig-zag: each M_i loses the actions at N_i's states that do not
        come from N_i (``puncture``); N_{i-1} -> M_i is factored through the smaller M_i,
        which fails with ``ZigZagError`` if a removed action is in N_{i-1}'s image."""
        comps = list(self.components)
        lefts = [p[0] for p in self.interfaces]
        rights = [p[1] for p in self.interfaces]
        for i in range(len(lefts)):
            lefts[i], incl = puncture(comps[i], lefts[i])
            comps[i] = incl.source
            if i > 0:
                try:
                    rights[i - 1] = factor(rights[i - 1], incl)
                except FactorizationError as exc:
                    raise ZigZagError(f"cannot puncture M_{i}: N_{i - 1} uses an action that "
                                      f"leaves N_{i}: {exc}") from exc
        return ZigZag(comps, list(zip(lefts, rights)), self.atol)


def zigzag(components: Sequence[MDP], interfaces: Sequence[tuple[Morphism, Morphism]],
           atol: float = ATOL) -> ZigZag:
    """Function form of ``ZigZag(...)``."""
    return ZigZag(tuple(components), tuple(interfaces), atol)
