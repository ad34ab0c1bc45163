"""The noise realisation file (``smcjax._spec.noise``): what ``smcjax simulate --export-noise``
writes reads back bit for bit; a file the bridge cannot replay is refused with one line, for
families of broken files (property-based)."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smcjax._spec.errors import ConfigError
from smcjax._spec.noise import read_noise, write_noise

HYPOTHESIS = settings(
    max_examples=40,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
FLOATS = st.floats(allow_nan=False, allow_infinity=False, width=64)


@HYPOTHESIS
@given(st.lists(st.tuples(FLOATS, FLOATS), min_size=1, max_size=30), st.floats(1e-6, 10.0))
def test_a_realisation_reads_back_bit_for_bit(tmp_path, rows, period):
    path = tmp_path / "noise.csv"
    times = [k * period for k in range(len(rows))]
    write_noise(path, ("theta", "x"), times, rows)
    noise = read_noise(path)
    assert noise.signals == ("theta", "x")
    assert noise.times == tuple(times)
    assert noise.values == tuple(rows)
    assert noise.check(("theta", "x"), period, len(rows)) is noise


def _valid(rows: int = 5, period: float = 0.1) -> list[list[str]]:
    return [["k", "t", "h"]] + [[str(k), repr(k * period), repr(0.01 * k)] for k in range(rows)]


def _text(table: list[list[str]]) -> str:
    return "".join(",".join(row) + "\n" for row in table)


def _broken(draw) -> tuple[str, str]:
    """A broken file's text and a fragment its refusal must hold ("": too short, refused by
    the check)."""
    table = _valid()
    kind = draw(st.sampled_from(["header", "fields", "k", "number", "finite", "empty", "short"]))
    row = draw(st.integers(1, len(table) - 1))
    if kind == "header":
        table[0] = draw(
            st.sampled_from([["t", "k", "h"], ["k", "t"], ["k", "t", ""], ["k", "t", "h", "h"]])
        )
        return _text(table), "expected k,t,<signal>"
    if kind == "fields":
        size = draw(st.sampled_from([1, 2, 4, 5]))
        table[row] = [str(row - 1)] + ["1.0"] * (size - 1)
        return _text(table), f"line {row + 1} has {size} fields"
    if kind == "k":
        wrong = draw(st.integers(-5, 50).filter(lambda k: k != row - 1))
        table[row][0] = str(wrong)
        return _text(table), f"line {row + 1}: k is {wrong}, expected {row - 1}"
    if kind == "number":
        table[row][2] = draw(st.sampled_from(["", "x", '"1,0"', "0x1p3", "--1", "1e"]))
        return _text(table), f"line {row + 1}: h is"
    if kind == "finite":
        column = draw(st.sampled_from([1, 2]))
        table[row][column] = draw(st.sampled_from(["nan", "inf", "-inf"]))
        return _text(table), "not a finite number"
    if kind == "empty":
        return draw(st.sampled_from([("", "is empty"), ("k,t,h\n", "no draws")]))
    return _text(table[: draw(st.integers(2, 5))]), ""


@HYPOTHESIS
@given(st.data())
def test_a_broken_file_is_refused_with_one_line(tmp_path, data):
    text, fragment = _broken(data.draw)
    path = tmp_path / "noise.csv"
    path.write_text(text)
    try:
        noise = read_noise(path)
    except ConfigError as err:
        message = str(err)
    else:
        # Read, but too short for the 5 samples the loop needs.
        with pytest.raises(ConfigError) as caught:
            noise.check(("h",), 0.1, 5)
        message = str(caught.value)
        assert "the run needs 5" in message
    assert "\n" not in message and len(message) < 400
    assert "noise realisation" in message and fragment in message


@HYPOTHESIS
@given(st.floats(1e-4, 1.0), st.floats(1e-4, 1.0), st.lists(st.sampled_from("hxyz"), max_size=3))
def test_a_realisation_for_another_loop_is_refused(tmp_path, period, other, signals):
    path = tmp_path / "noise.csv"
    path.write_text(_text(_valid(period=period)))
    noise = read_noise(path)
    if not math.isclose(period, other, rel_tol=1e-9):
        with pytest.raises(ConfigError, match=f"a draw every {period:g} s"):
            noise.check(("h",), other, 5)
    if tuple(signals) != ("h",):
        with pytest.raises(ConfigError, match="the scenario's sensor measures"):
            noise.check(tuple(signals) or ("x",), period, 5)


def test_a_missing_file_is_one_line(tmp_path):
    with pytest.raises(ConfigError, match="no such noise realisation"):
        read_noise(tmp_path / "missing.csv")
