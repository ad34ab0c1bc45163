"""Damaged or foreign checkpoints on ``--resume``: one line, exit 2, never a wrong resume.

A real checkpoint is written once; hypothesis then truncates it, flips its bytes and
rebuilds it with wrong fields. Each damaged file is either refused with a ConfigError or,
where the damage missed the content (a zip timestamp, say), loads to exactly the saved
state: never a traceback, never a silently different swarm.
"""

import io
import pickle
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import smcjax as sj
from smcjax._cli.main import main
from smcjax._tuning import tune as _tune
from smcjax._tuning.tune import tune

ROOT = Path(__file__).resolve().parents[2]
VDP = ROOT / "examples" / "van_der_pol_tracking.toml"
RUN = dict(particles=4, subswarms=2, iterations=4, checkpoint_every=2, seed=5)
FAST = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A checkpoint after 2 of 4 iterations, with what a resume must rebuild from it."""
    folder = tmp_path_factory.mktemp("ckpt")
    scenario = sj.load_scenario(VDP).replace(t1=0.2)
    path = folder / "run.npz"

    def stop(iteration, best, rate):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune(scenario, checkpoint=path, progress=stop, **RUN)
    names, bounds = _tune.search_bounds(scenario)
    optimizer = _tune.make_optimizer("mpso", bounds, 4, 2, 4)
    import jax

    template = optimizer.init(jax.random.split(jax.random.PRNGKey(RUN["seed"]))[0])
    fingerprint = _tune._fingerprint(scenario, "mpso", 4, 2, 4, RUN["seed"], True)
    state, history = _tune._load_checkpoint(path, fingerprint, template)
    return dict(
        path=path,
        data=path.read_bytes(),
        scenario=scenario,
        template=template,
        fingerprint=fingerprint,
        state=state,
        history=history,
    )


def load(saved, path):
    return _tune._load_checkpoint(path, saved["fingerprint"], saved["template"])


def same_state(a, b):
    return all(
        np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
        for x, y in zip(a, b, strict=True)
    )


def assert_refused_or_identical(saved, path):
    try:
        state, history = load(saved, path)
    except sj.ConfigError as err:
        assert "\n" not in str(err) and str(path) in str(err)
        return
    assert same_state(state, saved["state"]) and history == saved["history"]


def test_the_real_checkpoint_loads(saved):
    assert int(saved["state"].iteration) == 2 and len(saved["history"]) == 2


@FAST
@given(cut=st.integers(0, 10**6))
def test_truncated_checkpoints_are_refused(saved, tmp_path, cut):
    data = saved["data"]
    path = tmp_path / "cut.npz"
    path.write_bytes(data[: cut % len(data)])
    with pytest.raises(sj.ConfigError):
        load(saved, path)


@FAST
@given(
    flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(1, 255)), min_size=1, max_size=4)
)
def test_flipped_bytes_are_refused_or_harmless(saved, tmp_path, flips):
    data = bytearray(saved["data"])
    for position, mask in flips:
        data[position % len(data)] ^= mask
    path = tmp_path / "flipped.npz"
    path.write_bytes(bytes(data))
    assert_refused_or_identical(saved, path)


def resaved(saved, path, edit):
    """The checkpoint's arrays, edited, saved with a valid checksum (a well-formed forgery)."""
    with np.load(saved["path"]) as data:
        arrays = {k: data[k] for k in data.files if k != "checksum"}
    edit(arrays)
    np.savez(path, checksum=np.asarray(_tune._checkpoint_digest(arrays)), **arrays)
    return path


def grow(name):
    def edit(arrays):
        arrays[name] = np.concatenate([arrays[name], arrays[name][:1]])

    return edit


FORGERIES = {
    "no fingerprint": lambda a: a.pop("fingerprint"),
    "no history": lambda a: a.pop("history"),
    "short history": lambda a: a.__setitem__("history", a["history"][:1]),
    "missing state field": lambda a: a.pop("state_velocity"),
    "extra state field": lambda a: a.__setitem__("state_extra", np.zeros(3)),
    "extra particle": grow("state_position"),
    "float32 position": lambda a: a.__setitem__(
        "state_position", a["state_position"].astype(np.float32)
    ),
    "other schema": lambda a: a.__setitem__("schema", np.asarray("something/9")),
}


@pytest.mark.parametrize("forgery", sorted(FORGERIES))
def test_wrong_fields_with_a_valid_checksum_are_refused(saved, tmp_path, forgery):
    path = resaved(saved, tmp_path / "forged.npz", FORGERIES[forgery])
    with pytest.raises(sj.ConfigError, match="checkpoint"):
        load(saved, path)


def test_an_edited_checkpoint_without_a_new_checksum_is_refused(saved, tmp_path):
    with np.load(saved["path"]) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["state_position"] = arrays["state_position"] + 1e-9
    np.savez(tmp_path / "edited.npz", **arrays)
    with pytest.raises(sj.ConfigError, match="checksum"):
        load(saved, tmp_path / "edited.npz")


@pytest.mark.parametrize("kind", ["empty", "npy", "pickle", "object npz", "old format", "text"])
def test_other_files_are_refused_without_unpickling(saved, tmp_path, kind):
    path = tmp_path / "other.npz"
    if kind == "empty":
        path.write_bytes(b"")
    elif kind == "npy":
        np.save(path.with_suffix(".npy"), np.arange(5.0))
        path.write_bytes(path.with_suffix(".npy").read_bytes())
    elif kind == "pickle":
        path.write_bytes(pickle.dumps({"fingerprint": saved["fingerprint"]}))
    elif kind == "object npz":
        buffer = io.BytesIO()
        np.savez(buffer, fingerprint=np.array([{"a": 1}], dtype=object))
        path.write_bytes(buffer.getvalue())
    elif kind == "old format":  # what the earlier checkpoint writer saved: no checksum
        with np.load(saved["path"]) as data:
            arrays = {k: data[k] for k in data.files if k not in ("checksum", "schema")}
        np.savez(path, **arrays)
    else:
        path.write_text("not a checkpoint\n")
    with pytest.raises(sj.ConfigError, match="checkpoint"):
        load(saved, path)


def test_a_checkpoint_of_another_scenario_is_refused(saved, tmp_path):
    other = saved["scenario"].replace(t1=0.4)
    fingerprint = _tune._fingerprint(other, "mpso", 4, 2, 4, RUN["seed"], True)
    with pytest.raises(sj.ConfigError, match="another tuning run"):
        _tune._load_checkpoint(saved["path"], fingerprint, saved["template"])


def test_cli_resume_from_a_damaged_checkpoint_is_one_line(saved, tmp_path, capsys):
    scenario = tmp_path / "vdp.toml"
    scenario.write_text(VDP.read_text().replace("t1 = 10.0", "t1 = 0.2"))
    damaged = tmp_path / "ck.npz"
    damaged.write_bytes(saved["data"][: len(saved["data"]) // 2])
    args = ["tune", str(scenario), "--out", str(tmp_path / "g.json"), "--checkpoint"]
    args += [str(damaged), "--resume", "--particles", "4", "--subswarms", "2"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("smcjax: error: checkpoint") and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "g.json").exists()
