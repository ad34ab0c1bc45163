"""Each law's switching loop, as the harmonic balance sees it: the one place that knows the
laws (docs/derivations.md, "Chattering prediction").

A law imposes its reaching law s^(rho) = R(s, ...) on the controller's model. Between the
command and the plant the actuator's lag and the sample-and-hold delay the demand, so on the
fast time scale of the chattering

    s^(rho) = -W(p) [N(A, omega) s],   W(p) = exp(-p delay) / (p^rho (lag p + 1))

where N is the describing function of -R (its switching term, with the linear and integral
terms that act on s) and rho the loop's order (1: a first-order reaching law on s; 2: the
second-order laws and twisting, which impose s''). The equivalent-control terms the law also
computes are taken as slow beside the cycle.

:data:`LOOPS` maps a scenario law name to a function of the validated ``[controller]``
(:class:`smcjax._spec.schema.scenario.ControllerSpec`: gains, ``switching``, ``boundary``,
``alpha``) that returns the law's :class:`SwitchingLoop`; a law without an entry (the PID
baseline, the open loop) has no switching term to predict. A new law plugs in with
:func:`register_loop`. JAX-free.
"""

from collections.abc import Callable
from functools import partial
from typing import NamedTuple

from .._spec import registry
from .._spec.errors import ConfigError
from .._spec.text import quoted
from . import describing


class SwitchingLoop(NamedTuple):
    """A law's switching loop.

    Attributes
    ----------
    describing : callable
        ``describing(A, omega) -> N``: the describing function of -R acting on s, complex,
        broadcasting over arrays of A and omega.
    order : int
        rho: the reaching law acts on s^(rho).
    input_scale : float
        d s^(rho) / d y^(r) on the model (1 on the linear surface, Kd on the PID surface, Kp
        on the PI surface): the command's first harmonic is |N| A / (input_scale |G|), G the
        plant's input gain.
    describes : str
        What N is, in words (the report's).
    """

    describing: Callable
    order: int
    input_scale: float
    describes: str


LOOPS: dict[str, Callable] = {}


def register_loop(name: str):
    """Decorator: ``@register_loop("law")`` on ``def loop(spec) -> SwitchingLoop``."""

    def decorate(build):
        LOOPS[name] = build
        return build

    return decorate


def switching_loop(spec) -> SwitchingLoop:
    """The :class:`SwitchingLoop` of a validated ``[controller]``, or :class:`ConfigError`
    for a law without a switching term."""
    build = LOOPS.get(spec.name)
    if build is None:
        known = sorted(name for name in LOOPS if name in registry.CONTROLLERS)
        raise ConfigError(
            f"controller {quoted(spec.name)} has no switching loop whose chattering can be "
            f"predicted; laws with one: {', '.join(known)}"
        )
    return build(spec)


def _reaching(spec, linear: str | None, switched: str, alpha: float | None, scale: str | None):
    """A first-order reaching law -R = k s + eps |s|^alpha sw(s) (alpha None: sw(s))."""
    gains = spec.gains
    k = 0.0 if linear is None else gains[linear]
    eps = gains[switched]
    name, phi = spec.switching, spec.boundary

    def N(A, omega):
        term = (
            describing.switching(name, A, phi)
            if alpha is None
            else describing.power(A, alpha, name, phi)
        )
        return k + eps * term + 0.0j

    power = "" if alpha is None else f" |s|^{alpha:g}"
    linear_text = "" if linear is None else f"{linear} s + "
    return SwitchingLoop(
        N,
        order=1,
        input_scale=1.0 if scale is None else gains[scale],
        describes=f"{linear_text}{switched}{power} {name}(s)",
    )


@register_loop("smc")
def _smc(spec):
    """s' = -eps sw(s) - k s (2.23)."""
    return _reaching(spec, "k", "eps", None, None)


@register_loop("pid_smc")
def _pid_smc(spec):
    """s' = -k s - ksc |s|^alpha sw(s) (3.16) on the PID surface (d s'/d y'' = -Kd)."""
    return _reaching(spec, "k", "ksc", spec.alpha, "Kd")


@register_loop("pi_smc")
def _pi_smc(spec):
    """(3.16) on the PI surface of a relative-degree-1 plant (d s'/d y' = -Kp)."""
    return _reaching(spec, "k", "ksc", spec.alpha, "Kp")


@register_loop("pid_smc_eq")
def _pid_smc_eq(spec):
    """The constant-rate switching term s' = -eps sw(s) (2.22) on the PID surface."""
    return _reaching(spec, None, "eps", None, "Kd")


@register_loop("super_twisting")
def _super_twisting(spec):
    """s' = -k1 |s|^(1/2) sw(s) + v, v' = -k2 sw(s)."""
    gains = spec.gains
    return SwitchingLoop(
        partial(
            describing.super_twisting,
            k1=gains["k1"],
            k2=gains["k2"],
            name=spec.switching,
            phi=spec.boundary,
        ),
        order=1,
        input_scale=1.0,
        describes=f"k1 |s|^0.5 {spec.switching}(s) + k2 int {spec.switching}(s)",
    )


@register_loop("twisting")
def _twisting(spec):
    """Twisting on the output error, s = e of relative degree 2: the law demands
    y''* = y_d'' + r1 sw(s) + r2 sw(s'), so s'' = -r1 sw(s) - r2 sw(s') (d s''/d y'' = -1)."""
    gains = spec.gains
    return SwitchingLoop(
        partial(
            describing.twisting,
            r1=gains["r1"],
            r2=gains["r2"],
            name=spec.switching,
            phi=spec.boundary,
        ),
        order=2,
        input_scale=1.0,
        describes=f"r1 {spec.switching}(s) + r2 {spec.switching}(s')",
    )


@register_loop("pi_2smc")
def _pi_2smc(spec):
    """s'' = -k1 s' - k2 s - eps1 |s|^alpha sw(s) - eps2 |s|^alpha sw(s') (4.12) on the PI
    surface (d s''/d y'' = -Kp)."""
    gains, name, phi, alpha = spec.gains, spec.switching, spec.boundary, spec.alpha

    def N(A, omega):
        return (
            gains["k2"]
            + 1j * omega * gains["k1"]
            + gains["eps1"] * describing.power(A, alpha, name, phi)
            + gains["eps2"] * describing.power_of_rate(A, omega, alpha, name, phi)
        )

    return SwitchingLoop(
        N,
        order=2,
        input_scale=gains["Kp"],
        describes=(f"k1 s' + k2 s + eps1 |s|^{alpha:g} {name}(s) + eps2 |s|^{alpha:g} {name}(s')"),
    )
