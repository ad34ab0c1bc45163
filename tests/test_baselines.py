"""The benchmark's reference implementations agree with each other and with the JAX core.

(a) the Numba kernel, (b) the NumPy loop and (c1) the pure-Python loop perform bitwise the same
arithmetic, so they agree to 1e-9 relative on any gain vector, including the ill-conditioned
ones of the tuning box whose cost moves by percent under a one-ulp perturbation. XLA contracts
multiply-adds into FMAs, so the JAX core is compared at 1e-9 only on well-conditioned vectors
(``rounding_sensitivity`` below 1e-11) and for the rest only for consistency. The
ill-conditioned vectors are those whose sliding surface is too fast for RK4 at dt = 0.01 s.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import _baselines as bl  # noqa: E402

RTOL = 1e-9
SCENARIO = ROOT / "examples" / "van_der_pol_tracking.toml"


def _sample_gains():
    # Seed 1 includes an ill-conditioned vector (row 6 of the stack: Kd = 0.18, ksc = 15.9).
    return np.vstack([bl.THESIS_GAINS, bl.random_gains(8, seed=1)])


def _with(index, value):
    gains = np.array(bl.THESIS_GAINS)
    gains[index] = value
    return gains


def test_setup_is_the_scenario_file():
    assert bl.VdpSetup.from_toml(SCENARIO) == bl.DEFAULT_SETUP
    assert bl.DEFAULT_SETUP.n_steps == 1000


def test_random_gains_stay_in_the_tuning_box():
    gains = bl.random_gains(200, seed=3)
    for j, name in enumerate(bl.GAIN_NAMES):
        lo, hi = bl.TUNING_BOUNDS[name]
        assert np.all((gains[:, j] >= lo) & (gains[:, j] <= hi))


def test_numba_numpy_python_agree():
    gains = _sample_gains()
    result = bl.check_agreement(gains, rtol=RTOL)
    costs = result["costs"]["numpy"]
    assert np.all(np.isfinite(costs)) and np.all(costs > 0)
    assert max(result["max_rel_diff"].values()) <= RTOL
    # The sample must exercise the hard case: some vector sensitive to rounding.
    assert np.max(bl.rounding_sensitivity(gains)) > 1e-6


def test_ill_conditioning_is_rk4_instability_of_the_surface():
    # The vectors whose cost is chaotic under one-ulp perturbations are those whose surface
    # pole -Kp/Kd lies beyond RK4's real stability limit at dt = 0.01 s.
    gains = bl.random_gains(100, seed=11)
    ill = bl.rounding_sensitivity(gains) > 1e-9
    unstable = bl.surface_pole_step(gains) > bl.RK4_REAL_STABILITY_LIMIT
    assert 5 <= unstable.sum() <= 50
    assert np.mean(ill == unstable) >= 0.95
    assert bl.surface_pole_step(bl.THESIS_GAINS)[0] < bl.RK4_REAL_STABILITY_LIMIT


def test_thesis_gains_cost():
    cost = bl.numba_swarm_cost(bl.THESIS_GAINS)[0]
    assert cost == pytest.approx(7.311010790e-05, rel=1e-8)


@pytest.mark.parametrize(
    ("index", "value"),
    [(2, -1.0), (0, -105.0), (0, math.nan), (2, math.nan), (4, math.nan), (1, math.inf)],
    ids=["Kd=-1", "Kp=-105", "Kp=nan", "Kd=nan", "ksc=nan", "Ki=inf"],
)
def test_divergent_gains_cost_inf(index, value):
    gains = _with(index, value)
    for swarm_cost in (bl.numba_swarm_cost, bl.numpy_swarm_cost, bl.python_swarm_cost):
        assert swarm_cost(gains)[0] == math.inf, swarm_cost.__name__


@pytest.mark.parametrize("kd", [1e-9, 0.0])
def test_vanishing_kd_saturates_but_stays_bounded(kd):
    # Kd -> 0 makes the law bang-bang at the actuator limit |u| = 200; the Van der Pol state
    # stays bounded, so by the divergence rule (|z| > 1e6 or non-finite) this is a finite cost.
    costs = [f(_with(2, kd))[0] for f in (bl.numba_swarm_cost, bl.numpy_swarm_cost)]
    costs.append(bl.python_swarm_cost(_with(2, kd))[0])
    assert math.isfinite(costs[0])
    assert costs[0] == costs[1] == costs[2]


def test_reference_trajectory():
    traj = bl.vdp_reference_trajectory(bl.THESIS_GAINS)
    setup = bl.DEFAULT_SETUP
    assert traj.shape == (setup.n_steps + 1, 3)
    np.testing.assert_array_equal(traj[0], [setup.x0[0], setup.x0[1], 0.0])
    err = setup.ref_amplitude * np.sin(setup.ref_omega * setup.time_grid()) - traj[:, 0]
    ise = setup.dt * np.sum(0.5 * (err[:-1] ** 2 + err[1:] ** 2))
    assert ise == pytest.approx(bl.numpy_swarm_cost(bl.THESIS_GAINS)[0], rel=1e-12)
    stopped = bl.vdp_reference_trajectory(_with(2, -1.0))
    assert np.isnan(stopped[-1]).all() and np.isfinite(stopped[0]).all()


def test_scipy_rk45_is_close_to_rk4():
    adaptive = bl.scipy_swarm_cost(bl.THESIS_GAINS)[0]
    fixed = bl.numpy_swarm_cost(bl.THESIS_GAINS)[0]
    assert adaptive == pytest.approx(fixed, rel=1e-2)


def test_pyswarms_drives_the_python_objective():
    best_cost, best_gains = bl.tune_with_pyswarms(n_particles=3, iters=1, seed=0)
    assert math.isfinite(best_cost) and best_gains.shape == (5,)
    assert best_cost == pytest.approx(bl.python_swarm_cost(best_gains)[0], rel=1e-12)


# ---------------------------------------------------------------------------------------------
# The JAX core against the reference (skipped until smcjax.swarm_cost exists).
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def jax_core():
    sys.path.insert(0, str(ROOT / "src"))
    sj = pytest.importorskip("smcjax")
    if not hasattr(sj, "swarm_cost"):
        pytest.skip("smcjax.swarm_cost not available")
    return sj, sj.load_scenario(SCENARIO)


@pytest.fixture(scope="module")
def jax_costs(jax_core):
    """JAX and NumPy costs of one batch (one compilation): thesis, 16 random, 3 special."""
    sj, scenario = jax_core
    cost = sj.swarm_cost(scenario, names=bl.GAIN_NAMES, objective="ise")
    special = [_with(2, -1.0), _with(0, math.nan), _with(2, 1e-9)]
    gains = np.vstack([bl.THESIS_GAINS, bl.random_gains(16, seed=1), *special])
    return gains, np.asarray(cost(gains)), bl.numpy_swarm_cost(gains)


def test_jax_swarm_cost_matches_numpy(jax_costs):
    gains, got, reference = (a[:17] for a in jax_costs)
    rel = bl.relative_difference(got, reference)
    well_conditioned = bl.rounding_sensitivity(gains) < 1e-11
    assert well_conditioned[0] and well_conditioned.sum() >= 10
    assert np.max(rel[well_conditioned]) <= RTOL, rel
    # Ill-conditioned vectors: the difference is of the size of a one-ulp perturbation.
    assert np.all(np.isfinite(got) == np.isfinite(reference))
    assert np.max(rel) < 0.5


def test_jax_special_gains_match(jax_costs):
    _, got, reference = (a[17:] for a in jax_costs)
    assert got[0] == math.inf and got[1] == math.inf
    # Kd = 1e-9 divides rounding errors of the reaching term by 1e-9: XLA's FMAs move the cost
    # by ~1e-8 relative (1-ulp input perturbations move it by ~1e-16: not chaos, but 1/Kd).
    assert got[2] == pytest.approx(reference[2], rel=1e-6)
