"""One camera-location search problem (section 4.4's setting), shared by the library, the diagram and the CLI.

A :class:`SearchProblem` bundles what stage 1 of Figs. 2.2-2.3 needs: the realistic operational
space (section 4.3, nodes and one IK solution each), the energy matrix E(P_i, P_j) (section 4.2.4),
the environment's noise field sigma(p_VC) (chapter 4; W = V-bar), sigma_target, the search
configuration and the start node.

Energies: the closed-form cost of :mod:`vsdrake.search.energy` (physical model, mass-matrix
diagonals from Drake), multiplied by :func:`~vsdrake.diagrams.energy.calibrated_scale` so the
Table 4.1 move costs the printed value at the same tau_delay (docs/errata.md section 12, E7:
on the physical scale section 4.4's E_bound = 12 W s allows no move at all). The reference
problem itself (:func:`~vsdrake.diagrams.search.make_problem`) needs those Drake mass matrices, so
it is built in :mod:`vsdrake.diagrams.search`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from vsdrake.errors import InvalidArgumentError
from vsdrake.search.algorithm import SearchConfig, dissertation_field, random_field, two_minima_field
from vsdrake.search.space import OperationalSpace

__all__ = ["SearchProblem", "FIELDS", "make_field", "central_node"]

#: Noise-field families: the dissertation's two-minima setting and seeded random fields.
FIELDS = ("dissertation", "random", "two_minima")


@dataclass(frozen=True)
class SearchProblem:
    """Everything one search needs.

    Attributes
    ----------
    space : OperationalSpace
        Nodes p_VC (m, 3) in V-bar (= W) and joint angles q (m, 6) of the camera robot.
    energy : ndarray (m, m)
        E[i, j] in W s (calibrated, see the module docstring).
    field : NoiseField or callable
        sigma(p_VC) in 8-bit grey levels.
    sigma_target : float
        The noise level averaging must reach (section 2.3).
    config : SearchConfig
    start : int
        Index of the start node.
    energy_scale : float
        Factor applied to the physical energies (1 = physical).
    tau_delay : float
        Reference delay of eq. (4.42) the energies assume (s).
    scene : Scene or None
        The cell (default ``models/scene.yaml``) for rendering and simulation.
    """

    space: OperationalSpace
    energy: np.ndarray
    field: object
    sigma_target: float
    config: SearchConfig
    start: int
    energy_scale: float = 1.0
    tau_delay: float = 0.0
    scene: object = None

    def __post_init__(self):
        m = len(self.space.nodes)
        E = np.asarray(self.energy, float)
        if E.shape != (m, m):
            raise InvalidArgumentError(f"energy must be ({m}, {m}) for {m} nodes; got {E.shape}")
        if not (np.isfinite(self.sigma_target) and self.sigma_target > 0):
            raise InvalidArgumentError(f"sigma_target must be a finite number > 0; got {self.sigma_target!r}")
        if int(self.start) != self.start or not 0 <= self.start < m:
            raise InvalidArgumentError(f"start must index a node (0..{m - 1}); got {self.start!r}")

    @property
    def nodes(self) -> np.ndarray:
        return self.space.nodes

    @property
    def q(self) -> np.ndarray:
        return self.space.q

    def with_config(self, **changes) -> "SearchProblem":
        """The same problem with some SearchConfig fields changed (E_T, K_est, seed, ...)."""
        return replace(self, config=replace(self.config, **changes))


def central_node(nodes) -> int:
    """The node nearest the centroid of the space (the default start)."""
    P = np.asarray(nodes, float)
    return int(np.argmin(np.linalg.norm(P - P.mean(axis=0), axis=1)))


def make_field(kind: str, nodes, seed: int = 0, *, base_sigma: float = 12.0):
    """A noise field over ``nodes``: ``"dissertation"`` (two minima, one global; seed-free),
    ``"random"`` (three random wells) or ``"two_minima"`` (two random wells, one deeper), seeded."""
    if kind == "dissertation":
        return dissertation_field(nodes, base_sigma)
    if kind == "random":
        return random_field(nodes, seed, base_sigma=base_sigma)
    if kind == "two_minima":
        return two_minima_field(nodes, seed, base_sigma=base_sigma)
    raise InvalidArgumentError(f"field must be one of {list(FIELDS)}; got {kind!r}")
