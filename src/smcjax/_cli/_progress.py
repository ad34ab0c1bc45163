"""The progress line of the long-running commands (``tune``, ``refine``, ``simulate``,
``demo``), on stderr, so that stdout keeps only the result.

When it shows
    Nothing is drawn before the command has worked for :data:`DELAY_S` (2 s): a short run
    prints no progress at all, as tqdm's ``delay`` and cargo do. ``--quiet`` draws nothing.
On a terminal
    One line redrawn in place (``\\r``, then erased to its end), at most every
    :data:`REDRAW_S` (0.1 s), ended by a newline when the work is done: what git, pip and
    cargo draw on a terminal.
Elsewhere (a log file, a pipe, CI)
    A redrawn line would fill the log with carriage returns, and git and pip draw nothing
    there; but a run that is silent for minutes looks hung. So one plain line is written
    at most every :data:`LOG_EVERY_S` (30 s), and the last one when the work is done if
    any was written: a 2-minute run adds about five lines to a log, a short one none.
"""

import sys
import time

DELAY_S = 2.0
REDRAW_S = 0.1
LOG_EVERY_S = 30.0
BAR_WIDTH = 28


class ProgressLine:
    """``[#########-------------------] simulate 350,000/1,000,000 steps  4 s, about 8 s left``.

    Parameters
    ----------
    stream : file, optional
        Where to draw (default ``sys.stderr``); a terminal if its ``isatty()`` says so.
    clock : callable, optional
        Seconds, monotonic (default ``time.monotonic``); tests pass their own.
    """

    def __init__(self, stream=None, *, clock=time.monotonic):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.clock = clock
        self.start = clock()
        self.drawn_at = None  # when the last line was drawn; None: nothing drawn yet
        self.open = False  # a terminal line without its newline yet
        self.what = None  # what the updates count; another one starts another rate
        self.first = None  # (time, done) of its first update: the rate is measured from it

    def update(self, done: int, total: int, what: str, detail: str = "") -> None:
        """Report ``done`` of ``total`` units of ``what`` (e.g. ``"simulate steps"``)."""
        now = self.clock()
        elapsed = now - self.start
        finished = done >= total
        if what != self.what:
            self.what, self.first = what, (now, done)
        if elapsed < DELAY_S:
            return
        if self.drawn_at is not None and not finished:
            if now - self.drawn_at < (REDRAW_S if self.tty else LOG_EVERY_S):
                return
        if finished and not self.tty and self.drawn_at is None:
            return  # done before the first log line was due: nothing to add to the log
        self._draw(self._text(done, total, what, detail, elapsed, self._left(now, done, total)))
        self.drawn_at = now
        if finished:
            self.close()

    def close(self) -> None:
        """End an open terminal line (after the last update, or when the work stops)."""
        if self.open:
            self.stream.write("\n")
            self.stream.flush()
            self.open = False

    def _left(self, now, done, total):
        """Seconds left at the rate since the first update (which leaves out compilation
        and the work of a resumed run); None before there is a rate."""
        then, done_then = self.first
        if done >= total or done <= done_then or now <= then:
            return None
        return (total - done) * (now - then) / (done - done_then)

    def _text(self, done, total, what, detail, elapsed, left) -> str:
        fraction = min(max(done / total, 0.0), 1.0) if total > 0 else 1.0
        filled = int(BAR_WIDTH * fraction)
        bar = "#" * filled + "-" * (BAR_WIDTH - filled)
        label, _, unit = what.partition(" ")
        text = f"[{bar}] {label} {done:,}/{total:,}{' ' + unit if unit else ''}"
        if detail:
            text += f"  {detail}"
        text += f"  {elapsed:.0f} s"
        if left is not None:
            text += f", about {left:.0f} s left"
        return text

    def _draw(self, text: str) -> None:
        if self.tty:
            self.stream.write("\r\x1b[K" + text)
            self.open = True
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
