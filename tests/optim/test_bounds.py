"""``smcjax.optim.Bounds``: validation, the search coordinates, and the logistic map to the
unconstrained coordinates of refine and identify (round trip, inside the box, the edge rule),
over families of boxes (hypothesis)."""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from smcjax._spec.errors import ConfigError  # noqa: E402
from smcjax.optim import Bounds  # noqa: E402
from smcjax.optim.bounds import UNCONSTRAINED_EDGE  # noqa: E402

HYPOTHESIS = settings(max_examples=60, deadline=None, database=None)


@st.composite
def boxes(draw, max_dims=4):
    """A box of 1 to ``max_dims`` dimensions, each linear or log-scale, narrow to wide."""
    lower, upper, log_scale = [], [], []
    for _ in range(draw(st.integers(1, max_dims))):
        if draw(st.booleans()):
            low = draw(st.floats(1e-6, 1e4))
            lower.append(low)
            upper.append(low * 10.0 ** draw(st.floats(1e-3, 8.0)))
            log_scale.append(True)
        else:
            low = draw(st.floats(-1e4, 1e4))
            lower.append(low)
            upper.append(low + draw(st.floats(1e-3, 1e5)))
            log_scale.append(False)
    return Bounds(lower, upper, log_scale)


def _fractions(bounds, x):
    """Where points lie in the box, 0 to 1, in search coordinates."""
    width = bounds.search_upper - bounds.search_lower
    return np.asarray((bounds.to_search_space(x) - bounds.search_lower) / width)


def _resolution(bounds):
    """The rounding of a fraction of the box: a few ulps of the search coordinates over the
    box's width (a narrow box far from 0 resolves fractions coarsely)."""
    lo, hi = np.asarray(bounds.search_lower), np.asarray(bounds.search_upper)
    return 8 * np.finfo(float).eps * (np.maximum(np.abs(lo), np.abs(hi)) / (hi - lo) + 1.0)


def _points(bounds, fractions):
    """The points at these fractions of the box (search coordinates)."""
    width = bounds.search_upper - bounds.search_lower
    return bounds.to_real_space(bounds.search_lower + width * jnp.asarray(fractions))


def test_bounds_validation():
    with pytest.raises(ConfigError, match="lower < upper"):
        Bounds([0.0, 1.0], [1.0, 1.0])
    with pytest.raises(ConfigError, match="one shape"):
        Bounds([0.0, 0.0], [1.0])
    with pytest.raises(ConfigError, match="finite"):
        Bounds([0.0], [np.inf])
    with pytest.raises(ConfigError, match="lower > 0"):
        Bounds([0.0, 1.0], [1.0, 2.0], log_scale=[True, False])
    with pytest.raises(ConfigError, match="log_scale"):
        Bounds([1.0, 1.0], [2.0, 2.0], log_scale=[True])


def test_coordinate_transforms():
    bounds = Bounds([1e-2, -3.0], [1e3, 3.0], log_scale=[True, False])
    np.testing.assert_allclose(bounds.search_lower, [-2.0, -3.0])
    np.testing.assert_allclose(bounds.search_upper, [3.0, 3.0])
    x = jnp.array([[5.0, -1.5], [1e-2, 3.0]])
    z = bounds.to_search_space(x)
    np.testing.assert_allclose(z, [[np.log10(5.0), -1.5], [-2.0, 3.0]])
    np.testing.assert_allclose(bounds.to_real_space(z), x, rtol=1e-14)
    # The un-logged upper limit is clipped back onto it, whatever the rounding of 10**z.
    assert np.all(bounds.to_real_space(bounds.search_upper) <= bounds.upper)


@HYPOTHESIS
@given(st.data())
def test_the_unconstrained_round_trip_returns_the_point(data):
    bounds = data.draw(boxes())
    fractions = data.draw(
        st.lists(st.floats(1e-4, 1.0 - 1e-4), min_size=bounds.num_dims, max_size=bounds.num_dims)
    )
    x = _points(bounds, fractions)
    back = bounds.from_unconstrained(bounds.to_unconstrained(x))
    # Within the rounding of the point itself: logit and sigmoid invert each other to an ulp.
    error = np.abs(_fractions(bounds, back) - _fractions(bounds, x))
    assert np.all(error <= 4 * _resolution(bounds)), error


@HYPOTHESIS
@given(st.data())
def test_every_unconstrained_point_lies_in_the_box(data):
    bounds = data.draw(boxes())
    z = jnp.asarray(
        data.draw(
            st.lists(
                st.floats(-1e3, 1e3) | st.sampled_from([-1e300, -40.0, 40.0, 1e300]),
                min_size=bounds.num_dims,
                max_size=bounds.num_dims,
            )
        )
    )
    x = bounds.from_unconstrained(z)
    assert np.all(np.isfinite(x))
    assert np.all(x >= bounds.lower) and np.all(x <= bounds.upper)
    # Increasing in z: a larger z is never lower in the box.
    assert np.all(_fractions(bounds, bounds.from_unconstrained(z + 1.0)) >= _fractions(bounds, x))


@HYPOTHESIS
@given(st.data())
def test_a_point_on_or_next_to_a_bound_is_moved_the_edge_inside(data):
    """The edge rule: a fraction of the box below UNCONSTRAINED_EDGE from a bound (0 on it)
    maps to a finite z whose point is UNCONSTRAINED_EDGE of the box inside that bound."""
    bounds = data.draw(boxes())
    d = bounds.num_dims
    depth = data.draw(st.lists(st.floats(0.0, 0.99 * UNCONSTRAINED_EDGE), min_size=d, max_size=d))
    upper_side = np.array(data.draw(st.lists(st.booleans(), min_size=d, max_size=d)))
    fractions = np.where(upper_side, 1.0 - np.array(depth), np.array(depth))
    x = jnp.where(upper_side, bounds.upper, bounds.lower)
    x = jnp.where(np.array(depth) > 0, _points(bounds, fractions), x)
    z = bounds.to_unconstrained(x)
    assert np.all(np.isfinite(z))
    moved = _fractions(bounds, bounds.from_unconstrained(z))
    expected = np.where(upper_side, 1.0 - UNCONSTRAINED_EDGE, UNCONSTRAINED_EDGE)
    assert np.all(np.abs(moved - expected) <= 4 * _resolution(bounds)), moved


def test_the_map_is_the_logistic_one_in_search_coordinates():
    """x = c^-1(c(lo) + (c(hi) - c(lo)) sigmoid(z)), c = log10 on the log-scale dimension."""
    bounds = Bounds([1e-2, -3.0], [1e2, 5.0], log_scale=[True, False])
    z = jnp.array([0.3, -1.2])
    s = 1.0 / (1.0 + np.exp(-np.asarray(z)))
    expected = [10.0 ** (-2.0 + 4.0 * s[0]), -3.0 + 8.0 * s[1]]
    np.testing.assert_allclose(bounds.from_unconstrained(z), expected, rtol=1e-14)
    np.testing.assert_allclose(bounds.from_unconstrained(jnp.zeros(2)), [1.0, 1.0], rtol=1e-14)
