"""Outputs never fail badly: atomic writes, output paths and numeric arguments checked first.

The atomic-write helper is tested with injected failures (a full disk at any point of the
write, a SIGKILL of a process in the middle of one): the earlier file stays byte for byte.
Families of bad output paths and bad numbers go through the CLI's own entry point
in-process (``smcjax._cli.main.main``, what ``python -m smcjax`` exits with), with the
compute functions replaced by ones that fail the test: a refusal must come before any work.
"""

import errno
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import smcjax
from smcjax._cli import _output
from smcjax._cli.main import build_parser, main
from smcjax._spec import files as _atomic
from smcjax._spec.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
VDP = ROOT / "examples" / "van_der_pol_tracking.toml"
FAST = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def no_leftovers(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


# ------------------------------------------------------------------------ atomic writes


@FAST
@given(
    old=st.binary(max_size=5000),
    new=st.binary(min_size=1, max_size=20000),
    cut=st.floats(0.0, 1.0),
    binary=st.booleans(),
)
def test_a_write_failing_anywhere_keeps_the_earlier_file(tmp_path, old, new, cut, binary):
    """ENOSPC after any number of written bytes: ConfigError, the old bytes, no temp file."""
    target = tmp_path / "out.dat"
    target.write_bytes(old)
    written = int(cut * len(new))
    with pytest.raises(ConfigError, match="No space left"):
        with _atomic.atomic_write(target, "wb" if binary else "w", newline="") as handle:
            chunk = new[:written]
            handle.write(chunk if binary else chunk.decode("latin-1"))
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert target.read_bytes() == old
    assert no_leftovers(tmp_path)


@pytest.mark.parametrize("failing", ["fsync", "replace"])
def test_a_failing_fsync_or_rename_keeps_the_earlier_file(tmp_path, monkeypatch, failing):
    target = tmp_path / "g.json"
    target.write_text("earlier\n")

    def full_disk(*args):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(_atomic.os, failing, full_disk)
    with pytest.raises(ConfigError, match=r"cannot write .*g\.json.*earlier file"):
        _atomic.write_text(target, "x" * 100_000)
    monkeypatch.undo()
    assert target.read_text() == "earlier\n"
    assert no_leftovers(tmp_path)


def test_an_exception_inside_the_block_keeps_the_earlier_file(tmp_path):
    target = tmp_path / "t.csv"
    target.write_text("a,b\n")
    with pytest.raises(ZeroDivisionError):
        with _atomic.atomic_write(target) as handle:
            handle.write("partial")
            1 / 0  # noqa: B018
    assert target.read_text() == "a,b\n" and no_leftovers(tmp_path)


def test_a_success_replaces_the_file_and_keeps_its_permissions(tmp_path):
    target = tmp_path / "sub" / "r.json"
    _atomic.write_text(target, "one")
    assert target.read_text() == "one"
    target.chmod(0o640)
    _atomic.write_bytes(target, b"two")
    assert target.read_bytes() == b"two"
    assert target.stat().st_mode & 0o777 == 0o640
    assert no_leftovers(target.parent)


def test_a_name_at_the_length_limit_is_written(tmp_path):
    target = tmp_path / ("g" * 250 + ".json")
    _atomic.write_text(target, "{}")
    assert target.read_text() == "{}" and no_leftovers(tmp_path)


def test_sigkill_in_the_middle_of_a_write_keeps_the_earlier_file(tmp_path):
    """A process killed while writing 100 chunks leaves the earlier file byte-identical."""
    target = tmp_path / "trace.csv"
    earlier = b"t,x\n" + b"0.1,0.2\n" * 40_000
    target.write_bytes(earlier)
    script = textwrap.dedent(
        f"""
        import sys, time
        from smcjax._spec.files import atomic_write
        with atomic_write({str(target)!r}, "wb") as handle:
            for i in range(100):
                handle.write(b"9" * 65536)
                handle.flush()
                if i == 3:
                    print("writing", flush=True)
                time.sleep(0.05)
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script],
        stdout=subprocess.PIPE,
        env={**os.environ, "PYTHONPATH": str(Path(smcjax.__file__).parents[1])},
    )
    assert proc.stdout.readline() == b"writing\n"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    assert target.read_bytes() == earlier


def test_figure_is_written_atomically_in_its_suffix_format(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from smcjax import plot

    path = tmp_path / "fig.svg"
    fig, _ = plt.subplots()
    plot._save(fig, path)
    assert path.read_text().lstrip().startswith("<?xml")
    before = path.read_bytes()
    fig, _ = plt.subplots()
    monkeypatch.setattr(
        _atomic.os, "fsync", lambda fd: (_ for _ in ()).throw(OSError(errno.ENOSPC, "full"))
    )
    with pytest.raises(ConfigError, match="full"):
        plot._save(fig, path)
    assert path.read_bytes() == before and no_leftovers(tmp_path)


def test_figure_formats_match_matplotlib():
    from matplotlib.backend_bases import FigureCanvasBase

    supported = set(FigureCanvasBase.get_supported_filetypes())
    assert set(_output.FIGURE_FORMATS) <= supported
    # avif needs an optional Pillow plugin; every other format matplotlib lists is offered.
    assert supported - set(_output.FIGURE_FORMATS) <= {"avif"}


# ------------------------------------------------------------ output paths, before work


@pytest.fixture
def no_compute(monkeypatch):
    """Any rollout, tuning or refinement fails the test: refusals must come before work."""

    def forbidden(*args, **kwargs):
        raise AssertionError("the command started working before refusing its output path")

    import smcjax._sim.build
    import smcjax._tuning.refine
    import smcjax._tuning.tune

    monkeypatch.setattr(smcjax._sim.build, "load_scenario", forbidden)
    monkeypatch.setattr(smcjax._tuning.tune, "tune", forbidden)
    monkeypatch.setattr(smcjax._tuning.refine, "refine", forbidden)


def bad_file_path(kind: str, tmp_path: Path, name: str) -> str:
    folder = tmp_path / "a_folder"
    folder.mkdir(exist_ok=True)
    a_file = tmp_path / "a_file.txt"
    a_file.write_text("x")
    return {
        "empty": "",
        "blank": "   ",
        "folder": str(folder),
        "under_a_file": str(a_file / name),
        "proc": f"/proc/no-such-{name}/{name}",
    }[kind]


COMMANDS = {
    "simulate": lambda out: ["simulate", str(VDP), "--out", out],
    "tune": lambda out: ["tune", str(VDP), "--out", out],
    "refine": lambda out: ["refine", "gains.json", "--out", out],
}
BAD_KINDS = ("empty", "blank", "folder", "under_a_file", "proc")
NAMES = st.from_regex(r"[a-z][a-z0-9_]{0,12}\.(json|csv)", fullmatch=True)


def run_main(args, capsys):
    try:
        code = main(args)
    except SystemExit as stop:  # argparse usage errors exit through SystemExit
        code = stop.code
    err = capsys.readouterr().err
    return code, err


def assert_one_line_refusal(code, err, *fragments):
    assert code == 2, err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    for fragment in fragments:
        assert fragment in err, err


@FAST
@given(command=st.sampled_from(sorted(COMMANDS)), kind=st.sampled_from(BAD_KINDS), name=NAMES)
def test_bad_out_paths_are_refused_before_any_work(
    tmp_path, capsys, no_compute, command, kind, name
):
    out = bad_file_path(kind, tmp_path, name)
    code, err = run_main(COMMANDS[command](out), capsys)
    assert_one_line_refusal(code, err, "--out")


@FAST
@given(
    option=st.sampled_from(["--plot", "--checkpoint"]),
    kind=st.sampled_from(BAD_KINDS),
    name=NAMES,
)
def test_bad_plot_and_checkpoint_paths_are_refused_before_any_work(
    tmp_path, capsys, no_compute, option, kind, name
):
    path = bad_file_path(kind, tmp_path, name.replace(".json", ".png").replace(".csv", ".png"))
    args = ["tune", str(VDP), "--out", str(tmp_path / "g.json"), option, path]
    code, err = run_main(args, capsys)
    assert_one_line_refusal(code, err, option)


@FAST
@given(
    command=st.sampled_from(["simulate", "tune"]),
    suffix=st.from_regex(r"\.[a-z0-9]{0,5}", fullmatch=True).filter(
        lambda s: s[1:] not in _output.FIGURE_FORMATS
    ),
)
def test_unsupported_figure_formats_are_refused_before_any_work(
    tmp_path, capsys, no_compute, command, suffix
):
    csv = tmp_path / "trace.csv"
    csv.write_text("earlier")
    args = [command, str(VDP), "--out", str(csv), "--plot", str(tmp_path / f"fig{suffix}")]
    code, err = run_main(args, capsys)
    assert_one_line_refusal(code, err, "unsupported figure format", "valid: eps")
    assert csv.read_text() == "earlier"


def test_one_file_for_two_outputs_is_refused(tmp_path, capsys, no_compute):
    same = str(tmp_path / "g.json")
    code, err = run_main(["tune", str(VDP), "--out", same, "--checkpoint", same], capsys)
    assert_one_line_refusal(code, err, "same file")


@pytest.mark.parametrize("command", ["demo", "reproduce"])
def test_demo_and_reproduce_refuse_an_existing_file_as_out(
    tmp_path, capsys, no_compute, monkeypatch, command
):
    import smcjax._reproduce

    monkeypatch.setattr(smcjax._reproduce, "reproduce", lambda *a, **k: 1 / 0)
    existing = tmp_path / "results"
    existing.write_text("mine")
    code, err = run_main([command, "--out", str(existing)], capsys)
    assert_one_line_refusal(code, err, "existing file")
    assert existing.read_text() == "mine"


@FAST
@given(
    name=st.one_of(
        st.text(min_size=1, max_size=300),
        st.text(alphabet="ab/.\x00", min_size=1, max_size=20),
        st.integers(256, 5000).map(lambda n: "x" * n),
    ),
    folder=st.booleans(),
)
def test_any_path_text_is_accepted_or_refused_in_one_line(tmp_path, name, folder):
    """Names the OS refuses (too long, NUL bytes, ...) are ConfigErrors, never tracebacks."""
    path = str(tmp_path / "sub") + "/" + name
    check = _output.check_output_folder if folder else _output.check_output_file
    try:
        check(path, "--out")
    except ConfigError as err:
        assert "\n" not in str(err) and len(str(err)) < 600
    assert no_leftovers(tmp_path)


def test_missing_folders_that_can_be_made_are_accepted(tmp_path):
    target = tmp_path / "new" / "deeper" / "g.json"
    assert _output.check_output_file(target, "--out") == target
    assert not (tmp_path / "new").exists(), "checking must not create anything"


def test_a_full_disk_at_the_end_is_one_line_and_keeps_the_earlier_trace(
    tmp_path, monkeypatch, capsys
):
    """`simulate` whose trace cannot be written at the end: exit 2, one line, earlier CSV."""
    scenario = tmp_path / "vdp.toml"
    scenario.write_text(VDP.read_text().replace("t1 = 10.0", "t1 = 0.2"))
    trace = tmp_path / "trace.csv"
    trace.write_text("earlier trace\n")

    def full_disk(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(_atomic.os, "fsync", full_disk)
    code, err = run_main(["simulate", str(scenario), "--out", str(trace)], capsys)
    assert_one_line_refusal(code, err, "No space left on device", "earlier file")
    assert trace.read_text() == "earlier trace\n"
    assert no_leftovers(tmp_path)


@pytest.mark.parametrize(
    ("extra", "start"),
    [
        (["--out", "/proc/x/g.json"], "smcjax: error: --out '/proc/x/g.json'"),
        (["--out", "g.json", "--plot", "fig.txt"], "smcjax: error: --plot 'fig.txt'"),
        (["--out", "g.json", "--seed", str(2**64)], "smcjax tune: error: argument --seed"),
        (["--out", "g.json", "--particles", "nan"], "smcjax tune: error: argument --particles"),
    ],
)
def test_bad_arguments_in_a_real_process(tmp_path, extra, start):
    """The in-process refusals are what a real `python -m smcjax` prints, before any work."""
    began = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "smcjax", "tune", str(VDP), *extra],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith(start), proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not list(tmp_path.iterdir()), "nothing written"
    assert time.perf_counter() - began < 120, "refused without tuning"


# -------------------------------------------------------------------- numeric arguments

INT_OPTIONS = {
    ("tune", "--particles"): (1, 1_000_000),
    ("tune", "--iterations"): (1, 1_000_000),
    ("tune", "--subswarms"): (1, 1_000_000),
    ("tune", "--checkpoint-every"): (1, 1_000_000),
    ("tune", "--seed"): (0, 2**32 - 1),
    ("demo", "--seed"): (0, 2**32 - 1),
    ("demo", "--particles"): (1, 1_000_000),
}
POSITIONAL = {"tune": ["s.toml", "--out", "g.json"]}


def parse(command, option, text):
    return build_parser().parse_args([command, *POSITIONAL.get(command, []), option, text])


@FAST
@given(
    key=st.sampled_from(sorted(INT_OPTIONS)),
    bad=st.one_of(
        st.integers(max_value=-1).map(str),
        st.integers(min_value=2**32).map(str),
        st.sampled_from(["2^64", "1e3", "nan", "inf", "-inf", "", "ten", "0x10", "1.5"]),
        st.floats(allow_nan=True).map(repr),
    ),
)
def test_out_of_range_whole_numbers_are_usage_errors(capsys, key, bad):
    command, option = key
    lo, hi = INT_OPTIONS[key]
    try:
        value = int(bad)
    except ValueError:
        value = None
    if value is not None and lo <= value <= hi:
        return  # a float repr such as "0" can land in range: nothing to refuse
    with pytest.raises(SystemExit) as stop:
        parse(command, option, bad)
    err = capsys.readouterr().err
    assert stop.value.code == 2 and option in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


@FAST
@given(key=st.sampled_from(sorted(INT_OPTIONS)), data=st.data())
def test_whole_numbers_in_range_are_accepted(key, data):
    command, option = key
    lo, hi = INT_OPTIONS[key]
    value = data.draw(st.integers(lo, hi))
    args = parse(command, option, str(value))
    assert getattr(args, option.lstrip("-").replace("-", "_")) == value


@pytest.fixture(scope="module")
def gains_document(tmp_path_factory):
    """A GAINS.json by hand (no tuning): refine checks its settings before any rollout."""
    import json

    import smcjax as sj

    scenario = sj.load_scenario(VDP)
    path = tmp_path_factory.mktemp("gains") / "gains.json"
    document = {
        "schema": "smcjax.gains/1",
        "scenario": scenario.to_dict(),
        "gains": dict(scenario.controller.gains),
    }
    path.write_text(json.dumps(document))
    return path


@FAST
@given(option=st.sampled_from(["--lr", "--clip-norm", "--steps"]), data=st.data())
def test_refine_rejects_non_finite_non_positive_or_huge_settings(
    tmp_path, capsys, monkeypatch, gains_document, option, data
):
    """Through the whole CLI in-process; refine's settings are checked before any rollout."""
    import smcjax._tuning.refine

    def no_compile(*args, **kwargs):
        raise AssertionError("refine compiled before refusing its settings")

    monkeypatch.setattr(smcjax._tuning.refine, "make_cost", no_compile)
    if option == "--steps":
        bad = data.draw(
            st.one_of(st.integers(max_value=0), st.integers(min_value=1_000_001)).map(str)
        )
    else:
        bad = data.draw(
            st.one_of(
                st.floats(max_value=0.0).map(repr),
                st.sampled_from(["nan", "inf", "-inf", "1e999", "NaN", "-0.0"]),
            )
        )
    args = ["refine", str(gains_document), "--out", str(tmp_path / "r.json"), f"{option}={bad}"]
    code, err = run_main(args, capsys)
    fragment = {"--lr": "learning rate", "--clip-norm": "clip norm", "--steps": "steps must"}
    assert_one_line_refusal(code, err, fragment[option])
    assert not (tmp_path / "r.json").exists()
