"""Outputs never fail badly: atomic writes, output paths and numeric arguments checked first.

The atomic-write helper is tested with injected failures (a full disk at any point of the
write, a SIGKILL of a process in the middle of one): the earlier file stays byte for byte.
Families of bad output paths and bad numbers go through the CLI's own entry point
in-process (``smcjax._cli.main.main``, what ``python -m smcjax`` exits with), with the
compute functions replaced by ones that fail the test: a refusal must come before any work.
"""

import contextlib
import errno
import json
import os
import select
import signal
import socket
import stat
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import smcjax
from smcjax._cli import _output
from smcjax._cli.main import build_parser, main
from smcjax._spec import files
from smcjax._spec.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
VDP = ROOT / "examples" / "van_der_pol_tracking.toml"
FAST = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def no_leftovers(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


def fresh_folder(tmp_path: Path) -> Path:
    """A new folder per hypothesis example (``tmp_path`` is shared by all of them)."""
    return Path(tempfile.mkdtemp(dir=tmp_path))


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
        with files.atomic_write(target, "wb" if binary else "w", newline="") as handle:
            chunk = new[:written]
            handle.write(chunk if binary else chunk.decode("latin-1"))
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert target.read_bytes() == old
    assert no_leftovers(tmp_path)


WRITE_ERRNOS = (errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EDQUOT, errno.EIO, errno.EFBIG)


@FAST
@given(
    failing=st.sampled_from(["mkstemp", "fsync", "replace"]),
    code=st.sampled_from(WRITE_ERRNOS),
    through_link=st.booleans(),
)
def test_a_failing_step_of_the_write_is_one_line_and_keeps_the_earlier_file(
    tmp_path, monkeypatch, failing, code, through_link
):
    """Any errno at any step (temporary file, fsync, rename), written directly or through a
    symlink: one line naming the reason, the earlier file and the link as they were."""
    folder = fresh_folder(tmp_path)
    target = folder / "g.json"
    target.write_text("earlier\n")
    path = folder / "link.json"
    path.symlink_to(target.name)

    def fails(*args, **kwargs):
        raise OSError(code, os.strerror(code))

    owner = files.tempfile if failing == "mkstemp" else files.os
    with monkeypatch.context() as patch:
        patch.setattr(owner, failing, fails)
        with pytest.raises(ConfigError) as raised:
            files.write_text(path if through_link else target, "x" * 100_000)
    message = str(raised.value)
    assert os.strerror(code) in message and "earlier file" in message and "\n" not in message
    assert target.read_text() == "earlier\n" and os.readlink(path) == target.name
    assert no_leftovers(folder)


def test_an_exception_inside_the_block_keeps_the_earlier_file(tmp_path):
    target = tmp_path / "t.csv"
    target.write_text("a,b\n")
    with pytest.raises(ZeroDivisionError):
        with files.atomic_write(target) as handle:
            handle.write("partial")
            1 / 0  # noqa: B018
    assert target.read_text() == "a,b\n" and no_leftovers(tmp_path)


def test_a_success_replaces_the_file_and_keeps_its_permissions(tmp_path):
    target = tmp_path / "sub" / "r.json"
    files.write_text(target, "one")
    assert target.read_text() == "one"
    target.chmod(0o640)
    files.write_bytes(target, b"two")
    assert target.read_bytes() == b"two"
    assert target.stat().st_mode & 0o777 == 0o640
    assert no_leftovers(target.parent)


def test_a_name_at_the_length_limit_is_written(tmp_path):
    target = tmp_path / ("g" * 250 + ".json")
    files.write_text(target, "{}")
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
        files.os, "fsync", lambda fd: (_ for _ in ()).throw(OSError(errno.ENOSPC, "full"))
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


# ----------------------------------------------- write through links, stream to devices


def make_chain(folder: Path, target: Path, depth: int, absolute: list[bool], nest: list[bool]):
    """``depth`` symlinks ending at ``target``, each relative or absolute, in ``folder`` or a
    subfolder of it; returns the first link."""
    following = target
    for index in reversed(range(depth)):
        link = (folder / "sub" if nest[index] else folder) / f"l{index}.png"
        link.parent.mkdir(exist_ok=True)
        pointer = following if absolute[index] else os.path.relpath(following, link.parent)
        link.symlink_to(pointer)
        following = link
    return following


@FAST
@given(
    depth=st.integers(1, 4),
    absolute=st.lists(st.booleans(), min_size=4, max_size=4),
    nest=st.lists(st.booleans(), min_size=4, max_size=4),
    existing=st.booleans(),
    target_elsewhere=st.booleans(),
    binary=st.booleans(),
)
def test_a_symlink_chain_is_written_through_and_kept(
    tmp_path, monkeypatch, depth, absolute, nest, existing, target_elsewhere, binary
):
    """The temporary file goes beside the resolved target and replaces it; every link of the
    chain stays the link it was; a dangling chain creates its target; the mode is kept."""
    folder = fresh_folder(tmp_path)
    target = (folder / "elsewhere" if target_elsewhere else folder) / "target.png"
    target.parent.mkdir(exist_ok=True)
    if existing:
        target.write_bytes(b"earlier")
        target.chmod(0o640)
    first = make_chain(folder, target, depth, absolute, nest)
    links = {link: os.readlink(link) for link in folder.rglob("l*.png")}
    renames = []
    replace = os.replace

    def spy(source, destination):
        renames.append((Path(source), Path(destination)))
        replace(source, destination)

    with monkeypatch.context() as patch:
        patch.setattr(files.os, "replace", spy)
        if binary:
            files.write_bytes(first, b"new \x00 bytes")
        else:
            files.write_text(first, "new text")
    assert target.read_bytes() == (b"new \x00 bytes" if binary else b"new text")
    assert {link: os.readlink(link) for link in folder.rglob("l*.png")} == links
    assert all(link.is_symlink() for link in links)
    [(source, destination)] = renames
    resolved = Path(os.path.realpath(target))
    assert destination == resolved and source.parent == resolved.parent
    if existing:
        assert target.stat().st_mode & 0o777 == 0o640
    assert all(no_leftovers(p) for p in (folder, folder / "sub", target.parent) if p.exists())


def test_a_symlink_loop_is_one_line_and_creates_nothing(tmp_path, capsys):
    (tmp_path / "a.csv").symlink_to("b.csv")
    (tmp_path / "b.csv").symlink_to("a.csv")
    with pytest.raises(ConfigError, match="symbolic links") as raised:
        files.write_text(tmp_path / "a.csv", "x")
    assert "\n" not in str(raised.value)
    code, err = run_main(["simulate", str(VDP), "--out", str(tmp_path / "a.csv")], capsys)
    assert_one_line_refusal(code, err, "--out", "symbolic links")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "b.csv"]
    assert (tmp_path / "a.csv").is_symlink() and (tmp_path / "b.csv").is_symlink()


def node_identity(path) -> tuple:
    info = os.lstat(path)
    return info.st_ino, stat.S_IFMT(info.st_mode), info.st_rdev


@pytest.fixture
def char_device(tmp_path):
    """``char_device("null" | "full")``: a private node of /dev/null or /dev/full in
    ``tmp_path`` (the same driver; a writer that replaced it would harm nothing), or, where
    nodes cannot be made, the real one, but only for a user who cannot replace it."""
    numbers = {"null": (1, 3), "full": (1, 7)}

    def make(name: str) -> Path:
        node = tmp_path / f"dev_{name}"
        if not node.exists():
            try:
                os.mknod(node, 0o666 | stat.S_IFCHR, os.makedev(*numbers[name]))
            except (OSError, AttributeError):
                if os.name != "posix" or os.geteuid() == 0 or os.access("/dev", os.W_OK):
                    pytest.skip("cannot make a private device node here")
                return Path("/dev") / name
        return node

    return make


@pytest.mark.parametrize("binary", [False, True])
def test_a_character_device_is_streamed_to_and_never_replaced(char_device, binary):
    null, full = char_device("null"), char_device("full")
    before = {path: node_identity(path) for path in (null, full)}
    data = b"t,x\n" * 10_000
    if binary:
        files.write_bytes(null, data)
    else:
        files.write_text(null, data.decode())
    with pytest.raises(ConfigError, match="No space left on device") as raised:
        files.write_bytes(full, data) if binary else files.write_text(full, data.decode())
    assert "\n" not in str(raised.value)
    assert {path: node_identity(path) for path in (null, full)} == before
    assert all(stat.S_ISCHR(os.stat(path).st_mode) for path in (null, full))
    assert no_leftovers(null.parent)


def test_a_terminal_is_streamed_to_through_a_symlink(tmp_path):
    """A pseudo-terminal (a character device outside ``tmp_path``): the text arrives at the
    other end and the device node, and the link to it, stay what they were."""
    leader, follower = os.openpty()
    try:
        device = os.ttyname(follower)
        link = tmp_path / "tty.csv"
        link.symlink_to(device)
        before = node_identity(device)
        files.write_text(link, "a,b\n")
        readable, _, _ = select.select([leader], [], [], 10)
        assert readable, "nothing arrived at the terminal"
        assert os.read(leader, 100).replace(b"\r\n", b"\n") == b"a,b\n"
        assert node_identity(device) == before and stat.S_ISCHR(before[1])
        assert link.is_symlink() and os.readlink(link) == device
    finally:
        os.close(leader)
        os.close(follower)


def read_fifo_in_background(fifo: Path) -> tuple[threading.Thread, list]:
    received: list = []

    def read():
        with open(fifo, "rb") as handle:
            received.append(handle.read())

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    return reader, received


@pytest.mark.parametrize("through_link", [False, True])
@pytest.mark.parametrize("binary", [False, True])
def test_a_fifo_is_streamed_to_and_never_replaced(tmp_path, binary, through_link):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    path = fifo
    if through_link:
        path = tmp_path / "link.csv"
        path.symlink_to(fifo.name)
    before = node_identity(fifo)
    reader, received = read_fifo_in_background(fifo)
    data = b"row\n" * 50_000  # more than a pipe buffer: the writer waits on the reader
    files.write_bytes(path, data) if binary else files.write_text(path, data.decode())
    reader.join(30)
    assert received == [data]
    assert node_identity(fifo) == before and stat.S_ISFIFO(before[1])
    assert no_leftovers(tmp_path)


def test_dash_is_standard_output(tmp_path, monkeypatch, capsysbinary):
    monkeypatch.chdir(tmp_path)
    files.write_text("-", "text,1\n")
    files.write_bytes("-", b"\x89PNG\x00")
    assert capsysbinary.readouterr().out == b"text,1\n\x89PNG\x00"
    assert not Path("-").exists()


def test_dev_stdout_on_a_pipe_is_streamed_to(tmp_path):
    """/dev/stdout of a process whose output is a pipe is a link, through /proc, to no file
    name: written by opening it, the bytes reach the pipe and nothing is created or replaced.
    (A private link like /dev/stdout's: a writer that replaced it would harm nothing.)"""
    link = tmp_path / "stdout"
    link.symlink_to("/proc/self/fd/1")
    script = f"from smcjax._spec.files import write_text; write_text({str(link)!r}, 'a,b\\n')"
    proc = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        timeout=60,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(Path(smcjax.__file__).parents[1])},
    )
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, b"a,b\n", b"")
    assert os.listdir(tmp_path) == ["stdout"] and os.readlink(link) == "/proc/self/fd/1"


@pytest.mark.parametrize("kind", ["block device", "socket"])
def test_other_special_files_are_refused_and_kept(kind, capsys):
    folder = Path(tempfile.mkdtemp(prefix="smcjax-"))  # short: a socket name has ~100 bytes
    node = folder / "node"
    try:
        if kind == "socket":
            server = socket.socket(socket.AF_UNIX)
            server.bind(str(node))
        else:
            try:  # a loop device number nothing uses; writing it is refused before opening
                os.mknod(node, 0o600 | stat.S_IFBLK, os.makedev(7, 250))
            except (OSError, AttributeError):
                pytest.skip("cannot make a block device node here")
        before = node_identity(node)
        with pytest.raises(ConfigError, match=f"it is a {kind}"):
            files.write_text(node, "x")
        code, err = run_main(["simulate", str(VDP), "--out", str(node)], capsys)
        assert_one_line_refusal(code, err, f"is a {kind}")
        assert node_identity(node) == before and os.listdir(folder) == ["node"]
    finally:
        if kind == "socket":
            server.close()
        node.unlink(missing_ok=True)
        folder.rmdir()


@pytest.mark.skipif(os.name != "posix" or os.geteuid() != 0, reason="needs root to chown")
def test_a_file_of_another_owner_keeps_its_owner(tmp_path):
    target = tmp_path / "theirs.json"
    target.write_text("earlier")
    os.chown(target, 12345, 23456)
    files.write_text(target, "new")
    info = target.stat()
    assert (info.st_uid, info.st_gid, target.read_text()) == (12345, 23456, "new")


# ------------------------------------------------------------ output paths, before work


@pytest.fixture
def no_compute(monkeypatch):
    """Any rollout, tuning or refinement fails the test: refusals must come before work."""

    def forbidden(*args, **kwargs):
        raise AssertionError("the command started working before refusing its output path")

    import smcjax._cli.simulate
    import smcjax._spec.schema
    import smcjax._tuning.refine
    import smcjax._tuning.tune

    monkeypatch.setattr(smcjax._spec.schema, "load_scenario", forbidden)
    monkeypatch.setattr(smcjax._cli.simulate, "load_scenario", forbidden)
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
    "pareto pick": lambda out: ["pareto", "pick", "front.json", "--index", "0", "--out", out],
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

    monkeypatch.setattr(files.os, "fsync", full_disk)
    code, err = run_main(["simulate", str(scenario), "--out", str(trace)], capsys)
    assert_one_line_refusal(code, err, "No space left on device", "earlier file")
    assert trace.read_text() == "earlier trace\n"
    assert no_leftovers(tmp_path)


# ------------------------------------------------ an output never replaces an input


@pytest.fixture
def no_reads(monkeypatch, no_compute):
    """Reading any input fails the test: an output naming an input is refused before."""

    def forbidden(*args, **kwargs):
        raise AssertionError("the command read an input before refusing its output path")

    import smcjax._identify.log
    import smcjax._spec.schema.read
    import smcjax._tuning.tune

    for module in (smcjax._spec.schema.read, smcjax._identify.log, smcjax._tuning.tune):
        monkeypatch.setattr(module, "read_input", forbidden)


#: Another spelling of ``work/name``, from the working folder ``work``; some make a link.
SPELLINGS = (
    "same",
    "dot",
    "parent",
    "absolute",
    "dot segment",
    "double slash",
    "hard link",
    "linked folder",
    "symlink chain",
)


def spell(how: str, work: Path, name: str, data) -> str:
    if how == "same":
        return name
    if how == "dot":
        return f"./{name}"
    if how == "parent":
        return f"../{work.name}/{name}"
    if how == "absolute":
        return str(work / name)
    if how == "dot segment":
        return f"{work}/./{name}"
    if how == "double slash":
        return f"{work}//{name}"
    if how == "hard link":
        os.link(work / name, work / "hard.png")
        return "hard.png"
    if how == "linked folder":
        (work / "alias").symlink_to(work if data.draw(st.booleans()) else ".")
        return f"alias/{name}"
    depth = data.draw(st.integers(1, 3))
    flags = st.lists(st.booleans(), min_size=3, max_size=3)
    first = make_chain(work, work / name, depth, data.draw(flags), data.draw(flags))
    return os.path.relpath(first, work)


# (command, the input, the output): the arguments, given the input's and the output's paths.
CLASHES = {
    ("simulate", "scenario", "--out"): lambda i, o: ["simulate", i, "--out", o],
    ("simulate", "scenario", "--plot"): lambda i, o: [
        "simulate", i, "--out", "trace.csv", "--plot", o,
    ],
    ("simulate", "--gains file", "--out"): lambda i, o: [
        "simulate", str(VDP), "--gains", i, "--out", o,
    ],
    ("tune", "scenario", "--out"): lambda i, o: ["tune", i, "--out", o],
    ("tune", "scenario", "--plot"): lambda i, o: ["tune", i, "--out", "g.json", "--plot", o],
    ("tune", "scenario", "--checkpoint"): lambda i, o: [
        "tune", i, "--out", "g.json", "--checkpoint", o, "--resume",
    ],
    ("refine", "gains file", "--out"): lambda i, o: ["refine", i, "--out", o],
    ("identify", "scenario", "--out"): lambda i, o: [
        "identify", i, "--log", "log.csv", "--fit", "mu", "--out", o,
    ],
    ("identify", "--log", "--out"): lambda i, o: [
        "identify", str(VDP), "--log", i, "--fit", "mu", "--out", o,
    ],
    ("identify", "--log", "--plot"): lambda i, o: [
        "identify", str(VDP), "--log", i, "--fit", "mu", "--out", "f.toml", "--plot", o,
    ],
    ("tank run", "--gains file", "--log"): lambda i, o: ["tank", "run", "--gains", i, "--log", o],
}  # fmt: skip


@FAST
@given(
    case=st.sampled_from(sorted(CLASHES)),
    input_how=st.sampled_from(["same", "absolute"]),
    output_how=st.sampled_from(SPELLINGS),
    data=st.data(),
)
def test_an_output_naming_an_input_is_refused_before_any_work(
    tmp_path, capsys, no_reads, case, input_how, output_how, data
):
    """Every command and output flag, the output spelled any way that reaches the input
    (``./x``, ``../dir/x``, a hard link, a symlink chain, a linked folder): one line, exit 2,
    the input byte for byte."""
    command, what, option = case
    work = fresh_folder(tmp_path)
    name = "input.png"  # a figure suffix, so that --plot's format check lets it through
    (work / name).write_bytes(b"the input, never to be replaced\n")
    with contextlib.chdir(work):
        given_input = spell(input_how, work, name, data)
        given_output = spell(output_how, work, name, data)
        code, err = run_main(CLASHES[case](given_input, given_output), capsys)
    assert_one_line_refusal(code, err, option, f"is the {what}", "would replace the input")
    assert (work / name).read_bytes() == b"the input, never to be replaced\n"
    assert not (work / name).is_symlink()


@pytest.mark.parametrize("log", ["run.csv", "./run", "sub/../run.txt"])
def test_a_tank_run_summary_that_would_replace_the_gains_is_refused(
    tmp_path, capsys, no_reads, monkeypatch, log
):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    gains = tmp_path / "run.summary.json"
    gains.write_text("{}")
    code, err = run_main(["tank", "run", "--gains", "run.summary.json", "--log", log], capsys)
    assert_one_line_refusal(code, err, "the run summary", "is the --gains file")
    assert gains.read_text() == "{}" and sorted(os.listdir(tmp_path)) == [
        "run.summary.json",
        "sub",
    ]


def test_a_demo_folder_holding_its_scenario_is_refused(tmp_path, capsys, no_reads):
    scenario = tmp_path / "metrics.md"
    scenario.write_text("[plant]\n")
    code, err = run_main(["demo", "--scenario", str(scenario), "--out", str(tmp_path)], capsys)
    assert_one_line_refusal(code, err, "--out", "metrics.md", "is the --scenario")
    assert scenario.read_text() == "[plant]\n"


@FAST
@given(how=st.sampled_from(SPELLINGS[1:]), data=st.data())
def test_two_outputs_naming_one_file_in_any_spelling_are_refused(
    tmp_path, capsys, no_compute, how, data
):
    work = fresh_folder(tmp_path)
    (work / "g.png").write_text("earlier output")
    with contextlib.chdir(work):
        other = spell(how, work, "g.png", data)
        code, err = run_main(["tune", str(VDP), "--out", "g.png", "--checkpoint", other], capsys)
    assert_one_line_refusal(code, err, "--out and --checkpoint name the same file")
    assert (work / "g.png").read_text() == "earlier output"


# ---------------------------------------------- inputs: only regular files are read

#: Where each command reads a file, as arguments given that file's path.
INPUTS = {
    "simulate scenario": lambda i, t: ["simulate", i, "--out", t / "o.csv"],
    "simulate --gains": lambda i, t: ["simulate", VDP, "--gains", i, "--out", t / "o.csv"],
    "tune scenario": lambda i, t: ["tune", i, "--out", t / "g.json"],
    "refine gains": lambda i, t: ["refine", i, "--out", t / "r.json"],
    "identify scenario": lambda i, t: [
        "identify", i, "--log", t / "log.csv", "--fit", "mu", "--out", t / "f.toml",
    ],
    "identify --log": lambda i, t: [
        "identify", VDP, "--log", i, "--fit", "mu", "--out", t / "f.toml",
    ],
    "tank run --gains": lambda i, t: ["tank", "run", "--gains", i, "--log", t / "run.csv"],
    "tank serve --gains": lambda i, t: ["tank", "serve", "--gains", i],
    "demo --scenario": lambda i, t: ["demo", "--scenario", i, "--out", t / "demo"],
    "tune --resume --checkpoint": lambda i, t: [
        "tune", VDP, "--out", t / "g.json", "--checkpoint", i, "--resume",
    ],
    "pareto pick": lambda i, t: ["pareto", "pick", i, "--index", "0", "--out", t / "g.json"],
}  # fmt: skip
SPECIAL_INPUTS = ("FIFO", "FIFO behind a symlink", "folder", "character device")


def special_input(kind: str, folder: Path, char_device) -> tuple[Path, object]:
    """An input path of ``kind`` and what unblocks a reader stuck on it."""
    path = folder / "input"
    if kind.startswith("FIFO"):
        os.mkfifo(path)

        def release():  # a writer that comes and goes wakes a reader blocked in open()
            with contextlib.suppress(OSError):
                os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))

        if kind.endswith("symlink"):
            (folder / "link.toml").symlink_to(path)
            return folder / "link.toml", release
        return path, release
    if kind == "folder":
        path.mkdir()
        return path, lambda: None
    return char_device("null"), lambda: None


def within(seconds: float, call, release):
    """``call()``, failed if it blocks longer than ``seconds`` (then ``release()`` frees it)."""
    outcome: list = []
    worker = threading.Thread(target=lambda: outcome.append(call()), daemon=True)
    worker.start()
    worker.join(seconds)
    if worker.is_alive():
        release()
        worker.join(10)
        pytest.fail("reading the input blocked")
    assert outcome, "the call raised (see the thread's traceback above)"
    return outcome[0]


@FAST
@given(where=st.sampled_from(sorted(INPUTS)), kind=st.sampled_from(SPECIAL_INPUTS))
def test_an_input_that_is_not_a_regular_file_is_refused_without_blocking(
    tmp_path, capsys, char_device, where, kind
):
    """A FIFO (whose open() waits for a writer), a device or a folder as any command's input:
    refused in one line, exit 2, at once; never opened for reading, never replaced."""
    folder = fresh_folder(tmp_path)
    path, release = special_input(kind, folder, char_device)
    before = node_identity(path)
    args = [str(a) for a in INPUTS[where](str(path), folder)]
    code, err = within(60, lambda: run_main(args, capsys), release)
    # A folder given as --checkpoint is refused as an output first ("is a folder").
    assert_one_line_refusal(code, err, repr(str(path)))
    assert "not a regular file" in err or (kind == "folder" and "is a folder" in err), err
    assert node_identity(path) == before


# ------------------------------ streams and standard output from the command line


def short_scenario(folder: Path) -> Path:
    scenario = folder / "vdp.toml"
    scenario.write_text(VDP.read_text().replace("t1 = 10.0", "t1 = 0.2"))
    return scenario


def test_simulate_streams_to_devices_and_standard_output(
    tmp_path, monkeypatch, capsys, char_device
):
    """`--out /dev/null --plot /dev/null` (one device may take both), `--out -` (the CSV on
    standard output, the metrics on standard error) and `--out /dev/full` (one line, exit 2;
    the metrics were printed first): no device node is replaced."""
    monkeypatch.chdir(tmp_path)
    scenario = short_scenario(tmp_path)
    null, full = char_device("null"), char_device("full")
    before = {path: node_identity(path) for path in (null, full)}

    code = main(["simulate", str(scenario), "--out", str(null), "--plot", str(null)])
    out, err = capsys.readouterr()
    assert code == 0 and "ise" in out and not err

    code = main(["simulate", str(scenario), "--out", "-", "--json"])
    out, err = capsys.readouterr()
    assert code == 0 and out.startswith("t,x1,x2,u,e,s,y_d,I\r\n") and len(out.splitlines()) == 22
    assert '"ise"' in err and '"ise"' not in out

    code, err = run_main(["simulate", str(scenario), "--out", str(full)], capsys)
    assert_one_line_refusal(code, err, "No space left on device")
    assert {path: node_identity(path) for path in (null, full)} == before


def test_an_earlier_output_is_kept_when_a_later_one_fails(tmp_path, capsys, char_device):
    """The trace is written, the figure cannot be (a full device): exit 2, one line; the new
    trace stays, and the metrics were printed before."""
    scenario = short_scenario(tmp_path)
    trace = tmp_path / "trace.csv"
    trace.write_text("earlier trace\n")
    code = main(
        ["simulate", str(scenario), "--out", str(trace), "--plot", str(char_device("full"))]
    )
    out, err = capsys.readouterr()
    assert code == 2 and "No space left on device" in err and len(err.splitlines()) == 1
    assert "ise" in out
    assert trace.read_text().startswith("t,x1,x2") and len(trace.read_text().splitlines()) == 22


def test_tuned_gains_survive_an_output_that_cannot_be_written(tmp_path, capsys, char_device):
    """Long work is never lost: the gains are printed before GAINS.json is written, and the
    checkpoint holds the finished swarm."""
    scenario = short_scenario(tmp_path)
    checkpoint = tmp_path / "tune.ckpt"
    args = ["tune", str(scenario), "--out", str(char_device("full")), "--quiet"]
    args += ["--particles", "2", "--subswarms", "1", "--iterations", "1"]
    code = main([*args, "--checkpoint", str(checkpoint), "--checkpoint-every", "1"])
    out, err = capsys.readouterr()
    assert code == 2 and "No space left on device" in err and len(err.splitlines()) == 1
    assert out.startswith("tuned Kp") and "cost (ise)" in out and "wrote" not in out
    assert checkpoint.stat().st_size > 0


def test_a_checkpoint_on_standard_output_is_refused(capsys, no_compute):
    code, err = run_main(["tune", str(VDP), "--out", "g.json", "--checkpoint", "-"], capsys)
    assert_one_line_refusal(code, err, "--checkpoint must be a file")


def test_a_tank_log_streams_and_its_write_errors_are_one_line(
    tmp_path, monkeypatch, capsys, char_device
):
    """`tank run --log -`: the log on standard output, the report on standard error, no
    summary file; `--log /dev/full`: one line, exit 2, the device kept."""
    sys.path.insert(0, str(ROOT / "tests" / "bridge"))
    try:
        from tank_helpers import gains_document
    finally:
        sys.path.pop(0)
    monkeypatch.chdir(tmp_path)
    gains = tmp_path / "gains.json"
    gains.write_text(json.dumps(gains_document()))
    run = ["tank", "run", "--gains", str(gains), "--duration", "1", "--speed", "50"]
    code = main([*run, "--log", "-"])
    out, err = capsys.readouterr()
    assert code == 0 and out.startswith("k,t_planned_s") and out.rstrip().endswith("safe_stop")
    assert "tank run: completed" in err and "summary not written" in err
    assert sorted(os.listdir(tmp_path)) == ["gains.json"]
    full = char_device("full")
    before = node_identity(full)
    code, err = run_main([*run, "--log", str(full)], capsys)
    assert_one_line_refusal(code, err, "cannot write the log", "No space left on device")
    assert node_identity(full) == before


def test_a_fifo_input_in_a_real_process(tmp_path):
    """The real `python -m smcjax` refuses a FIFO scenario at once (before this, it hung)."""
    fifo = tmp_path / "scenario.toml"
    os.mkfifo(fifo)
    proc = subprocess.run(
        [sys.executable, "-m", "smcjax", "simulate", str(fifo), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().endswith(
        "it is a FIFO, not a regular file (reading it could block or never end)"
    )
    assert len(proc.stderr.strip().splitlines()) == 1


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
