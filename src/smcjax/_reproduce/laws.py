"""The compared laws: their stated gains (the thesis's where it prints them), where those come
from, and the MPSO search box of each; and the loop that runs a set of laws on one case."""

import dataclasses

from .._tuning.tune import objective_text as tuning_objective_text
from .context import STATED, TUNED, ComparedLoop, Context
from .runs import Batch, Request, closed_loop, tune_seeds, variant

CHAPTER3_GAINS = {"Kp": 105.0, "Ki": 4.0, "Kd": 0.8, "k": 35.0, "ksc": 1.5}
CHAPTER4_GAINS = {"Kp": 2.0, "Ki": 125.0, "k1": 125.0, "k2": 95.0, "eps1": 5.0, "eps2": 5.0}
TANK_GAINS = {"Kp": 105.0, "Ki": 4.2, "k": 35.0, "ksc": 1.5}
# Table 3.1: rise and settling time [s]. The thesis prints it after the swing-up figures
# (3.5-3.7), its columns are the swing-up's laws and its 1-SMC rise time 0.35 s is Table 4.1's
# (a swing-up) too, so the report compares it with both the stabilisation and the swing-up.
THESIS_TABLE_3_1 = {"smc": (0.35, 0.55), "pid_smc_eq": (0.1, 0.125), "pid_smc": (0.02, 0.02)}


@dataclasses.dataclass(frozen=True)
class Law:
    """A controller as compared in the report.

    Attributes
    ----------
    name : str
        The scenario controller name.
    label : str
        The thesis's name for it.
    gains : dict
        The stated gains.
    origin : str
        Where the stated gains come from.
    bounds : dict or None
        The MPSO search box (searched on a log scale); None keeps the scenario's [tuning].
    settings : dict
        Other [controller] settings (``blend``).
    """

    name: str
    label: str
    gains: dict
    origin: str
    bounds: dict
    settings: dict = dataclasses.field(default_factory=dict)

    def controller(self, **overrides) -> dict:
        """The [controller] table of this law (gains, name, settings, overrides)."""
        return {"name": self.name, "gains": dict(self.gains), **self.settings, **overrides}


PID = Law(
    "pid",
    "PID",
    {"Kp": 60.0, "Ki": 10.0, "Kd": 6.0},
    "not printed; smcjax's choice: the linearised loop at upright has "
    "omega_n = 9.7 rad/s, zeta = 0.59",
    {"Kp": [1.0, 1000.0], "Ki": [0.1, 1000.0], "Kd": [0.1, 100.0]},
)
SMC = Law(
    "smc",
    "1-SMC",
    {"lam": 10.0, "k": 35.0, "eps": 1.5},
    "not printed; smcjax's choice: lam = 10 1/s, k and eps = the thesis's k and ksc",
    {"lam": [1.0, 200.0], "k": [1.0, 500.0], "eps": [0.01, 100.0]},
)
PID_SMC_EQ = Law(
    "pid_smc_eq",
    "PID-SMC (eq.)",
    {"Kp": 105.0, "Ki": 4.0, "Kd": 0.8, "eps": 1.0},
    "the thesis's chapter-3 surface gains; eps = 1, the unit switching gain of (3.31)",
    {"Kp": [1.0, 1000.0], "Ki": [0.1, 1000.0], "Kd": [0.05, 10.0], "eps": [0.1, 5000.0]},
)
PID_SMC = Law(
    "pid_smc",
    "proposed PID-SMC",
    dict(CHAPTER3_GAINS),
    "the thesis's chapter-3 gains",
    {
        "Kp": [1.0, 1000.0],
        "Ki": [0.1, 1000.0],
        "Kd": [0.05, 10.0],
        "k": [1.0, 500.0],
        "ksc": [0.01, 100.0],
    },
)
PI_2SMC = Law(
    "pi_2smc",
    "PI-2SMC",
    dict(CHAPTER4_GAINS),
    "the thesis's chapter-4 gains (K1, K2 -> k1, k2; eta -> eps1 = eps2)",
    {
        "Kp": [0.1, 100.0],
        "Ki": [1.0, 2000.0],
        "k1": [1.0, 2000.0],
        "k2": [1.0, 2000.0],
        "eps1": [0.01, 100.0],
        "eps2": [0.01, 100.0],
    },
)
PI_2SMC_PD = Law(
    "pi_2smc_pd",
    "PI-2SMC + PD-SMC",
    {**CHAPTER4_GAINS, "c": 25.0},
    "the thesis's chapter-4 gains, c = 25 the PD slope; blend = 0.5 (smcjax's reading)",
    {**PI_2SMC.bounds, "c": [1.0, 500.0]},
    {"blend": 0.5},
)
VAN_DER_POL_PID_SMC = Law(
    "pid_smc",
    "proposed PID-SMC",
    {**CHAPTER3_GAINS, "Ki": 8.0},
    "the thesis's Example-2 gains (Ki = 8)",
    None,
)
PI_SMC = Law(
    "pi_smc",
    "PI-SMC (tank)",
    dict(TANK_GAINS),
    "the thesis's chapter-5 gains (its Kd = 0.8 has no role on the PI surface)",
    {"Kp": [1.0, 1000.0], "Ki": [0.01, 100.0], "k": [0.1, 500.0], "ksc": [0.01, 100.0]},
)

# Beyond the thesis (docs/derivations.md): shown beside the thesis's laws in the chattering
# case, with smcjax's gains for d = 10 sin t (|d'| <= L = 10).
SUPER_TWISTING = Law(
    "super_twisting",
    "super-twisting (beyond the thesis)",
    {"lam": 10.0, "k1": 12.0, "k2": 20.0},
    "beyond the thesis; smcjax's choice: k2 = 20 > L = 10 and k1^2 = 144 >= 4 L (k2 + L)/(k2 - L)",
    {"lam": [1.0, 200.0], "k1": [0.5, 100.0], "k2": [1.0, 500.0]},
)
TERMINAL = Law(
    "terminal",
    "nonsingular terminal SMC (beyond the thesis)",
    {"beta": 5.0, "gamma": 1.5, "k": 20.0, "eps": 0.01},
    "beyond the thesis; smcjax's choice: k = 20 > |d| = 10, gamma = 1.5, eps = 0.01 rad/s",
    {"beta": [0.5, 100.0], "gamma": [1.1, 1.9], "k": [1.0, 500.0], "eps": [1e-3, 1.0]},
)

# Beyond the thesis too: adaptive, convergence-time, integral and discrete SMC
# (docs/derivations.md), in the chattering case on the pendulum against d = 10 sin t.
ADAPTIVE_SMC = Law(
    "adaptive_smc",
    "adaptive SMC (beyond the thesis)",
    {"lam": 10.0, "kbar": 1000.0, "eps": 0.05, "mu": 0.5},
    "beyond the thesis; smcjax's choice: the gain adapts from its floor mu = 0.5",
    {"lam": [1.0, 200.0], "kbar": [10.0, 1e4], "eps": [1e-3, 1.0], "mu": [0.01, 10.0]},
)
ADAPTIVE_SUPER_TWISTING = Law(
    "adaptive_super_twisting",
    "adaptive super-twisting (beyond the thesis)",
    {"lam": 10.0, "omega": 20.0, "eps": 1.0, "mu": 0.01, "alpha_m": 1.0},
    "beyond the thesis; smcjax's choice: the gain adapts from its floor alpha_m = 1",
    {
        "lam": [1.0, 200.0],
        "omega": [1.0, 500.0],
        "eps": [0.1, 10.0],
        "mu": [1e-3, 0.1],
        "alpha_m": [0.1, 50.0],
    },
)
FIXED_TIME = Law(
    "fixed_time",
    "fixed-time SMC (beyond the thesis)",
    {"lam": 10.0, "k1": 30.0, "k2": 5.0, "p": 0.5, "q": 1.5},
    "beyond the thesis; smcjax's choice: reaching within 1/(k1 (1 - p)) + 1/(k2 (q - 1)) = 0.47 s",
    {
        "lam": [1.0, 200.0],
        "k1": [1.0, 500.0],
        "k2": [1.0, 500.0],
        "p": [0.1, 0.9],
        "q": [1.1, 2.0],
    },
)
PREDEFINED_TIME = Law(
    "predefined_time",
    "predefined-time SMC (beyond the thesis)",
    {"lam": 10.0, "Tc": 0.05, "p": 0.5},
    "beyond the thesis; smcjax's choice: reaching within Tc = 0.05 s",
    {"lam": [1.0, 200.0], "Tc": [0.01, 1.0], "p": [0.1, 0.9]},
)
FAST_TERMINAL = Law(
    "fast_terminal",
    "nonsingular fast terminal SMC (beyond the thesis)",
    {"beta": 5.0, "gamma": 1.5, "c": 1.0, "rho": 2.0, "k": 20.0, "eps": 0.01},
    "beyond the thesis; smcjax's choice: the terminal law's gains, c = 1, rho = 2",
    {**TERMINAL.bounds, "c": [0.01, 10.0], "rho": [1.1, 3.0]},
)
INTEGRAL_SMC = Law(
    "integral_smc",
    "integral SMC (beyond the thesis)",
    {"Kp": 100.0, "Kd": 20.0, "k": 20.0},
    "beyond the thesis; smcjax's choice: nominal poles -10, -10, k = 20 > |d| = 10",
    {"Kp": [1.0, 1000.0], "Kd": [1.0, 100.0], "k": [1.0, 500.0]},
)
DISCRETE_SMC = Law(
    "discrete_smc",
    "discrete-time SMC, Gao's law (beyond the thesis)",
    {"lam": 10.0, "q": 35.0, "eps": 30.0},
    "beyond the thesis; smcjax's choice: eps = 30 > |d| = 10, q T = 0.035 < 1",
    {"lam": [1.0, 200.0], "q": [1.0, 900.0], "eps": [1.0, 500.0]},
)


# The higher-order sliding modes (docs/derivations.md, "Higher-order sliding modes") on the
# pendulum's angle error (relative degree 2), with smcjax's gains for |d| <= 10 that keep u
# within the case's 20 N (|G| = 1.9 near upright: |theta''*| <= 38).
TWISTING = Law(
    "twisting",
    "twisting (beyond the thesis)",
    {"r1": 25.0, "r2": 12.0},
    "beyond the thesis; smcjax's choice: r1 - r2 = 13 > |d| = 10 and r2 = 12 > |d|",
    {"r1": [11.0, 200.0], "r2": [0.5, 10.9]},
)
QUASI_CONTINUOUS = Law(
    "quasi_continuous",
    "quasi-continuous 2-SMC (beyond the thesis)",
    {"k": 30.0},
    "beyond the thesis; smcjax's choice: k = 30 > |d| = 10",
    {"k": [1.0, 500.0]},
)
HOSM = Law(
    "hosm",
    "quasi-continuous HOSM (beyond the thesis)",
    {"k": 30.0, "lam": 1.0},
    "beyond the thesis; smcjax's choice: order 2 (the pendulum's), k = 30, Levant's time scale",
    {"k": [1.0, 500.0], "lam": [0.1, 10.0]},
)


def gains_text(gains: dict) -> str:
    """``Kp = 105, Ki = 4, ...`` with 4 significant digits."""
    return ", ".join(f"{name} = {value:.4g}" for name, value in gains.items())


def solver_text(sim) -> str:
    """``solver rk4, dt = 0.001 s (sampled, u held over 0.001 s samples)``."""
    held = f", u held over {sim.sample_time:g} s samples" if sim.mode == "sampled" else ""
    return f"solver {sim.solver}, dt = {sim.dt:g} s ({sim.mode}{held})"


def objective_text(tuning) -> str:
    """``ISE + 1e-06 x chattering``: the objective as the CLI names it, in the report's
    capitals."""
    return tuning_objective_text(tuning.objective.upper(), tuning.weights)


def compare_laws(ctx: Context, case: str, scenario, laws, *, tuned_on=None) -> dict:
    """Run each law on ``scenario`` with its stated gains and MPSO-tuned gains.

    The laws share the scenario's plant, reference, disturbance, simulation and [tuning]
    objective and weights. The MPSO gains are tuned here, or taken from ``tuned_on`` (the
    loops of another case with the same laws, e.g. the reduced pendulum for the cart-pole).
    Each law is registered for the robustness and Lyapunov sections. Returns
    ``{law.name: ComparedLoop}``.
    """
    loops = {}
    for law in laws:
        law_scenario = variant(scenario, law.controller(), law.bounds)
        batch = Batch(law_scenario, *closed_loop(law_scenario), ctx.settings.particles)
        gains = {STATED: dict(law.gains)}
        if tuned_on is None:
            gains[TUNED] = tune_seeds(batch, ctx.settings).gains[0]
        else:
            gains[TUNED] = dict(tuned_on[law.name].gains[TUNED])
        stated, tuned = batch.runs([Request(gains[STATED]), Request(gains[TUNED])])
        ctx.progress.advance(f"{case}: {law.label}")
        loops[law.name] = ctx.register(
            ComparedLoop(
                case=case,
                law=law.label,
                scenario=law_scenario,
                batch=batch,
                gains=gains,
                runs={STATED: stated, TUNED: tuned},
            )
        )
    return loops
