"""The one progress display: a tqdm bar on a terminal, plain throttled lines otherwise."""

from __future__ import annotations

import sys
import time

from tqdm import tqdm

__all__ = ["Progress"]


class Progress:
    """Progress of ``total`` items on ``stream`` (stderr by default).

    On a terminal a tqdm bar; on a pipe or file one line per item (at most one every
    ``interval`` seconds, and always the last), so logs stay readable. ``enabled=False`` prints
    nothing.

    Parameters
    ----------
    total : int
        Number of items.
    initial : int, default 0
        Items already done (a resumed run).
    unit : str, default "run"
        What an item is, for the bar.
    desc : str, default ""
        A label before the count.
    enabled : bool, default True
        False prints nothing.
    stream : file-like, optional
        Where to write; stderr by default.
    interval : float, default 0.0
        Least seconds between two lines on a pipe or file.
    """

    def __init__(self, total: int, *, initial: int = 0, unit: str = "run", desc: str = "", enabled: bool = True,
                 stream=None, interval: float = 0.0) -> None:
        self.stream = stream or sys.stderr
        self.total, self.done = int(total), int(initial)
        self.enabled = bool(enabled)
        self.desc, self.interval = desc, float(interval)
        self.start = time.perf_counter()
        self._last = -float("inf")
        self.bar = None
        isatty = getattr(self.stream, "isatty", None)
        if self.enabled and callable(isatty) and isatty():
            self.bar = tqdm(total=self.total, initial=self.done, unit=unit, desc=desc or None, file=self.stream,
                            dynamic_ncols=True)

    def step(self, label: str = "", **postfix) -> None:
        """One more item done; ``label`` says which, ``postfix`` counts (e.g. ``failed=2``).

        Parameters
        ----------
        label : str, default ""
            Which item was done.
        **postfix
            Counts to show after the label, by name.
        """
        self.done += 1
        if not self.enabled:
            return
        if self.bar is not None:
            if label:
                self.bar.set_description(label, refresh=False)
            if postfix:
                self.bar.set_postfix(postfix, refresh=False)
            self.bar.update(1)
            return
        now = time.perf_counter()
        if now - self._last < self.interval and self.done < self.total:
            return
        self._last = now
        extra = "".join(f", {v} {k}" for k, v in postfix.items())
        head = f"{self.desc}: " if self.desc else ""
        print(f"{head}[{self.done}/{self.total}] {label}{extra} ({now - self.start:.0f} s)".replace(" ]", "]"),
              file=self.stream, flush=True)

    def note(self, text: str) -> None:
        """A line of its own (above the bar on a terminal).

        Parameters
        ----------
        text : str
            The line.
        """
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def close(self) -> None:
        """Close the terminal bar, if there is one."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None
