"""The bridge is NumPy-only: importing and running it (and ``smcjax tank``) never imports JAX,
nor a protocol package (pymodbus, asyncua) before its backend is opened."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from tank_helpers import HERE, cli_env

SCRIPT = textwrap.dedent(
    """
    import json, sys, tempfile, pathlib

    import smcjax.bridge as bridge
    from smcjax._cli import tank
    sys.path.insert(0, {here!r})
    from tank_helpers import gains_document

    folder = pathlib.Path(tempfile.mkdtemp())
    gains = folder / "GAINS.json"
    gains.write_text(json.dumps(gains_document()))
    config = bridge.load_gains(gains)
    bridge.simulate_sampled(config, t1=5.0)
    # The scenario's sensor and estimator, with a replayed noise file, in NumPy too.
    document = gains_document()
    document["scenario"]["sensor"] = {{"measure": ["h"], "noise": {{"h": 0.01}}}}
    document["scenario"]["estimator"] = {{"kind": "eso", "omega_o": 20.0, "compensate": True}}
    observed = folder / "OBSERVED.json"
    observed.write_text(json.dumps(document))
    from smcjax._spec.noise import read_noise, write_noise
    write_noise(folder / "noise.csv", ["h"], [0.1 * k for k in range(51)], [[0.0]] * 51)
    bridge.simulate_sampled(
        bridge.load_gains(observed), t1=5.0, noise=read_noise(folder / "noise.csv")
    )

    # A whole `tank run` through the command's own function, against the sim, sped up.
    import argparse
    parser = argparse.ArgumentParser(prog="smcjax")
    tank.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(
        ["tank", "run", "--gains", str(gains), "--log", str(folder / "run.csv"),
         "--duration", "3", "--speed", "100"]
    )
    assert args.func(args) == 0
    args = parser.parse_args(
        ["tank", "run", "--gains", str(observed), "--log", str(folder / "observed.csv"),
         "--duration", "3", "--speed", "100"]
    )
    assert args.func(args) == 0
    # The protocol packages (the `hardware` extra) only with their backends.
    assert "pymodbus" not in sys.modules and "asyncua" not in sys.modules
    bridge.open_io("modbus://127.0.0.1:9", timeout=0.1).close()  # the Modbus client too
    assert "asyncua" not in sys.modules
    bridge.open_io("opc.tcp://127.0.0.1:9", timeout=0.1).close()  # and the OPC UA client
    from smcjax._cli import main
    main.build_parser()  # what `python -m smcjax tank ...` goes through

    heavy = sorted(name for name in sys.modules if name == "jax" or name.startswith("jax."))
    print(json.dumps(heavy))
    """
)


def test_importing_and_running_the_bridge_leaves_jax_out():
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT.format(here=str(HERE))],
        capture_output=True,
        text=True,
        timeout=120,
        env=cli_env(),
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]", done.stdout
