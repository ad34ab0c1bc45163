"""Output feedback in NumPy: the scenario's ``[sensor]`` and ``[estimator]`` in the bridge's loop.

The JAX closed loop (``smcjax._sim.closed_loop``, sampled mode) runs, at each sample t_k:

1. the reading y_k = Q(h(t_k) + sigma xi_k) (``smcjax._sim.sensor``), through the delay line;
2. the estimate x^_k of the display state from the estimator's state z_k and y_k, which the
   law reads in place of the level (mapped through the model, so that a level at or below an
   empty tank is 0);
3. the law on x^_k, then (``compensate``) u_raw - f^_k / G(x^_k), then the clip to the
   input bounds, the anti-windup gate and the command u_k;
4. the estimator's update z_(k+1) = step(z_k, y_k, u_k, known_k, T_s) with known_k = F + G u_k
   at x^_k, the model's y' (``ConicalTank.affine_terms``: ``smcjax.bridge.tank.affine_terms``).

This module is that chain without JAX: :class:`SensorModel` (step 1, from a replayed noise
realisation: the bridge cannot draw JAX's), :class:`LoopEstimator` (the estimators'
closed-loop form on the NumPy twins of ``smcjax.bridge.estimators``: Levant, high-gain, ESO)
and :class:`OutputFeedback`, which runs steps 1, 2 and 4 around the law for
:func:`~smcjax.bridge.simulate_sampled` and the real-time loop alike. The update of step 4 is
applied when the next sample comes, over the time that has really passed (a real-time loop
that missed deadlines held u_k longer than T_s); without missed samples it is the JAX update.

On a rig the sensor is the rig's: the real-time loop applies the estimator only (the
transmitter's noise, the DAQ's quantisation and the process's delay are the real ones), and
the ``[sensor]`` model with a replayed realisation only when asked to (``tank run
--replay-noise``, a parity check of the loop against ``smcjax simulate``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._spec.errors import ConfigError
from .._spec.estimators import EsoParams, HighGainParams
from .._spec.noise import NoiseRealisation
from .._spec.registry import ESTIMATORS, PLANTS
from . import estimators as twin
from .gains import PLANT_NAME, GainsFile, check_bridge_estimator
from .tank import affine_terms


@dataclass(frozen=True)
class SensorModel:
    """A validated ``[sensor]`` in NumPy: y_i = Q_i(x_i + n_i), Q_i(v) = q_i round(v / q_i)
    (q_i = 0: none), then ``delay`` whole samples of transport delay.

    Attributes
    ----------
    signals : tuple of str
        The measured display states (the tank's ``h``).
    indices : tuple of int
        Their indices in the display state.
    noise : tuple of float
        The noise's standard deviation per signal (a signal with 0 takes no noise, as in
        the JAX sensor).
    quantisation : tuple of float
        The quantiser's step per signal.
    delay : int
        Whole samples.
    """

    signals: tuple
    indices: tuple
    noise: tuple
    quantisation: tuple
    delay: int = 0

    @staticmethod
    def from_spec(spec: Any, states: tuple) -> SensorModel:
        """The model of a validated ``SensorSpec`` on a plant with display ``states``."""
        return SensorModel(
            signals=tuple(spec.measure),
            indices=tuple(states.index(name) for name in spec.measure),
            noise=tuple(float(spec.noise.get(name, 0.0)) for name in spec.measure),
            quantisation=tuple(float(spec.quantisation.get(name, 0.0)) for name in spec.measure),
            delay=int(spec.delay),
        )

    def read(self, display, noise) -> np.ndarray:
        """The readings of the display state under the noise ``noise`` (sigma_i xi_i per
        signal, a row of a replayed realisation), before the delay."""
        out = []
        for i, n, sigma, q in zip(self.indices, noise, self.noise, self.quantisation, strict=True):
            reading = float(display[i])
            if sigma > 0:
                reading = reading + float(n)
            if q > 0:
                # Half to even, as jnp.round.
                reading = q * float(np.round(reading / q))
            out.append(reading)
        return np.array(out)


class DelayLine:
    """``delay`` samples of transport delay, filled with the first reading (as the JAX
    sensor's buffer): :meth:`push` returns the reading taken ``delay`` samples ago."""

    def __init__(self, delay: int, first: np.ndarray) -> None:
        self.delay = delay
        self.buffer: deque = deque([first] * delay)

    def push(self, reading: np.ndarray) -> np.ndarray:
        if self.delay == 0:
            return reading
        seen = self.buffer.popleft()
        self.buffer.append(reading)
        return seen


@dataclass(frozen=True)
class LoopEstimator:
    """A built-in estimator in the closed loop, in NumPy: the twin of ``smcjax.estimators``'
    ``Levant``, ``HighGain``, ``ESO`` and ``DOB`` classes (their ``init_state``, ``estimate``,
    ``sample_update`` and ``disturbance``) on the math of ``smcjax.bridge.estimators``.

    Attributes
    ----------
    kind : str
        ``levant``, ``high_gain``, ``eso`` or ``dob``.
    parameters : dict
        Its parameters (``L``; ``omega``; ``omega_o``; ``bandwidth``), the scenario's (tuned
        ones included).
    order : int or None
        Levant's and the high-gain observer's order.
    signals : tuple of str
        The measured signals.
    fill : tuple of (int, int)
        Per display state, its source: measured signal j's k-th derivative
        (``smcjax._spec.schema.estimator_fill``, the rule the JAX loop uses).
    output : int
        The controlled output's index among the measured signals (-1: not measured).
    relative_degree : int
        The output's relative degree r.
    """

    kind: str
    parameters: dict
    order: int | None
    signals: tuple
    fill: tuple
    output: int
    relative_degree: int
    _forms: dict = field(default_factory=dict, compare=False, repr=False)

    @staticmethod
    def from_spec(spec: Any, sensor: Any, plant: Any) -> LoopEstimator:
        """The estimator of a validated ``EstimatorSpec`` (``sensor``: its ``SensorSpec``;
        ``plant``: the plant's registry entry)."""
        if spec.kind not in ESTIMATORS:
            check_bridge_estimator(spec.kind, "the scenario")
        output = plant.outputs[0]
        return LoopEstimator(
            kind=spec.kind,
            parameters={k: float(v) for k, v in spec.parameters.items()},
            order=spec.order,
            signals=tuple(sensor.measure),
            fill=tuple(spec.fill),
            output=sensor.measure.index(output) if output in sensor.measure else -1,
            relative_degree=plant.relative_degree,
        )

    @property
    def state_names(self) -> tuple[str, ...]:
        """The names of the flattened state's components (the JAX classes' ``state_names``:
        the trace's and the log's columns)."""
        if self.kind == "eso":
            name = self.signals[self.output]
            return (*(f"{name}_d{k}" for k in range(self.relative_degree)), "disturbance")
        if self.kind == "dob":
            return ("dob_p",)
        assert self.order is not None
        return tuple(f"{name}_d{k}" for name in self.signals for k in range(self.order + 1))

    def init_state(self, y0) -> np.ndarray:
        """The state at the first reading ``y0``: the reading and zero derivatives."""
        y0 = np.asarray(y0, dtype=float)
        if self.kind == "eso":
            z = np.zeros(self.relative_degree + 1)
            z[0] = y0[self.output]
            return z
        if self.kind == "dob":
            return np.asarray(-self._chain_end(y0))
        assert self.order is not None
        z = np.zeros((len(self.signals), self.order + 1))
        z[:, 0] = y0
        return z

    def estimate(self, state: np.ndarray, y) -> np.ndarray:
        """The display state as the law knows it."""
        if self.kind == "eso":
            return np.array([state[k] if j == self.output else y[j] for j, k in self.fill])
        if self.kind == "dob":
            return np.array([y[j] for j, _ in self.fill])
        return np.array([state[j, k] for j, k in self.fill])

    def _chain_end(self, y) -> float:
        """The disturbance observer's v = y^(r-1): the tank's level itself (r = 1)."""
        if self.relative_degree != 1:
            raise ConfigError(
                "the bridge's disturbance observer runs a plant of relative degree 1"
            )
        return float(y[self.output])

    def disturbance(self, state: np.ndarray, y) -> float | None:
        """The ESO's estimate f^ or the disturbance observer's d^ = w + lambda v of the lumped
        disturbance on y^(r); None for the others."""
        if self.kind == "eso":
            return twin.eso_disturbance(state)
        if self.kind == "dob":
            return self.parameters["bandwidth"] * (float(state) + self._chain_end(y))
        return None

    def _form(self, tau: float) -> twin.Zoh:
        # The exact hold's matrices depend on tau alone: computed once per tau.
        if tau not in self._forms:
            if self.kind == "eso":
                params = EsoParams(omega_o=self.parameters["omega_o"])
                form = twin.eso_zoh(params, self.relative_degree, tau)
            else:
                assert self.order is not None
                params = HighGainParams(eps=1.0, omega=self.parameters["omega"])
                form = twin.high_gain_zoh(params, self.order + 1, tau)
            self._forms[tau] = form
        return self._forms[tau]

    def sample_update(self, state: np.ndarray, y, u: float, known: float, tau: float):
        """The state at the next sample from this sample's reading ``y``, command ``u`` and
        the model's y^(r) ``known``, held over ``tau``."""
        if self.kind == "eso":
            return twin.zoh_step(self._form(tau), state, y[self.output], known)
        if self.kind == "dob":
            # The exact hold of p' = -lambda (p + v) - known, as the JAX DOB.
            lam = self.parameters["bandwidth"]
            decay = math.exp(-lam * tau)
            return np.asarray(decay * state - (1.0 - decay) * (self._chain_end(y) + known / lam))
        assert self.order is not None
        if self.kind == "levant":
            L = self.parameters["L"]
            return np.stack(
                [twin.levant_step(z, y[j], L, self.order, tau) for j, z in enumerate(state)]
            )
        form = self._form(tau)
        full = self.order + 1 == self.relative_degree
        return np.stack(
            [
                twin.zoh_step(form, z, y[j], known if (j == self.output and full) else 0.0)
                for j, z in enumerate(state)
            ]
        )


def _seen_level(level: float) -> float:
    """The level the law's model holds for an estimate: the JAX loop maps the estimate into
    the model's volume, in which a level at or below an empty tank is 0."""
    return 0.0 if level <= 0.0 else level


class OutputFeedback:
    """What the tank's law reads at each sample: the level through the sensor model (with a
    replayed realisation) and the estimator, as the JAX sampled loop computes it (module
    docstring).

    Parameters
    ----------
    model : TankParams
        The law's model of the tank (no leak): F and G of the estimator's model input and of
        the compensation.
    estimator : LoopEstimator, optional
        None: the law reads the reading itself.
    sensor : SensorModel, optional
        The ``[sensor]`` model to apply to the measured level: noise from ``noise``,
        quantisation and delay. None: the reading is the measured level (a rig's own sensor).
    noise : array of shape (K, m), optional
        sigma_i xi_(k, i) at samples k = 0 .. K - 1 (``smcjax simulate --export-noise``);
        None with a sensor: no noise (quantisation and delay still apply).
    compensate : bool
        Cancel the ESO's disturbance estimate: the law's u_raw - f^ / G.
    """

    def __init__(
        self,
        model: Any,
        estimator: LoopEstimator | None = None,
        *,
        sensor: SensorModel | None = None,
        noise: Any = None,
        compensate: bool = False,
    ) -> None:
        if compensate and (estimator is None or estimator.kind not in ("eso", "dob")):
            raise ConfigError(
                "compensate needs an estimator with a disturbance estimate: eso or dob"
            )
        self.model = model
        self.estimator = estimator
        self.sensor = sensor
        self.compensate = compensate
        if noise is not None and sensor is None:
            raise ConfigError("a noise realisation needs a [sensor] to add it to")
        if isinstance(noise, NoiseRealisation):
            noise = noise.values
        self.noise = None if noise is None else np.asarray(noise, dtype=float)
        if self.noise is not None and sensor is not None:
            if self.noise.ndim != 2 or self.noise.shape[1] != len(sensor.signals):
                raise ConfigError(
                    f"the noise realisation must have shape (samples, {len(sensor.signals)}), "
                    f"one column per measured signal; got {self.noise.shape}"
                )
        self.state: np.ndarray | None = None
        self.reading: np.ndarray | None = None
        self.seen: np.ndarray | None = None
        self.level = math.nan
        self._delay: DelayLine | None = None
        self._pending: tuple | None = None

    @property
    def state_names(self) -> tuple[str, ...]:
        return () if self.estimator is None else self.estimator.state_names

    @property
    def log_columns(self) -> tuple[str, ...]:
        """The real-time loop's extra log columns: the reading the estimator took, the level
        the law read, and the estimator's state (before its update at the sample)."""
        return ("reading_cm", "level_seen_cm", *self.state_names)

    def samples_available(self) -> int | None:
        """How many samples the replayed realisation covers (None: no limit)."""
        return None if self.noise is None else self.noise.shape[0]

    def reset(self) -> None:
        """Forget the estimator's state: the next :meth:`sense` starts it afresh."""
        self.state = None
        self._pending = None

    def sense(self, level: float, k: int, *, elapsed: float, restart: bool = False) -> float:
        """The level the law reads at sample ``k`` from the measured ``level``.

        ``elapsed`` is the time since the previous sample [s], over which the previous
        command was held: the estimator's pending update runs over it. With ``restart`` (the
        first sample, or after a fault) the estimator and the delay line start afresh from
        this sample's reading, as the JAX loop starts them at t = 0.
        """
        if self.sensor is None:
            reading = np.array([float(level)])
        else:
            if self.noise is not None and k >= self.noise.shape[0]:
                raise ConfigError(
                    f"the noise realisation has {self.noise.shape[0]} samples; sample {k} "
                    "needs more (export it from a run at least as long)"
                )
            row = np.zeros(len(self.sensor.signals)) if self.noise is None else self.noise[k]
            reading = self.sensor.read([level], row)
        estimator = self.estimator
        if restart or self._delay is None or (estimator is not None and self.state is None):
            self._delay = DelayLine(0 if self.sensor is None else self.sensor.delay, reading)
            self.state = None if estimator is None else estimator.init_state(reading)
            self._pending = None
        elif self._pending is not None and estimator is not None:
            seen, u, known = self._pending
            self.state = estimator.sample_update(self.state, seen, u, known, elapsed)
        self._pending = None
        assert self._delay is not None
        seen = self._delay.push(reading)
        self.reading = seen
        display = seen if estimator is None else estimator.estimate(self.state, seen)
        self.level = _seen_level(float(display[0]))
        self.seen = display
        return self.level

    def compensation(self) -> float | None:
        """f^ / G at the estimate: what the law subtracts from u_raw (None: no compensation)."""
        if not self.compensate:
            return None
        assert self.estimator is not None
        d_hat = self.estimator.disturbance(self.state, self.reading)
        assert d_hat is not None
        _, gain = affine_terms(self.level, self.model)
        return d_hat / gain

    def commit(self, u: float) -> None:
        """The command sent at this sample: the estimator's update with (reading, u, known)
        runs at the next :meth:`sense`."""
        if self.estimator is None:
            return
        F, G = affine_terms(self.level, self.model)
        self._pending = (self.reading, float(u), F + G * float(u))

    def flat_state(self) -> np.ndarray:
        """The estimator's state flattened in ``state_names``' order (row-major, as the JAX
        loop flattens it); empty without an estimator."""
        if self.state is None:
            return np.full(len(self.state_names), math.nan)
        return np.reshape(self.state, (-1,))

    def row(self) -> dict[str, float]:
        """This sample's log fields (:attr:`log_columns`)."""
        out = {
            "reading_cm": math.nan if self.reading is None else float(self.reading[0]),
            "level_seen_cm": self.level,
        }
        out.update(zip(self.state_names, map(float, self.flat_state()), strict=True))
        return out


def feedback_for(
    config: GainsFile, *, noise: Any = None, sensor_model: bool = True
) -> OutputFeedback | None:
    """The output feedback of a gains file's scenario: its ``[estimator]``, and with
    ``sensor_model`` its ``[sensor]`` (noise from ``noise``, quantisation, delay); None
    where the law reads the level itself (no estimator, and no sensor model to apply).

    ``simulate_sampled`` applies the sensor model (the JAX loop's); the real-time loop does
    only with a replayed realisation (``tank run --replay-noise``): on a rig the sensor is
    the rig's.
    """
    plant = PLANTS[PLANT_NAME]
    sensor = config.sensor if sensor_model else None
    if noise is not None and config.sensor is None:
        raise ConfigError(
            f"{config.source}: a noise realisation needs the scenario's [sensor] table, which "
            "it has none of"
        )
    if config.estimator is None and sensor is None:
        return None
    estimator = None
    if config.estimator is not None:
        estimator = LoopEstimator.from_spec(config.estimator, config.sensor, plant)
    return OutputFeedback(
        config.model,
        estimator,
        sensor=None if sensor is None else SensorModel.from_spec(sensor, plant.states),
        noise=noise,
        compensate=bool(config.estimator is not None and config.estimator.compensate),
    )
