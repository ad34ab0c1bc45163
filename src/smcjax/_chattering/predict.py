"""``smcjax.chattering``: the limit cycle a scenario's switching law is predicted to show,
beside the one its simulation shows (docs/derivations.md, "Chattering prediction").

The prediction is the harmonic balance (:mod:`smcjax._chattering.balance`) of the law's
switching loop (:mod:`smcjax._chattering.loops`) behind what the scenario puts between the
law and the plant: the actuator's first-order lag (``[actuator] lag``), the zero-order hold
of sampled mode (half a sample of delay, T_s / 2) and the sensor's transport delay
(``[sensor] delay`` whole samples, or steps in continuous mode). The simulation is the
scenario's own rollout, measured in its steady window (:mod:`smcjax._chattering.measure`).
"""

import dataclasses
import math

import numpy as np

from .._spec.errors import ConfigError
from .._spec.schema import Scenario
from .._spec.text import quoted
from .balance import harmonic_balance
from .loops import SwitchingLoop, switching_loop
from .measure import MIN_SAMPLES, Oscillation, measure

# Fewer rollout steps than this per predicted period: the simulation cannot resolve the
# cycle (a note says so).
STEPS_PER_PERIOD = 10


@dataclasses.dataclass(frozen=True)
class Cause:
    """What makes the loop cycle: the lag [s] (None: none), the delay [s] (hold plus
    sensor), the sample time (None in continuous mode)."""

    lag: float | None
    delay: float
    sample_time: float | None


@dataclasses.dataclass(frozen=True)
class Prediction:
    """The describing-function prediction: frequency [rad/s] and the first-harmonic
    amplitudes of s and u; all None, with ``reason``, where the loop has no finite-frequency
    limit cycle."""

    frequency: float | None
    amplitude_s: float | None
    amplitude_u: float | None
    reason: str | None = None

    @property
    def limit_cycle(self) -> bool:
        return self.frequency is not None


@dataclasses.dataclass(frozen=True)
class Chattering:
    """:func:`chattering`'s result.

    Attributes
    ----------
    law, switching : str
        The scenario's controller and switching function.
    describes : str
        The nonlinearity whose describing function was balanced.
    cause : Cause
        The lag, delay and sample time the prediction used.
    predicted : Prediction
    simulated : Oscillation
        The measured cycle (``frequency``, ``amplitude_s``, ``amplitude_u``).
    start : float
        The steady window's start [s] (it ends at t1).
    window : tuple of arrays
        ``(t, s, u)`` in the steady window.
    notes : tuple of str
        What the prediction leaves out for this scenario.
    """

    law: str
    switching: str
    describes: str
    cause: Cause
    predicted: Prediction
    simulated: Oscillation
    start: float
    window: tuple
    notes: tuple = ()

    def to_dict(self) -> dict:
        """The ``--json`` document."""

        def cycle(c):
            return {
                "frequency": c.frequency,
                "amplitude_s": c.amplitude_s,
                "amplitude_u": c.amplitude_u,
                "reason": c.reason,
            }

        return {
            "law": self.law,
            "switching": self.switching,
            "describing_function": self.describes,
            "lag": self.cause.lag,
            "sample_time": self.cause.sample_time,
            "delay": self.cause.delay,
            "predicted": {**cycle(self.predicted), "limit_cycle": self.predicted.limit_cycle},
            "simulated": {**cycle(self.simulated), "start": self.start},
            "notes": list(self.notes),
        }


def cycle_cause(scenario: Scenario) -> Cause:
    """The lag and delay between the law and the plant, or :class:`ConfigError` where
    nothing there makes the loop cycle or the loop holds what the prediction cannot model."""
    if scenario.estimator is not None:
        raise ConfigError(
            f"[estimator] kind = {quoted(scenario.estimator.kind)}: the chattering "
            "prediction models the law reading the state, not an estimator's dynamics; "
            "remove [estimator]"
        )
    sim = scenario.simulation
    lag = None if scenario.actuator is None else scenario.actuator.lag
    sample_time = sim.sample_time if sim.mode == "sampled" else None
    delay = 0.0 if sample_time is None else 0.5 * sample_time
    if scenario.sensor is not None and scenario.sensor.delay:
        delay += scenario.sensor.delay * (sim.dt if sample_time is None else sample_time)
    if lag is None and delay == 0.0:
        raise ConfigError(
            "nothing in the loop makes the switching term cycle: no [actuator] lag, mode "
            "'continuous' (no sampling) and no [sensor] delay; give [actuator] lag, or "
            "[simulation] mode = 'sampled' with a sample_time"
        )
    return Cause(lag, delay, sample_time)


def _no_cycle_reason(loop: SwitchingLoop, cause: Cause) -> str:
    probe = np.asarray(loop.describing(np.array([1.0]), np.array([1.0])))
    real = bool(np.all(np.abs(probe.imag) <= 1e-12 * np.abs(probe)))
    if cause.delay == 0.0 and loop.order == 1 and real:
        return (
            f"no finite-frequency limit cycle: a static switching term ({loop.describes}) "
            "behind a single lag has none, the lagged loop's phase -90 - atan(omega lag) "
            "degrees reaching -180 only as omega -> infinity (what the simulation shows is "
            "set by its step, not by the loop)"
        )
    return (
        "no finite-frequency limit cycle: the harmonic balance 1 + N(A, omega) W(j omega) = 0 "
        "has no stable root (the loop's gain is too low where its phase reaches -180 degrees)"
    )


def predict(loop: SwitchingLoop, cause: Cause, input_gain: float) -> Prediction:
    """The harmonic balance of ``loop`` behind ``cause``; ``input_gain``: |G| of the plant,
    which scales u's amplitude."""
    balance = harmonic_balance(loop, cause.lag, cause.delay)
    if balance.frequency is None:
        return Prediction(None, None, None, _no_cycle_reason(loop, cause))
    assert balance.amplitude is not None and balance.gain is not None
    u = abs(balance.gain) * balance.amplitude / (abs(loop.input_scale) * input_gain)
    return Prediction(balance.frequency, balance.amplitude, u)


def steady_start(scenario: Scenario, start: float | None) -> float:
    """The steady window's start: ``start``, checked, or half the horizon."""
    sim = scenario.simulation
    if start is None:
        return 0.5 * sim.t1
    if not (isinstance(start, int | float) and math.isfinite(start) and 0 <= start < sim.t1):
        raise ConfigError(
            f"the steady window's start must be a time in [0, t1 = {sim.t1:g}) s, got {start!r}"
        )
    if (sim.t1 - start) / sim.dt < MIN_SAMPLES:
        raise ConfigError(
            f"the steady window from {start:g} s to t1 = {sim.t1:g} s holds fewer than "
            f"{MIN_SAMPLES} steps of dt = {sim.dt:g} s; start it earlier"
        )
    return float(start)


def input_gain(system, params, states) -> float:
    """|G| of the controller's model at the mean of the display ``states`` (rows)."""
    import jax.numpy as jnp

    plant = system.plant
    params = plant.prepare(params)
    model = system.model_params(params)
    if system.model is not None:
        model = plant.prepare(model)
    x = plant.to_state(jnp.asarray(np.mean(states, axis=0)), params)
    _, G = plant.affine_terms(x, model)
    return float(abs(G))


def notes_for(scenario: Scenario, cause: Cause, predicted: Prediction, window) -> tuple:
    """What the prediction leaves out for this scenario, in words."""
    notes = []
    actuator = scenario.actuator
    if actuator is not None and (actuator.rate_limit is not None or actuator.deadband):
        notes.append("the actuator's rate limit and deadband are not in the prediction")
    sensor = scenario.sensor
    if sensor is not None and (any(sensor.noise.values()) or any(sensor.quantisation.values())):
        notes.append("the sensor's noise and quantisation are not in the prediction")
    u_limit = scenario.controller.u_limit
    if u_limit is not None and np.max(np.abs(window[2])) >= u_limit * (1 - 1e-12):
        notes.append(
            f"u reaches the input bound {u_limit:g} in the window: the prediction assumes it "
            "does not"
        )
    dt = scenario.simulation.dt
    # In sampled mode the command is held over whole samples, which the steps resolve; in
    # continuous mode the law acts at every stage and the step must resolve the cycle.
    if predicted.frequency is not None and cause.sample_time is None:
        steps = 2 * math.pi / (predicted.frequency * dt)
        if steps < STEPS_PER_PERIOD:
            notes.append(
                f"the predicted period is {steps:.3g} steps of dt = {dt:g} s: the simulation "
                f"cannot resolve it; lower [simulation] dt"
            )
    return tuple(notes)


def chattering(scenario: Scenario, *, gains=None, start=None, progress=None) -> Chattering:
    """The chattering of a scenario's switching law: predicted, and simulated.

    Parameters
    ----------
    scenario : Scenario
        A scenario whose law has a switching term (``smc``, ``pid_smc``, ``pi_smc``,
        ``pid_smc_eq``, ``super_twisting``, ``pi_2smc``) and whose loop holds something that
        makes it cycle: an ``[actuator] lag``, sampled mode, or a sensor delay.
    gains : dict, optional
        Gains in place of the scenario's.
    start : float, optional
        Start [s] of the steady window measured (default: half the horizon).
    progress : callable, optional
        ``progress(steps_done, steps)`` while the rollout runs (:func:`smcjax.simulate`).

    Returns
    -------
    Chattering
        ``predicted`` (the harmonic balance: frequency in rad/s, the first-harmonic
        amplitudes of s and u, or none with the reason) and ``simulated`` (measured).

    Raises
    ------
    ConfigError
        A law without a switching term, a loop without a lag, sampling or delay, an
        estimator, or a bad ``start``.
    """
    if gains is not None:
        scenario = scenario.replace(gains=gains)
    loop = switching_loop(scenario.controller)
    cause = cycle_cause(scenario)
    start = steady_start(scenario, start)

    from .._sim.build import build_closed_loop
    from .._sim.simulate import simulate

    system, params, x0, config = build_closed_loop(scenario)
    solution = simulate(system, scenario.controller.gains, params, x0, config, progress=progress)
    ts = np.asarray(solution.ts)
    steady = ts >= start - 1e-9 * config.dt
    window = (ts[steady], np.asarray(solution.s)[steady], np.asarray(solution.u)[steady])
    simulated = measure(*window)
    states = np.asarray(solution.states)[steady]
    gain = input_gain(system, params, states) if np.all(np.isfinite(states)) else math.nan
    predicted = predict(loop, cause, gain)
    return Chattering(
        law=scenario.controller.name,
        switching=scenario.controller.switching,
        describes=loop.describes,
        cause=cause,
        predicted=predicted,
        simulated=simulated,
        start=start,
        window=window,
        notes=notes_for(scenario, cause, predicted, window),
    )
