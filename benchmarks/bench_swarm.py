"""Swarm-rollout throughput of the JAX hot path against the reference implementations.

Benchmark 1 (50 particles, the Van der Pol PID-SMC scenario, T = 10 s, dt = 0.01 s):
particle-steps per second of ``smcjax.swarm_cost`` (jitted, warm, timed after
``block_until_ready``) against (a) the hand-written Numba kernel, (b) the NumPy loop vectorised
over particles, (c1) the per-particle pure-Python loop driven by pyswarms' ``GlobalBestPSO``
and (c2) per-particle ``scipy.integrate.solve_ivp`` (RK45). (c1) and (c2) are timed on a few
particles and extrapolated to the swarm (their cost is linear in the particle count). The
implementations are timed round-robin, so that the load of a shared machine hits them alike.
A profile section times what the JAX formulation costs (the core's own pieces in an ISE-only
scan, and a hand-written JAX scan) with each loop compiled as one function (smcjax's default)
and, in a subprocess, with XLA's default of one kernel per fused operation.

Benchmark 3: throughput from 10 to 10,000 particles and for horizons of 1 s to 100 s
(dt fixed) for JAX and Numba, a log-log plot, and the peak-RSS increase of one cost evaluation
at 10,000 particles, measured in a fresh subprocess per engine.

Everything runs pinned to one CPU (single-threaded comparison; XLA sizes its thread pool from
the affinity mask); a subprocess repeats the 50- and 10,000-particle points on all cores, with
Numba's ``prange`` kernel. Results: ``results/swarm.json``, ``results/swarm.md`` and
``results/swarm_scaling.png``.

Run ``python benchmarks/bench_swarm.py`` (about 5 minutes; ``--quick`` for a smoke run).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SCENARIO = ROOT / "examples" / "van_der_pol_tracking.toml"
sys.path.insert(0, str(HERE))

SWARM_SIZE = 50
SCALING_PARTICLES = (10, 30, 100, 300, 1000, 3000, 10000)
SCALING_HORIZONS = (1.0, 3.0, 10.0, 30.0, 100.0)
HORIZON_PARTICLES = (50, 1000)
MEMORY_PARTICLES = 10000
PYTHON_PARTICLES = 5  # (c1) particles actually timed
# XLA's own small-loop threshold (1 KiB): the profile's subprocess runs the thunk runtime's
# one-kernel-per-fusion loops, as JAX does without smcjax's setting (smcjax._xla_flags).
XLA_DEFAULT_LOOPS = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1024"
SCIPY_PARTICLES = 3  # (c2) particles actually timed


# ---------------------------------------------------------------------------------------------
# Small helpers (no heavy imports at module level: the CPU affinity is set first).
# ---------------------------------------------------------------------------------------------


def _import_smcjax():
    """Import smcjax and make sure float64 is on before any array is created.

    ``import smcjax`` alone is lazy and does not enable x64: a ``jnp.asarray`` made before the
    first use of an smcjax name is float32, and a float32 gains array passed to ``swarm_cost``
    gives costs of float32-rounded gains (2e-7 relative off on this benchmark's gains).
    """
    try:
        import smcjax
    except ImportError:  # running from a checkout without an installed package
        sys.path.insert(0, str(ROOT / "src"))
        import smcjax
    smcjax.load_scenario  # noqa: B018  (the lazy attribute import enables float64)
    import jax

    if not jax.config.read("jax_enable_x64"):
        raise RuntimeError("smcjax did not enable float64 in JAX")
    return smcjax


def _device_array(a):
    import jax
    import jax.numpy as jnp

    return jax.device_put(jnp.asarray(a, dtype=jnp.float64))


_CPUS_ENV = "BENCH_SWARM_CPUS"


def _set_affinity(pin: bool) -> int | None:
    """Pin this process (and the threads it starts later) to one CPU, or undo an inherited pin.

    The CPU set found at the first call is kept in an environment variable, so that an
    unpinned subprocess of a pinned benchmark gets all CPUs back.
    """
    if not hasattr(os, "sched_setaffinity"):
        return None
    if _CPUS_ENV not in os.environ:
        os.environ[_CPUS_ENV] = ",".join(str(c) for c in sorted(os.sched_getaffinity(0)))
    cpus = {int(c) for c in os.environ[_CPUS_ENV].split(",")}
    if not pin:
        os.sched_setaffinity(0, cpus)
        return None
    cpu = max(cpus)
    os.sched_setaffinity(0, {cpu})
    return cpu


def _summary(timing: dict, work: float) -> dict:
    """Statistics of repeated runs (``timing`` from :func:`_round_robin`) of ``work``
    particle-steps each: wall-clock (``time.perf_counter``) best / median / quartiles, and the
    median process CPU time, which a shared machine's other processes do not inflate."""
    ordered = sorted(timing["wall"])
    cpu = statistics.median(timing["cpu"])
    n = len(ordered)
    q1 = ordered[(n - 1) // 4]
    q3 = ordered[(3 * (n - 1) + 3) // 4]
    return {
        "cpu_median_s": cpu,
        "throughput_cpu_median": work / cpu,
        "cpu_over_wall_median": cpu / statistics.median(ordered),
        "repeats": n,
        "best_s": ordered[0],
        "median_s": statistics.median(ordered),
        "q1_s": q1,
        "q3_s": q3,
        "max_s": ordered[-1],
        "throughput_best": work / ordered[0],
        "throughput_median": work / statistics.median(ordered),
        "spread_iqr_over_median": (q3 - q1) / statistics.median(ordered),
    }


def _round_robin(functions: dict, repeats: dict, budget_s: float | None = None) -> dict:
    """Time each function ``repeats[name]`` times, interleaved.

    Returns name -> {"wall": [s, ...], "cpu": [s, ...]} (process CPU time of each run).
    """
    times = {name: {"wall": [], "cpu": []} for name in functions}
    start = time.perf_counter()
    rounds = max(repeats.values())
    for r in range(rounds):
        for name, fn in functions.items():
            if r < repeats[name]:
                c0 = time.process_time()
                t0 = time.perf_counter()
                fn()
                times[name]["wall"].append(time.perf_counter() - t0)
                times[name]["cpu"].append(time.process_time() - c0)
        if budget_s is not None and time.perf_counter() - start > budget_s and r >= 2:
            break
    return times


def _repeats_for(seconds_per_call: float, target_s: float = 0.6, lo: int = 3, hi: int = 15):
    return int(min(hi, max(lo, round(target_s / max(seconds_per_call, 1e-9)))))


def _machine_info(pinned_cpu) -> dict:
    import jax
    import jaxlib
    import numba
    import numpy
    import pyswarms
    import scipy

    model = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu_model": model,
        "logical_cpus": os.cpu_count(),
        "pinned_to_cpu": pinned_cpu,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "numba": numba.__version__,
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
        "jax_devices": [str(d) for d in jax.devices()],
        "scipy": scipy.__version__,
        "pyswarms": pyswarms.__version__,
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "load_average_at_start": os.getloadavg() if hasattr(os, "getloadavg") else None,
    }


def _jax_cost(sj, horizon: float | None = None):
    scenario = sj.load_scenario(SCENARIO)
    if horizon is not None:
        scenario = scenario.replace(t1=horizon)
    return sj.swarm_cost(scenario, names=("Kp", "Ki", "Kd", "k", "ksc"), objective="ise")


# ---------------------------------------------------------------------------------------------
# Diagnostic JAX formulations for the profile section.
# ---------------------------------------------------------------------------------------------


def _lean_core_scan(sj):
    """The core's own closed loop (``ClosedLoop.vector_field``, ``rk4_step``) in a scan that
    carries only (z, ISE, alive): what the core costs without its metrics and records."""
    import jax
    import jax.numpy as jnp

    from smcjax._sim.solvers import rk4_step

    system, params, x0, config = sj.build_closed_loop(sj.load_scenario(SCENARIO))
    dt, n_steps, threshold = config.dt, config.num_steps, config.divergence_threshold

    def one(vector):
        gains = dict(zip(("Kp", "Ki", "Kd", "k", "ksc"), vector, strict=True))

        def field(t, z):
            return system.vector_field(t, z, gains, params)

        def body(carry, n):
            z, acc, alive = carry
            t = n * dt
            z_new = rk4_step(field, t, z, dt, field(t, z))
            e0 = system.reference(t)[0] - z[0]
            e1 = system.reference(t + dt)[0] - z_new[0]
            ok = alive & jnp.all(jnp.abs(z_new) <= threshold)
            acc = jnp.where(ok, acc + 0.5 * (e0 * e0 + e1 * e1), acc)
            return (jnp.where(ok, z_new, z), acc, ok), None

        z0 = jnp.array([x0[0], x0[1], 0.0])
        init = (z0, jnp.asarray(0.0), jnp.asarray(True))
        (_, acc, alive), _ = jax.lax.scan(body, init, jnp.arange(n_steps))
        return jnp.where(alive, dt * acc, jnp.inf)

    return jax.jit(jax.vmap(one))


def _handwritten_scan(setup, layout: str):
    """A minimal JAX scan with the baselines' arithmetic and the time-only signals precomputed
    as the scan's xs; ``layout`` "aos": a vmapped per-particle (3,) state (the core's layout),
    "soa": three (P,) arrays (the Numba kernel's layout)."""
    import jax
    import jax.numpy as jnp
    from _baselines import signal_table

    table = jnp.asarray(signal_table(setup))
    dt, half, dt6 = setup.dt, 0.5 * setup.dt, setup.dt / 6.0
    alpha_is_half = setup.alpha == 0.5
    big = setup.blowup

    def rhs(x1, x2, integ, sig, gains):
        r, rd, rdd, dist = sig
        kp, ki, kd, kk, ksc = gains
        e = r - x1
        ed = rd - x2
        s = kp * e + ki * integ + kd * ed
        sat = jnp.clip(s / setup.phi, -1.0, 1.0)
        power = jnp.sqrt(jnp.abs(s)) if alpha_is_half else jnp.abs(s) ** setup.alpha
        reach = ki * e + kp * ed + kk * s + ksc * power * sat
        drift = -2.0 * x1 + 3.0 * (1.0 - x1 * x1) * x2
        u_raw = rdd + reach / kd - drift
        u = jnp.clip(u_raw, -setup.u_limit, setup.u_limit)
        return x2, drift + u + dist, jnp.where(e * (u_raw - u) > 0.0, 0.0, e)

    def step(x1, x2, integ, row, gains):
        sa, sb, sc = row[0:4], row[4:8], row[8:12]
        a = rhs(x1, x2, integ, sa, gains)
        b = rhs(x1 + half * a[0], x2 + half * a[1], integ + half * a[2], sb, gains)
        c = rhs(x1 + half * b[0], x2 + half * b[1], integ + half * b[2], sb, gains)
        d = rhs(x1 + dt * c[0], x2 + dt * c[1], integ + dt * c[2], sc, gains)
        new = tuple(
            v + dt6 * (a[i] + 2.0 * b[i] + 2.0 * c[i] + d[i])
            for i, v in enumerate((x1, x2, integ))
        )
        e0, e1 = row[0] - x1, row[12] - new[0]
        return new, 0.5 * (e0 * e0 + e1 * e1)

    def advance(carry, row, gains):
        x1, x2, integ, acc, alive = carry
        (n1, n2, ni), inc = step(x1, x2, integ, row, gains)
        ok = alive & (jnp.abs(n1) <= big) & (jnp.abs(n2) <= big) & (jnp.abs(ni) <= big)
        keep = (jnp.where(ok, n1, x1), jnp.where(ok, n2, x2), jnp.where(ok, ni, integ))
        return (*keep, jnp.where(ok, acc + inc, acc), ok), None

    def run(init, gains):
        (_, _, _, acc, alive), _ = jax.lax.scan(
            lambda carry, row: advance(carry, row, gains), init, table
        )
        return jnp.where(alive, dt * acc, jnp.inf)

    if layout == "soa":

        def swarm(g):
            n = g.shape[0]
            init = (
                jnp.full(n, setup.x0[0]),
                jnp.full(n, setup.x0[1]),
                jnp.zeros(n),
                jnp.zeros(n),
                jnp.ones(n, dtype=bool),
            )
            return run(init, tuple(g[:, j] for j in range(5)))

        return jax.jit(swarm)

    def one(vector):
        init = (
            jnp.asarray(setup.x0[0]),
            jnp.asarray(setup.x0[1]),
            jnp.asarray(0.0),
            jnp.asarray(0.0),
            jnp.asarray(True),
        )
        return run(init, tuple(vector[j] for j in range(5)))

    return jax.jit(jax.vmap(one))


# ---------------------------------------------------------------------------------------------
# Benchmark 1: 50 particles.
# ---------------------------------------------------------------------------------------------


def bench_swarm_throughput(sj, quick: bool) -> dict:
    import _baselines as bl
    import numpy as np
    import pyswarms

    setup = bl.DEFAULT_SETUP
    n_steps = setup.n_steps
    gains = bl.random_gains(SWARM_SIZE, seed=0)
    gains_device = _device_array(gains)
    py_gains = gains[:PYTHON_PARTICLES]
    sp_gains = gains[:SCIPY_PARTICLES]

    cost = _jax_cost(sj)
    t0 = time.perf_counter()
    jax_costs = np.asarray(cost(gains_device).block_until_ready())
    jax_compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    numba_costs = bl.numba_swarm_cost(gains)
    bl.numba_swarm_cost(gains, force_pow=True)
    numba_compile_s = time.perf_counter() - t0

    lo = np.array([bl.TUNING_BOUNDS[n][0] for n in bl.GAIN_NAMES])
    hi = np.array([bl.TUNING_BOUNDS[n][1] for n in bl.GAIN_NAMES])

    def pyswarms_iteration():
        # One GlobalBestPSO iteration = one objective call on the whole (P, 5) swarm.
        optimizer = pyswarms.single.GlobalBestPSO(
            n_particles=PYTHON_PARTICLES,
            dimensions=5,
            options={"c1": 1.49445, "c2": 1.49445, "w": 0.729},
            bounds=(lo, hi),
            init_pos=py_gains.copy(),
        )
        optimizer.optimize(bl.pyswarms_objective, iters=1, verbose=False)

    functions = {
        "jax": lambda: cost(gains_device).block_until_ready(),
        "numba": lambda: bl.numba_swarm_cost(gains),
        "numba_libm_pow": lambda: bl.numba_swarm_cost(gains, force_pow=True),
        "numpy": lambda: bl.numpy_swarm_cost(gains),
        "python_pyswarms": pyswarms_iteration,
        "scipy_rk45": lambda: bl.scipy_swarm_cost(sp_gains),
    }
    many = 8 if quick else 25
    repeats = {
        "jax": many,
        "numba": many,
        "numba_libm_pow": many,
        "numpy": 3 if quick else 7,
        "python_pyswarms": 2 if quick else 3,
        "scipy_rk45": 1 if quick else 2,
    }
    times = _round_robin(functions, repeats)
    particles = {
        "jax": SWARM_SIZE,
        "numba": SWARM_SIZE,
        "numba_libm_pow": SWARM_SIZE,
        "numpy": SWARM_SIZE,
        "python_pyswarms": PYTHON_PARTICLES,
        "scipy_rk45": SCIPY_PARTICLES,
    }
    rows = {}
    for name, ts in times.items():
        row = _summary(ts, particles[name] * n_steps)
        row["particles_timed"] = particles[name]
        row["extrapolated"] = particles[name] != SWARM_SIZE
        row["swarm_time_s_best"] = row["best_s"] * SWARM_SIZE / particles[name]
        rows[name] = row
    rows["jax"]["compile_s"] = jax_compile_s
    rows["numba"]["compile_s"] = numba_compile_s

    # Agreement on the benchmark's own gains.
    numpy_costs = bl.numpy_swarm_cost(gains)
    sensitivity = bl.rounding_sensitivity(gains)
    well = sensitivity < 1e-11
    rk4_unstable = bl.surface_pole_step(gains) > bl.RK4_REAL_STABILITY_LIMIT
    rel_jax = bl.relative_difference(jax_costs, numpy_costs)
    python_costs = bl.python_swarm_cost(py_gains)
    scipy_costs = bl.scipy_swarm_cost(sp_gains)
    fine_costs = bl.numba_swarm_cost(sp_gains, setup.replace(dt=setup.dt / 10))
    agreement = {
        "numba_vs_numpy_max_rel": float(np.max(bl.relative_difference(numba_costs, numpy_costs))),
        "python_vs_numpy_max_rel": float(
            np.max(bl.relative_difference(python_costs, numpy_costs[:PYTHON_PARTICLES]))
        ),
        "jax_vs_numpy_max_rel_well_conditioned": float(np.max(rel_jax[well])),
        "n_well_conditioned": int(well.sum()),
        "n_ill_conditioned": int((~well).sum()),
        "jax_vs_numpy_max_rel_ill_conditioned": float(np.max(rel_jax[~well]))
        if (~well).any()
        else 0.0,
        "ill_conditioned_max_rounding_sensitivity": float(np.max(sensitivity[~well]))
        if (~well).any()
        else 0.0,
        "n_rk4_unstable_surface": int(np.sum(rk4_unstable)),
        "n_ill_conditioned_and_rk4_unstable": int(np.sum(~well & rk4_unstable)),
        "scipy_rk45_vs_rk4_rel": [
            float(v) for v in bl.relative_difference(scipy_costs, numpy_costs[:SCIPY_PARTICLES])
        ],
        # Which of the two is converged: RK4 with a ten times smaller step.
        "rk4_dt_1e-3_vs_rk45_rel": [
            float(v) for v in bl.relative_difference(fine_costs, scipy_costs)
        ],
        "rk4_dt_1e-3_vs_rk4_rel": [
            float(v) for v in bl.relative_difference(fine_costs, numpy_costs[:SCIPY_PARTICLES])
        ],
        "thesis_gains": {
            "numpy": float(bl.numpy_swarm_cost(bl.THESIS_GAINS)[0]),
            "jax": float(np.asarray(cost(_device_array([bl.THESIS_GAINS])))[0]),
            "scipy_rk45": float(bl.scipy_swarm_cost(bl.THESIS_GAINS)[0]),
        },
    }
    agreement["per_particle"] = {
        "gains": gains.tolist(),
        "numpy": numpy_costs.tolist(),
        "jax": jax_costs.tolist(),
        "rounding_sensitivity": sensitivity.tolist(),
    }
    th = agreement["thesis_gains"]
    # Trajectory of the thesis's gains: smcjax.simulate against the NumPy reference.
    system, params, x0, config = sj.build_closed_loop(sj.load_scenario(SCENARIO))
    thesis = dict(zip(bl.GAIN_NAMES, bl.THESIS_GAINS, strict=True))
    sol = sj.simulate(system, thesis, params, x0, config)
    got = np.column_stack([np.asarray(sol.states), np.asarray(sol.controller_state)])
    expected = bl.vdp_reference_trajectory(bl.THESIS_GAINS)
    th["trajectory_max_abs_diff_over_max_abs"] = [
        float(v) for v in np.max(np.abs(got - expected), axis=0) / np.max(np.abs(expected), axis=0)
    ]
    th["jax_vs_numpy_rel"] = float(bl.relative_difference(th["jax"], th["numpy"]))
    th["scipy_vs_rk4_rel"] = float(bl.relative_difference(th["scipy_rk45"], th["numpy"]))

    jax_best = rows["jax"]["throughput_best"]
    jax_median = rows["jax"]["throughput_median"]
    ratios = {
        f"jax/{name}": {
            "best": jax_best / rows[name]["throughput_best"],
            "median": jax_median / rows[name]["throughput_median"],
            "cpu_median": rows["jax"]["throughput_cpu_median"]
            / rows[name]["throughput_cpu_median"],
        }
        for name in rows
        if name != "jax"
    }
    return {
        "particles": SWARM_SIZE,
        "steps": n_steps,
        "rows": rows,
        "ratios": ratios,
        "target_jax_over_numba": 0.5,
        "target_met": ratios["jax/numba"]["best"] >= 0.5,
        "agreement": agreement,
    }


def bench_profile(sj, quick: bool) -> dict:
    """What the JAX formulation costs at 50 particles (round-robin with Numba), under the XLA
    settings of this process: the main run compiles each loop whole (smcjax's default), the
    ``--probe-profile`` subprocess runs XLA's default, one kernel per fused operation."""
    import _baselines as bl
    import jax

    setup = bl.DEFAULT_SETUP
    gains = bl.random_gains(SWARM_SIZE, seed=0)
    gains_device = _device_array(gains)
    reference = bl.numpy_swarm_cost(gains)
    well = bl.rounding_sensitivity(gains) < 1e-11
    variants = {
        "core swarm_cost": _jax_cost(sj),
        "core pieces, ISE-only scan": _lean_core_scan(sj),
        "hand-written aos, table xs": _handwritten_scan(setup, "aos"),
        "hand-written soa, table xs": _handwritten_scan(setup, "soa"),
    }
    functions, compile_s, max_rel = {}, {}, {}
    for name, fn in variants.items():
        t0 = time.perf_counter()
        out = fn(gains_device).block_until_ready()
        compile_s[name] = time.perf_counter() - t0
        max_rel[name] = float(bl.relative_difference(out, reference)[well].max())
        functions[name] = (lambda f: lambda: f(gains_device).block_until_ready())(fn)
    functions["numba"] = lambda: bl.numba_swarm_cost(gains)
    many = 6 if quick else 20
    times = _round_robin(functions, dict.fromkeys(functions, many))
    work = SWARM_SIZE * setup.n_steps
    numba = _summary(times["numba"], work)
    rows = {}
    for name, ts in times.items():
        row = _summary(ts, work)
        row["ratio_to_numba_best"] = numba["best_s"] / row["best_s"]
        row["ratio_to_numba_cpu_median"] = numba["cpu_median_s"] / row["cpu_median_s"]
        if name in compile_s:
            row["compile_s"] = compile_s[name]
            row["max_rel_vs_numpy_well_conditioned"] = max_rel[name]
        rows[name] = row
    # Per-particle-step work that XLA's cost model sees in one loop iteration, and whether
    # the loop was compiled as one function (XLA's "small call").
    analysis = {}
    for name, fn in variants.items():
        try:
            compiled = jax.jit(fn).lower(gains_device).compile()
            ca = compiled.cost_analysis()
            ca = ca[0] if isinstance(ca, list) else ca
            text = compiled.as_text()
            analysis[name] = {
                "flops_per_particle_step": float(ca.get("flops", float("nan"))) / SWARM_SIZE,
                "bytes_per_particle_step": float(ca.get("bytes accessed", float("nan")))
                / SWARM_SIZE,
                "hlo_divides": text.count(" divide("),
                "hlo_selects": text.count(" select("),
                "hlo_concatenates": text.count(" concatenate("),
                "hlo_fusions": text.count(" fusion("),
                "loop_compiled_whole": 'xla_cpu_small_call="true"' in text,
            }
        except Exception as exc:  # cost analysis is best effort across jax versions
            analysis[name] = {"error": repr(exc)}
    # Fixed per-step cost of the core's scan: one particle.
    one = _device_array(gains[:1])
    core = variants["core swarm_cost"]
    core(one).block_until_ready()
    single = _round_robin({"core": lambda: core(one).block_until_ready()}, {"core": many})
    return {
        "particles": SWARM_SIZE,
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "rows": rows,
        "xla_cost_analysis": analysis,
        "core_us_per_step_at_1_particle": 1e6 * min(single["core"]["wall"]) / setup.n_steps,
    }


# ---------------------------------------------------------------------------------------------
# Benchmark 3: scaling and memory.
# ---------------------------------------------------------------------------------------------


def _time_pair(jax_fn, numba_fn, work: float, quick: bool) -> dict:
    t0 = time.perf_counter()
    jax_fn()
    compile_s = time.perf_counter() - t0
    numba_fn()
    t0 = time.perf_counter()
    jax_fn()
    jax_once = time.perf_counter() - t0
    t0 = time.perf_counter()
    numba_fn()
    numba_once = time.perf_counter() - t0
    target = 0.2 if quick else 0.6
    repeats = {
        "jax": _repeats_for(jax_once, target),
        "numba": _repeats_for(numba_once, target),
    }
    times = _round_robin({"jax": jax_fn, "numba": numba_fn}, repeats)
    out = {name: _summary(ts, work) for name, ts in times.items()}
    out["jax"]["compile_s"] = compile_s
    return out


def bench_scaling(sj, quick: bool) -> dict:
    import _baselines as bl

    particles = SCALING_PARTICLES[:5] if quick else SCALING_PARTICLES
    horizons = SCALING_HORIZONS[:3] if quick else SCALING_HORIZONS
    horizon_particles = HORIZON_PARTICLES[:1] if quick else HORIZON_PARTICLES
    cost = _jax_cost(sj)
    by_particles = []
    for p in particles:
        g = bl.random_gains(p, seed=p)
        gd = _device_array(g)
        res = _time_pair(
            lambda gd=gd: cost(gd).block_until_ready(),
            lambda g=g: bl.numba_swarm_cost(g),
            p * bl.DEFAULT_SETUP.n_steps,
            quick,
        )
        by_particles.append({"particles": p, "horizon_s": bl.DEFAULT_SETUP.t1, **res})
        print(
            f"  P={p:6d}: jax {res['jax']['throughput_best']:.3e}  "
            f"numba {res['numba']['throughput_best']:.3e} particle-steps/s",
            flush=True,
        )
    by_horizon = []
    for t1 in horizons:
        setup = bl.DEFAULT_SETUP.replace(t1=t1)
        cost_t = _jax_cost(sj, horizon=t1)
        for p in horizon_particles:
            g = bl.random_gains(p, seed=p)
            gd = _device_array(g)
            res = _time_pair(
                lambda gd=gd, c=cost_t: c(gd).block_until_ready(),
                lambda g=g, s=setup: bl.numba_swarm_cost(g, s),
                p * setup.n_steps,
                quick,
            )
            by_horizon.append({"particles": p, "horizon_s": t1, "steps": setup.n_steps, **res})
            print(
                f"  T={t1:5.0f} s, P={p:5d}: jax {res['jax']['throughput_best']:.3e}  "
                f"numba {res['numba']['throughput_best']:.3e} particle-steps/s",
                flush=True,
            )
    return {"by_particles": by_particles, "by_horizon": by_horizon}


def _current_rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _hwm_bytes() -> int | None:
    """The kernel's peak-RSS mark of this process (VmHWM), or None where unavailable."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _reset_hwm() -> bool:
    """Reset VmHWM to the current RSS (Linux ``clear_refs`` 5); False where not allowed."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


class _RssSampler:
    """Samples the current RSS in a thread; ``peak`` is the largest value seen."""

    def __init__(self, interval_s: float = 0.0005):
        self.interval_s = interval_s
        self.peak = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.is_set():
            self.peak = max(self.peak, _current_rss_bytes())
            time.sleep(self.interval_s)

    def __enter__(self):
        self.peak = _current_rss_bytes()
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, _current_rss_bytes())


def _peak_increase(run) -> dict:
    """Peak-RSS increase of ``run()`` over the RSS just before it.

    ``getrusage``'s ``ru_maxrss`` is not used: Linux carries the parent's high-water mark
    across fork and exec, so a probe started by a large benchmark process would report the
    parent's peak. VmHWM reset through ``clear_refs`` measures this call alone; a sampling
    thread backs it up where the reset is not allowed.
    """
    import gc

    gc.collect()
    before = _current_rss_bytes()
    exact = _reset_hwm()
    with _RssSampler() as sampler:
        run()
    hwm = _hwm_bytes() if exact else None
    peak = max(sampler.peak, hwm or 0)
    return {
        "rss_before_bytes": before,
        "peak_increase_bytes": peak - before,
        "method": "VmHWM after clear_refs" if exact else "sampled /proc/self/statm",
        "sampled_peak_increase_bytes": sampler.peak - before,
    }


def probe_memory(engine: str, particles: int) -> dict:
    """Run in a fresh process: RSS increase of one cost evaluation of ``particles``."""
    import _baselines as bl
    import numpy as np

    gains = bl.random_gains(particles, seed=1)
    if engine == "jax":
        sj = _import_smcjax()
        cost = _jax_cost(sj)
        gd = _device_array(gains)

        def run():
            return np.asarray(cost(gd).block_until_ready())

    elif engine == "numba":

        def run():
            return bl.numba_swarm_cost(gains)

    else:
        raise ValueError(engine)
    out = {
        "engine": engine,
        "particles": particles,
        "first_call": _peak_increase(run),  # includes compilation
        "warm_call": _peak_increase(run),
        "getrusage_ru_maxrss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
    }
    if engine == "jax":
        try:
            import jax

            mem = jax.jit(lambda g: cost(g)).lower(gd).compile().memory_analysis()
            out["xla_temp_bytes"] = int(mem.temp_size_in_bytes)
            out["xla_argument_bytes"] = int(mem.argument_size_in_bytes)
            out["xla_output_bytes"] = int(mem.output_size_in_bytes)
        except Exception as exc:  # best effort
            out["xla_memory_analysis_error"] = repr(exc)
    return out


def probe_all_cores(quick: bool) -> dict:
    """Run in a fresh, unpinned process: JAX and the prange kernel on every CPU."""
    import _baselines as bl

    sj = _import_smcjax()
    cost = _jax_cost(sj)
    out = {"cpus": sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None}
    for p in (SWARM_SIZE, MEMORY_PARTICLES):
        g = bl.random_gains(p, seed=0)
        gd = _device_array(g)
        fns = {
            "jax": lambda gd=gd: cost(gd).block_until_ready(),
            "numba_prange": lambda g=g: bl.numba_swarm_cost_parallel(g),
            "numba": lambda g=g: bl.numba_swarm_cost(g),
        }
        for fn in fns.values():
            fn()
        reps = 5 if quick else (15 if p == SWARM_SIZE else 4)
        times = _round_robin(fns, dict.fromkeys(fns, reps))
        out[str(p)] = {k: _summary(v, p * bl.DEFAULT_SETUP.n_steps) for k, v in times.items()}
        out[str(p)]["prange_equals_serial"] = bool(
            (bl.numba_swarm_cost_parallel(g) == bl.numba_swarm_cost(g)).all()
        )
    return out


def _subprocess_json(args: list[str], pin: bool, timeout: float, env: dict | None = None) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), *args]
    if not pin:
        cmd.append("--no-pin")
    full_env = {**os.environ, **(env or {})}
    proc = subprocess.run(
        cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=full_env
    )
    if proc.returncode != 0:
        return {"error": proc.stderr[-2000:]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------------------------------------
# Reporting.
# ---------------------------------------------------------------------------------------------


def plot_scaling(scaling: dict, path: Path) -> None:
    """Log-log throughput plots: markers the best wall-clock run, thin lines the median
    process CPU time (the trend once other processes' load on a shared machine is removed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    engines = (("jax", "JAX smcjax.swarm_cost", "o"), ("numba", "Numba kernel (a)", "s"))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.6))
    rows = scaling["by_particles"]
    ps = [r["particles"] for r in rows]
    for k, (engine, label, marker) in enumerate(engines):
        color = f"C{k}"
        best = [r[engine]["throughput_best"] for r in rows]
        cpu = [r[engine]["throughput_cpu_median"] for r in rows]
        ax1.plot(ps, best, marker, color=color, ls="none", label=f"{label}, best wall time")
        ax1.plot(ps, cpu, "-", color=color, lw=1.2, label=f"{label}, median CPU time")
    ax1.set_xscale("log")
    ax1.set_yscale("log")
    ax1.set_xlabel("particles P")
    ax1.set_ylabel("throughput [particle-steps / s]")
    ax1.set_title("Horizon 10 s (1000 RK4 steps)")
    ax1.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=8)
    horizon_rows = scaling["by_horizon"]
    for k, p in enumerate(sorted({r["particles"] for r in horizon_rows})):
        rows_p = [r for r in horizon_rows if r["particles"] == p]
        hs = [r["horizon_s"] for r in rows_p]
        for engine, label, marker in engines:
            color = f"C{2 * k + (engine == 'numba')}"
            best = [r[engine]["throughput_best"] for r in rows_p]
            cpu = [r[engine]["throughput_cpu_median"] for r in rows_p]
            short = label.split()[0]
            ax2.plot(hs, best, marker, color=color, ls="none", label=f"{short}, P={p}, best wall")
            ax2.plot(hs, cpu, "-", color=color, lw=1.2, label=f"{short}, P={p}, median CPU")
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xlabel("horizon T [s] (dt = 0.01 s)")
    ax2.set_ylabel("throughput [particle-steps / s]")
    ax2.set_title("Horizon sweep")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=7, ncol=2)
    fig.suptitle("Van der Pol PID-SMC swarm rollout throughput, one CPU core, float64")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fmt_rate(x: float) -> str:
    return f"{x:.3g}"


def write_markdown(results: dict, path: Path) -> None:
    m = results["machine"]
    b1 = results["benchmark_1"]
    lines = [
        "# Swarm-rollout benchmark (Van der Pol PID-SMC, RK4, dt = 0.01 s, float64)",
        "",
        f"Machine: {m['cpu_model']}, {m['logical_cpus']} logical CPUs, pinned to CPU "
        f"{m['pinned_to_cpu']}; Python {m['python']}, NumPy {m['numpy']}, Numba {m['numba']}, "
        f"JAX {m['jax']}, SciPy {m['scipy']}, pyswarms {m['pyswarms']}. Load average at start "
        f"{m['load_average_at_start']}, at end {results.get('load_average_at_end')} (shared "
        "machine: the implementations were timed round-robin; best and median wall-clock "
        "times reported, and throughput by median process CPU time, which other processes do "
        "not inflate).",
        "",
        f"## Benchmark 1: {b1['particles']} particles, {b1['steps']} steps",
        "",
        "| implementation | particles timed | best [particle-steps/s] | median | IQR / median "
        "| by median CPU time | swarm time (best) [s] | JAX / this (best) | JAX / this (median) "
        "| JAX / this (CPU time) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    names = {
        "jax": "JAX `smcjax.swarm_cost`",
        "numba": "(a) Numba kernel",
        "numba_libm_pow": "(a) Numba kernel, libm pow for \\|s\\|^alpha",
        "numpy": "(b) NumPy, vectorised over particles",
        "python_pyswarms": "(c1) pure Python + pyswarms GlobalBestPSO",
        "scipy_rk45": "(c2) scipy solve_ivp RK45",
    }
    for name, row in b1["rows"].items():
        ratio = b1["ratios"].get(f"jax/{name}")
        ext = " (extrapolated)" if row["extrapolated"] else ""
        lines.append(
            f"| {names[name]} | {row['particles_timed']}{ext} | "
            f"{_fmt_rate(row['throughput_best'])} | {_fmt_rate(row['throughput_median'])} | "
            f"{row['spread_iqr_over_median']:.2f} | {_fmt_rate(row['throughput_cpu_median'])} | "
            f"{row['swarm_time_s_best']:.4g} | "
            + (
                f"{ratio['best']:.3g} | {ratio['median']:.3g} | {ratio['cpu_median']:.3g} |"
                if ratio
                else "1 | 1 | 1 |"
            )
        )
    ag = b1["agreement"]
    lines += [
        "",
        f"Target JAX / (a) >= {b1['target_jax_over_numba']}: "
        f"**{'met' if b1['target_met'] else 'not met'}** "
        f"({b1['ratios']['jax/numba']['best']:.3g} best, "
        f"{b1['ratios']['jax/numba']['median']:.3g} median, "
        f"{b1['ratios']['jax/numba']['cpu_median']:.3g} by CPU time). JAX compile (first call) "
        f"{b1['rows']['jax']['compile_s']:.2f} s.",
        "",
        "Agreement on the benchmark gains: (a) vs (b) "
        f"{ag['numba_vs_numpy_max_rel']:.1e}, (c1) vs (b) {ag['python_vs_numpy_max_rel']:.1e}; "
        f"JAX vs (b) {ag['jax_vs_numpy_max_rel_well_conditioned']:.1e} on the "
        f"{ag['n_well_conditioned']} well-conditioned vectors, up to "
        f"{ag['jax_vs_numpy_max_rel_ill_conditioned']:.1e} on the {ag['n_ill_conditioned']} "
        "ill-conditioned ones (their cost moves by up to "
        f"{ag['ill_conditioned_max_rounding_sensitivity']:.1e} under a one-ulp input change; "
        "XLA contracts multiply-adds into FMAs; "
        f"{ag['n_ill_conditioned_and_rk4_unstable']} of them, and "
        f"{ag['n_rk4_unstable_surface']} vectors in all, have the surface's fast pole beyond "
        "RK4's stability limit, |lambda| dt > 2.785). (c2) RK45 vs RK4: "
        + ", ".join(f"{v:.1e}" for v in ag["scipy_rk45_vs_rk4_rel"])
        + " (RK4 at dt/10 vs RK45: "
        + ", ".join(f"{v:.1e}" for v in ag["rk4_dt_1e-3_vs_rk45_rel"])
        + "; a large RK45-RK4 gap with a small dt/10 gap means the dt = 0.01 s RK4 cost "
        "itself is not converged for that vector)"
        + f"; thesis gains: ISE {ag['thesis_gains']['numpy']:.10e} (RK4), JAX rel. diff "
        f"{ag['thesis_gains']['jax_vs_numpy_rel']:.1e}, RK45 rel. diff "
        f"{ag['thesis_gains']['scipy_vs_rk4_rel']:.1e}; `smcjax.simulate` trajectory vs "
        "`vdp_reference_trajectory`, max |difference| / max |value| for (x1, x2, I): "
        + ", ".join(f"{v:.1e}" for v in ag["thesis_gains"]["trajectory_max_abs_diff_over_max_abs"])
        + ".",
    ]
    prof = results.get("profile")
    if prof:
        whole, per_op = prof["whole_loop"], prof["per_operation"]
        lines += [
            "",
            f"## Profile: where the time goes ({whole['particles']} particles)",
            "",
            "XLA:CPU's thunk runtime launches one kernel per fused operation (about 50 ns "
            "each), and one RK4 step of the closed loop is dozens of small fusions. smcjax "
            "lets XLA compile each rollout loop as one function instead (`smcjax._xla_flags`, "
            "docs/scaling.md). The same JAX formulations were timed in this process (loops "
            "compiled whole) and in a subprocess with XLA's default small-loop threshold "
            f"(`XLA_FLAGS={XLA_DEFAULT_LOOPS}`: one kernel per operation), each round-robin "
            "with the Numba kernel in its own process.",
            "",
            "| variant | loop compiled whole: best [particle-steps/s] | / Numba (best) "
            "| / Numba (CPU time) | compile [s] | one kernel per operation: best "
            "| / Numba (best) | / Numba (CPU time) | compile [s] |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for name, row in whole["rows"].items():
            other = per_op.get("rows", {}).get(name)
            cells = [
                name,
                _fmt_rate(row["throughput_best"]),
                f"{row['ratio_to_numba_best']:.3f}",
                f"{row['ratio_to_numba_cpu_median']:.3f}",
                f"{row.get('compile_s', float('nan')):.2f}",
            ]
            if other:
                cells += [
                    _fmt_rate(other["throughput_best"]),
                    f"{other['ratio_to_numba_best']:.3f}",
                    f"{other['ratio_to_numba_cpu_median']:.3f}",
                    f"{other.get('compile_s', float('nan')):.2f}",
                ]
            else:
                cells += ["error" if "error" in per_op else "-", "", "", ""]
            lines.append("| " + " | ".join(cells) + " |")
        per_op_step = per_op.get("core_us_per_step_at_1_particle", float("nan"))
        lines += [
            "",
            "Core scan at 1 particle (the fixed cost of one loop iteration): "
            f"{whole['core_us_per_step_at_1_particle']:.2f} us per step compiled whole, "
            f"{per_op_step:.2f} us with one kernel per operation.",
            "",
            "| variant | XLA cost model: flops / particle-step | bytes / particle-step "
            "| HLO divides | selects | concatenates | fusions (whole module) "
            "| loop compiled whole (this process / subprocess) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        per_op_analysis = per_op.get("xla_cost_analysis", {})
        for name, a in whole["xla_cost_analysis"].items():
            if "error" in a:
                continue
            sub = per_op_analysis.get(name, {}).get("loop_compiled_whole", "-")
            lines.append(
                f"| {name} | {a['flops_per_particle_step']:.0f} | "
                f"{a['bytes_per_particle_step']:.0f} | {a['hlo_divides']} | {a['hlo_selects']} "
                f"| {a['hlo_concatenates']} | {a['hlo_fusions']} "
                f"| {a['loop_compiled_whole']} / {sub} |"
            )
    sc = results["benchmark_3"]
    lines += [
        "",
        "## Benchmark 3: scaling (best of runs, particle-steps/s)",
        "",
        "| particles | horizon [s] | JAX | Numba | JAX / Numba | JAX / Numba (CPU time) "
        "| JAX compile [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in sc["by_particles"] + sc["by_horizon"]:
        j, n = r["jax"]["throughput_best"], r["numba"]["throughput_best"]
        jc, nc = r["jax"]["throughput_cpu_median"], r["numba"]["throughput_cpu_median"]
        lines.append(
            f"| {r['particles']} | {r['horizon_s']:g} | {_fmt_rate(j)} | {_fmt_rate(n)} | "
            f"{j / n:.3g} | {jc / nc:.3g} | {r['jax']['compile_s']:.2f} |"
        )
    mem = results.get("memory", {})
    if mem:
        lines += [
            "",
            f"## Peak memory at {MEMORY_PARTICLES} particles (fresh subprocess per engine)",
            "",
            "| engine | first call (compile + run) peak RSS increase [MiB] "
            "| warm call peak RSS increase [MiB] | XLA temp buffers [MiB] |",
            "|---|---|---|---|",
        ]
        for engine, r in mem.items():
            if "error" in r:
                lines.append(f"| {engine} | error | | |")
                continue
            temp = r.get("xla_temp_bytes")
            lines.append(
                f"| {engine} | {r['first_call']['peak_increase_bytes'] / 2**20:.1f} | "
                f"{r['warm_call']['peak_increase_bytes'] / 2**20:.2f} | "
                + (f"{temp / 2**20:.2f} |" if temp is not None else "- |")
            )
    allc = results.get("all_cores")
    if allc and "error" not in allc:
        lines += [
            "",
            f"## All cores (unpinned subprocess, CPUs {allc['cpus']}), best particle-steps/s",
            "",
            "| particles | JAX | Numba prange (blocks) | Numba serial | prange == serial |",
            "|---|---|---|---|---|",
        ]
        for p in (str(SWARM_SIZE), str(MEMORY_PARTICLES)):
            r = allc[p]
            lines.append(
                f"| {p} | {_fmt_rate(r['jax']['throughput_best'])} | "
                f"{_fmt_rate(r['numba_prange']['throughput_best'])} | "
                f"{_fmt_rate(r['numba']['throughput_best'])} | {r['prange_equals_serial']} |"
            )
    lines += [
        "",
        f"(c1) times {PYTHON_PARTICLES} particles through one `GlobalBestPSO.optimize` "
        f"iteration and (c2) {SCIPY_PARTICLES} particles; their swarm times are extrapolated "
        "linearly to 50 particles.",
        "",
    ]
    path.write_text("\n".join(lines))


# ---------------------------------------------------------------------------------------------


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller sweeps (smoke run)")
    parser.add_argument("--out", type=Path, default=HERE / "results")
    parser.add_argument("--no-pin", action="store_true", help="do not pin to one CPU")
    parser.add_argument("--skip-profile", action="store_true")
    parser.add_argument("--probe-memory", choices=("jax", "numba"), help=argparse.SUPPRESS)
    parser.add_argument("--probe-all-cores", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--probe-profile", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    pinned = _set_affinity(pin=not args.no_pin)
    if args.probe_memory:
        print(json.dumps(probe_memory(args.probe_memory, MEMORY_PARTICLES)))
        return 0
    if args.probe_all_cores:
        print(json.dumps(probe_all_cores(args.quick)))
        return 0
    if args.probe_profile:
        print(json.dumps(bench_profile(_import_smcjax(), args.quick)))
        return 0

    start = time.perf_counter()
    import logging

    logging.getLogger("jax._src.xla_bridge").setLevel(logging.WARNING)  # pyswarms sets INFO
    sj = _import_smcjax()
    results = {"machine": _machine_info(pinned)}
    print("benchmark 1: 50 particles", flush=True)
    results["benchmark_1"] = bench_swarm_throughput(sj, args.quick)
    for name, row in results["benchmark_1"]["rows"].items():
        print(f"  {name:16s} best {row['throughput_best']:.3e} particle-steps/s", flush=True)
    print("  ratios:", json.dumps(results["benchmark_1"]["ratios"]), flush=True)
    if not args.skip_profile:
        print("profile: JAX formulations, loops compiled whole / per operation", flush=True)
        per_op_args = ["--probe-profile", *(["--quick"] if args.quick else [])]
        results["profile"] = {
            "whole_loop": bench_profile(sj, args.quick),
            "per_operation": _subprocess_json(
                per_op_args, pin=True, timeout=600, env={"XLA_FLAGS": XLA_DEFAULT_LOOPS}
            ),
        }
        for mode, prof in results["profile"].items():
            for name, row in prof.get("rows", {}).items():
                print(f"  {mode:13s} {name:28s} {row['ratio_to_numba_best']:.3f} of Numba")
    print("benchmark 3: scaling", flush=True)
    results["benchmark_3"] = bench_scaling(sj, args.quick)
    print("memory and all-core subprocesses", flush=True)
    results["memory"] = {
        engine: _subprocess_json(["--probe-memory", engine], pin=True, timeout=300)
        for engine in ("jax", "numba")
    }
    all_core_args = ["--probe-all-cores", *(["--quick"] if args.quick else [])]
    results["all_cores"] = _subprocess_json(all_core_args, pin=False, timeout=300)
    results["load_average_at_end"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    results["wall_time_s"] = time.perf_counter() - start

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "swarm.json").write_text(json.dumps(results, indent=2))
    plot_scaling(results["benchmark_3"], args.out / "swarm_scaling.png")
    write_markdown(results, args.out / "swarm.md")
    print(f"wrote swarm.json, swarm.md, swarm_scaling.png in {results['wall_time_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
