import pytest

from vsdrake.diagrams.energy import calibrated_scale, mass_matrix_diagonals
from vsdrake.search.energy import EnergyModel, energy_matrix
from vsdrake.search.space import build_operational_space


@pytest.fixture(scope="session")
def space():
    return build_operational_space(resolution=0.025)


@pytest.fixture(scope="session")
def coarse_space():
    return build_operational_space(resolution=0.04)


@pytest.fixture(scope="session")
def mass_diag(space):
    return mass_matrix_diagonals(space.q)


@pytest.fixture(scope="session")
def calibrated_E(space, mass_diag):
    """Section 4.4's energy matrix: tau_delay = 0, scaled to Table 4.1's printed 10.895 W s."""
    m = EnergyModel(tau_delay=0.0)
    return energy_matrix(space.q, m, M_diag=mass_diag) * calibrated_scale(m)


@pytest.fixture(scope="session")
def coarse_E(coarse_space):
    m = EnergyModel(tau_delay=0.0)
    return energy_matrix(coarse_space.q, m) * calibrated_scale(m)
