"""``[sensor]`` and ``[estimator]``: what the controller reads, and what fills the rest.

```toml
[sensor]
measure = ["theta"]          # display states the controller reads; default: every state
noise = { theta = 1e-3 }     # white Gaussian standard deviation per measured signal
quantisation = { theta = 0.0 }  # quantiser step per measured signal (0: none)
delay = 0                    # whole samples of transport delay
seed = 0                     # the noise realisation's seed
noise_seeds = 1              # the tuning cost: the mean over this many realisations

[estimator]
kind = "levant"              # none | levant | high_gain | eso | dob | "module:attribute"
order = 2                    # levant, high_gain: estimates y, y', ..., y^(order)
L = 50.0                     # levant: the bound on |y^(order+1)|
# high_gain: omega = 50.0 (its poles); eso: omega_o = 40.0, compensate = false;
# dob: bandwidth = 20.0, compensate = false
```

Without ``[sensor]`` the law reads the exact state (smcjax's behaviour before sensors). The
estimator must fill every state the law reads: :func:`estimator_fill` says from which
measured signal and derivative each state comes, one rule for the schema (which refuses a
combination that cannot work), the JAX closed loop and the NumPy bridge.
"""

import dataclasses
import math

from .. import registry
from ..errors import ConfigError
from ..text import quoted
from .values import MAX_MAGNITUDE, check_keys, names, number, physical

SENSOR_KEYS = ("measure", "noise", "quantisation", "delay", "seed", "noise_seeds")
# A noise batch beyond this is a typo for a seed, not a cost anyone waits for: each
# realisation is a whole rollout of every particle.
MAX_NOISE_SEEDS = 1024
MAX_SEED = 2**32 - 1


@dataclasses.dataclass(frozen=True)
class SensorSpec:
    """A validated ``[sensor]``: the measured states and their noise, quantisers and delay."""

    measure: tuple
    noise: dict
    quantisation: dict
    delay: int = 0
    seed: int = 0
    noise_seeds: int = 1

    def to_dict(self) -> dict:
        return {
            "measure": list(self.measure),
            "noise": dict(self.noise),
            "quantisation": dict(self.quantisation),
            "delay": self.delay,
            "seed": self.seed,
            "noise_seeds": self.noise_seeds,
        }


@dataclasses.dataclass(frozen=True)
class EstimatorSpec:
    """A validated ``[estimator]``: its registry entry, parameters and settings, and the
    source of each display state (:func:`estimator_fill`)."""

    kind: str
    parameters: dict
    order: int | None
    compensate: bool | None
    fill: tuple
    base: str | None = dataclasses.field(default=None, compare=False)

    @property
    def info(self) -> registry.EstimatorInfo:
        return registry.estimator_info(self.kind, base=self.base)

    def to_dict(self) -> dict:
        out: dict = {"kind": self.kind, **self.parameters}
        if self.order is not None:
            out["order"] = self.order
        if self.compensate is not None:
            out["compensate"] = self.compensate
        return out


def _integer(value, where: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{where} must be a whole number in [{lo}, {hi}], got {quoted(value)}")
    if not lo <= value <= hi:
        raise ConfigError(f"{where} must be in [{lo}, {hi}], got {value}")
    return value


def _per_signal(table: dict, key: str, measure: tuple) -> dict:
    values = table.get(key, {})
    if not isinstance(values, dict):
        raise ConfigError(f"[sensor] {key} must be a table of measured signal = value")
    unknown = sorted(map(str, set(values) - set(measure)))
    if unknown:
        raise ConfigError(
            f"[sensor] {key} names {quoted(', '.join(unknown))[1:-1]}, which is not measured; "
            f"valid: {', '.join(measure)}"
        )
    out = {}
    for name, value in values.items():
        v = physical(value, f"sensor.{key}.{name}")
        if v < 0:
            raise ConfigError(f"sensor.{key}.{name} must be >= 0, got {v}")
        out[name] = v
    return out


def parse_sensor(table: dict, states: tuple, samples: int, solver: str) -> SensorSpec | None:
    """The ``[sensor]`` table (None when the scenario has none); ``states``: the plant's
    display states; ``samples``: the run's samples (steps in continuous mode), which the
    delay must stay below."""
    if not table:
        return None
    check_keys(table, SENSOR_KEYS, "sensor")
    if solver == "adaptive":
        raise ConfigError(
            "[sensor] needs a fixed-step solver (its noise is drawn per step); valid: every "
            "solver but 'adaptive'"
        )
    measure = tuple(names(table.get("measure", list(states)), "sensor.measure"))
    if not measure:
        raise ConfigError(f"sensor.measure is empty; name states of {', '.join(states)}")
    unknown = [m for m in measure if m not in states]
    if unknown:
        raise ConfigError(
            f"sensor.measure names {quoted(', '.join(unknown))[1:-1]}, not a state; valid: "
            f"{', '.join(states)}"
        )
    if len(set(measure)) != len(measure):
        raise ConfigError(f"sensor.measure names a state twice: {', '.join(measure)}")
    noise = _per_signal(table, "noise", measure)
    quantisation = _per_signal(table, "quantisation", measure)
    delay = _integer(table.get("delay", 0), "sensor.delay", 0, max(samples - 1, 0))
    seed = _integer(table.get("seed", 0), "sensor.seed", 0, MAX_SEED)
    noise_seeds = _integer(table.get("noise_seeds", 1), "sensor.noise_seeds", 1, MAX_NOISE_SEEDS)
    return SensorSpec(measure, noise, quantisation, delay, seed, noise_seeds)


def estimator_fill(info: registry.EstimatorInfo, plant: registry.PlantInfo, measure, order):
    """The source ``(j, k)`` of each display state: measured signal j's k-th derivative (k =
    0: the signal itself) as the estimator estimates it. A state no source fills raises one
    line naming it and what would fill it."""
    states = plant.states
    index = {name: j for j, name in enumerate(measure)}
    derivative_of = dict(plant.derivatives)
    next_of = {base: state for state, base in derivative_of.items()}
    source: dict[str, tuple[int, int]] = {}
    if info.fills == "measured":
        chains = []
        source.update({name: (j, 0) for name, j in index.items()})
    elif info.fills == "output":
        output = plant.outputs[0]
        if output not in index:
            raise ConfigError(
                f"estimator {quoted(info.name)} estimates the output {quoted(output)}'s chain "
                f"and needs it measured; sensor.measure has {', '.join(measure)}"
            )
        chains = [(output, plant.relative_degree - 1)]
        source.update({name: (j, 0) for name, j in index.items()})
    else:
        chains = [(name, order) for name in measure]
    for head, depth in chains:
        j, state = index[head], head
        for k in range(depth + 1):
            if source.get(state, (0, math.inf))[1] > k:
                source[state] = (j, k)
            if state not in next_of:
                break
            state = next_of[state]
    missing = [s for s in states if s not in source]
    if missing:
        how = {
            "derivatives": f"measure them or raise estimator.order (now {order})",
            "output": f"measure them ({info.name} estimates the output's chain only)",
            "measured": f"measure them ({info.name} estimates no state, only the disturbance)",
        }[info.fills]
        raise ConfigError(
            f"estimator {quoted(info.name)} cannot fill {', '.join(missing)} from "
            f"{', '.join(measure)} (the plant's derivatives: "
            f"{', '.join(f'{d} = d{b}/dt' for d, b in derivative_of.items()) or 'none'}); {how}"
        )
    return tuple(source[s] for s in states)


def parse_estimator(
    table: dict, plant: registry.PlantInfo, sensor: SensorSpec | None, base: str | None = None
) -> EstimatorSpec | None:
    """The ``[estimator]`` table (None for none: the law reads the sensor's readings, so the
    sensor must measure every state)."""
    kind = table.get("kind", "none")
    if kind == "none":
        check_keys(table, ("kind",), "estimator")
        if sensor is not None and set(sensor.measure) != set(plant.states):
            unmeasured = [s for s in plant.states if s not in sensor.measure]
            raise ConfigError(
                f"[estimator] kind 'none' reads the sensor as the state, but "
                f"{', '.join(unmeasured)} is not measured; measure every state or choose an "
                f"estimator: levant, high_gain, eso, dob"
            )
        return None
    info = registry.estimator_info(kind, base=base)
    if sensor is None:
        raise ConfigError(
            f"[estimator] {quoted(kind)} needs a [sensor] table saying what it measures"
        )
    allowed = ["kind", *info.parameters]
    if info.order is not None:
        allowed.append("order")
    if info.compensate is not None:
        allowed.append("compensate")
    check_keys(table, allowed, "estimator")
    parameters = {}
    for name, setting in info.parameters.items():
        value = number(table.get(name, setting.default), f"estimator.{name}", limit=MAX_MAGNITUDE)
        if not setting.lo <= value <= setting.hi:
            raise ConfigError(
                f"estimator.{name} of {info.name} must be in [{setting.lo:g}, {setting.hi:g}], "
                f"got {value:g}"
            )
        parameters[name] = value
    order = None
    if info.order is not None:
        lo, hi = int(info.order.lo), int(info.order.hi)
        order = _integer(table.get("order", int(info.order.default)), "estimator.order", lo, hi)
    compensate = None
    if info.compensate is not None:
        compensate = table.get("compensate", info.compensate)
        if not isinstance(compensate, bool):
            raise ConfigError(
                f"estimator.compensate must be true or false, got {quoted(compensate)}"
            )
    fill = estimator_fill(info, plant, sensor.measure, order or 0)
    return EstimatorSpec(kind, parameters, order, compensate, fill, base)
