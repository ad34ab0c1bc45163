"""The tank's PI-type sliding-mode law (5.8)-(5.9) as a small, stateful NumPy-side controller.

Convention e = h_d - h (3.5). With the PI surface

    s = Kp e + Ki I,      I = integral of e,                                        (5.8)

and the power-rate exponential reaching law s' = -k s - ksc |s|^alpha sw(s) (3.16), the level
rate the law asks for is

    a* = h_d' + (Ki e + k s + ksc |s|^alpha sw(s)) / Kp,

and the tank's inverse (5.7), h' = (u - discharge sqrt(h)) / A(h), turns it into the inflow

    u_raw = A(h) a* + discharge sqrt(h)                                             (5.9)

on the controller's model of the tank, which has no leak: a leak is an unknown disturbance to
the law. The inflow sent on is u = clip(u_raw, lo, hi) with lo = 0, hi = F_in_max (both
intersected with [-u_limit, u_limit] when the scenario gives u_limit).

Sampled at t_k = k Ts the law keeps one state, the integral, updated after each sample with
conditional-integration anti-windup:

    I_{k+1} = I_k + Ts e_k,  except I_{k+1} = I_k when u_raw > hi and e_k > 0
                                                or u_raw < lo and e_k < 0,

since du/dI = A(h) Ki (1 + ...) / Kp > 0: integrating would push u deeper into saturation.

The API follows simple-pid: ``law(level, setpoint)`` returns the output, ``reset()`` clears the
state, ``output_limits`` bounds the output. :meth:`PiSmcLaw.bumpless` chooses I so that the
first output equals the one the process already has.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._spec.errors import ConfigError
from .._spec.tank import MODEL_LEVEL_FLOOR, model_level
from .gains import PiSmcGains, PiSmcSettings, TankParams
from .tank import sqrt0, surface_area

#: The inflow a non-finite law output is replaced by: zero, the valve closed (air-to-open).
SAFE_INFLOW = 0.0


def switching(s: float, name: str, boundary: float) -> float:
    """sw(s): sign(s), clip(s/phi, -1, 1) or tanh(s/phi) for ``sign``, ``sat``, ``tanh`` (2.29)."""
    if name == "sat":
        return min(max(s / boundary, -1.0), 1.0)
    if name == "tanh":
        return math.tanh(s / boundary)
    if name == "sign":
        if s > 0.0:
            return 1.0
        if s < 0.0:
            return -1.0
        return 0.0 if s == 0.0 else math.nan
    raise ConfigError(f"unknown switching function {name!r}; valid: sign, sat, tanh")


def abs_power(s: float, alpha: float) -> float:
    """|s|^alpha, with 0^alpha = 0 for alpha > 0 and 1 for alpha = 0 (as in the JAX core)."""
    magnitude = abs(s)
    if magnitude > 0.0:
        return magnitude**alpha
    if magnitude == 0.0:
        return 1.0 if alpha == 0.0 else 0.0
    return math.nan


@dataclass(frozen=True)
class LawStep:
    """What one evaluation of the law computed (for the log and the tests).

    Attributes
    ----------
    e : float
        Tracking error h_d - h [cm].
    s : float
        Sliding variable Kp e + Ki I, with I before this step's update.
    u_raw : float
        The unsaturated inflow (5.9) [cm^3/s], less the compensation where there is one;
        NaN or inf if the inputs were not finite.
    u : float
        The output: u_raw clipped to the limits, or :data:`SAFE_INFLOW` if u_raw is not finite.
    integral : float
        I after this step's update.
    frozen : bool
        The anti-windup froze the integral in this step.
    finite : bool
        u_raw was finite (``False`` means the safe output was used and the integral kept).
    """

    e: float
    s: float
    u_raw: float
    u: float
    integral: float
    frozen: bool
    finite: bool


class PiSmcLaw:
    """The sampled PI-type sliding-mode law of the conical tank (5.8)-(5.9).

    Parameters
    ----------
    gains : PiSmcGains
        Kp (> 0), Ki, k, ksc (>= 0).
    settings : PiSmcSettings, optional
        alpha, switching function, boundary layer and optional u_limit.
    plant : TankParams, optional
        The controller's model of the tank. Its ``leak`` is ignored: the law never knows it.
    sample_time : float, optional
        Ts [s], the default integration step of the integral.
    output_limits : tuple of float, optional
        ``(lo, hi)`` [cm^3/s]; default [0, F_in_max] intersected with [-u_limit, u_limit].
    model_level_floor : float, optional
        The model terms A(h) and sqrt(h) of (5.9) use max(h, floor) [cm], 0 <= floor < H;
        default
        ``smcjax._spec.tank.MODEL_LEVEL_FLOOR`` (1 cm), the JAX core's ``ConicalTank``
        floor. The printed inverse (floor 0) gives u = 0 at an empty tank whatever s is
        (A(0) = 0, sqrt(0) = 0), so an emptied tank would never be refilled; the floor keeps
        the law able to fill it and changes nothing above it.

    Examples
    --------
    >>> gains = PiSmcGains(Kp=10.0, Ki=2.0, k=5.0, ksc=1.5)
    >>> law = PiSmcLaw(gains, plant=TankParams(F_in_max=416.7))
    >>> u = law(level=10.0, setpoint=30.0)   # one sample
    >>> law.reset()                          # back to I = 0
    """

    def __init__(
        self,
        gains: PiSmcGains,
        settings: PiSmcSettings | None = None,
        plant: TankParams | None = None,
        *,
        sample_time: float = 0.1,
        output_limits: tuple[float, float] | None = None,
        model_level_floor: float = MODEL_LEVEL_FLOOR,
    ) -> None:
        self.gains = gains
        self.settings = settings if settings is not None else PiSmcSettings()
        self.plant = plant if plant is not None else TankParams()
        if not (sample_time > 0.0 and math.isfinite(sample_time)):
            raise ConfigError(f"sample time must be a finite number > 0 s, got {sample_time}")
        self.sample_time = float(sample_time)
        if not 0.0 <= model_level_floor < self.plant.H:
            raise ConfigError(
                f"model level floor (--model-floor) must be >= 0 and below the tank's height "
                f"H = {self.plant.H:g} cm, got {model_level_floor}"
            )
        self.model_level_floor = float(model_level_floor)
        if output_limits is None:
            lo, hi = 0.0, self.plant.F_in_max
            if self.settings.u_limit is not None:
                lo, hi = max(lo, -self.settings.u_limit), min(hi, self.settings.u_limit)
            output_limits = (lo, hi)
        self.output_limits = output_limits
        self.integral = 0.0
        self.last: LawStep | None = None

    @property
    def output_limits(self) -> tuple[float, float]:
        """``(lo, hi)``, the range the output is clipped to [cm^3/s]."""
        return self._limits

    @output_limits.setter
    def output_limits(self, limits: tuple[float, float]) -> None:
        lo, hi = float(limits[0]), float(limits[1])
        if not lo <= hi:
            raise ConfigError(f"output limits need lo <= hi, got ({lo}, {hi})")
        self._limits = (lo, hi)

    def reset(self, integral: float = 0.0) -> None:
        """Forget the past: set the integral to ``integral`` (default 0) and clear ``last``."""
        self.integral = float(integral)
        self.last = None

    def reaching(self, s: float) -> float:
        """k s + ksc |s|^alpha sw(s): minus the reaching law (3.16), monotone in s."""
        g, st = self.gains, self.settings
        return g.k * s + g.ksc * abs_power(s, st.alpha) * switching(s, st.switching, st.boundary)

    def inflow(self, level: float, target_rate: float) -> float:
        """The model's inverse (5.9): the inflow that gives the level rate ``target_rate``."""
        h = model_level(level, self.model_level_floor)
        return surface_area(h, self.plant) * target_rate + self.plant.discharge * sqrt0(h)

    def __call__(
        self,
        level: float,
        setpoint: float,
        setpoint_rate: float = 0.0,
        *,
        dt: float | None = None,
        compensation: float | None = None,
    ) -> float:
        """Evaluate the law at one sample and advance the integral.

        Parameters
        ----------
        level : float
            Measured level h_k [cm]. A negative reading (sensor noise near an empty tank)
            enters e as it is; the model terms A(h) and sqrt(h) use max(h, floor), floor
            being ``model_level_floor`` (default 1 cm).
        setpoint : float
            h_d(t_k) [cm].
        setpoint_rate : float, optional
            h_d'(t_k) [cm/s].
        dt : float, optional
            Time since the previous sample [s] for the integral; default ``sample_time``.
        compensation : float, optional
            Subtracted from the inflow (5.9) before the clip and the anti-windup: an
            extended state observer's f^ / G, which cancels the disturbance it estimates
            (``[estimator] compensate``, ``smcjax.bridge.feedback``), as the JAX closed loop
            subtracts it. None (default): nothing.

        Returns
        -------
        float
            The inflow u_k [cm^3/s], always finite and inside ``output_limits``.
        """
        g = self.gains
        lo, hi = self._limits
        e = setpoint - level
        s = g.Kp * e + g.Ki * self.integral
        # a* = h_d' + (Ki e + k s + ksc |s|^alpha sw(s)) / Kp, the rate that imposes (3.16).
        target_rate = setpoint_rate + (g.Ki * e + self.reaching(s)) / g.Kp
        u_raw = self.inflow(level, target_rate) if math.isfinite(level) else math.nan
        if compensation is not None:
            u_raw = u_raw - compensation
        finite = math.isfinite(u_raw)
        if finite:
            u = min(max(u_raw, lo), hi)
            # Conditional integration: du/dI > 0, so integrating while u_raw is beyond a limit
            # in the direction e pushes it would only wind the integral up.
            frozen = (u_raw > hi and e > 0.0) or (u_raw < lo and e < 0.0)
            if not frozen:
                self.integral += (self.sample_time if dt is None else dt) * e
        else:
            # A NaN/inf must never reach the valve: close it and keep the integral as it was.
            u = min(max(SAFE_INFLOW, lo), hi)
            frozen = True
        self.last = LawStep(
            e=e, s=s, u_raw=u_raw, u=u, integral=self.integral, frozen=frozen, finite=finite
        )
        return u

    def integral_range(self, setpoint: float, setpoint_rate: float = 0.0) -> tuple[float, float]:
        """The integrals whose term alone drives the output to a limit at the set-point.

        At h = h_d (e = 0) the law gives u = A(h_d) (h_d' + g(Ki I) / Kp) + discharge
        sqrt(h_d), g(s) = k s + ksc |s|^alpha sw(s), which rises with Ki I. The returned
        ``(I_min, I_max)`` are the integrals at which that u reaches ``lo`` and ``hi``.
        Outside this range the integral would hold the valve saturated even with the level
        on the set-point: it is wind-up, which the conditional integration exists to prevent.
        ``(-inf, inf)`` if there is no integral action (Ki = 0) or no model there.
        """
        g = self.gains
        lo, hi = self._limits
        h = model_level(setpoint, self.model_level_floor)
        area = surface_area(h, self.plant)
        values = (setpoint, setpoint_rate)
        if g.Ki == 0.0 or not area > 0.0 or not all(math.isfinite(v) for v in values):
            return -math.inf, math.inf
        ends = []
        for limit in (lo, hi):
            if not math.isfinite(limit):
                ends.append(math.copysign(math.inf, limit * g.Ki))
                continue
            rate = (limit - self.plant.discharge * sqrt0(h)) / area
            s = _solve_monotone(self.reaching, g.Kp * (rate - setpoint_rate))
            ends.append(s / g.Ki)
        return min(ends), max(ends)

    def bumpless(
        self, level: float, setpoint: float, output: float, setpoint_rate: float = 0.0
    ) -> float:
        """Choose the integral so that the next output equals ``output`` (bumpless transfer).

        The output is u = A(h) (h_d' + (Ki e + g(s)) / Kp) + discharge sqrt(h) with
        g(s) = k s + ksc |s|^alpha sw(s) nondecreasing, so the s that gives ``output`` is found
        by bisection and I = (s - Kp e) / Ki. That I is then clipped to
        :meth:`integral_range`: taking over a running loop near its set-point is exact, while
        an output held at a limit far from the set-point (a closed valve with the tank below
        it) cannot wind the integral up. Where no I exists (Ki = 0, non-finite inputs) the
        integral is reset to 0.

        Parameters
        ----------
        level, setpoint, setpoint_rate : float
            The first sample's h_k, h_d(t_k), h_d'(t_k).
        output : float
            The inflow the process already receives (the valve's current command) [cm^3/s],
            clipped to ``output_limits``.

        Returns
        -------
        float
            The new integral.
        """
        g = self.gains
        lo, hi = self._limits
        values = (level, setpoint, output, setpoint_rate)
        if g.Ki == 0.0 or not all(math.isfinite(v) for v in values):
            self.reset(0.0)
            return self.integral
        h = model_level(level, self.model_level_floor)
        area = surface_area(h, self.plant)
        if area <= 0.0:
            self.reset(0.0)
            return self.integral
        target = min(max(output, lo), hi)
        e = setpoint - level
        rate = (target - self.plant.discharge * sqrt0(h)) / area
        wanted = g.Kp * (rate - setpoint_rate) - g.Ki * e  # the g(s) that gives ``target``
        s = _solve_monotone(self.reaching, wanted)
        low, high = self.integral_range(setpoint, setpoint_rate)
        self.reset(min(max((s - g.Kp * e) / g.Ki, low), high))
        return self.integral


def _solve_monotone(function, wanted: float, *, iterations: int = 200) -> float:
    """Solve function(s) = wanted for a nondecreasing ``function`` by bracketing + bisection.

    If ``wanted`` is outside the function's range (possible only for k = 0 with a bounded
    switching term), the end of the widest bracket tried is returned.
    """
    low, high = -1.0, 1.0
    for _ in range(80):
        if function(low) <= wanted:
            break
        low *= 2.0
    for _ in range(80):
        if function(high) >= wanted:
            break
        high *= 2.0
    for _ in range(iterations):
        middle = 0.5 * (low + high)
        if middle in (low, high):
            break
        if function(middle) < wanted:
            low = middle
        else:
            high = middle
    return 0.5 * (low + high)
