"""A catalogue of bad inputs to every sub-command, each through the real CLI (issue 14).

Each :class:`Case` is an argv, the exit code it must give and words its one-line message must
contain. Every case runs in-process through :func:`nf_pin.cli.main.main` (a few also as a real
``nf-pin`` subprocess), under an alarm: a case that raises out of ``main`` is a *traceback*, one
that outlives the alarm a *hang*, one that exits 0 where an error was due *silent*. The counts
(tried / clear error / traceback / hang / silent) are printed by :func:`test_catalogue` (``-s``)
and by ``python tests/test_bad_inputs.py``.

Size limits are those of :mod:`nf_pin.limits`; the property test lowers them through their
environment variables so that any run it accepts is short.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nf_pin import TSModel
from nf_pin.cli.main import main
from nf_pin.limits import IDENTIFICATION_SAMPLES, PROPERTY_SAMPLES, STEPS, SWEEP_POINTS

#: Seconds a case may take before it counts as a hang.
ALARM_S = 60

#: The valid base of the bad sweep specs (GRID of tests/test_sweep.py).
SPEC = """\
arm = "two_link"
scenario = "fig3"
duration = 1.0
controllers = ["pd", "pd-gravity"]

[parameters]
payload = [0.0, 4.0]
disturbance = {start = 0.0, stop = 100.0, num = 2}
onset = 0.5
"""


@dataclass(frozen=True)
class Case:
    """``argv`` (``{tmp}`` is the test's folder), the exit code and the words of the message."""

    argv: tuple
    code: int
    words: tuple = ()
    spec: str | None = None  # written to {tmp}/spec.toml before the run
    env: tuple = ()  # (name, value) set for the run

    @property
    def id(self) -> str:
        return " ".join(self.argv)[:90]


def _c(argv: str, code: int, *words: str, spec: str | None = None, env: tuple = ()) -> Case:
    return Case(tuple(argv.split()), code, words, spec, env)


def _spec(old: str, new: str) -> str:
    assert old in SPEC
    return SPEC.replace(old, new)


_STEPS, _PROP, _IDENT, _POINTS = STEPS.env, PROPERTY_SAMPLES.env, IDENTIFICATION_SAMPLES.env, SWEEP_POINTS.env
_SPEC = "sweep {tmp}/spec.toml --out {new} --serial --quiet --no-figure"

CATALOGUE: list[Case] = [
    # ------------------------------------------------------------------ verify
    _c("verify two_link --samples 1000000000", 2, "limit", "--samples", _PROP),
    _c("verify two_link --samples 1e9", 2, "--samples", "whole number"),
    _c("verify two_link --samples 0", 2, "--samples", ">= 1"),
    _c("verify two_link --samples -3", 2, "--samples"),
    _c("verify two_link --velocity-bound nan", 2, "--velocity-bound", "positive"),
    _c("verify two_link --velocity-bound -1", 2, "--velocity-bound", "positive"),
    _c("verify two_link --seed -1", 2, "--seed", ">= 0"),
    _c("verify two_link --K 60", 2, "--K", "--r"),
    _c("verify two_link --v-max 3", 2, "--v-max", "--K"),
    _c("verify two_link --K 0 --r 5", 2, "--K", "positive"),
    _c("verify two_link --v-max inf --K 60 --r 5", 2, "--v-max"),
    _c("verify two_link --junit-xml /sys/verify.xml", 2, "cannot write", "/sys"),
    _c("verify two_link --junit-xml {tmp}/verify.txt", 2, ".xml"),
    _c("verify no_such_arm", 2, "no_such_arm"),
    _c("verify {tmp}/missing.urdf", 2, "missing.urdf"),
    # ------------------------------------------------------------------ identify
    _c("identify two_link --out {tmp}/m.npz --dt 10", 2, "limit", "--samples", "--dt", _STEPS),
    _c("identify two_link --out {tmp}/m.npz --samples 100000000", 2, "limit", "--samples", _IDENT),
    _c("identify two_link --out {tmp}/m.npz --samples 1e6", 2, "--samples", "whole number"),
    _c("identify two_link --out {tmp}/m.npz --rules 0", 2, "--rules", ">= 1"),
    _c("identify two_link --out {tmp}/m.npz --rules 100000", 2, "samples", "fewer", "rules"),
    _c("identify two_link --out {tmp}/m.npz --kappa nan", 2, "--kappa", "positive"),
    _c("identify two_link --out {tmp}/m.npz --kappa -9.8", 2, "--kappa", "positive"),
    _c("identify two_link --out {tmp}/m.npz --kappa inf", 2, "--kappa", "positive"),
    _c("identify two_link --out {tmp}/m.npz --dt 0.0015", 2, "dt", "multiple", "1 ms"),
    _c("identify two_link --out {tmp}/m.npz --dt -0.02", 2, "--dt", "positive"),
    _c("identify two_link --out {tmp}/m.npz --ridge -1", 2, "--ridge", ">= 0"),
    _c("identify two_link --out {tmp}/m.npz --excitation inf", 2, "--excitation"),
    _c("identify two_link --out {tmp}/m.npz --fit lsq", 2, "--fit", "invalid choice"),
    _c("identify two_link --out /sys/m.npz", 2, "cannot write", "/sys"),
    _c("identify two_link --out {tmp}/no/such/dir/m.npz", 2, "does not exist"),
    _c("identify two_link --out {tmp}", 2, "is a directory"),
    _c("identify two_link", 2, "--out", "required"),
    # ------------------------------------------------------------------ simulate
    _c("simulate two_link --duration 1e9", 2, "limit", "--duration", "--dt", _STEPS),
    _c("simulate two_link --dt 1e-12", 2, "limit", "--duration", "--dt", _STEPS),
    _c("simulate two_link --duration 2000", 2, "limit", "--duration", _STEPS),
    _c("simulate two_link --duration 0", 2, "--duration", "positive"),
    _c("simulate two_link --duration -5", 2, "--duration", "positive"),
    _c("simulate two_link --duration nan", 2, "--duration", "positive"),
    _c("simulate two_link --duration inf", 2, "--duration", "positive"),
    _c("simulate two_link --duration ten", 2, "--duration", "number"),
    _c("simulate two_link --dt 0", 2, "--dt", "positive"),
    _c("simulate two_link --controller pd --duration 1 --dt 5", 2, "dt", "longer", "duration"),
    _c("simulate two_link --controller pd --duration 1 --control-period 0.0015", 2, "control_period", "multiple"),
    _c("simulate two_link --controller pd --control-period -1", 2, "--control-period", "positive"),
    _c("simulate two_link --scenario fig9", 2, "--scenario", "invalid choice"),
    _c("simulate two_link --controller lqr", 2, "--controller", "invalid choice"),
    _c("simulate", 2, "arm", "required"),
    _c("simulate no_such_arm", 2, "no_such_arm"),
    _c("simulate two_link --controller nf --model {tmp}/none.npz --duration 0.1", 2, "none.npz", "does not exist"),
    _c("simulate two_link --controller nf --model {tmp}/not_a_model.npz --duration 0.1", 2, "not_a_model.npz"),
    _c("simulate two_link --controller nf --model {tmp}/other_arm.npz --duration 0.1", 2,
       "identified on", "other_arm", "--force"),
    _c("simulate two_link --controller nf --model {tmp}/three_joints.npz --duration 0.1", 2, "3 joints"),
    # ------------------------------------------------------------------ animate
    _c("animate two_link --duration 0.1 --out /sys/x.html", 2, "cannot write", "/sys"),
    _c("animate two_link --duration 0.1 --out /proc/x.html", 2, "cannot write", "/proc"),
    _c("animate two_link --duration 0.1 --out {tmp}/no/such/x.html", 2, "does not exist"),
    _c("animate two_link --duration 0.1 --out {tmp}/x.txt", 2, ".html"),
    _c("animate two_link --duration 1e9 --out {tmp}/x.html", 2, "limit", "--duration", _STEPS),
    _c("animate two_link --dt 1e-12 --out {tmp}/x.html", 2, "limit", "--dt", _STEPS),
    _c("animate two_link --dt 60 --out {tmp}/x.html", 2, "--dt", "longer"),
    _c("animate two_link --fps 1e6 --out {tmp}/x.html", 2, "--fps", "at most"),
    _c("animate two_link --fps 0 --out {tmp}/x.html", 2, "--fps", "positive"),
    _c("animate two_link --controller nf --model {tmp}/other_arm.npz --duration 0.1 --out {tmp}/x.html", 2,
       "identified on", "--force"),
    _c("animate two_link", 2, "--out", "required"),
    # ------------------------------------------------------------------ reproduce
    _c("reproduce --out {tmp}/r --duration 1e9", 2, "limit", "--duration", _STEPS),
    _c("reproduce --out {tmp}/r --dt 1e-12", 2, "limit", "--dt", _STEPS),
    _c("reproduce --out {tmp}/r --duration -1", 2, "--duration", "positive"),
    _c("reproduce --out {tmp}/r --jobs 0", 2, "--jobs", ">= 1"),
    _c("reproduce --out {tmp}/r --controllers lqr", 2, "unknown controller", "lqr"),
    _c("reproduce --out {tmp}/r --scenarios fig9", 2, "unknown scenario", "fig9"),
    _c("reproduce --out {tmp}/r --arm no_such_arm", 2, "no_such_arm"),
    _c("reproduce --out {tmp}/foreign", 2, "not empty", "thesis.tex"),
    _c("reproduce --out {tmp}/a_file", 2, "not a folder"),
    _c("reproduce --out /sys/r --duration 0.1 --controllers pd --scenarios fig2 --no-animation --quiet", 2,
       "cannot write", "/sys"),
    _c("reproduce --fps -30", 2, "--fps", "positive"),
    # ------------------------------------------------------------------ sweep: flags
    _c("sweep {tmp}/none.toml --out {new}", 2, "none.toml", "does not exist"),
    _c("sweep {tmp}/spec.toml", 2, "--out", "required"),
    _c("sweep {tmp}/spec.toml --out {new} --serial --workers 2", 2, "--workers"),
    _c("sweep {tmp}/spec.toml --out {new} --workers 0", 2, "--workers", ">= 1"),
    _c("sweep {tmp}/spec.toml --out {new} --limit -1", 2, "--limit", ">= 1"),
    _c("sweep {tmp}/spec.toml --out {new} --workers 100000", 2, "limit", "--workers", "NF_PIN_MAX_WORKERS"),
    _c("sweep {tmp}/spec.toml --out {tmp}/a_file --serial --quiet", 2, "a_file", "not a folder", spec=SPEC),
    _c("sweep {tmp}/spec.toml --out {tmp}/foreign --serial --quiet", 2, "not empty", "thesis.tex", spec=SPEC),
    # ------------------------------------------------------------------ sweep: specs (one edit of SPEC each)
    _c(_SPEC, 2, "parameters.disturbance.num", "limit", _POINTS,
       spec=_spec("num = 2", "num = 100000000")),
    _c(_SPEC, 2, "parameters", "limit", _POINTS,
       spec=_spec("payload = [0.0, 4.0]", "payload = {start = 0.0, stop = 8.0, num = 10000}")
       .replace("num = 2", "num = 10000")),
    _c(_SPEC, 2, "parameters.disturbance.step", "limit", _POINTS,
       spec=_spec("num = 2", "step = 1e-9")),
    _c(_SPEC, 2, "parameters.disturbance.step", "step = 1e-300", spec=_spec("num = 2", "step = 1e-300")),
    _c(_SPEC, 2, "samples", "limit", _POINTS,
       spec=_spec('controllers = ["pd", "pd-gravity"]', 'controllers = ["pd", "pd-gravity"]\nmode = "random"\n'
                  "samples = 100000000").replace("[0.0, 4.0]", "{low = 0.0, high = 4.0}")
       .replace("{start = 0.0, stop = 100.0, num = 2}", "{low = 0.0, high = 100.0}")),
    _c(_SPEC, 2, "duration", "limit", _STEPS, spec=_spec("duration = 1.0", "duration = 1e9")),
    _c(_SPEC, 2, "duration", "limit", _STEPS, spec=_spec("duration = 1.0", "duration = 1.0\ndt = 1e-12")),
    _c(_SPEC, 2, "dt", "at most the duration", spec=_spec("duration = 1.0", "duration = 1.0\ndt = 2.0")),
    _c(_SPEC, 2, "duration", spec=_spec("duration = 1.0", "duration = nan")),
    _c(_SPEC, 2, "duration", spec=_spec("duration = 1.0", "duration = -inf")),
    _c(_SPEC, 2, "parameters.payload[1]", spec=_spec("[0.0, 4.0]", "[0.0, -4.0]")),
    _c(_SPEC, 2, "parameters.payloadd", "unknown parameter", spec=_spec("payload =", "payloadd =")),
    _c(_SPEC, 2, "controllers", "lqr", spec=_spec('"pd-gravity"]', '"lqr"]')),
    _c(_SPEC, 2, "arm", "no_such_arm", spec=_spec('"two_link"', '"no_such_arm"')),
    _c(_SPEC, 2, "invalid TOML", spec=_spec("[parameters]", "[parameters")),
    _c(_SPEC, 2, "parameters.disturbance", "empty range", spec=_spec("num = 2", "num = 0")),
    _c(_SPEC, 2, "parameters.disturbance", "empty range", spec=_spec("stop = 100.0", "stop = -100.0")),
    _c(_SPEC, 2, "parameters.K[0]", "2 entries", spec=_spec("onset = 0.5", "onset = 0.5\nK = [[1.0, 2.0, 3.0]]")),
    _c(_SPEC, 2, "nested", "16 levels", spec=SPEC + "\n[options.pd]\nK = " + "[" * 10_000 + "1.0" + "]" * 10_000),
    _c(_SPEC, 2, "options.pd.Kp", "unknown setting 'Kp' of pd: use one of K, r",
       spec=SPEC + "\n[options.pd]\nKp = 5.0\n"),
    _c(_SPEC, 2, "options.pd.scenario", "sweep itself", spec=SPEC + "\n[options.pd]\nscenario = 1.0\n"),
    _c(_SPEC, 2, "arm", "spec_dir/arm.urdf", spec=_spec('"two_link"', '"spec_dir/arm.urdf"')),
    # ------------------------------------------------------------------ sweep: scheduler addresses (issue 27)
    _c("sweep {tmp}/spec.toml --out {new} --scheduler notaurl", 2, "--scheduler", "tcp://HOST:PORT"),
    _c("sweep {tmp}/spec.toml --out {new} --scheduler http://127.0.0.1:1", 2, "http://", "tcp://HOST:PORT"),
    _c("sweep {tmp}/spec.toml --out {new} --scheduler tcp://[::1", 2, "not an address", "tcp://HOST:PORT"),
    _c("sweep {tmp}/spec.toml --out {new} --scheduler 127.0.0.1:1 --scheduler-timeout nan", 2,
       "--scheduler-timeout"),
    # ------------------------------------------------------------------ extreme numbers (issue 27)
    _c("simulate two_link --controller pd --duration 1e-300 --dt 1e-300", 2, "--dt", "nanosecond"),
    _c("simulate two_link --controller pd --duration 0.2 --control-period 1e9", 2, "control_period", "longer"),
    _c("verify two_link --velocity-bound 1e308", 2, "velocity bound", "at most"),
    _c("identify two_link --out {tmp}/m.npz --ridge 1e308", 2, "ridge", "between"),
    _c("identify two_link --out {tmp}/fifo.npz", 2, "a FIFO", "regular file"),
    _c("identify two_link --out {tmp}/loop.npz", 2, "loops"),
    _c("simulate two_link --controller nf --model {tmp}/complex.npz --duration 0.1", 2, "complex numbers"),
    _c("verify {tmp}/comment.urdf", 2, "bytes of URDF text", "NF_PIN_MAX_URDF_BYTES"),
    # ------------------------------------------------------------------ sweep: every point failed
    _c(_SPEC, 1, "4 of 8 points failed", spec=SPEC + "\n[options.pd]\nK = -5.0\n"),
    _c(_SPEC, 1, "8 of 8 points failed", spec=SPEC + "\n[options.pd]\nK = -5.0\n[options.pd-gravity]\nK = -5.0\n"),
]

#: Cases also run as a real `nf-pin` process (start-up ~5 s each: the rest of them in the slow tier).
SUBPROCESS = [
    _c("simulate two_link --duration 1e9", 2, "limit", "--duration", _STEPS),
    _c("animate two_link --duration 0.1 --out /sys/x.html", 2, "cannot write"),
    _c("verify two_link --samples 1000000000", 2, "limit", _PROP),
    _c("identify two_link --out {tmp}/m.npz --dt 10", 2, "limit", _STEPS),
]


# ---------------------------------------------------------------------- running a case
class _Hang(BaseException):
    """Raised by the alarm: the case did not finish in time."""


@contextlib.contextmanager
def _alarm(seconds: int):
    def ring(signum, frame):
        raise _Hang()

    old = signal.signal(signal.SIGALRM, ring)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _prepare(tmp: Path) -> None:
    """The files the catalogue refers to: models, a foreign folder, a file where a folder is due."""
    rng = np.random.default_rng(0)
    m, n = 4, 2

    def model(n_joints: int, info: dict) -> TSModel:
        return TSModel(centers=rng.normal(size=(m, 2 * n_joints)), widths=np.ones((m, 2 * n_joints)),
                       A_bar=np.zeros((m, n_joints, 2 * n_joints)),
                       B_bar=np.tile(np.eye(n_joints), (m, 1, 1)), premise="x", info=info)

    model(n, {"arm": "other_arm", "arm_fingerprint": "0123456789abcdef"}).save(tmp / "other_arm.npz")
    model(3, {"arm": "three"}).save(tmp / "three_joints.npz")
    (tmp / "not_a_model.npz").write_text("not a model\n")
    (tmp / "foreign").mkdir(exist_ok=True)
    (tmp / "foreign" / "thesis.tex").write_text("precious\n")
    (tmp / "a_file").write_text("a file, not a folder\n")
    os.mkfifo(tmp / "fifo.npz")
    os.symlink("loop.npz", tmp / "loop.npz")
    model(n, {"arm": "two_link"}).save(tmp / "real.npz")
    with np.load(tmp / "real.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    np.savez(tmp / "complex.npz", **{**arrays, "A_bar": arrays["A_bar"] + 1j})
    two_link = (Path(__file__).resolve().parents[1] / "nf_pin" / "arm" / "shipped" / "two_link.urdf").read_text()
    at = two_link.index(">", two_link.index("<robot")) + 1
    (tmp / "comment.urdf").write_text(two_link[:at] + "<!--" + "x" * 10_000_001 + "-->" + two_link[at:])
    (tmp / "spec_dir").mkdir(exist_ok=True)  # the spec's arm is looked up beside the spec: {tmp}/spec_dir/...


def _argv(case: Case, tmp: Path) -> list[str]:
    return [a.replace("{tmp}", str(tmp)) for a in case.argv]


_RUNS = iter(range(10 ** 9))


def execute(case: Case, tmp: Path) -> tuple:
    """Run ``case`` in-process: ``("done", code, stdout, stderr)``, or ``("traceback" | "hang", detail)``.

    ``{tmp}`` in the argv is the test's folder, ``{new}`` a path that does not exist yet.
    """
    (tmp / "spec.toml").write_text(case.spec if case.spec is not None else SPEC)
    new = tmp / f"new-{next(_RUNS)}"
    argv = [a.replace("{new}", str(new)) for a in _argv(case, tmp)]
    out, err = io.StringIO(), io.StringIO()
    saved = {k: os.environ.get(k) for k, _ in case.env}
    os.environ.update(dict(case.env))
    try:
        with _alarm(ALARM_S), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse
                code = exc.code if isinstance(exc.code, int) else 2
    except _Hang:
        return "hang", f"no answer in {ALARM_S} s"
    except Exception as exc:  # anything escaping main is a traceback for the user
        return "traceback", f"{type(exc).__name__}: {exc}"
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return "done", code, out.getvalue(), err.getvalue()


def run_case(case: Case, tmp: Path) -> tuple[str, str]:
    """``(outcome, detail)``: outcome ``clear``, ``traceback``, ``hang``, ``silent`` or ``wrong``."""
    ran = execute(case, tmp)
    if ran[0] != "done":
        return ran[0], ran[1]
    return judge(case, *ran[1:])


def judge(case: Case, code: int, out: str, err: str) -> tuple[str, str]:
    """The outcome of a finished case from its exit code and output."""
    if "Traceback" in err or "Traceback" in out:
        return "traceback", err.strip().splitlines()[-1] if err.strip() else out
    lines = [ln for ln in err.splitlines() if ln.strip() and "warning:" not in ln]
    if code == 0 and case.code != 0:
        return "silent", f"exit 0; stderr {err.strip()!r}"
    missing = [w for w in case.words if w.lower() not in " ".join(lines).lower()]
    if code != case.code or len(lines) != 1 or missing:
        return "wrong", f"exit {code} (want {case.code}); {len(lines)} stderr line(s) {lines!r}; missing {missing}"
    return "clear", lines[0]


def counts(outcomes) -> str:
    """``tried / clear error / traceback / hang / silent / wrong`` of a list of outcomes."""
    kinds = [o for o, _ in outcomes]
    return (f"tried {len(kinds)} / clear error {kinds.count('clear')} / traceback {kinds.count('traceback')} / "
            f"hang {kinds.count('hang')} / silent {kinds.count('silent')} / other {kinds.count('wrong')}")


# ---------------------------------------------------------------------- tests
@pytest.fixture(scope="module")
def tmp(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("bad_inputs")
    _prepare(d)
    return d


def test_catalogue(tmp):
    """Every case of the catalogue: its exit code, one stderr line with its words, no traceback or hang."""
    outcomes = []
    for case in CATALOGUE:
        outcomes.append(run_case(case, tmp))
    print("\nbad-input catalogue:", counts(outcomes))
    bad = [f"{case.id!r}: {o}: {d}" for case, (o, d) in zip(CATALOGUE, outcomes) if o != "clear"]
    assert not bad, "\n".join(bad)


def _subprocess(case: Case, tmp: Path) -> tuple[str, str]:
    try:
        proc = subprocess.run([sys.executable, "-m", "nf_pin.cli.main", *_argv(case, tmp)], capture_output=True,
                              text=True, timeout=ALARM_S, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    except subprocess.TimeoutExpired:
        return "hang", f"no answer in {ALARM_S} s"
    return judge(case, proc.returncode, proc.stdout, proc.stderr)


@pytest.mark.slow  # a real process (3 s): the fast tier's CLI processes are in test_cli_verify / test_reproduce
def test_end_to_end_one_process(tmp):
    """One case as a real process: exit code, one stderr line, no traceback."""
    outcome, detail = _subprocess(SUBPROCESS[0], tmp)
    assert outcome == "clear", detail


@pytest.mark.slow
@pytest.mark.parametrize("case", SUBPROCESS[1:], ids=lambda c: c.id)
def test_end_to_end(tmp, case):
    outcome, detail = _subprocess(case, tmp)
    assert outcome == "clear", detail


# ---------------------------------------------------------------------- the limits themselves
def test_a_limit_can_be_raised_and_a_bad_override_is_one_line(tmp, monkeypatch):
    """NF_PIN_MAX_STEPS lets a run past the default limit through; a bad value of it is a clear error."""
    argv = ["simulate", "two_link", "--controller", "pd", "--duration", "0.05", "--dt", "1e-5", "--json"]
    case = Case(tuple(argv), 2, ("limit", "5,000", _STEPS), env=((_STEPS, "4000"),))
    assert run_case(case, tmp)[0] == "clear"
    assert run_case(Case(tuple(argv), 0, env=((_STEPS, "5000"),)), tmp)[0] == "wrong"  # exit 0: not an error
    outcome, detail = run_case(Case(tuple(argv), 2, (_STEPS, "whole number"), env=((_STEPS, "many"),)), tmp)
    assert outcome == "clear", detail


def test_limits_in_the_python_api(two_link):
    """The API refuses the same sizes, naming its parameters (no CLI flags)."""
    from nf_pin import collect_data, verify_properties
    from nf_pin.exceptions import SizeLimitError

    with pytest.raises(SizeLimitError, match=r"samples 400 x dt 10 s .*NF_PIN_MAX_STEPS"):
        collect_data(two_link, dt=10.0)
    with pytest.raises(SizeLimitError, match=r"samples 1000000000 .*NF_PIN_MAX_PROPERTY_SAMPLES"):
        verify_properties(two_link, samples=10 ** 9)


# ---------------------------------------------------------------------- property test over numeric flags
_NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                     st.sampled_from([0.0, -0.0, -1.0, 1e-300, 1e-12, 1e-3, 0.5, 1e9, 1e300]),
                     st.integers(-10 ** 12, 10 ** 12))
#: Flags with their command prefix; a number is put after the flag (repr: "nan", "inf", "1e+300").
_FLAGS = [
    (["simulate", "two_link", "--controller", "pd", "--duration", "0.2"], "--dt"),
    (["simulate", "two_link", "--controller", "pd", "--dt", "0.01"], "--duration"),
    (["simulate", "two_link", "--controller", "pd", "--duration", "0.2"], "--control-period"),
    (["verify", "two_link"], "--samples"),
    (["verify", "two_link"], "--velocity-bound"),
    (["verify", "two_link", "--K", "60", "--r", "5"], "--v-max"),
    (["identify", "two_link", "--samples", "60", "--rules", "2"], "--kappa"),
    (["identify", "two_link", "--samples", "60"], "--rules"),
    (["identify", "two_link", "--rules", "2"], "--samples"),
    (["identify", "two_link", "--samples", "60", "--rules", "2"], "--dt"),
    (["animate", "two_link", "--duration", "0.2"], "--fps"),
]


@pytest.mark.slow
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(flag=st.sampled_from(_FLAGS), value=_NUMBERS)
def test_numeric_flags_never_crash_or_hang(tmp, flag, value):
    """Any number for a numeric flag: exit 0/1, or exit 2 with one line; never a traceback or a hang.

    The limits are lowered (2,000 steps, 200 states, 120 samples) so that any accepted run is short.
    """
    prefix, name = flag
    text = repr(float(value)) if isinstance(value, float) else str(value)
    argv = [*prefix, name, text]
    if prefix[0] in ("identify", "animate"):
        argv += ["--out", str(tmp / ("p.npz" if prefix[0] == "identify" else "p.html"))]
    env = ((_STEPS, "2000"), (_PROP, "200"), (_IDENT, "120"))
    case = Case(tuple(argv), 2, env=env)
    ran = execute(case, tmp)
    assert ran[0] == "done", f"{argv}: {ran}"
    code, out, err = ran[1:]
    assert "Traceback" not in out + err, f"{argv}: {err}"
    if code in (0, 1):
        return  # a run that was accepted (1: it diverged, failed to track, or its check failed)
    outcome, detail = judge(case, code, out, err)
    assert outcome == "clear", f"{argv}: {outcome}: {detail}"


if __name__ == "__main__":  # print the counts of the catalogue
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        _prepare(Path(d))
        results = [run_case(c, Path(d)) for c in CATALOGUE]
        for c, (o, detail) in zip(CATALOGUE, results):
            print(f"{o:9} {c.id}: {detail}")
        print(counts(results))


# ---------------------------------------------------------------------- what used to pass without a word
def test_effort_check_against_hand_numbers():
    """effort_ratio = max |tau| / limit per joint; joints without a positive finite limit are not judged."""
    from nf_pin.simulation.metrics import effort_check

    ratios, over = effort_check([2.0, 0.5, 7.0, 3.0], [1.0, 1.0, 0.0, np.inf])
    assert ratios == [2.0, 0.5, None, None]
    assert over == {"joints": [1], "max_ratio": 2.0}
    assert effort_check([0.9, 1.0], [1.0, 1.0]) == ([0.9, 1.0], None)  # at the limit is within it
    assert effort_check([1.0], None) == (None, None)


@pytest.mark.slow
def test_simulate_reports_torques_above_the_urdf_limits(capsys):
    """ur10 under PD asks several times its URDF effort limits: JSON, text and one stderr line say so, and the
    exit status is 1 (a torque the arm cannot produce); saturated at the limits, the same run exits 0."""
    from nf_pin import Arm

    arm = Arm.load("ur10")
    code = main(["simulate", "ur10", "--controller", "pd", "--duration", "0.5", "--torque-limit", "none", "--json"])
    out, err = capsys.readouterr()
    assert code == 1, err
    data = json.loads(out)
    ratio = np.asarray(data["tau_max"]) / arm.effort_limits  # independently, from the arm's own limits
    assert data["effort_ratio"] == pytest.approx(ratio.tolist())
    assert data["effort_limit_exceeded"]["joints"] == [int(j) + 1 for j in np.flatnonzero(ratio > 1)]
    assert data["effort_limit_exceeded"]["max_ratio"] == pytest.approx(ratio.max()) and ratio.max() > 2
    assert sum("effort limit" in line for line in err.splitlines()) == 1
    assert main(["simulate", "ur10", "--controller", "pd", "--duration", "0.5", "--torque-limit", "none"]) == 1
    assert "LIMIT EXCEEDED: max |torque|" in capsys.readouterr().out
    # the default plant (--torque-limit auto) is saturated at the URDF limits
    code = main(["simulate", "ur10", "--controller", "pd", "--duration", "0.5", "--json"])
    out, err = capsys.readouterr()
    assert code == 0 and not json.loads(out).get("effort_limit_exceeded"), err
    assert json.loads(out)["saturated_fraction"] > 0  # the limits were reached: the saturation is real


def test_a_model_of_another_arm_is_refused(two_link, tmp):
    """The factory compares the model's arm fingerprint with the arm's: the same arm passes, an arm with one
    mass changed is refused (force=True warns), a model without a fingerprint warns."""
    from nf_pin import Arm, make_controller
    from nf_pin.exceptions import ModelMismatchError
    from nf_pin.identification.models import arm_fingerprint

    urdf = Path(two_link.describe()["source"]).read_text()
    heavier = tmp / "heavier.urdf"
    assert urdf.count('<mass value="10.0"/>') == 1
    heavier.write_text(urdf.replace('<mass value="10.0"/>', '<mass value="10.5"/>'))
    other = Arm.load(str(heavier))
    assert arm_fingerprint(other) != arm_fingerprint(two_link) == arm_fingerprint(Arm.load("two_link"))

    m, n = 4, 2
    rng = np.random.default_rng(1)

    def model(info):
        return TSModel(centers=rng.normal(size=(m, 2 * n)), widths=np.ones((m, 2 * n)),
                       A_bar=np.zeros((m, n, 2 * n)), B_bar=np.tile(np.eye(n), (m, 1, 1)), premise="x", info=info)

    ours = model({"arm": "two_link", "arm_fingerprint": arm_fingerprint(two_link)})
    make_controller("nf", two_link, model=ours)
    with pytest.raises(ModelMismatchError, match="another arm named 'two_link'.*--force"):
        make_controller("nf", other, model=ours)
    with pytest.warns(UserWarning, match="used anyway"):
        make_controller("nf", other, model=ours, force=True)
    with pytest.warns(UserWarning, match="no arm fingerprint"):
        make_controller("nf", other, model=model({"arm": "two_link"}))


@pytest.mark.slow
def test_identify_writes_the_fingerprint(two_link):
    from nf_pin import identify
    from nf_pin.identification.models import arm_fingerprint

    res = identify(two_link, samples=60, rules=2, free_run_check=False)
    assert res.model.info["arm_fingerprint"] == arm_fingerprint(two_link) and res.model.info["arm"] == "two_link"


def test_simulate_api_checks_the_step_limit_first(two_link, monkeypatch):
    """simulate() refuses more than NF_PIN_MAX_STEPS steps before allocating; allow_large=True runs it."""
    from nf_pin import make_controller, paper_scenario, simulate, tracking_metrics
    from nf_pin.exceptions import SizeLimitError

    sc = paper_scenario("fig2", two_link, duration=0.2)
    pd = make_controller("pd", two_link)
    with pytest.raises(SizeLimitError, match=r"duration 1e\+09 s at dt 0.001 s is 1e\+12 RK4 steps.*NF_PIN_MAX_STEPS"):
        simulate(sc, pd, duration=1e9)
    monkeypatch.setenv(STEPS.env, "100")
    with pytest.raises(SizeLimitError, match="200 RK4 steps in one simulation, more than the limit of 100"):
        simulate(sc, pd)
    res = simulate(sc, pd, allow_large=True)
    assert res.steps == 200 and not res.diverged
    # the result carries the plant's effort limits: every consumer of the metrics gets the check
    assert np.array_equal(res.effort_limits, two_link.effort_limits)
    m = tracking_metrics(res)
    assert m.effort_ratio == pytest.approx((np.asarray(m.tau_max) / two_link.effort_limits).tolist())


def test_report_lists_the_runs_above_the_effort_limits():
    """report.md's effort section: one line per run above its limits, or one sentence that none was."""
    from nf_pin.report import _effort_lines
    from nf_pin.simulation.metrics import Metrics

    def metrics(controller, exceeded):
        return Metrics(scenario="fig2", controller=controller, arm="ur10", duration=1.0, steps=1, wall_s=0.0,
                       diverged=False, neurons=None, rms_first10=[0.0], max_first10=[0.0], rms_last10=[0.0],
                       max_last10=[0.0], tau_rms=[0.0], tau_max=[0.0], weights_norm_end=None,
                       effort_limit_exceeded=exceeded)

    lines = _effort_lines([metrics("pd", {"joints": [1, 2], "max_ratio": 4.6}), metrics("nf", None)])
    assert any("fig2 / pd" in ln and "4.6 x the URDF effort limit" in ln and "joints 1, 2" in ln for ln in lines)
    assert not any("/ nf:" in ln for ln in lines)
    assert _effort_lines([metrics("nf", None)])[0].startswith("Every run stayed within the URDF effort")
