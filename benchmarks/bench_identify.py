"""Which solver for ``smcjax identify``, and how long the issue's done-when case takes.

The case (issue 11): a conical-tank log of 300 s at 0.1 s samples (with up to 5 ms of
jitter, as the real-time loop has), 0.02 cm level noise, varied inflow (random levels in
[120, 416] cm^3/s held 5 to 30 s), the truth R = 18.4 cm and discharge = 61, the fit starting
from Table 5.1's R = 17.5 cm and discharge = 55. The log is integrated by SciPy
(tests/identify/identify_logs.py), independently of the replay.

Every solver minimises the same residuals (the replay's output minus the log's, in the same
unconstrained coordinates) from the same start:

- optimistix Levenberg-Marquardt (QR) and Gauss-Newton, to convergence (rtol 1e-8);
- optax Adam (learning rate 0.05, gradient of the mean squared residual) and optax L-BFGS
  with its zoom line search, for a fixed number of steps in one ``lax.scan`` (each step
  one ``jax.value_and_grad``; L-BFGS adds its line search).

Each is compiled, then timed (best and median of REPEATS runs, interleaved); the error of R
and discharge from the truth, the RMSE and the number of steps are recorded. Last, the
whole ``smcjax.identify`` call as a user makes it (compile included) in a fresh process.
Writes benchmarks/results/identify.json and identify.md.
"""

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx

import smcjax as sj
from smcjax._identify import ExperimentLog
from smcjax._identify.fit import _build_problem

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests" / "identify"))
from identify_logs import TANK_TRUTH, tank_log, tank_scenario  # noqa: E402

REPEATS = 5
ADAM_STEPS = (500, 2000)
LBFGS_STEPS = (50, 200)


def _problem():
    t, u, y, _ = tank_log(seed=11, duration=300.0, jitter=0.005)
    log = ExperimentLog(t=t, u=u, y=y, columns=("t", "u", "y"), kind="columns")
    scenario = sj.scenario_from_dict(tank_scenario())
    problem, z0, *_ = _build_problem(scenario, log, "R,discharge", None, False, False, ())
    return problem, z0, log


def least_squares_solver(solver):
    def run(problem, z0):
        solution = optx.least_squares(
            lambda z, _: problem.residuals(problem.to_theta(z)),
            solver,
            z0,
            max_steps=500,
            throw=False,
        )
        return solution.value, solution.stats["num_steps"]

    return jax.jit(run)


def optax_solver(transformation, steps):
    def run(problem, z0):
        def loss(z):
            r = problem.residuals(problem.to_theta(z))
            return jnp.mean(r**2)

        value_and_grad = jax.value_and_grad(loss)

        def step(carry, _):
            z, state = carry
            value, grad = value_and_grad(z)
            updates, state = transformation.update(
                grad, state, z, value=value, grad=grad, value_fn=loss
            )
            return (optax.apply_updates(z, updates), state), None

        (z, _), _ = jax.lax.scan(step, (z0, transformation.init(z0)), None, length=steps)
        return z, jnp.asarray(steps)

    return jax.jit(run)


def measure(label, fn, problem, z0):
    start = time.perf_counter()
    compiled = fn.lower(problem, z0).compile()
    compile_s = time.perf_counter() - start
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        z, steps = jax.block_until_ready(compiled(problem, z0))
        times.append(time.perf_counter() - start)
    theta = np.asarray(problem.to_theta(z))
    residuals = np.asarray(problem.residuals(jnp.asarray(theta)))
    errors = {
        name: 100.0 * (theta[i] - TANK_TRUTH[name]) / TANK_TRUTH[name]
        for i, name in enumerate(problem.names)
    }
    return {
        "solver": label,
        "steps": int(steps),
        "compile_s": compile_s,
        "run_best_s": min(times),
        "run_median_s": float(np.median(times)),
        "error_percent": errors,
        "rmse_cm": float(np.sqrt(np.mean(residuals**2))),
    }


WHOLE_CALL = """
import json, sys, time
start = time.perf_counter()
import smcjax as sj
from smcjax._identify import ExperimentLog
sys.path.insert(0, {tests!r})
from identify_logs import tank_log, tank_scenario
t, u, y, _ = tank_log(seed=11, duration=300.0, jitter=0.005)
log = ExperimentLog(t=t, u=u, y=y, columns=("t", "u", "y"), kind="columns")
ready = time.perf_counter()
result = sj.identify(sj.scenario_from_dict(tank_scenario()), log, "R,discharge")
end = time.perf_counter()
print(json.dumps({{"import_and_log_s": ready - start, "identify_s": end - ready,
                  "timing": result.timing, "params": result.params, "stderr": result.stderr,
                  "iterations": result.iterations, "rmse": result.rmse}}))
"""


def whole_call():
    code = WHOLE_CALL.format(tests=str(HERE.parent / "tests" / "identify"))
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    problem, z0, log = _problem()
    rows = [
        measure("optimistix LevenbergMarquardt", least_squares_solver(
            optx.LevenbergMarquardt(rtol=1e-8, atol=1e-10)), problem, z0),
        measure("optimistix GaussNewton", least_squares_solver(
            optx.GaussNewton(rtol=1e-8, atol=1e-10)), problem, z0),
    ]  # fmt: skip
    for steps in ADAM_STEPS:
        rows.append(
            measure(f"optax adam lr 0.05, {steps} steps", optax_solver(optax.adam(0.05), steps),
                    problem, z0)
        )  # fmt: skip
    for steps in LBFGS_STEPS:
        rows.append(
            measure(f"optax lbfgs, {steps} steps", optax_solver(optax.lbfgs(), steps), problem, z0)
        )
    whole = whole_call()
    result = {
        "device": jax.devices()[0].device_kind,
        "platform": platform.platform(),
        "cores": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "samples": len(log),
        "substeps": int(np.count_nonzero(np.asarray(problem.schedule.h))),
        "truth": TANK_TRUTH,
        "solvers": rows,
        "identify_call": whole,
    }
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "identify.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        f"Device: {result['device']}; {result['cores']} cores, 1-minute load average "
        f"{result['load_average_1min']:.1f}. Tank log of {result['samples']} samples (300 s), "
        f"{result['substeps']} RK4 substeps per replay; truth R = 18.4, discharge = 61, start "
        "17.5, 55.",
        "",
        "| solver | steps | compile [s] | run best [s] | run median [s] | R error [%] | "
        "discharge error [%] | RMSE [cm] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        e = row["error_percent"]
        lines.append(
            f"| {row['solver']} | {row['steps']} | {row['compile_s']:.2f} | "
            f"{row['run_best_s']:.3f} | {row['run_median_s']:.3f} | {e['R']:+.4f} | "
            f"{e['discharge']:+.4f} | {row['rmse_cm']:.5f} |"
        )
    timing = whole["timing"]
    lines += [
        "",
        "The whole `smcjax.identify` call in a fresh process (no compilation cache): "
        f"{whole['identify_s']:.2f} s (compile {timing['compile_s']:.2f} s, run "
        f"{timing['run_s']:.2f} s, {whole['iterations']} iterations), after "
        f"{whole['import_and_log_s']:.2f} s of imports and log synthesis; R = "
        f"{whole['params']['R']:.4f} +- {whole['stderr']['R']:.4f}, discharge = "
        f"{whole['params']['discharge']:.4f} +- {whole['stderr']['discharge']:.4f}.",
    ]
    (out / "identify.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
