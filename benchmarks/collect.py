"""Collect the result tables of ``results/*.md`` into ``benchmarks/README.md``.

Run by ``run_all.py`` after the benchmarks, or alone after rerunning one script.
"""

from pathlib import Path

HERE = Path(__file__).resolve().parent

INTRO = """# Benchmarks

Speed and memory targets are measured here, never as timed tests. Each script writes JSON
(with the machine it ran on, its load average and the `XLA_FLAGS` in effect) and a markdown
table to `results/`; the tables are collected below by `collect.py`. They were measured on a
2-core CPU machine shared with other work, so compare the ratios within one table, which
were measured in one run, rather than absolute times. No GPU was available for these runs.

Run them with `make bench` or one script at a time, e.g.
`.venv/bin/python benchmarks/bench_swarm.py` (then `.venv/bin/python benchmarks/collect.py`).
"""

SECTIONS = (
    (
        "Swarm rollouts against a hand-written Numba kernel",
        "`bench_swarm.py`, benchmarks 1 and 3",
        "swarm.md",
    ),
    (
        "Every example scenario against its own Numba kernel",
        "`bench_scenarios.py`",
        "scenarios.md",
    ),
    ("Design of the hot path", "`bench_stepper.py`", "stepper.md"),
    (
        "Whole MPSO tune and optimiser convergence",
        "`bench_tune.py`, benchmarks 2 and 4",
        "tune.md",
    ),
    ("Optimisers on analytic functions", "`bench_optimisers.py`", "optimisers.md"),
    ("Gradient refinement", "`bench_refine.py`", "refine.md"),
    ("Reverse-mode memory over long horizons", "`bench_memory.py`", "memory.md"),
    ("Every core: speed-up against devices", "`bench_sharding.py`", "sharding.md"),
    ("Several processes: a robust tune over two", "`bench_distributed.py`", "distributed.md"),
    ("Time to result: compile once", "`bench_time_to_result.py`", "time_to_result.md"),
    (
        "Time to result: the robust tank tune",
        "`bench_time_to_result.py --robust`",
        "time_to_result_robust.md",
    ),
    ("The NumPy bridge and the real-time loop", "`bench_bridge.py`", "bridge.md"),
    (
        "Output feedback: tuning with noise in the loop",
        "`bench_output_feedback.py`, issue 23",
        "output_feedback.md",
    ),
    (
        "Design to specifications: constrained tuning",
        "`bench_constraints.py`, issue 24",
        "constraints.md",
    ),
    ("Design to specifications: Pareto fronts", "`bench_pareto.py`, issue 24", "pareto.md"),
    (
        "Design to specifications: Monte Carlo validation of robust tuning",
        "`bench_validate.py`, issue 24",
        "validate.md",
    ),
)


def _demoted(markdown: str) -> str:
    """One heading level down, so each results file nests under its section."""
    return "\n".join(
        "#" + line if line.startswith("#") else line for line in markdown.strip().splitlines()
    )


def collect(results: Path = HERE / "results") -> str:
    parts = [INTRO]
    for title, script, name in SECTIONS:
        parts.append(f"## {title} ({script})\n\n{_demoted((results / name).read_text())}\n")
    return "\n".join(parts)


if __name__ == "__main__":
    (HERE / "README.md").write_text(collect())
    print(f"wrote {HERE / 'README.md'}")
