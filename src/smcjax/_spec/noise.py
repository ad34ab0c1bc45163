"""A sensor noise realisation on file: what ``smcjax simulate --export-noise`` writes and the
NumPy bridge replays (docs/tank-bridge.md, "Output feedback").

The JAX rollout draws the ``[sensor]`` noise from the scenario's seed (``smcjax._sim.sensor``:
the draw of sample k is ``normal(fold_in(key, k))``); the bridge, which has no JAX, cannot draw
the same numbers, so the realisation travels as a file. One CSV row per draw (per sample in
sampled mode, per step in continuous mode), before quantisation:

    k,t,h
    0,0.0,0.0012...
    1,0.02,-0.0031...

``k`` the draw's index, ``t`` its time [s] (k T_s, or k dt), then sigma_i xi_(k, i) for each
measured signal in the sensor's order, in its unit. The numbers are written as Python's
``repr``, which reads back to the same float64 bit for bit.

Pure Python (no NumPy, no JAX): the schema layer's rule.
"""

import csv
import io
import math
from typing import NamedTuple

from .errors import ConfigError
from .files import atomic_write
from .schema.read import read_text
from .text import cut, quoted

#: The columns before the measured signals'.
HEAD = ("k", "t")
#: What the messages call the file.
WHAT = "noise realisation"


class NoiseRealisation(NamedTuple):
    """A realisation read back: the measured signals' names, the draws' times and values.

    Attributes
    ----------
    signals : tuple of str
        The measured signals, in the sensor's order.
    times : tuple of float
        t_k of each draw [s].
    values : tuple of tuple of float
        sigma_i xi_(k, i): one tuple per draw, one value per signal.
    source : str
        The file it came from (for messages).
    """

    signals: tuple
    times: tuple
    values: tuple
    source: str = WHAT

    def __len__(self) -> int:
        return len(self.values)

    def check(self, signals, sample_time: float, samples: int) -> "NoiseRealisation":
        """Refuse a realisation that cannot feed a loop measuring ``signals`` every
        ``sample_time`` s for ``samples`` samples (k = 0 .. samples - 1); returns itself."""
        where = f"{WHAT} {self.source}"
        if tuple(signals) != self.signals:
            raise ConfigError(
                f"{where} has the signals {', '.join(self.signals)}; the scenario's sensor "
                f"measures {', '.join(signals)}"
            )
        if len(self.times) > 1:
            spacing = self.times[1] - self.times[0]
            if not math.isclose(spacing, sample_time, rel_tol=1e-9):
                raise ConfigError(
                    f"{where} has a draw every {spacing:g} s; the loop samples every "
                    f"{sample_time:g} s (export it from a run in mode 'sampled' at that "
                    "sample_time)"
                )
        if len(self) < samples:
            raise ConfigError(
                f"{where} has {len(self)} draws; the run needs {samples} (k = 0 .. "
                f"{samples - 1}): export it from a run at least as long"
            )
        return self


def write_noise(path, signals, times, values) -> None:
    """Write a realisation (atomically, ``smcjax._spec.files``).

    Parameters
    ----------
    path : str or Path
        The CSV to write.
    signals : sequence of str
        The measured signals' names.
    times : sequence of float
        t_k [s].
    values : sequence of sequence of float
        sigma_i xi_(k, i), one row per draw.
    """
    with atomic_write(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow([*HEAD, *signals])
        for k, (t, row) in enumerate(zip(times, values, strict=True)):
            writer.writerow([k, repr(float(t)), *(repr(float(v)) for v in row)])


def _number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"{where} is {quoted(cut(text))}, not a number") from None
    if not math.isfinite(value):
        raise ConfigError(f"{where} is {text}, not a finite number")
    return value


def read_noise(path) -> NoiseRealisation:
    """Read a realisation written by :func:`write_noise`; every fault of the file is one
    :class:`ConfigError` line naming the file, the row and what was expected."""
    source = quoted(str(path))
    text = read_text(path, WHAT)
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise ConfigError(f"{WHAT} {source} is empty; expected a header k,t,<signal>...")
    header = tuple(name.strip() for name in rows[0])
    if header[:2] != HEAD or len(header) < 3 or "" in header or len(set(header)) < len(header):
        raise ConfigError(
            f"{WHAT} {source} has the header {quoted(cut(','.join(header)))}; expected "
            "k,t,<signal>... (smcjax simulate --export-noise)"
        )
    signals = header[2:]
    times, values = [], []
    for index, row in enumerate(rows[1:]):
        line = index + 2
        if len(row) != len(header):
            raise ConfigError(
                f"{WHAT} {source} line {line} has {len(row)} fields; the header has {len(header)}"
            )
        k = _number(row[0], f"{WHAT} {source} line {line}: k")
        if k != index:
            raise ConfigError(f"{WHAT} {source} line {line}: k is {row[0]}, expected {index}")
        times.append(_number(row[1], f"{WHAT} {source} line {line}: t"))
        values.append(
            tuple(
                _number(v, f"{WHAT} {source} line {line}: {name}")
                for name, v in zip(signals, row[2:], strict=True)
            )
        )
    if not values:
        raise ConfigError(f"{WHAT} {source} has a header but no draws")
    return NoiseRealisation(signals, tuple(times), tuple(values), source)
