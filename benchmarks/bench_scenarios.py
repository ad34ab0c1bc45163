"""Every example scenario's swarm cost against a hand-written Numba kernel of its closed loop.

For each ``examples/*.toml`` (and the conical tank under a robust grid of four true plants,
R and discharge +-10 % at the corners, worst case), ``smcjax.swarm_cost`` with 50 particles
(log-uniform in the scenario's tuning box, the scenario's own gains first) is timed against
the kernel of ``_scenario_kernels`` (``_baselines.numba_swarm_cost`` for the continuous Van der
Pol PID-SMC loop), round-robin in one process pinned to one CPU, best and median of several warm
calls. The costs must agree: on every vector whose kernel cost moves by less than 1e-10
relative when any gain or initial state moves by 1 or 8 ulps either way (the others are
chaotic discrete loops, where only bitwise-equal arithmetic agrees), to
:data:`AGREEMENT_RTOL`; infinite
(diverged) costs must be infinite in both. The run fails otherwise.

Profile of each compiled JAX program (XLA's cost analysis and its optimised HLO): flops and
bytes per particle-step, and per step, in the rollout loop's body, the transcendental
operations (cbrt, sqrt, sin, cos, exp, log, power, tanh), divides and selects, and whether the
loop is compiled as one function (XLA's small-while-loop call, ``smcjax._xla_flags``).

Results: ``results/scenarios.json`` and ``results/scenarios.md``. Run
``python benchmarks/bench_scenarios.py`` (a few minutes; ``--quick`` for fewer repeats).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

from bench_swarm import (  # noqa: E402  (the affinity helpers import nothing heavy)
    _import_smcjax,
    _machine_info,
    _round_robin,
    _set_affinity,
    _summary,
)

SWARM_SIZE = 50
AGREEMENT_RTOL = 1e-6
CONDITIONING_RTOL = 1e-10
ROBUST_EXAMPLE = "conical_tank_leak"
ROBUST_VARY = {"R": 0.1, "discharge": 0.1}
TARGET_RATIO = 0.5
TRANSCENDENTALS = (
    "cbrt",
    "sqrt",
    "rsqrt",
    "sine",
    "cosine",
    "exponential",
    "log",
    "power",
    "tanh",
)


def _cases():
    """(label, example path, robust vary or None), every example then the robust grid."""
    cases = [(p.stem, p, None) for p in sorted((ROOT / "examples").glob("*.toml"))]
    cases.append(
        (
            f"{ROBUST_EXAMPLE}, robust grid (4 corners)",
            ROOT / "examples" / f"{ROBUST_EXAMPLE}.toml",
            ROBUST_VARY,
        )
    )
    return cases


def _gains(doc: dict, n: int, seed: int = 0):
    import numpy as np

    bounds = doc["tuning"]["bounds"]
    names = list(bounds)
    lo = np.array([bounds[k][0] for k in names], dtype=float)
    hi = np.array([bounds[k][1] for k in names], dtype=float)
    u = np.random.default_rng(seed).random((n, len(names)))
    vectors = np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo)))
    own = doc["controller"]["gains"]
    vectors[0] = [own[k] for k in names]
    return vectors


def _ulps_moved(x, k):
    """x moved by k ulps (k > 0 up, k < 0 down)."""
    import numpy as np

    x = np.asarray(x, dtype=float)
    for _ in range(abs(k)):
        x = np.nextafter(x, np.inf if k > 0 else -np.inf)
    return x


def _numba_cost(doc: dict, path: Path, vary, x0_component: int | None = None, ulps: int = 1):
    """The kernel's cost function; with ``x0_component``, that component of x0 moved by
    ``ulps`` ulps."""
    import copy

    import _baselines as bl
    import _scenario_kernels as sk

    doc = copy.deepcopy(doc)
    if x0_component is not None:
        x0 = doc["simulation"]["x0"]
        x0[x0_component] = float(_ulps_moved(x0[x0_component], ulps))
    continuous = doc["simulation"].get("mode", "continuous") == "continuous"
    if continuous and doc["controller"]["name"] == "pid_smc":
        setup = bl.VdpSetup.from_toml(path)
        setup = setup.replace(x0=tuple(float(v) for v in doc["simulation"]["x0"]))
        return lambda g: bl.numba_swarm_cost(g, setup)
    return sk.scenario_kernel(doc, robust_vary=vary)


def _jax_cost(sj, path: Path, vary):
    import jax

    scenario = sj.load_scenario(path)
    if vary is None:
        return sj.swarm_cost(scenario), scenario
    from smcjax._spec.schema import scenario_from_dict
    from smcjax._tuning.robust import robust_cost

    data = scenario.to_dict()
    data["robust"] = {"vary": dict(vary), "aggregate": "worst"}
    robust = scenario_from_dict(data)
    return jax.jit(jax.vmap(robust_cost(robust))), robust


# The moves of each gain and x0 component that probe a cost's conditioning: a chaotic
# discrete loop's cost can happen not to move under one ulp (the tank's saturated loops: a
# vector unchanged by +1 ulp moved by 2.5e-4 under +5), so several moves are tried.
CONDITIONING_ULPS = (1, -1, 8, -8)


def _conditioning(doc, path, vary, gains):
    """The kernel's costs, and their largest relative change when any gain or any
    component of x0 moves by each of :data:`CONDITIONING_ULPS` ulps."""
    import _baselines as bl
    import numpy as np

    def each(fn):
        # The robust grid's conditioning is that of its worst corner.
        return getattr(fn, "corner_costs", lambda g: fn(g)[:, None])

    numba_fn = _numba_cost(doc, path, vary)
    base = each(numba_fn)(gains)
    worst = np.zeros(len(gains))
    for k in CONDITIONING_ULPS:
        for j in range(gains.shape[1]):
            bumped = gains.copy()
            bumped[:, j] = _ulps_moved(bumped[:, j], k)
            change = bl.relative_difference(each(numba_fn)(bumped), base).max(axis=1)
            worst = np.maximum(worst, change)
        for i in range(len(doc["simulation"]["x0"])):
            shifted = each(_numba_cost(doc, path, vary, x0_component=i, ulps=k))(gains)
            worst = np.maximum(worst, bl.relative_difference(shifted, base).max(axis=1))
    return base.max(axis=1), worst


# ---------------------------------------------------------------------------------------------
# HLO profile.
# ---------------------------------------------------------------------------------------------

_HEADER = re.compile(r"^(?:ENTRY )?%?([\w.\-]+) .*\{\s*$")
_CALLEE = re.compile(
    r"(?:calls|to_apply|body|condition|true_computation|false_computation)=%?([\w.\-]+)"
)
_BRANCHES = re.compile(r"branch_computations=\{([^}]*)\}")
_OPCODE = re.compile(r"=\s*[^=]*?\s([a-z][\w\-]*)\(")


def _computations(text: str) -> dict:
    comps, name, body = {}, None, []
    for line in text.splitlines():
        match = _HEADER.match(line)
        if match and name is None:
            name, body = match.group(1), []
        elif name is not None and line.strip() == "}":
            comps[name] = body
            name = None
        elif name is not None:
            body.append(line)
    return comps


def _closure(comps: dict, root: str) -> set:
    seen, todo = set(), [root]
    while todo:
        name = todo.pop()
        if name in seen or name not in comps:
            continue
        seen.add(name)
        for line in comps[name]:
            todo += _CALLEE.findall(line)
            for group in _BRANCHES.findall(line):
                todo += [c.strip().lstrip("%") for c in group.split(",")]
    return seen


def loop_profile(text: str) -> dict:
    """Op counts in the largest while loop's body (and what it calls) of an HLO module."""
    comps = _computations(text)
    bodies = {
        m
        for lines in comps.values()
        for line in lines
        for m in re.findall(r"body=%?([\w.\-]+)", line)
    }
    if not bodies:
        return {"loop_found": False}
    closures = {b: _closure(comps, b) for b in bodies}
    outer = max(closures, key=lambda b: sum(len(comps[c]) for c in closures[b]))
    counts: dict = {}
    for comp in closures[outer]:
        for line in comps[comp]:
            match = _OPCODE.search(line)
            if match:
                counts[match.group(1)] = counts.get(match.group(1), 0) + 1
    return {
        "loop_found": True,
        "transcendentals": {op: counts[op] for op in TRANSCENDENTALS if counts.get(op)},
        "transcendental_total": sum(counts.get(op, 0) for op in TRANSCENDENTALS),
        "divides": counts.get("divide", 0),
        "selects": counts.get("select", 0),
        "nested_while_loops": counts.get("while", 0),
    }


def profile(fn, gains_device, n_steps: int, rollouts_per_particle: int) -> dict:
    import jax

    compiled = jax.jit(fn).lower(gains_device).compile()
    ca = compiled.cost_analysis()
    ca = ca[0] if isinstance(ca, list) else ca
    text = compiled.as_text()
    per = SWARM_SIZE * rollouts_per_particle
    out = {
        "flops_per_particle_step": float(ca.get("flops", float("nan"))) / per,
        "bytes_per_particle_step": float(ca.get("bytes accessed", float("nan"))) / per,
        "xla_transcendentals_per_particle_step": float(ca.get("transcendentals", float("nan")))
        / per,
        "loop_compiled_whole": 'xla_cpu_small_call="true"' in text,
    }
    out.update(loop_profile(text))
    return out


# ---------------------------------------------------------------------------------------------


def bench_case(sj, label: str, path: Path, vary, repeats: int) -> dict:
    import _baselines as bl
    import _scenario_kernels as sk
    import jax
    import jax.numpy as jnp
    import numpy as np

    doc = sk.load(path)
    gains = _gains(doc, SWARM_SIZE)
    gains_device = jax.device_put(jnp.asarray(gains, dtype=jnp.float64))
    numba_fn = _numba_cost(doc, path, vary)
    jax_fn, scenario = _jax_cost(sj, path, vary)
    t0 = time.perf_counter()
    jax_costs = np.asarray(jax_fn(gains_device).block_until_ready())
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    numba_costs, sensitivity = _conditioning(doc, path, vary, gains)
    numba_compile_s = time.perf_counter() - t0
    rel = bl.relative_difference(jax_costs, numba_costs)
    both_inf = np.isinf(jax_costs) & np.isinf(numba_costs)
    well = (sensitivity < CONDITIONING_RTOL) & ~both_inf
    n_steps = int(round(float(doc["simulation"]["t1"]) / float(doc["simulation"]["dt"])))
    rollouts = 1 if vary is None else 2 ** len(vary)
    work = SWARM_SIZE * rollouts * n_steps
    times = _round_robin(
        {
            "jax": lambda: jax_fn(gains_device).block_until_ready(),
            "numba": lambda: numba_fn(gains),
        },
        {"jax": repeats, "numba": repeats},
    )
    jax_row, numba_row = _summary(times["jax"], work), _summary(times["numba"], work)
    agreement = {
        "rtol": AGREEMENT_RTOL,
        "well_conditioned": int(well.sum()),
        "ill_conditioned": int((~well & ~both_inf).sum()),
        "diverged_in_both": int(both_inf.sum()),
        "inf_mismatch": int((np.isinf(jax_costs) != np.isinf(numba_costs)).sum()),
        "max_rel_well_conditioned": float(rel[well].max()) if well.any() else float("nan"),
        "median_rel_all_finite": float(np.median(rel[~both_inf])) if (~both_inf).any() else 0.0,
        "scenario_gains_rel": float(rel[0]),
        "scenario_gains_cost": float(jax_costs[0]),
    }
    agreement["ok"] = bool(
        agreement["inf_mismatch"] == 0
        and well.any()
        and agreement["max_rel_well_conditioned"] <= AGREEMENT_RTOL
    )
    return {
        "label": label,
        "example": path.name,
        "mode": doc["simulation"].get("mode", "continuous"),
        "plant": doc["plant"]["name"],
        "controller": doc["controller"]["name"],
        "steps": n_steps,
        "rollouts_per_particle": rollouts,
        "particles": SWARM_SIZE,
        "jax": jax_row,
        "numba": numba_row,
        "ratio_best": numba_row["best_s"] / jax_row["best_s"],
        "ratio_median": numba_row["median_s"] / jax_row["median_s"],
        "ratio_cpu_median": numba_row["cpu_median_s"] / jax_row["cpu_median_s"],
        "jax_compile_s": compile_s,
        "numba_compile_and_conditioning_s": numba_compile_s,
        "agreement": agreement,
        "profile": profile(jax_fn, gains_device, n_steps, rollouts),
    }


NOTES = """Reading the table:

- This table was measured on another machine than the previous one (an AMD EPYC where the
  previous was an Intel Xeon): the same programs give other ratios there (the PID-SMC and
  DC motor loops higher, the tank and the continuous Van der Pol loops lower), so compare
  ratios within one table.
- The laws of costly terms (terminal, fast terminal, fixed- and predefined-time, twisting,
  quasi-continuous, super-twisting and adaptive super-twisting, adaptive, integral and
  discrete SMC) declare `keep_control`: their rollouts carry the closed-loop state as the
  tuple of its components. Carried as one (n,) array, a step's new state is one concatenate,
  and XLA:CPU fused the whole RK4 step into it: each of its n parts, one per state
  component, evaluated its own copy of the law's four stages. With n outputs XLA keeps a
  costly term that several read (it copies no expensive operation into several consumers),
  at the price of a fusion a kept term, which costs more than it saves where the law is
  cheap. Measured in one session on the same code with the layout forced either way (load
  average 3 to 4, so the CPU-time ratios), JAX / Numba apart against whole: terminal 0.53 /
  0.31, fast terminal 0.49 / 0.29, fixed time 0.72 / 0.41, predefined time 0.40 / 0.19,
  twisting 0.83 / 0.48, quasi-continuous 0.84 / 0.57, super-twisting 0.62 / 0.45, adaptive
  0.56 / 0.48, adaptive super-twisting 0.51 / 0.44, integral 0.76 / 0.69, discrete 0.39 /
  0.32. The others stay whole: the DC motor's tanh law 0.72 / 1.08, chapter 4's PI-2SMC with
  PD 1.03 / 1.10 and 0.88 / 1.16, the PID-SMC loops mixed (pendulum 0.97 / 1.04, swing-up
  0.97 / 0.86, cart-pole 0.61 / 0.64, Van der Pol 0.80 / 0.78), the tank's PI-SMC 0.78 /
  0.72 but its robust grid 0.56 / 0.59, HOSM 0.83 / 0.79. The implicit example is the `smc`
  law. Measured later, with the plant library and on a quiet machine (best ratios): `smc`
  apart against whole on the magnetic levitation 1.30 / 0.48, the double integrator 0.34 /
  0.26, the implicit example 0.39 / 0.26 and the DC motor 0.79 / 1.07 (so `smc` stays whole:
  apart, the DC motor's examples would fall by a third, below their earlier ratios, to lift
  the levitation's over the target); HOSM mixed (ball and beam 0.50 / 0.45, the lagged motor
  0.81 / 0.92, whole); hierarchical SMC on the crane 0.21 / 0.47 (whole). The terminal law
  had been at 0.58 before the closed loop's restructuring (06273e6), when the integral's
  rate gave each stage's command a second consumer; the restructuring dropped that unused
  column and the law fell to 0.31.
- The tank: its kernel (since this run) computes the level's cube root with s_cbrt.c's
  algorithm inline, keeps gains and parameters in contiguous (P,) rows and writes no
  integer power (Numba's `x ** 2` is a loop, which stopped LLVM's vectoriser), so its particle
  loop vectorises (about 2.4e7 particle-steps/s, some 4 times the kernel it replaces, which
  called libm's `cbrt`, a scalar call of about 18 ns, five per step: 6.0e6 in the previous
  table). smcjax's tank uses the same cube root (`smcjax._sim.cube_root.cbrt`, within one ulp of
  NumPy's, where XLA's `cbrt` is a scalar `pow` call of about 16 ns per element), keeps each
  RK4 stage's rate (`keep_stages`, `smcjax._sim.fusion.computed_once`: XLA:CPU's fusion had
  copied each stage's whole computation into every consumer, 2.4 times the arithmetic) and
  computes its geometry's factors once per rollout (`ConicalTank.prepare`: with them in
  every term XLA computed nine roots per step instead of four): about 4 times its previous
  7.2e6 particle-steps/s. The volume formulation needs five roots per
  step (the law's level and one per stage). A kernel in the level itself,
  h' = (u - k sqrt h) / A(h), needs none; the issue's kernel (5.4e7, costs within 0.6 % of
  smcjax's, so not the same discretisation) was presumably of that form, which is singular
  at an empty tank (docs/derivations.md, "Conical tank") and was not rebuilt here.
- XLA:CPU always contracts a multiply and an add into one fused multiply-add (its LLVM
  target options allow FP-op fusion); the kernels, compiled without fastmath, do not. So the
  two agree to rounding, not bit for bit, and which products XLA contracts depends on how it
  fuses a program: a program of another shape (parameters as data, another swarm size, a
  shard of a sharded batch) can round differently in the last bits, which the chaotic
  (ill-conditioned) vectors amplify.
- The pendulum and cart-pole loops are dominated by float64 sin and cos, which XLA:CPU (like
  the kernel) evaluates as libm calls per element: a `perf` profile of the cart-pole swarm
  puts about four fifths of the warm run in libm's `sincos`/`cos`. The kernel evaluates 4
  sin/cos pairs per step (the law and the first RK4 stage share one). XLA merges the
  identical sin and cos of the law, of the input gain G and of the first stage into one
  operation, then copies it into each fusion that consumes it. The pendulum's dynamics are
  therefore written as F + G u + d with the law's own F and G, which removed one copy (the
  loop body's count above: 4 vector sines and 5 cosines per step, the scalar, time-only
  sines of a sine disturbance apart); the cart-pole, whose cart acceleration needs its own
  terms, keeps 6 of each, the remaining gap to the kernel. An optimisation barrier around
  sin and cos did not stop the copies (measured: one more of each).
- Van der Pol's trigonometry is time-only (reference, disturbance), so its loop is mostly
  arithmetic, and both reach about the same speed.
- The continuous loops beyond the thesis evaluate the law at every RK4 stage (four per step).
  Super-twisting's only transcendental is the square root of |s|, vectorised in both; the
  kernel keeps each gain's particles contiguous ((D, P) rows), without which its vector loop
  gathers the gains and runs at about a third of the speed (measured while writing it).
  The terminal law needs q^((gamma-1)/2) and q^((3-gamma)/2), q = e'^2 + eps^2, with gamma a
  tuned (traced) gain: smcjax evaluates both, 8 `power` per step (the profile), where the
  kernel takes the second from the first, q / q^((gamma-1)/2): 4 libm `pow` per step.
- The DC motor (a user plant, tanh switching) was at 0.47 of its kernel in the previous
  table: its loop ran 1.6 times slower with its parameters as data than with them as
  constants, the difference in XLA's own code (a `perf` profile: libm's `sin` took the same
  time in both). Arithmetic on a parameter inside `affine_terms` (`b / J`, ..., even `-c * x`
  with `c` a parameter, where `-(c * x)` was as fast as a constant) made the compiled loop
  slower; the example now computes its coefficients once per rollout
  (`ControlAffine(..., prepare=terms)`, docs/extending.md), which this table measures. Both
  evaluate 4 `sine` (the gravity torque, one per stage) and 4 `tanh` per step; XLA's f64
  `tanh` is a vectorised polynomial, the kernel's libm's.
- The adaptive, convergence-time, integral and discrete laws (docs/derivations.md, "Adaptive,
  convergence-time, integral and discrete SMC"). The adaptive and integral laws add a state
  and no transcendental. The fixed- and predefined-time and fast terminal laws raise |s| (or
  |e|, e'^2 + eps^2) to tuned, traced exponents: smcjax as exp(p log x), the kernel with libm's
  `pow`. In the rollout's loop, compiled as one function, XLA's float64 `exp` and `log` cost
  about as much per element as a libm call (a one-operation loop vectorises them, about ten
  times faster), and its `power` more: exp(p log x) measured 1.7 times faster per rollout
  than `power`. Per stage smcjax evaluates 1 log and 2 exp (fixed time), 1 log and 2 exp
  (predefined time) and 2 log and 3 exp (fast terminal; the profile), the kernel 2 `pow`,
  a `pow` and an `exp`, and 2 `pow`.
  `discrete_smc` and `implicit_smc` are sampled at 0.05 s with dt = 0.05 s on Van der Pol:
  one RK4 step with u held per sample, so little arithmetic that a loop iteration's fixed cost
  (the metrics' updates, the loop itself) dominates smcjax's time.
- The higher-order sliding modes (docs/derivations.md, "Higher-order sliding modes") have no
  controller state. Twisting's law is two signs per stage, so its kernel is the cheapest loop
  here (about 9e7 particle-steps/s, vectorised), and the JAX loop runs at its own fixed cost
  per step, about that of the PID-SMC loop on the same plant; the quasi-continuous law adds a
  square root and a divide per stage. The lagged motor (`dc_motor_lag`, relative degree 3,
  `hosm`) evaluates a sine and a cosine per RK4 stage and Levant's ratio (a `power` and a
  square root); without `keep_stages` XLA copied the stage's sine and cosine into each of
  their consumers (19 vector sines and 19 cosines per step instead of 4 and 4) and its loop
  ran 3.6 times slower, so the plant keeps its stages.
"""


def _cpu_share(results: dict) -> float:
    import statistics

    return statistics.median(
        r[engine]["cpu_over_wall_median"] for r in results["cases"] for engine in ("jax", "numba")
    )


def _target(row: dict) -> str:
    """Whether the ratio reaches the target by each of the three measures."""
    ratios = (row["ratio_best"], row["ratio_median"], row["ratio_cpu_median"])
    met = sum(r >= TARGET_RATIO for r in ratios)
    return {3: "met", 0: "not met"}.get(met, f"met by {met} of 3")


def _fmt(x: float) -> str:
    return f"{x:.3g}"


def write_markdown(results: dict, path: Path) -> None:
    m = results["machine"]
    lines = [
        "## Every example scenario against a hand-written Numba kernel (50 particles, float64)",
        "",
        f"Machine: {m['cpu_model']}, {m['logical_cpus']} logical CPUs, pinned to CPU "
        f"{m['pinned_to_cpu']}; JAX {m['jax']}, Numba {m['numba']}. Load average at start "
        f"{m['load_average_at_start']}, at end {results['load_average_at_end']} (shared machine: "
        "JAX and Numba timed round-robin in one process, "
        f"{results['repeats']} warm calls each; ratios = Numba time / JAX time, >= 1 means JAX "
        "is as fast as the kernel). This process had a median "
        f"{_cpu_share(results):.0%} of its CPU (process CPU time / wall time of a call): where "
        "that is low, other processes shared the core and the CPU-time ratio, which they do "
        "not inflate, is the most reliable of the three.",
        "",
        "| example | mode | steps | JAX best [particle-steps/s] | Numba best | JAX / Numba (best) "
        "| (median) | (CPU time) | target >= 0.5 (best, median, CPU) "
        "| costs agree (well-conditioned, max rel) | JAX compile [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results["cases"]:
        a = r["agreement"]
        agree = (
            f"{'yes' if a['ok'] else 'NO'} ({a['well_conditioned']}/{r['particles']}, "
            f"{a['max_rel_well_conditioned']:.1e})"
        )
        lines.append(
            f"| {r['label']} | {r['mode']} | {r['steps']} | {_fmt(r['jax']['throughput_best'])} "
            f"| {_fmt(r['numba']['throughput_best'])} | {r['ratio_best']:.2f} "
            f"| {r['ratio_median']:.2f} | {r['ratio_cpu_median']:.2f} "
            f"| {_target(r)} | {agree} "
            f"| {r['jax_compile_s']:.2f} |"
        )
    lines += [
        "",
        "Agreement: relative difference of the costs on the vectors whose kernel cost moves by "
        f"less than {CONDITIONING_RTOL:g} when any gain or x0 moves by 1 or 8 ulps either way, "
        f"required <= {AGREEMENT_RTOL:g}; a diverged (infinite) cost must diverge in both. "
        "Particle 0 is the scenario's own gains:",
        "",
        "| example | scenario gains: cost | rel. diff | median rel. diff (all finite) "
        "| ill-conditioned | diverged in both |",
        "|---|---|---|---|---|---|",
    ]
    for r in results["cases"]:
        a = r["agreement"]
        lines.append(
            f"| {r['label']} | {a['scenario_gains_cost']:.10g} | {a['scenario_gains_rel']:.1e} "
            f"| {a['median_rel_all_finite']:.1e} | {a['ill_conditioned']} "
            f"| {a['diverged_in_both']} |"
        )
    lines += [
        "",
        "Profile of the compiled JAX program (XLA cost analysis per particle-step; op counts "
        "per step in the rollout loop's body):",
        "",
        "| example | flops | bytes | transcendentals in the loop body | divides | selects "
        "| loop compiled whole |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results["cases"]:
        p = r["profile"]
        trans = ", ".join(f"{k} {v}" for k, v in p.get("transcendentals", {}).items()) or "-"
        lines.append(
            f"| {r['label']} | {p['flops_per_particle_step']:.0f} "
            f"| {p['bytes_per_particle_step']:.0f} | {trans} | {p.get('divides', '-')} "
            f"| {p.get('selects', '-')} | {p['loop_compiled_whole']} |"
        )
    notes = results.get("notes")
    if notes:
        lines += ["", notes]
    path.write_text("\n".join(lines) + "\n")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats (smoke run)")
    parser.add_argument("--out", type=Path, default=HERE / "results")
    parser.add_argument("--only", help="run only the cases whose label contains this")
    args = parser.parse_args(argv)
    pinned = _set_affinity(pin=True)
    sj = _import_smcjax()
    start = time.perf_counter()
    repeats = 5 if args.quick else 15
    results = {"machine": _machine_info(pinned), "repeats": repeats, "cases": []}
    for label, path, vary in _cases():
        if args.only and args.only not in label:
            continue
        row = bench_case(sj, label, path, vary, repeats)
        results["cases"].append(row)
        agree = row["agreement"]
        print(
            f"{label:45s} JAX/Numba best {row['ratio_best']:.2f} median {row['ratio_median']:.2f}"
            f"  agree {agree['ok']} ({agree['max_rel_well_conditioned']:.1e})",
            flush=True,
        )
    results["notes"] = NOTES
    results["load_average_at_end"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    results["wall_time_s"] = time.perf_counter() - start
    if not args.only:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "scenarios.json").write_text(json.dumps(results, indent=2))
        write_markdown(results, args.out / "scenarios.md")
        print(f"wrote scenarios.json, scenarios.md in {results['wall_time_s']:.0f} s")
    failed = [r["label"] for r in results["cases"] if not r["agreement"]["ok"]]
    if failed:
        print(f"costs disagree with the kernel: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
