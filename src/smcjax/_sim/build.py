"""Building the closed loop of a validated scenario: the step where names become objects.

The schema (:mod:`smcjax._spec.schema`, JAX-free) validates the document against the registry's
metadata; this module imports the classes and assembles :class:`smcjax.ClosedLoop`,
:class:`smcjax.SimulationConfig`, the reference and the disturbance; a
:class:`~smcjax.Scenario` itself is pure data.
"""

import dataclasses

import numpy as np

from .. import _jax_setup  # noqa: F401  (float64 before any array)
from .._spec.errors import ConfigError
from .._spec.schema import Scenario, SignalSpec
from ..estimators.base import Wiring
from ..signals import (
    ConstantDisturbance,
    ConstantReference,
    NoDisturbance,
    PulseDisturbance,
    SineDisturbance,
    SineReference,
    StepReference,
    SumDisturbance,
)
from .actuator import Actuator
from .closed_loop import ClosedLoop
from .sensor import Sensor, noise_key, noise_realisation
from .simulate import SimulationConfig

REFERENCES = {"constant": ConstantReference, "step": StepReference, "sine": SineReference}
DISTURBANCES = {
    "none": NoDisturbance,
    "constant": ConstantDisturbance,
    "sine": SineDisturbance,
    "pulse": PulseDisturbance,
}


def build_reference(spec: SignalSpec):
    """The reference of a validated ``[reference]`` table."""
    return REFERENCES[spec.kind](**spec.fields)


def build_disturbance(spec: SignalSpec | dict):
    """The disturbance of a validated ``[disturbance]`` table (a :class:`SignalSpec`, or its
    resolved dict as ``[robust] disturbances`` holds it)."""
    if isinstance(spec, dict):
        fields = {k: v for k, v in spec.items() if k != "kind"}
        if spec["kind"] == "sum":
            return SumDisturbance(tuple(build_disturbance(t) for t in fields["terms"]))
        return DISTURBANCES[spec["kind"]](**fields)
    if spec.kind == "sum":
        return SumDisturbance(tuple(build_disturbance(t) for t in spec.fields["terms"]))
    return DISTURBANCES[spec.kind](**spec.fields)


def build_sensor(scenario: Scenario):
    """``(sensor, estimator)`` of a validated scenario's ``[sensor]`` and ``[estimator]``
    (None each where it has none); the sensor draws realisation 0 of its seed."""
    spec = scenario.sensor
    if spec is None:
        return None, None
    states = scenario.plant.info.states
    measured = tuple(states.index(name) for name in spec.measure)
    sensor = Sensor(
        measured=measured,
        noise=tuple(spec.noise.get(name, 0.0) for name in spec.measure),
        quantisation=tuple(spec.quantisation.get(name, 0.0) for name in spec.measure),
        delay=spec.delay,
        key=noise_key(spec.seed),
    )
    if scenario.estimator is None:
        return sensor, None
    est = scenario.estimator
    info = scenario.plant.info
    output = info.outputs[0]
    # The output's chain y, y', ..., y^(r-1) along the plant's derivatives, as measured.
    next_of = {base: state for state, base in info.derivatives.items()}
    chain, state = [], output
    for _ in range(info.relative_degree):
        chain.append(spec.measure.index(state) if state in spec.measure else -1)
        state = next_of.get(state)
    wiring = Wiring(
        measured=measured,
        signals=tuple(spec.measure),
        fill=est.fill,
        output=spec.measure.index(output) if output in spec.measure else -1,
        relative_degree=info.relative_degree,
        chain=tuple(chain),
    )
    order = {} if est.order is None else {"order": est.order}
    return sensor, est.info.load()(wiring=wiring, **order, **est.parameters)


def sensor_noise(scenario: Scenario, realisation: int = 0):
    """``(t, noise)``: the ``[sensor]`` noise of one realisation of the scenario's seed, as a
    rollout of the scenario draws it, for a replay without JAX (the NumPy bridge's
    ``simulate_sampled(config, noise=...)``, ``smcjax tank run --replay-noise``).

    Parameters
    ----------
    scenario : Scenario
        A validated scenario with a ``[sensor]`` table; its mode decides the draws: one per
        sample in sampled mode (t_k = k T_s), one per step in continuous mode (t_n = n dt),
        the last grid point's included (k = 0 .. N / m, or 0 .. N).
    realisation : int, optional
        Which realisation (``smcjax._sim.sensor.noise_key``): ``smcjax simulate`` runs 0
        (the default), a tuning cost averages 0 .. ``noise_seeds`` - 1.

    Returns
    -------
    t : ndarray, shape (K,)
        The draws' times [s].
    noise : ndarray, shape (K, m)
        sigma_i xi_(k, i) per measured signal (``scenario.sensor.measure``), before
        quantisation (``smcjax._sim.sensor.noise_realisation``).
    """
    if scenario.sensor is None:
        raise ConfigError("the scenario has no [sensor] table: there is no noise to export")
    if isinstance(realisation, bool) or not isinstance(realisation, int) or realisation < 0:
        raise ConfigError(f"realisation must be a whole number >= 0, got {realisation!r}")
    sensor, _ = build_sensor(scenario)
    sensor = dataclasses.replace(sensor, key=noise_key(scenario.sensor.seed, realisation))
    sim = scenario.simulation
    steps = round(sim.t1 / sim.dt)
    if sim.mode == "sampled" and sim.sample_time is not None:
        draws, period = steps // round(sim.sample_time / sim.dt) + 1, sim.sample_time
    else:
        draws, period = steps + 1, sim.dt
    # The times as the rollout computes them: k T_s (or n dt), an integer times the period.
    return np.arange(draws) * period, np.asarray(noise_realisation(sensor, draws))


def build_closed_loop(scenario: Scenario, scale: dict | None = None, *, nominal_model=False):
    """``(system, params, x0, config)`` of a validated scenario, ready for
    :func:`smcjax.simulate`: the step where names become objects.

    The true plant's parameters carry ``[plant] scale`` and ``scale``; the controller's model
    (``ClosedLoop.model``) keeps the nominal ones when either is given or ``nominal_model`` is
    set (the robust grid varies the true plant only). Otherwise the model follows the true
    parameters, so a caller may vmap over them.
    """
    sim = scenario.simulation
    plant = scenario.plant.plant()
    model = None
    if nominal_model or scenario.plant.scale or scale:
        model = plant.model_params(scenario.plant.nominal())
    u_limit = scenario.controller.u_limit
    actuator = None
    if scenario.actuator is not None:
        spec = scenario.actuator
        actuator = Actuator(spec.lag, spec.rate_limit, spec.deadband, step=sim.dt)
    sensor, estimator = build_sensor(scenario)
    system = ClosedLoop(
        plant=plant,
        controller=scenario.controller.controller(),
        reference=build_reference(scenario.reference),
        disturbance=build_disturbance(scenario.disturbance),
        u_limit=float("inf") if u_limit is None else u_limit,
        model=model,
        actuator=actuator,
        sensor=sensor,
        estimator=estimator,
        compensate=bool(scenario.estimator is not None and scenario.estimator.compensate),
    )
    config = SimulationConfig(
        t1=sim.t1,
        dt=sim.dt,
        solver=sim.solver,
        mode=sim.mode,
        sample_time=sim.sample_time,
        band=sim.band,
        hf_tau=sim.hf_tau,
    )
    return system, scenario.plant.parameters(scale), tuple(sim.x0), config
