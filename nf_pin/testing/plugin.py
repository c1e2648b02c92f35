"""pytest plugin: one test item per URDF and property, without writing a test.

Registered through the ``pytest11`` entry point of nf-pin, so it is active wherever nf-pin is
installed (without the entry point: ``pytest -p nf_pin.testing.plugin``)::

    pytest --urdf urdf/robot.urdf --urdf urdf/other.urdf
    pytest --urdf urdf/robot.urdf --nf-pin-samples 100 --nf-pin-velocity-bound 2

or in ``pytest.ini`` / ``[tool.pytest.ini_options]``::

    nf_pin_urdfs = urdf/*.urdf          # globs, relative to the rootdir; one per line
    nf_pin_properties = symmetry positive_definite skew_symmetry   # default: all
    nf_pin_samples = 50
    nf_pin_velocity_bound = 2.0

For each URDF the items are ``<file>::physical`` (:func:`nf_pin.testing.assert_physical`) and one
``<file>::<property>`` per name of :data:`nf_pin.properties.PROPERTY_NAMES`; the arm is loaded and
verified once per file. A failure is reported as the one readable line of
:func:`nf_pin.testing.failure_message`, without a Python traceback.
"""

from __future__ import annotations

import glob
from pathlib import Path

import pytest

from nf_pin.exceptions import NfPinError
from nf_pin.limits import PROPERTY_SAMPLES
from nf_pin.properties import PROPERTY_NAMES, verify_properties
from nf_pin.properties.verify import MAX_VELOCITY_BOUND
from nf_pin.testing import failure_message, load_for_testing, physical_report


def pytest_addoption(parser) -> None:
    group = parser.getgroup("nf-pin", "nf-pin: the paper's properties of URDF arms")
    group.addoption("--urdf", action="append", default=[], metavar="FILE",
                    help="check this URDF file (repeatable): one test per property")
    group.addoption("--nf-pin-samples", default=None, metavar="N",
                    help="random states per URDF (default: ini nf_pin_samples or 50)")
    group.addoption("--nf-pin-velocity-bound", default=None, metavar="V",
                    help="bound on every |q'_k| (default: the URDF velocity limits, at most 10)")
    group.addoption("--nf-pin-seed", default=None, metavar="SEED", help="random seed (default 0)")
    parser.addini("nf_pin_urdfs", "URDF files or globs (relative to the rootdir) to check", type="linelist",
                  default=[])
    parser.addini("nf_pin_properties", "properties to check (default: all)", type="args", default=[])
    parser.addini("nf_pin_samples", "random states per URDF", default="50")
    parser.addini("nf_pin_velocity_bound", "bound on every |q'_k|", default="")
    parser.addini("nf_pin_seed", "random seed", default="0")


class NfPinPropertyFailure(AssertionError):
    """A property or physical check failed: reported as its message only."""


class URDFItem(pytest.Item):
    """One property (or ``physical``) of one URDF."""

    def __init__(self, *, urdf: Path, prop: str, cache: dict, **kwargs) -> None:
        super().__init__(**kwargs)
        self.urdf = urdf
        self.prop = prop
        self.cache = cache

    def runtest(self) -> None:
        if self.prop == "physical":
            problems = physical_report(self.urdf)
            self.cache["physical"] = problems
            if problems:
                raise NfPinPropertyFailure(f"{self.urdf}: physical: " + "; ".join(problems))
            return
        if self.cache.get("physical"):  # one clear failure (physical), not one per property
            pytest.skip(f"{self.urdf} is not physical (its 'physical' test says why): {self.prop} not checked")
        report = self._report()
        check = report[self.prop]
        if check.holds is False:
            raise NfPinPropertyFailure(f"{self.urdf}: {failure_message(report.arm, check)}")

    def _report(self):
        if "report" not in self.cache:
            config = self.config
            try:
                arm = load_for_testing(self.urdf)
                self.cache["report"] = verify_properties(arm, **settings(config))
            except NfPinError as exc:
                self.cache["report"] = exc
        report = self.cache["report"]
        if isinstance(report, Exception):
            raise NfPinPropertyFailure(f"{self.urdf}: cannot check {self.prop}: {report}")
        return report

    def repr_failure(self, excinfo, style=None):
        if isinstance(excinfo.value, NfPinPropertyFailure):
            return str(excinfo.value)
        return super().repr_failure(excinfo, style)

    def reportinfo(self):
        return self.path, None, self.prop


class URDFFile(pytest.File):
    """The items of one URDF: ``physical`` then the properties."""

    def __init__(self, *, urdf: Path, properties: list[str], **kwargs) -> None:
        super().__init__(**kwargs)
        self.urdf = urdf
        self.properties = properties

    def collect(self):
        cache: dict = {}
        for prop in ["physical", *self.properties]:
            yield URDFItem.from_parent(self, name=prop, urdf=self.urdf, prop=prop, cache=cache)


def settings(config) -> dict:
    """``samples``, ``seed`` and ``velocity_bound`` from the options (else the ini), checked.

    A value that is not a number, out of range or over :data:`~nf_pin.limits.PROPERTY_SAMPLES` is
    one :class:`pytest.UsageError` line naming the option, before any item runs.
    """
    out: dict = {}
    for name, default in (("samples", 50), ("seed", 0), ("velocity_bound", None)):
        flag = f"--nf-pin-{name.replace('_', '-')}"
        value = config.getoption(f"nf_pin_{name}")
        if value is None:
            value = str(config.getini(f"nf_pin_{name}")).strip() or None
            flag = f"ini nf_pin_{name}"
        if value is None:
            out[name] = default
            continue
        text = str(value).strip()
        try:
            number = float(text)
        except ValueError:
            raise pytest.UsageError(f"{flag}: expected a number, got {text!r}") from None
        if name == "velocity_bound":
            if not (0 < number <= MAX_VELOCITY_BOUND):  # also nan
                raise pytest.UsageError(f"{flag}: must be a number > 0 and at most {MAX_VELOCITY_BOUND:g}, "
                                        f"got {text!r}")
            out[name] = number
            continue
        low = 1 if name == "samples" else 0
        if not (number == number and number >= low and number == int(number) and number < 2 ** 63):
            raise pytest.UsageError(f"{flag}: must be a whole number >= {low}, got {text!r}")
        out[name] = int(number)
    try:
        PROPERTY_SAMPLES.check(out["samples"], asked=f"nf-pin samples {out['samples']}", fix="use fewer samples")
    except NfPinError as exc:
        raise pytest.UsageError(str(exc)) from None
    return out


def _urdf_paths(config) -> list[Path]:
    paths: list[Path] = [Path(p) for p in config.getoption("urdf")]
    for pattern in config.getini("nf_pin_urdfs"):
        full = pattern if Path(pattern).is_absolute() else str(Path(config.rootpath) / pattern)
        matches = sorted(glob.glob(full, recursive=True))
        if not matches:
            raise pytest.UsageError(f"nf_pin_urdfs: no file matches '{pattern}' (relative to {config.rootpath})")
        paths += [Path(m) for m in matches]
    out: list[Path] = []
    for p in paths:
        if not p.is_file():
            raise pytest.UsageError(f"--urdf {p}: no such file")
        if p.resolve() not in [q.resolve() for q in out]:
            out.append(p)
    return out


@pytest.hookimpl(tryfirst=True)  # before -k / -m deselection, which then applies to these items too
def pytest_collection_modifyitems(session, config, items) -> None:
    urdfs = _urdf_paths(config)
    if not urdfs:
        return
    settings(config)  # a bad option is one usage line now, not a traceback in every item
    properties = list(config.getini("nf_pin_properties")) or list(PROPERTY_NAMES)
    unknown = [p for p in properties if p not in PROPERTY_NAMES]
    if unknown:
        raise pytest.UsageError(f"nf_pin_properties: unknown {', '.join(unknown)} (choose from "
                                f"{', '.join(PROPERTY_NAMES)})")
    for urdf in urdfs:
        collector = URDFFile.from_parent(session, path=urdf.resolve(), urdf=urdf, properties=properties)
        items.extend(collector.collect())
