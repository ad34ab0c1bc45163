"""What the cases share while they run: settings, the figure folder, progress, and the
registry of compared closed loops that the robustness and Lyapunov sections revisit."""

import dataclasses
import sys
import time
from pathlib import Path

from .runs import Batch, Run, Settings, load_case_scenario

STATED = "stated"
TUNED = "MPSO"


@dataclasses.dataclass
class ComparedLoop:
    """A law on a case, with its gain sets (``stated``, ``MPSO``) and their nominal runs."""

    case: str
    law: str
    scenario: object
    batch: Batch
    gains: dict
    runs: dict

    @property
    def system(self):
        return self.batch.system

    @property
    def config(self):
        return self.batch.config

    def run(self, source: str) -> Run:
        return self.runs[source]

    def simulate(self, gains, *, system=None, params=None, x0=None) -> Run:
        """A run of this loop with other gains and, optionally, another system (its traced
        settings changed), true plant parameters or initial state."""
        return self.batch.run(gains, system, params=params, x0=x0)

    def simulate_many(self, requests, *, system=None) -> list:
        """Runs of several :class:`Request` s, batched."""
        return self.batch.runs(requests, system)


class Progress:
    """A progress bar on stderr: ``[####----] 5/23  case: step``.

    On a terminal the line is redrawn in place; otherwise one line is written per step.
    """

    def __init__(self, total: int, stream=None, enabled: bool = True, width: int = 28):
        self.total, self.done, self.width, self.enabled = total, 0, width, enabled
        self.stream = stream or sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.start = time.perf_counter()

    def advance(self, label: str) -> None:
        self.done += 1
        if not self.enabled:
            return
        filled = int(self.width * min(self.done, self.total) / self.total)
        bar = "#" * filled + "-" * (self.width - filled)
        elapsed = time.perf_counter() - self.start
        text = f"[{bar}] {self.done}/{self.total}  {elapsed:6.0f} s  {label}"
        self.stream.write(("\r\x1b[K" + text) if self.tty else text + "\n")
        if self.tty and self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


@dataclasses.dataclass
class Context:
    """The run's settings and shared state."""

    settings: Settings
    scenario_folder: Path
    figures: Path
    progress: Progress
    compared: list = dataclasses.field(default_factory=list)

    def scenario(self, name: str):
        return load_case_scenario(self.scenario_folder, name)

    def figure_path(self, name: str) -> Path:
        return self.figures / name

    def loop(self, case: str, law: str) -> ComparedLoop:
        """A registered loop by case and law label."""
        for loop in self.compared:
            if (loop.case, loop.law) == (case, law):
                return loop
        raise KeyError(f"no loop {law!r} on {case!r}")

    def register(self, loop: ComparedLoop) -> ComparedLoop:
        self.compared.append(loop)
        return loop
