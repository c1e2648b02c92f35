"""Regenerate the numbered passages of README.md and docs/*.md from the commands that measure them.

A passage between the markers::

    <!-- nf-pin:generated NAME -->
    ... text with numbers ...
    <!-- nf-pin:end -->

is the output of the generator ``NAME`` below, which runs nf-pin commands (in this process, as a
user types them) and formats what they print. ``python docs/generate.py`` rewrites every marked
passage; ``python docs/generate.py --check`` rewrites nothing and exits 1, listing the passages
whose text differs from what the commands give now (CI runs it); ``--only NAME`` runs one generator.
A marker naming an unknown generator is an error (exit 2).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MARKED = re.compile(r"(<!-- nf-pin:generated (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- nf-pin:end -->)", re.S)


def nf_pin(*argv: str) -> tuple[int, str]:
    """``nf-pin ARGV`` in this process: (exit code, stdout); stderr is dropped."""
    from nf_pin.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue()


def nf_pin_json(*argv: str) -> tuple[int, dict]:
    code, out = nf_pin(*argv, "--json")
    return code, json.loads(out)


def _vec(values, fmt: str = "{:.3g}") -> str:
    return "(" + ", ".join(fmt.format(v) for v in values) + ")"


# ---------------------------------------------------------------------- generators
def plant_limits_two_link() -> str:
    base = ("simulate", "two_link", "--scenario", "fig3", "--controller", "pd-gravity", "--duration", "3")
    _, sat = nf_pin_json(*base, "--torque-limit", "400,150")
    _, free = nf_pin_json(*base, "--torque-limit", "none")
    joints = sat["saturated_fraction_joints"]
    return (f"- two_link, fig3, PD + gravity, 3 s, `--torque-limit 400,150`: saturated "
            f"{100 * sat['saturated_fraction']:.3g} % of the time (joint 1 {100 * joints[0]:.3g} %, joint 2 "
            f"{100 * joints[1]:.2g} %), last-window RMS error {_vec(sat['rms_last10'])} rad against "
            f"{_vec(free['rms_last10'])} with `--torque-limit none`. With the URDF's 5000 N m nothing saturates.\n")


def plant_default_saturation() -> str:
    code, ur5 = nf_pin_json("simulate", "ur5", "--scenario", "fig3")
    code_free, free = nf_pin_json("simulate", "ur5", "--scenario", "fig3", "--torque-limit", "none")
    _, two = nf_pin_json("simulate", "two_link", "--controller", "nf-paper", "--duration", "4")
    return (f"Measured: on ur5, fig3, nf, 50 s, the default clips the t = 0 spike (saturated "
            f"{100 * ur5['saturated_fraction']:.2g} % of the time), the run is {ur5['status']} (exit {code}); "
            f"`--torque-limit none` asks {free['effort_limit_exceeded']['max_ratio']:.3g} x the effort limit "
            f"(exit {code_free}). On two_link (default: `--torque-limit {two['torque_limit_spec']}`) nf-paper "
            f"asks up to {max(two['tau_max']) / 1e3:.0f} kN m in 4 s of fig2 (its loop is chaotic: the last digits of the "
            f"identification, which depend on the CPU's BLAS kernels, move this peak by about 1 %; kN m keeps it "
            f"stable), above the arm's 5 kN m limits.\n")


def plant_velocity_scaling() -> str:
    import numpy as np

    from nf_pin.arm import Arm
    from nf_pin.controllers.trajectory import paper_trajectory

    arm = Arm.load("ur5")
    traj = paper_trajectory(arm)
    _, v, _ = traj.evaluate(np.arange(0.0, 2 * np.pi, 1e-3))
    return (f"On ur5 the joints of the second pattern move {traj.amplitude[1]:.3g} rad instead of 0.5 (their "
            f"reference asked 3.42 rad/s against the {arm.velocity_limits[1]:g} rad/s limit; now at most "
            f"{np.abs(v).max():.3g} rad/s); two_link's 50 rad/s limits leave Eq. (31) as it is.\n")


def identify_paper_two_link() -> str:
    """The paper's identification on two_link (for README.md: the fit's distance from M(q))."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        code, s = nf_pin_json("identify", "two_link", "--for", "nf-paper", "--out", str(Path(tmp) / "m.npz"))
    v = s["verdict"]
    return (f"`nf-pin identify two_link --for nf-paper` (the paper's settings): sum theta_i G_i^-1 is "
            f"{100 * s['g_inverse_vs_m']:.1f} % off M(q) on average, {s['g_positive_definite_rules']} of "
            f"{s['rules']} G_i positive definite: {'usable' if v['usable'] else 'NOT usable'} (exit {code}).\n")


def v_max_two_link() -> str:
    """V_max of Eq. (30) along nf on two_link fig2 (for docs/controller.md)."""
    _, s = nf_pin_json("simulate", "two_link")
    return f"V_max along nf's fig2 run on two_link (`nf-pin simulate two_link`): {s['v_max']:.4g}.\n"


GENERATORS: dict[str, Callable[[], str]] = {
    "plant-limits-two-link": plant_limits_two_link,
    "plant-default-saturation": plant_default_saturation,
    "plant-velocity-scaling": plant_velocity_scaling,
    "identify-paper-two-link": identify_paper_two_link,
    "v-max-two-link": v_max_two_link,
}


# ---------------------------------------------------------------------- files
def marked_files() -> list[Path]:
    return [p for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))] if p.is_file()]


def regenerate(paths, only: str | None = None, cache: dict | None = None) -> dict[Path, tuple[str, str, list[str]]]:
    """``{path: (old text, new text, names of the passages that changed)}`` for the marked files."""
    cache = {} if cache is None else cache
    out = {}
    for path in paths:
        old = path.read_text(encoding="utf-8")
        changed: list[str] = []

        def fill(m: re.Match, path=path, changed=changed) -> str:
            name = m.group("name")
            if name not in GENERATORS:
                raise SystemExit(f"{path}: unknown generator {name!r} (known: {', '.join(GENERATORS)})")
            if only is not None and name != only:
                return m.group(0)
            if name not in cache:
                cache[name] = GENERATORS[name]()
            if cache[name] != m.group("body"):
                changed.append(name)
            return m.group(1) + cache[name] + m.group(4)

        out[path] = (old, MARKED.sub(fill, old), changed)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python docs/generate.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if a passage is out of date")
    parser.add_argument("--only", choices=sorted(GENERATORS), help="run this generator only")
    parser.add_argument("files", nargs="*", type=Path, help="files to scan (default: README.md, docs/*.md)")
    args = parser.parse_args(argv)
    results = regenerate(args.files or marked_files(), only=args.only)
    stale = [(p, names) for p, (_, _, names) in results.items() if names]
    if args.check:
        for p, names in stale:
            print(f"{p}: out of date: {', '.join(names)} (run python docs/generate.py)")
        return 1 if stale else 0
    from nf_pin.atomic import write_atomically

    for p, (old, new, names) in results.items():
        if new != old:
            write_atomically(p, new)
            print(f"{p}: regenerated {', '.join(names)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
