"""Which fixed-step design should the swarm's hot path use?

Three ways to roll out the Van der Pol PID-SMC closed loop (T = 10 s, dt = 0.01, RK4, float64)
for a vmapped swarm of 50 particles, all computing the ISE:

1. ``diffeqsolve``: diffrax's own loop with a constant step, the trajectory saved on the grid,
   ISE computed afterwards (stores O(N) per particle);
2. ``scan + diffrax step``: a ``lax.scan`` over the classic RK4 tableau's ``solver.step`` with
   the online metrics (smcjax's ``rk4_diffrax``);
3. ``scan + fused rk4``: smcjax's ``rk4``, whose first stage is also the output evaluation.

And the same for Tsit5 and Heun (diffrax's tableaus): ``diffeqsolve`` with diffrax's solver
against smcjax's ``tsit5`` / ``heun``, which step the tableau in the scan body with the stage
sums written out (``smcjax._sim.solvers.erk_step``), so that the loop is compiled whole. Its time
is also given against fused rk4 (Tsit5 evaluates 6 stages per step, Heun 2, RK4 4); the costs
of each pair agree to rounding (the same method).

Writes benchmarks/results/stepper.json and stepper.md. Ratios are measured in one run, the
designs timed round-robin (median of 20 warm calls each).
"""

import json
import os
import platform
import time
from pathlib import Path

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import smcjax as sj
from smcjax._sim.solvers import classic_rk4

ROOT = Path(__file__).resolve().parent
SCENARIO = ROOT.parent / "examples" / "van_der_pol_tracking.toml"
PARTICLES = 50
REPEATS = 20


def gains_batch(scenario, particles, seed=0):
    rng = np.random.default_rng(seed)
    names = scenario.tuning.names
    lo = np.array([scenario.tuning.bounds[n][0] for n in names])
    hi = np.array([scenario.tuning.bounds[n][1] for n in names])
    return names, jnp.asarray(lo + (hi - lo) * rng.random((particles, len(names))))


def diffeqsolve_cost(scenario, names, solver=None):
    """``diffeqsolve`` of the closed loop with ``solver`` (default: the classic RK4 tableau)."""
    solver = classic_rk4() if solver is None else solver
    system, params, x0, config = sj.build_closed_loop(scenario)
    z0 = system.initial_state(jnp.asarray(x0, dtype=float))
    ts = jnp.linspace(0.0, config.t1, config.num_steps + 1)

    def one(vector):
        gains = {**scenario.controller.gains, **{n: vector[i] for i, n in enumerate(names)}}
        term = diffrax.ODETerm(lambda t, z, args: system.vector_field(t, z, gains, params))
        sol = diffrax.diffeqsolve(
            term,
            solver(),
            0.0,
            config.t1,
            config.dt,
            z0,
            saveat=diffrax.SaveAt(ts=ts),
            stepsize_controller=diffrax.ConstantStepSize(),
            max_steps=config.num_steps + 1,
        )
        e = system.reference(ts)[0] - sol.ys[:, 0]
        return config.dt * (jnp.sum(e**2) - 0.5 * (e[0] ** 2 + e[-1] ** 2))

    return jax.jit(jax.vmap(one))


def timed_first(fn, arg):
    """Seconds of the first call (compilation and one run)."""
    start = time.perf_counter()
    jax.block_until_ready(fn(arg))
    return time.perf_counter() - start


def main():
    scenario = sj.load_scenario(SCENARIO)
    names, batch = gains_batch(scenario, PARTICLES)
    variants = {
        "diffeqsolve": diffeqsolve_cost(scenario, names),
        "scan + diffrax step": sj.swarm_cost(scenario.replace(solver="rk4_diffrax"), names),
        "scan + fused rk4": sj.swarm_cost(scenario, names),
        "diffeqsolve, diffrax Tsit5": diffeqsolve_cost(scenario, names, diffrax.Tsit5),
        "scan + tsit5 from its tableau": sj.swarm_cost(scenario.replace(solver="tsit5"), names),
        "diffeqsolve, diffrax Heun": diffeqsolve_cost(scenario, names, diffrax.Heun),
        "scan + heun from its tableau": sj.swarm_cost(scenario.replace(solver="heun"), names),
    }
    # Each row's cost is compared with the same method's other implementation.
    pairs = {
        "diffeqsolve": "scan + fused rk4",
        "scan + diffrax step": "scan + fused rk4",
        "scan + fused rk4": "scan + fused rk4",
        "diffeqsolve, diffrax Tsit5": "scan + tsit5 from its tableau",
        "scan + tsit5 from its tableau": "diffeqsolve, diffrax Tsit5",
        "diffeqsolve, diffrax Heun": "scan + heun from its tableau",
        "scan + heun from its tableau": "diffeqsolve, diffrax Heun",
    }
    steps = sj.build_closed_loop(scenario)[3].num_steps
    rows, costs = {}, {}
    first = {label: timed_first(fn, batch) for label, fn in variants.items()}
    # Round-robin, so that the load of a shared machine hits every design alike.
    times = {label: [] for label in variants}
    for _ in range(REPEATS):
        for label, fn in variants.items():
            start = time.perf_counter()
            jax.block_until_ready(fn(batch))
            times[label].append(time.perf_counter() - start)
    for label, fn in variants.items():
        costs[label] = np.asarray(fn(batch))
        median = float(np.median(times[label]))
        rows[label] = {
            "first_call_s": first[label],
            "median_s": median,
            "min_s": float(np.min(times[label])),
            "particle_steps_per_s": PARTICLES * steps / median,
        }
    reference = rows["scan + fused rk4"]["median_s"]
    for label in rows:
        rows[label]["time_vs_fused"] = rows[label]["median_s"] / reference
    # Same scheme, so costs agree to rounding; a few random gain vectors make the loop stiff
    # for RK4 at dt = 0.01 (oscillating against the actuator limit), where rounding differences
    # grow: hence the median and the maximum.
    relative = {
        label: np.abs(costs[label] - costs[pairs[label]]) / np.abs(costs[pairs[label]])
        for label in costs
    }
    agree = {
        label: {"median": float(np.median(r)), "max": float(np.max(r))}
        for label, r in relative.items()
    }
    result = {
        "scenario": "examples/van_der_pol_tracking.toml",
        "particles": PARTICLES,
        "steps": steps,
        "machine": {
            "processor": platform.processor(),
            "python": platform.python_version(),
            "xla_flags": os.environ.get("XLA_FLAGS", ""),
            "jax": jax.__version__,
            "diffrax": diffrax.__version__,
        },
        "variants": rows,
        "relative_cost_difference_vs_same_method": agree,
    }
    out = ROOT / "results"
    out.mkdir(exist_ok=True)
    (out / "stepper.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        "| design | median per swarm call [ms] | particle-steps/s | time vs fused rk4 | "
        "first call (compile) [s] | cost vs the same method's other design (median, max rel) |",
        "|---|---|---|---|---|---|",
    ]
    for label, r in rows.items():
        lines.append(
            f"| {label} | {1e3 * r['median_s']:.2f} | {r['particle_steps_per_s']:.3g} | "
            f"{r['time_vs_fused']:.2f} | {r['first_call_s']:.2f} | "
            f"{agree[label]['median']:.1e}, {agree[label]['max']:.1e} |"
        )
    lines += [
        "",
        "The median of the relative cost differences is the well-conditioned vectors' (a few "
        "random gain vectors make the loop stiff at dt = 0.01 s, where rounding differences "
        "grow: the maximum).",
    ]
    (out / "stepper.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print("relative cost difference vs the same method:", agree)


if __name__ == "__main__":
    main()
