"""Where the commands' words go: the one place the build's stages and a rehearsal's lines
are printed (showgen's other modules hand them over through ``pipeline.Progress`` and
``rehearse.Listener`` and print nothing)."""

from __future__ import annotations

import sys


class Console:
    """Per-stage lines on stderr, '[3/8] choreography ... 1.2 s' (on a terminal; elsewhere
    '[3/8] choreography ...' then '[3/8] choreography done in 1.2 s'), the commands' other
    lines on stderr (``say``) and their results on stdout (``result``).

    ``total`` is the count of stages the command announces; ``quiet`` drops the stage lines
    only (what the command says and its result are printed all the same)."""

    def __init__(self, total: int, quiet: bool = False) -> None:
        self.total = total
        self.count = 0
        self.quiet = quiet

    def stage(self, name: str) -> None:
        """``pipeline.Progress``: the stage ``name`` starts."""
        self.count += 1
        if not self.quiet:
            end = "" if sys.stderr.isatty() else "\n"
            print(f"[{self.count}/{self.total}] {name} ...", end=end, file=sys.stderr, flush=True)

    def done(self, name: str, seconds: float) -> None:
        """``pipeline.Progress``: the stage ``name`` ended after ``seconds``."""
        if self.quiet:
            return
        if sys.stderr.isatty():  # the line the stage started is finished
            print(f" {seconds:.1f} s", file=sys.stderr, flush=True)
        else:
            print(f"[{self.count}/{self.total}] {name} done in {seconds:.1f} s", file=sys.stderr)

    def say(self, text: str) -> None:
        """A line for the operator, on stderr, at once."""
        print(text, file=sys.stderr, flush=True)

    def result(self, text: str) -> None:
        """What the command came to, on stdout."""
        print(text)
