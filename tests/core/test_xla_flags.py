"""Whole-loop compilation on XLA:CPU (``smcjax._xla_flags``): the ``XLA_FLAGS`` edit, its
opt-outs, the warning when JAX started first, and that the hot loops really are compiled as
one function (an op XLA cannot put inside one, such as a scatter, would silently undo it)."""

import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax._xla_flags import (
    HOST_DEVICES_KEY,
    SMALL_LOOP_BYTES,
    SMALL_LOOP_KEY,
    host_device_count,
    with_small_loop_threshold,
)

ROOT = Path(__file__).resolve().parents[2]
OPTION = f"{SMALL_LOOP_KEY}={SMALL_LOOP_BYTES}"


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        ("", f"--xla_backend_extra_options={OPTION}"),
        (
            "--xla_force_host_platform_device_count=2",
            f"--xla_force_host_platform_device_count=2 --xla_backend_extra_options={OPTION}",
        ),
        (
            "--xla_backend_extra_options=foo=1,bar --x=2",
            f"--xla_backend_extra_options=foo=1,bar,{OPTION} --x=2",
        ),
        ("--xla_backend_extra_options= --y", f"--xla_backend_extra_options={OPTION} --y"),
        (
            f"--xla_backend_extra_options={SMALL_LOOP_KEY}=5",
            f"--xla_backend_extra_options={SMALL_LOOP_KEY}=5",
        ),
    ],
)
def test_threshold_is_added_once_and_merged(flags, expected):
    assert with_small_loop_threshold(flags) == expected


def _python(code: str, **env) -> subprocess.CompletedProcess:
    drop = ("XLA_FLAGS", "SMCJAX_XLA_LOOPS", "SMCJAX_HOST_DEVICES")
    full = {k: v for k, v in os.environ.items() if k not in drop}
    full.update(env)
    full["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), full.get("PYTHONPATH", "")])
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=full, timeout=120
    )


PRINT_FLAGS = "import os, smcjax; print(os.environ.get('XLA_FLAGS', ''))"


CORES = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
DEVICES = f" --{HOST_DEVICES_KEY}={CORES}" if CORES > 1 else ""


def test_import_sets_the_threshold_and_one_device_per_core():
    proc = _python(PRINT_FLAGS)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"--xla_backend_extra_options={OPTION}{DEVICES}"


def test_opt_out_and_user_threshold_are_respected():
    assert _python(PRINT_FLAGS, SMCJAX_XLA_LOOPS="0").stdout.strip() == DEVICES.strip()
    mine = f"--xla_backend_extra_options={SMALL_LOOP_KEY}=4096"
    assert _python(PRINT_FLAGS, XLA_FLAGS=mine).stdout.strip() == mine + DEVICES


@pytest.mark.parametrize(
    ("env", "devices"),
    [
        ({"SMCJAX_HOST_DEVICES": "1"}, ""),
        ({"SMCJAX_HOST_DEVICES": "3"}, f" --{HOST_DEVICES_KEY}=3"),
        ({"XLA_FLAGS": f"--{HOST_DEVICES_KEY}=5"}, None),  # the user's own count is kept
    ],
)
def test_host_device_count_opt_out_and_user_setting(env, devices):
    proc = _python(PRINT_FLAGS, **env)
    assert proc.returncode == 0, proc.stderr
    if devices is None:
        assert (
            proc.stdout.strip() == f"--{HOST_DEVICES_KEY}=5 --xla_backend_extra_options={OPTION}"
        )
    else:
        assert proc.stdout.strip() == f"--xla_backend_extra_options={OPTION}{devices}"


@given(st.text(st.characters(codec="ascii", exclude_characters="\x00"), min_size=1, max_size=6))
@settings(max_examples=30, deadline=None)
def test_bad_host_device_counts_warn_and_use_one_device(value):
    """Any value but ``auto`` or a whole number >= 1 warns (an import never fails)."""
    text = value.strip()
    assume(text not in ("", "auto") and not (text.isdigit() and int(text) >= 1))
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("SMCJAX_HOST_DEVICES", value)
        with pytest.warns(RuntimeWarning, match="SMCJAX_HOST_DEVICES must be a whole number"):
            assert host_device_count() == 1


def _hoisted_loops(lowered) -> int:
    return lowered.compile().as_text().count('xla_cpu_small_call="true"')


def _every_loop_hoisted(lowered) -> bool:
    """Every while loop of the compiled program runs inside a function compiled whole.

    A long rollout without a trace is a scan of checkpointed segments, each a scan
    (``_simulate._scan``): two loops for the forward rollout, more for its gradient; each
    must be hoisted, none left to XLA's per-operation runtime.
    """
    text = lowered.compile().as_text()
    loops = text.count(" while(")
    return loops > 0 and loops == text.count('xla_cpu_small_call="true"')


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="an XLA:CPU compilation pass")
@pytest.mark.parametrize(
    "example", ["van_der_pol_tracking", "conical_tank_leak", "super_twisting_van_der_pol"]
)
def test_rollout_loops_are_compiled_whole(example):
    assert SMALL_LOOP_KEY in os.environ.get("XLA_FLAGS", "")
    scenario = sj.load_scenario(ROOT / "examples" / f"{example}.toml")
    cost = sj.make_cost(scenario)
    vectors = jnp.ones((50, len(scenario.tuning.names)))
    # The swarm's vmapped rollout, and its gradient (forward and reverse scans).
    assert _every_loop_hoisted(jax.jit(jax.vmap(cost)).lower(vectors))
    assert _every_loop_hoisted(jax.jit(jax.grad(cost)).lower(vectors[0]))


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="an XLA:CPU compilation pass")
@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_tableau_solver_loops_are_compiled_whole(mode):
    """Tsit5 stepped from its tableau (no dot over the stages) stays one function."""
    scenario = sj.load_scenario(ROOT / "examples" / "van_der_pol_tracking.toml")
    cost = sj.make_cost(scenario.replace(solver="tsit5", mode=mode, t1=1.0))
    vectors = jnp.ones((50, len(scenario.tuning.names)))
    assert _hoisted_loops(jax.jit(jax.vmap(cost)).lower(vectors)) == 1
