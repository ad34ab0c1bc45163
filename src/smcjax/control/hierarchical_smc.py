"""Hierarchical sliding mode for an underactuated plant of two subsystems driven by one input
(Wang, Rong, Li and Yang 2004; docs/derivations.md, "Hierarchical SMC")."""

import equinox as eqx

from .base import AbstractController, error_signals


class HierarchicalSMC(AbstractController, entry="hierarchical_smc"):
    """Two layers of surfaces on a plant that declares two subsystems, the actuated one (the
    output's, e.g. the crane's cart) and the unactuated one (the crane's swing), each
    x_i'' = f_i + b_i u (``plant.subsystem_terms``):

        first layer:   s1 = e1' + c1 e1,  e1 = y_d - y         (the output)
                       s2 = e2' + c2 e2,  e2 = -z              (the second subsystem to 0)
        second layer:  S = a s1 + s2,     S' = -k S - eta sw(S),

    which gives, from s1' = y_d'' + c1 e1' - f1 - b1 u and s2' = c2 e2' - f2 - b2 u,

        u = [a (y_d'' + c1 e1' - f1) + c2 e2' - f2 + k S + eta sw(S)] / (a b1 + b2),

    Wang et al.'s u = u_eq1 + u_eq2 + u_sw written out (docs/derivations.md). a b1 + b2 must
    keep its sign along the motion (for the crane a > 1/l); where it is below the plant's
    g_min the law divides by g_min with its sign. The reported sliding variable is S;
    :meth:`surface`, which sees the output's errors only, gives the first layer's s1.

    Gains: ``c1``, ``c2`` > 0 (the first layer's slopes), ``a`` > 0 (the second layer's
    weight), ``k`` >= 0 and ``eta`` >= 0 (the reaching law). Defaults: smcjax's choice for the
    crane example (linearised closed loop's slowest pole -1.7 1/s).
    """

    alpha: float = 0.5
    switching: str = eqx.field(static=True, default="sat")
    boundary: float = 0.05

    def surface(self, sig, state, gains):
        return sig.de + gains["c1"] * sig.e

    def control(self, t, x, state, gains, plant, params, reference):
        sig = error_signals(t, x, plant, params, reference)
        (f1, b1), (f2, b2) = plant.subsystem_terms(x, params)
        names = plant.state_names
        position, rate = (names.index(name) for name in plant.subsystems[1])
        e2, de2 = -x[position], -x[rate]
        c1, c2, a = gains["c1"], gains["c2"], gains["a"]
        s1 = sig.de + c1 * sig.e
        s2 = de2 + c2 * e2
        S = a * s1 + s2
        drift = a * (sig.ref[2] + c1 * sig.de - f1) + c2 * de2 - f2
        reaching = gains["k"] * S + gains["eta"] * self.sw(S)
        return (drift + reaching) / plant.regularised_gain(a * b1 + b2, params), S
