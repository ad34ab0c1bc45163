"""The switching term of a sign-type law at the samples: explicit Euler, the law as written, or
implicit Euler of the set-valued sign (docs/derivations.md, "Implicit discretisation")."""

import equinox as eqx

from .._spec.registry import DISCRETISATIONS
from ..sliding import implicit_sign
from .base import AbstractController


class AbstractSignLaw(AbstractController):
    """A law whose switching term acts on u itself: s' = drift - height sw(s) on the model.

    Fields
    ------
    discretisation : str
        ``explicit`` (default): the switching term is ``sw(s_k)`` at each sample, the law as
        written, which on a sampled loop switches sign every sample or so (chattering at the
        sample rate). ``implicit``: implicit Euler of the set-valued sign (Acary and
        Brogliato 2010), sigma_k in Sgn(s_(k+1)) for the sampled law
        s_(k+1) = s_k + T (drift_k - height_k sigma_k), i.e.
        sigma_k = sat((s_k + T drift_k) / (T height_k)): the term lands s on zero at the next
        sample when it can, and is the sign beyond. Needs ``switching = "sign"`` and the
        loop's ``sample_time``.
    sample_time : float, optional
        T [s], the sampled loop's period (the scenario's ``sample_time``); implicit only.
    """

    discretisation: str = eqx.field(static=True, default="explicit", kw_only=True)
    sample_time: float | None = eqx.field(static=True, default=None, kw_only=True)

    def __check_init__(self):
        if self.discretisation not in DISCRETISATIONS:
            raise ValueError(
                f"discretisation must be one of {', '.join(DISCRETISATIONS)}, "
                f"got {self.discretisation!r}"
            )
        if self.discretisation == "implicit":
            if self.sample_time is None or not self.sample_time > 0:
                raise ValueError("implicit discretisation needs the loop's sample_time > 0")
            if self.switching != "sign":
                raise ValueError("implicit discretisation is of the sign: switching 'sign'")

    def switch(self, s, terms):
        """sw(s) (explicit), or the implicit selection sigma in [-1, 1].

        ``terms()`` returns ``(height, drift)`` of the law's s' = drift - height sign(s) at
        this sample; it is called only for the implicit step, so the explicit law's program
        is the law as written.
        """
        if self.discretisation == "explicit":
            return self.sw(s)
        height, drift = terms()
        T = self.sample_time
        return implicit_sign(s + T * drift, T * height)
