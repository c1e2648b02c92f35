"""Size limits, checked before anything is allocated: one place for every "too large" of nf-pin.

A typo such as ``--duration 1e9`` or ``--dt 1e-12`` would otherwise allocate terabytes (a
``MemoryError`` deep in numpy) or run for days without a word. Each limit is a :class:`Limit`
with a default and an environment variable that raises (or lowers) it; the check raises a
one-line :class:`~nf_pin.exceptions.SizeLimitError` naming what was asked, the limit, the flag or
parameter to change and the variable that allows it. API callers may also pass
``allow_large=True`` to the functions that check (e.g. :func:`nf_pin.simulation.simulate`).

- :data:`STEPS`, 1,000,000 RK4 steps in one simulation (``NF_PIN_MAX_STEPS``): ``simulate()``,
  ``nf-pin simulate/animate/reproduce --duration/--dt``, the data runs of ``identify``
  (``samples x dt`` at 1 ms), a sweep spec's ``duration``/``dt``;
- :data:`PROPERTY_SAMPLES`, 100,000 random states (``NF_PIN_MAX_PROPERTY_SAMPLES``):
  ``verify_properties()``, ``nf-pin verify --samples``;
- :data:`IDENTIFICATION_SAMPLES`, 20,000 samples (``NF_PIN_MAX_IDENTIFICATION_SAMPLES``):
  ``identify()``, ``nf-pin identify --samples``;
- :data:`SWEEP_POINTS`, 100,000 points (``NF_PIN_MAX_SWEEP_POINTS``): a sweep spec's grid
  product, random ``samples``, and the values of one grid range;
- :data:`LOCAL_WORKERS`, 4 per core (``NF_PIN_MAX_WORKERS``): ``nf-pin sweep --workers`` (each
  is a process of its own on this machine);
- :data:`URDF_BYTES`, 10 MB (``NF_PIN_MAX_URDF_BYTES``) and :data:`URDF_LINKS`, 1,000 links
  (``NF_PIN_MAX_URDF_LINKS``): any URDF read (real arm descriptions are tens of kB and tens of links);
- :data:`VERIFY_JOINTS`, 64 joints (``NF_PIN_MAX_VERIFY_JOINTS``): ``verify_properties()``,
  ``nf-pin verify`` and ``reproduce`` (60 joints take about 10 s of CPU).

One million RK4 steps is 1000 s at the default 1 ms step (20 times the paper's 50 s runs): about
0.3 GB of reference and record buffers on a 2-joint arm, 1 GB on a 7-joint one, and tens of
seconds of computing.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from nf_pin.checks import time_step
from nf_pin.exceptions import InvalidInputError, SizeLimitError

__all__ = ["Limit", "STEPS", "PROPERTY_SAMPLES", "IDENTIFICATION_SAMPLES", "SWEEP_POINTS", "LOCAL_WORKERS", "LIMITS",
           "URDF_BYTES", "URDF_LINKS", "VERIFY_JOINTS", "check_steps"]


def _count(x: float) -> str:
    """A count as people write it: ``1,000,000`` or ``1e+12`` when huge."""
    return f"{int(x):,}" if x < 1e12 else f"{x:.3g}"


@dataclass(frozen=True)
class Limit:
    """A size limit: ``default``, raised or lowered by the environment variable ``env``.

    Attributes
    ----------
    what : str
        What is counted, plural (``"RK4 steps in one simulation"``).
    default : int
    env : str
        Environment variable overriding :attr:`default` (a whole number >= 1).
    """

    what: str
    default: int
    env: str

    @property
    def value(self) -> int:
        """The limit in force: ``$env`` when set, else :attr:`default`."""
        text = os.environ.get(self.env, "").strip()
        if not text:
            return self.default
        try:
            value = int(float(text)) if text.lower() not in ("inf", "nan") else -1
        except ValueError:
            value = -1
        if value < 1:
            raise InvalidInputError(f"environment variable {self.env} must be a whole number >= 1 (the limit of "
                                    f"{self.what}), got {text!r}")
        return value

    def check(self, count: float, *, asked: str, fix: str, allow_large: bool = False) -> int:
        """``count`` as an int if it is within the limit, else a one-line :class:`SizeLimitError`.

        ``asked`` says what the user asked for (``"--duration 1e9 s at --dt 0.001 s"``), ``fix``
        what to change (``"shorten --duration or lengthen --dt"``). ``allow_large`` skips the check.
        """
        count = float(count)
        if not math.isfinite(count):
            raise SizeLimitError(f"{asked} is an unbounded number of {self.what}: {fix}")
        if allow_large:
            return int(count)
        limit = self.value
        if count > limit:
            raise SizeLimitError(f"{asked} is {_count(count)} {self.what}, more than the limit of {_count(limit)}: "
                                 f"{fix}, or set {self.env}={_count(math.ceil(count)).replace(',', '')} "
                                 "to allow it")
        return int(count)


#: RK4 steps of one closed-loop simulation (``duration / dt``).
STEPS = Limit("RK4 steps in one simulation", 1_000_000, "NF_PIN_MAX_STEPS")
#: Random states of one property check (``nf-pin verify --samples``).
PROPERTY_SAMPLES = Limit("random states to check", 100_000, "NF_PIN_MAX_PROPERTY_SAMPLES")
#: Samples of one T-S identification (Gustafson-Kessel iterates over all of them).
IDENTIFICATION_SAMPLES = Limit("identification samples", 20_000, "NF_PIN_MAX_IDENTIFICATION_SAMPLES")
#: Points of one sweep (and values of one range of a sweep spec).
SWEEP_POINTS = Limit("sweep points", 100_000, "NF_PIN_MAX_SWEEP_POINTS")

#: Worker processes of a LocalCluster started on this machine (``nf-pin sweep --workers``).
LOCAL_WORKERS = Limit("worker processes on this machine", 4 * (os.cpu_count() or 1), "NF_PIN_MAX_WORKERS")

#: Bytes of one URDF file, read before it is parsed (also below the XML parser's 10 MB text-node cap).
URDF_BYTES = Limit("bytes of URDF text", 10_000_000, "NF_PIN_MAX_URDF_BYTES")
#: Links of one URDF (fixed ones included): each costs a frame and a body in every Pinocchio pass.
URDF_LINKS = Limit("links in one URDF", 1_000, "NF_PIN_MAX_URDF_LINKS")
#: Joints of an arm whose properties are checked (``nf-pin verify``, ``reproduce``): the check costs ~n^3.
VERIFY_JOINTS = Limit("joints to check the paper's properties on", 64, "NF_PIN_MAX_VERIFY_JOINTS")

#: Every limit, for the docs and the tests.
LIMITS = (STEPS, PROPERTY_SAMPLES, IDENTIFICATION_SAMPLES, SWEEP_POINTS, LOCAL_WORKERS, URDF_BYTES, URDF_LINKS,
          VERIFY_JOINTS)


def check_steps(duration: float, dt: float, *, names: tuple[str, str] = ("duration", "dt"),
                allow_large: bool = False) -> int:
    """The number of RK4 steps of a ``duration`` s run at step ``dt`` s, if within :data:`STEPS`.

    ``names`` are what the caller calls the two values (``("--duration", "--dt")`` in the CLI),
    so that the one-line error names them.
    """
    d_name, dt_name = names
    duration, dt = float(duration), float(dt)
    with_numbers = f"{d_name} {duration:g} s at {dt_name} {dt:g} s"
    if not (dt > 0):  # non-positive or nan: the callers' own checks say so; nothing to count
        return 0
    steps = STEPS.check(duration / dt, asked=with_numbers, fix=f"shorten {d_name} or lengthen {dt_name}",
                        allow_large=allow_large)
    time_step(dt, dt_name)  # at least a nanosecond: the step counts and the record indices stay in range
    return steps
