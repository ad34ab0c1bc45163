"""Building the closed loop of a validated scenario: the step where names become objects.

The schema (:mod:`smcjax._spec.schema`, JAX-free) validates the document against the registry's
metadata; this module imports the classes and assembles :class:`smcjax.ClosedLoop`,
:class:`smcjax.SimulationConfig`, the reference and the disturbance; a
:class:`~smcjax.Scenario` itself is pure data.
"""

from .. import _jax_setup  # noqa: F401  (float64 before any array)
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
from .sensor import Sensor, noise_key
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
    wiring = Wiring(
        measured=measured,
        signals=tuple(spec.measure),
        fill=est.fill,
        output=spec.measure.index(output) if output in spec.measure else -1,
        relative_degree=info.relative_degree,
    )
    order = {} if est.order is None else {"order": est.order}
    return sensor, est.info.load()(wiring=wiring, **order, **est.parameters)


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
        controller=scenario.controller.controller(sim.sample_time),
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
