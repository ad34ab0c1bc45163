"""The controller interface.

A controller is an :class:`equinox.Module` holding its static settings (reaching-law exponent,
switching function, boundary layer); its gains are a separate dict of scalars so the tuner can
vmap over them. Every integral state lives in the closed-loop state vector: a controller only
sees the current value of its integral state, I = int_0^t e (3.6) unless its ``integrand``
says otherwise, never keeps Python-side state.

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
import jax.numpy as jnp

from .._spec.errors import ConfigError
from .._spec.registry import CONTROLLERS, ControllerInfo
from .._spec.text import quoted
from .._spec.user_code import call_user_code
from ..sliding import switching_function


class ErrorSignals(eqx.Module):
    """e = y_d - y and its derivatives up to the plant's relative degree (those known from x)."""

    e: object
    de: object  # None for plants of relative degree 1
    ref: object  # (y_d, y_d', y_d'')


def error_signals(t, x, plant, params, reference) -> ErrorSignals:
    ref = reference(t)
    e = ref[0] - plant.output(x, params)
    de = ref[1] - plant.output_rate(x, params) if plant.relative_degree == 2 else None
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
    def surface(self, sig: ErrorSignals, integral, gains):
        """The sliding variable s (reported, and used by the reaching and Lyapunov metrics)."""

    @abc.abstractmethod
    def control(self, t, x, integral, gains, plant, params, reference):
        """Return ``(u_raw, s)``: the unsaturated input and the sliding variable."""

    def integrand(self, sig: ErrorSignals, s, gains):
        """What the closed loop's integral state integrates: I' = e (3.6) unless a law says
        otherwise (the super-twisting law integrates v' = -k2 sw(s))."""
        return sig.e

    def integral_direction(self, x, plant, params):
        """Sign of du/dI, for the conditional-integration anti-windup.

        Every sliding-mode law here raises the demanded y^(r) with I (all gains >= 0), so
        du/dI has the sign of the plant's input gain G.
        """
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
    call_user_code(lambda: obj(alpha=0.5, switching="sat", boundary=0.05), where)
    return ControllerInfo(
        name=obj.name if name is None else name,
        target=obj,
        gain_names=tuple(obj.gain_names),
        positive_gains=tuple(obj.positive_gains),
        relative_degrees=tuple(obj.relative_degrees),
        default_gains=MappingProxyType(dict(obj.default_gains)),
        gain_intervals=MappingProxyType(dict(obj.gain_intervals)),
    )
