"""The controller interface.

A controller is an :class:`equinox.Module` holding its static settings (reaching-law exponent,
switching function, boundary layer); its gains are a separate dict of scalars so the tuner can
vmap over them. A law's own state (the PID-type laws' integral I = int_0^t e (3.6), the
super-twisting law's v, an adaptive gain) is a pytree the law declares: its initial value
(:meth:`AbstractController.init_state`), its rate in continuous mode
(:meth:`AbstractController.state_rate`) and its update at the samples in sampled mode
(:meth:`AbstractController.sample_update`). The closed loop integrates it beside the plant's
state (``smcjax.ClosedLoop``); a law never keeps Python-side state.

Convention (one for the whole toolkit, docs/derivations.md): e = y_d - y (3.5). Every
sliding-mode law below computes the output derivative y^(r)* that makes the surface obey its
reaching law exactly on the controller's model, then asks the plant for the input that
produces it (``plant.invert``). With an exact model, no disturbance and no actuator limit the
closed-loop surface therefore follows the reaching law to solver accuracy.
"""

import abc
from types import MappingProxyType
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp

from .._spec.errors import ConfigError
from .._spec.registry import CONTROLLERS, ControllerInfo
from .._spec.text import quoted
from .._spec.user_code import call_user_code
from ..sliding import switching_function


class ErrorSignals(eqx.Module):
    """e = y_d - y and its derivatives e^(i), i < r, r the plant's relative degree (those
    known from the state), with the reference's y_d, y_d', y_d'' (and up to y_d^(r) for
    r > 2)."""

    e: object
    de: object  # None for plants of relative degree 1
    ref: object  # (y_d, y_d', y_d''), and on to y_d^(r) for r > 2
    higher: tuple = ()  # (e'', ..., e^(r-1)) for r > 2

    @property
    def errors(self) -> tuple:
        """``(e, e', ..., e^(r-1))``."""
        return (self.e,) if self.de is None else (self.e, self.de, *self.higher)


def error_signals(t, x, plant, params, reference) -> ErrorSignals:
    r = plant.relative_degree
    if r > 2:
        ref = reference.derivatives(t, r)
        outputs = plant.output_derivatives(x, params)
        errors = tuple(a - b for a, b in zip(ref[:r], outputs, strict=True))
        return ErrorSignals(e=errors[0], de=errors[1], ref=ref, higher=errors[2:])
    ref = reference(t)
    e = ref[0] - plant.output(x, params)
    de = ref[1] - plant.output_rate(x, params) if r >= 2 else None
    return ErrorSignals(e=e, de=de, ref=ref)


class AbstractController(eqx.Module):
    """Abstract controller.

    A built-in law names its registry entry (``class PIDSMC(AbstractController,
    entry="pid_smc")``), which gives it the class attributes below; a user's law declares
    them (docs/extending.md).

    Class attributes
    ----------------
    name : str
        Scenario name.
    gain_names : tuple of str
        The gains the law needs, in the order the tuner uses.
    positive_gains : tuple of str
        Gains that must be strictly positive (divisors, or terms the stability proof needs);
        the other gains must be >= 0.
    relative_degrees : tuple of int
        Plant relative degrees the law is defined for.
    default_gains : dict
        The thesis's values where it prints them, else smcjax's choice (said in the law's
        docstring).
    gain_intervals : dict of str to (lo, hi)
        Gains that must lie in the open interval lo < gain < hi (e.g. the terminal surface's
        exponent 1 < gamma < 2), checked at load like ``positive_gains``.
    state_names : tuple of str
        The names of the law's state components, in the order of the flattened
        :meth:`init_state` (the trace's columns); ``()`` (the default) for a law without
        state.
    keep_control : bool
        Whether the rollout keeps the law's output once per evaluation rather than letting
        XLA recompute it for each state component (the closed-loop state is then stepped
        as the tuple of its components, ``smcjax._sim.simulate``): a speed hint, the values
        agree to rounding. True where it was measured to pay, the laws of costly terms
        (fractional powers, roots, logarithms); ``False`` (the default) otherwise
        (benchmarks/README.md, "Every example scenario").

    Fields (declared by each concrete law)
    --------------------------------------
    alpha : float
        Exponent of the power-rate term of (3.16), in [0, 2] (0.5).
    switching : str
        ``sign``, ``sat`` or ``tanh`` (static; ``sat``).
    boundary : float
        Boundary-layer width phi (0.05).
    """

    name: eqx.AbstractClassVar[str]
    gain_names: eqx.AbstractClassVar[tuple[str, ...]]
    positive_gains: eqx.AbstractClassVar[tuple[str, ...]]
    relative_degrees: eqx.AbstractClassVar[tuple[int, ...]]
    default_gains: eqx.AbstractClassVar[dict[str, float]]
    # Optional: most laws constrain their gains by sign only, so a law (a user's too) need not
    # declare intervals.
    gain_intervals: ClassVar[dict[str, tuple[float, float]]] = {}
    # Optional: a law without state (a static feedback of the error) declares nothing.
    state_names: ClassVar[tuple[str, ...]] = ()
    # Optional: a speed hint, measured per law.
    keep_control: ClassVar[bool] = False

    alpha: eqx.AbstractVar[float]
    switching: eqx.AbstractVar[str]
    boundary: eqx.AbstractVar[float]

    def __init_subclass__(cls, entry: str | None = None, **kwargs):
        super().__init_subclass__(**kwargs)
        if entry is not None:
            (
                cls.name,
                cls.gain_names,
                cls.positive_gains,
                cls.relative_degrees,
                cls.default_gains,
                cls.gain_intervals,
            ) = CONTROLLERS[entry].class_attributes()

    def sw(self, s):
        return switching_function(self.switching)(s, self.boundary)

    @abc.abstractmethod
    def surface(self, sig: ErrorSignals, state, gains):
        """The sliding variable s (reported, and used by the reaching and Lyapunov metrics)."""

    @abc.abstractmethod
    def control(self, t, x, state, gains, plant, params, reference):
        """Return ``(u_raw, s)``: the unsaturated input and the sliding variable, at the
        state ``x`` as the law knows it and the law's own ``state``."""

    def init_state(self):
        """The law's state at t = 0: a pytree of arrays (``()``: none). Its structure is the
        state's, whatever :meth:`start_state` makes of its value."""
        return ()

    def start_state(self, sig: ErrorSignals, gains):
        """The law's state at t = 0 from the error signals it sees then and its gains:
        :meth:`init_state` unless a law overrides it (integral SMC's w(0) = e'(0), which puts
        its surface at zero from the start; an adaptive gain starting at its floor)."""
        return self.init_state()

    def state_rate(self, sig: ErrorSignals, s, state, gains):
        """The law's state's rate, a pytree like :meth:`init_state`'s: integrated with the
        plant in continuous mode, and by :meth:`sample_update` at the samples in sampled
        mode."""
        return ()

    def sample_update(self, state, rate, sample_time):
        """The state at the next sample from its value and :meth:`state_rate` at this one:
        forward Euler, x_(k+1) = x_k + T_s rate_k, as the real-time loop runs it
        (``smcjax.bridge``)."""
        return jax.tree.map(lambda x, r: x + sample_time * r, state, rate)

    def windup_direction(self, x, plant, params):
        """The sign of du/d(state) per state component, a pytree like :meth:`init_state`'s
        (0 for a component the anti-windup leaves alone), for conditional integration: a
        component stops integrating while its rate would push u further into saturation."""
        return jax.tree.map(jnp.zeros_like, self.init_state())


class AbstractIntegralController(AbstractController):
    """A law whose state is the error's integral I = int_0^t e (3.6), the PID-type surfaces'.

    Every sliding-mode law here raises the demanded y^(r) with I (all gains >= 0), so
    du/dI has the sign of the plant's input gain G (:meth:`windup_direction`).
    """

    state_names: ClassVar[tuple[str, ...]] = ("I",)

    def init_state(self):
        return jnp.zeros(())

    def state_rate(self, sig, s, state, gains):
        return sig.e

    def windup_direction(self, x, plant, params):
        _, G = plant.affine_terms(x, params)
        return jnp.where(G >= 0, 1.0, -1.0)


def controller_entry(obj, where: str, name: str | None = None) -> ControllerInfo:
    """The registry entry of a user's controller class ``obj`` (an :class:`AbstractController`
    subclass); ``name`` is its scenario name (default: its own)."""
    if not (isinstance(obj, type) and issubclass(obj, AbstractController)):
        raise ConfigError(
            f"{quoted(where)} is {quoted(getattr(obj, '__name__', type(obj).__name__))}, not an "
            "smcjax.control.AbstractController subclass"
        )
    # The scenario passes these settings: a class that cannot take them is refused now.
    law = call_user_code(lambda: obj(alpha=0.5, switching="sat", boundary=0.05), where)
    state = call_user_code(law.init_state, f"{where}: init_state")
    size = sum(int(jnp.size(leaf)) for leaf in jax.tree.leaves(state))
    names = tuple(obj.state_names)
    if size != len(names):
        raise ConfigError(
            f"{where}: init_state has {size} components but state_names names {len(names)} "
            f"({', '.join(names) or 'none'}); name each component of the flattened state"
        )
    return ControllerInfo(
        name=obj.name if name is None else name,
        target=obj,
        gain_names=tuple(obj.gain_names),
        positive_gains=tuple(obj.positive_gains),
        relative_degrees=tuple(obj.relative_degrees),
        default_gains=MappingProxyType(dict(obj.default_gains)),
        gain_intervals=MappingProxyType(dict(obj.gain_intervals)),
    )
