"""``[actuator]``: the actuator between the controller's command and the plant.

```toml
[actuator]
lag = 0.01          # first-order lag tau [s]
rate_limit = 500.0  # largest |du/dt| of the actuator's output [input units / s]
deadband = 0.1      # no output for |u| <= deadband, u - deadband sign(u) outside
```

Every key is optional; without the table (today's default) the plant receives the command.
``smcjax._sim.actuator`` holds the model.
"""

import dataclasses

from ..errors import ConfigError
from .values import check_keys, physical

ACTUATOR_KEYS = ("lag", "rate_limit", "deadband")
# The explicit solvers are stable on a lag a' = -a / tau for dt / tau up to 2 (Euler, Heun),
# 2.5 (midpoint, Ralston), 2.8 (RK4) and 3.3 (Tsit5): a lag of dt / 2 or more is stable for
# all of them.
LAG_STEPS_MIN = 0.5


@dataclasses.dataclass(frozen=True)
class ActuatorSpec:
    """A validated ``[actuator]``: lag [s] and rate limit [units/s] (None: none), deadband."""

    lag: float | None = None
    rate_limit: float | None = None
    deadband: float = 0.0

    def to_dict(self) -> dict:
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


def parse_actuator(table: dict, dt: float, solver: str) -> ActuatorSpec | None:
    """The ``[actuator]`` table (None when the scenario has none); ``dt`` and ``solver``: the
    rollout's step, which a lag must not be too fast for."""
    if not table:
        return None
    check_keys(table, ACTUATOR_KEYS, "actuator")
    lag = table.get("lag")
    if lag is not None:
        lag = physical(lag, "actuator.lag")
        if solver != "adaptive" and not lag >= LAG_STEPS_MIN * dt:
            raise ConfigError(
                f"actuator.lag = {lag:g} s is below {LAG_STEPS_MIN:g} dt = "
                f"{LAG_STEPS_MIN * dt:g} s, where the fixed-step solvers turn unstable; raise "
                "the lag or lower simulation.dt"
            )
    rate_limit = table.get("rate_limit")
    if rate_limit is not None:
        rate_limit = physical(rate_limit, "actuator.rate_limit")
        if not rate_limit > 0:
            raise ConfigError(f"actuator.rate_limit must be positive (units/s), got {rate_limit}")
    deadband = physical(table.get("deadband", 0.0), "actuator.deadband")
    if deadband < 0:
        raise ConfigError(f"actuator.deadband must be >= 0, got {deadband}")
    return ActuatorSpec(lag, rate_limit, deadband)
