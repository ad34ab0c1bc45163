"""The rollout as a pure JAX function: jit, vmap and grad, the batched swarm cost, divergence
handling (never an exception) and the zero-order hold of sampled mode."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smcjax as sj

T1, DT = 0.5, 0.01
METRIC_KEYS = {*sj.METRIC_NAMES, "diverged", "divergence_time"}


@pytest.fixture(scope="module")
def loop(smooth_vdp, build_scenario):
    data = smooth_vdp(t1=T1, dt=DT)
    data["tuning"] = {"bounds": {"Kp": [1.0, 50.0], "Kd": [0.1, 5.0]}}
    scenario, system, params, x0, config = build_scenario(data)
    gains = {k: jnp.asarray(v) for k, v in scenario.controller.gains.items()}
    params = jax.tree.map(jnp.asarray, params)
    return scenario, system, gains, params, jnp.asarray(x0), config


@pytest.fixture(scope="module")
def metrics_of(loop):
    """``(gains, params, x0) -> metrics`` of a rollout without a trace (the tuner's form):
    jitted, and raw for composing with vmap and grad."""
    _, system, _, _, _, config = loop

    def solution(gains, params, x0):
        return sj.rollout(system, gains, params, x0, config, save_trace=False)

    jitted = jax.jit(solution)
    return (lambda *args: jitted(*args).metrics), (lambda *args: solution(*args).metrics), jitted


def _assert_metrics_equal(a, b, tol=1e-12):
    for key in METRIC_KEYS:
        np.testing.assert_allclose(
            np.asarray(a[key], dtype=float),
            np.asarray(b[key], dtype=float),
            rtol=tol,
            atol=tol,
            equal_nan=True,
            err_msg=key,
        )


def test_jit_rollout_without_trace(loop, metrics_of):
    """A jitted rollout with save_trace=False returns scalar, finite metrics (no trace)."""
    _, _, gains, params, x0, _ = loop
    sol = metrics_of[2](gains, params, x0)
    assert sol.ts is None and sol.states is None and sol.u is None
    metrics = sol.metrics
    assert set(metrics) == METRIC_KEYS
    for key, value in metrics.items():
        assert np.shape(value) == (), key
    for key in ("ise", "iae", "itae", "chattering", "effort", "max_abs_u", "lyapunov_fraction"):
        assert np.isfinite(metrics[key]), key
    assert not bool(metrics["diverged"]) and np.isnan(metrics["divergence_time"])


def test_vmap_equals_loop(loop, metrics_of):
    """vmap over gains, plant parameters and initial states at once equals a Python loop of
    single rollouts to 1e-12: batching changes nothing in the arithmetic that matters."""
    _, _, gains, params, x0, _ = loop
    single, raw, _ = metrics_of
    batch = 4
    scale = jnp.linspace(0.7, 1.3, batch)
    gains_b = {k: v * scale for k, v in gains.items()}
    params_b = params._replace(
        a=params.a * scale, mu=params.mu * scale[::-1], b=params.b + 0.0 * scale
    )
    x0_b = x0[None, :] * jnp.stack([scale, scale[::-1]], axis=1)
    batched = jax.jit(jax.vmap(raw))(gains_b, params_b, x0_b)
    for key, value in batched.items():
        assert np.shape(value) == (batch,), key
    for i in range(batch):
        pick = jax.tree.map(lambda v, i=i: v[i], (gains_b, params_b, x0_b))
        _assert_metrics_equal({k: v[i] for k, v in batched.items()}, single(*pick))


def test_grad_of_ise(loop, metrics_of):
    """d ISE / d(gains, a plant parameter, x0) are finite and match central differences
    (the smooth loop's ISE is a smooth function of all of them)."""
    _, _, gains, params, x0, _ = loop
    _, raw, _ = metrics_of

    def ise(gains, mu, x0):
        return raw(gains, params._replace(mu=mu), x0)["ise"]

    d_gains, d_mu, d_x0 = jax.jit(jax.grad(ise, argnums=(0, 1, 2)))(gains, params.mu, x0)
    assert set(d_gains) == set(gains)
    flat = [*d_gains.values(), d_mu, *d_x0]
    assert all(np.isfinite(float(v)) for v in flat)
    assert float(d_x0[0]) != 0.0 and float(d_mu) != 0.0

    value = jax.jit(ise)

    def central(shift):
        h = 1e-6
        plus, minus = shift(h), shift(-h)
        return float(value(*plus) - value(*minus)) / (2 * h)

    for name in gains:
        fd = central(lambda h, n=name: ({**gains, n: gains[n] * (1 + h)}, params.mu, x0))
        assert float(d_gains[name]) * float(gains[name]) == pytest.approx(fd, rel=1e-5, abs=1e-12)
    fd = central(lambda h: (gains, params.mu + h, x0))
    assert float(d_mu) == pytest.approx(fd, rel=1e-5)
    fd = central(lambda h: (gains, params.mu, x0.at[1].add(h)))
    assert float(d_x0[1]) == pytest.approx(fd, rel=1e-5)


def test_swarm_cost_equals_per_row_costs(loop, metrics_of):
    """``swarm_cost`` evaluates a (P, D) swarm of (Kp, Kd) in one call; each entry is the ISE
    of a single rollout with that row's gains (the others fixed), and a NaN gain or an
    unstable gain vector costs +inf instead of raising."""
    scenario, _, gains, params, x0, _ = loop
    swarm = jnp.array([[10.0, 1.0], [20.0, 0.5], [5.0, 2.0], [jnp.nan, 1.0], [10.0, 1e-9]])
    costs = np.asarray(sj.swarm_cost(scenario)(swarm))
    assert costs.shape == (5,)
    single = metrics_of[0]
    per_row = []
    for kp, kd in swarm:
        metrics = single({**gains, "Kp": kp, "Kd": kd}, params, x0)
        per_row.append(float(sj.objective_value(metrics, "ise")))
    np.testing.assert_allclose(costs, per_row, rtol=1e-12)
    assert np.all(np.isfinite(costs[:3])) and np.all(costs[3:] == np.inf)


@pytest.fixture(scope="module")
def traced(loop):
    """The jitted traced rollout of the loop, for the divergence cases."""
    _, system, _, params, x0, config = loop
    return lambda gains: sj.simulate(system, gains, params, x0, config)


@pytest.mark.parametrize(
    "override", [{"Kp": float("nan")}, {"Kd": 1e-9}, {"k": float("inf")}], ids=str
)
def test_divergence_is_flagged_not_raised(loop, traced, override):
    """A NaN/inf gain, or Kd = 1e-9 (the inverse divides by Kd), blows the loop up. The
    rollout returns normally: diverged = True, a finite divergence time on the grid, cost
    +inf, and a trace that is finite before that time and NaN from it on."""
    gains = {**loop[2], **{k: jnp.asarray(v) for k, v in override.items()}}
    sol = traced(gains)
    assert bool(sol.diverged) and bool(sol.metrics["diverged"])
    t_div = float(sol.divergence_time)
    assert np.isfinite(t_div) and 0.0 < t_div <= T1
    assert t_div == pytest.approx(round(t_div / DT) * DT, abs=1e-12)
    assert float(sj.objective_value(sol.metrics, "ise")) == np.inf
    assert np.isnan(float(sol.metrics["settling_time"]))
    ts = np.asarray(sol.ts)
    after = ts >= t_div - 1e-12
    for trace in (sol.states, sol.e, sol.s, sol.u, sol.reference, sol.controller_state):
        trace = np.asarray(trace)
        assert np.all(np.isnan(trace[after]))
    assert np.all(np.isfinite(np.asarray(sol.states)[~after]))
    assert np.all(np.isfinite(np.asarray(sol.controller_state)[:, 0][~after]))


def test_kd_tiny_diverges_after_a_finite_start(loop, traced):
    """With Kd = 1e-9 the initial state is still recorded (finite) before the blow-up."""
    sol = traced({**loop[2], "Kd": jnp.asarray(1e-9)})
    assert np.all(np.isfinite(np.asarray(sol.states)[0]))


@pytest.fixture(scope="module")
def sampled(loop):
    scenario, system, gains, params, x0, _ = loop
    config = sj.SimulationConfig(t1=T1, dt=DT, mode="sampled", sample_time=0.05)
    return system, gains, params, x0, config


def test_sampled_mode_holds_u(sampled):
    """Zero-order hold: u is constant over each sample period [t_k, t_k + T_s), and the
    integral is updated only at the samples, by I_{k+1} = I_k + T_s e(t_k)."""
    system, gains, params, x0, config = sampled
    sol = sj.simulate(system, gains, params, x0, config)
    assert not bool(sol.diverged)
    per_sample = config.substeps
    assert per_sample == 5
    u = np.asarray(sol.u)[:-1].reshape(-1, per_sample)
    assert np.all(u == u[:, :1])
    assert np.any(np.abs(np.diff(u[:, 0])) > 1e-6), "u must change between samples"
    integral = np.asarray(sol.controller_state)[:, 0][:-1].reshape(-1, per_sample)
    assert np.all(integral == integral[:, :1])
    e_samples = np.asarray(sol.e)[::per_sample]
    expected = np.concatenate([[0.0], np.cumsum(0.05 * e_samples[:-1])])
    np.testing.assert_allclose(
        np.asarray(sol.controller_state)[:, 0][::per_sample], expected, atol=1e-12
    )


def test_grad_through_sampled_mode(sampled):
    """Gradients flow through the held input and the sample-time integral update."""
    system, gains, params, x0, config = sampled

    def ise(gains):
        return sj.rollout(system, gains, params, x0, config, save_trace=False).metrics["ise"]

    grads = jax.jit(jax.grad(ise))(gains)
    assert all(np.isfinite(float(v)) for v in grads.values())
    assert any(float(v) != 0.0 for v in grads.values())
