"""Shared code of the experiment scripts: one command line, one runner, one table, one figure style.

Every script in ``experiments/`` is a thin call into this module, which only uses the library's
public functions (the ones ``nf-pin simulate`` and ``nf-pin reproduce`` use):

- :func:`reproduce_main`: a paper figure or an n-DOF demonstration, through
  :func:`nf_pin.reproduce.reproduce` (identification, every controller, the paper's figure
  layout, comparison, torques, metrics, report, meshcat animations);
- :func:`ablation_main`: a list of :class:`Variant` (label, controller name, options), each run on
  every scenario by :func:`run_variants` (``make_controller`` + ``paper_scenario`` + ``simulate``
  in a process pool of 2, scored by ``tracking_metrics``), printed as one table
  (:func:`metrics_table`), drawn with ``plot_comparison`` and written as JSON.

The T-S models of NF variants are identified once in the parent process by
:func:`nf_pin.identification.nf_model` (the cache ``make_controller`` itself uses; the same settings
give the same model) and handed to the workers as files.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nf_pin.arm import Arm
from nf_pin.atomic import write_atomically
from nf_pin.cli.common import positive_float, positive_int
from nf_pin.controllers.registry import CONTROLLERS
from nf_pin.controllers.trajectory import paper_trajectory
from nf_pin.identification import load_model, nf_model
from nf_pin.reproduce import DEFAULT_CONTROLLERS, ReproduceConfig, reproduce
from nf_pin.runner import Failure, Job, ProcessExecutor, run_batch
from nf_pin.serialize import dumps, jsonable
from nf_pin.simulation import SCENARIOS as PAPER_SCENARIOS
from nf_pin.simulation import Metrics
from nf_pin.visual import figure_style, plot_comparison, save_figure

EXPERIMENTS = Path(__file__).resolve().parent
#: Default output root: ``experiments/out/<name>/`` (gitignored).
OUT_ROOT = EXPERIMENTS / "out"
SCENARIOS = tuple(PAPER_SCENARIOS)
DEFAULT_DURATION = 50.0


# --------------------------------------------------------------------------------- variants
@dataclass(frozen=True)
class Variant:
    """One row of an ablation: ``make_controller(controller, arm, scenario=..., **options)``.

    ``options`` may hold ``identify`` (overrides of the NF variant's identification settings),
    as :func:`nf_pin.controllers.make_controller` takes it.
    """

    label: str
    controller: str
    options: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"label": self.label, "controller": self.controller, "options": jsonable(self.options)}


@dataclass
class VariantRun:
    """One (variant, scenario) run: its metrics, its result (for figures) and the settings used."""

    variant: Variant
    scenario: str
    metrics: object  # nf_pin.simulation.Metrics
    result: object  # nf_pin.simulation.SimulationResult
    parameters: dict
    model: str | None = None

    def to_dict(self) -> dict:
        return {"label": self.variant.label, "controller": self.variant.controller,
                "options": jsonable(self.variant.options), "model": self.model,
                "metrics": jsonable(self.metrics.to_dict()), "parameters": jsonable(self.parameters)}


# --------------------------------------------------------------------------------- command line
def _resolve(args, name: str, arm: str):
    """Fill in the default ``--out`` (``experiments/out/<name>[_<arm>]``) after parsing."""
    if args.out is None:
        args.out = OUT_ROOT / (name if args.arm == arm else f"{name}_{Path(str(args.arm)).stem}")
    return args


def parser(name: str, description: str, *, duration: float = DEFAULT_DURATION, scenarios: tuple = SCENARIOS,
           arm: str = "two_link") -> argparse.ArgumentParser:
    """The command line every script shares: ``[--duration T] [--out DIR] [--jobs N] ...``."""
    p = argparse.ArgumentParser(prog=f"experiments/{name}.py", description=description)
    p.add_argument("--arm", default=arm, help=f"built-in arm name or URDF path (default {arm})")
    p.add_argument("--duration", type=positive_float, default=duration,
                   help=f"simulated seconds per run (default {duration:g})")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default experiments/out/{name}/, or {name}_ARM/ with another --arm)")
    p.add_argument("--jobs", type=positive_int, default=min(2, os.cpu_count() or 1),
                   help="worker processes (default 2: the machine's cores)")
    p.add_argument("--scenarios", nargs="+", default=list(scenarios), choices=SCENARIOS, metavar="NAME",
                   help=f"scenarios to run (default {' '.join(scenarios)})")
    p.add_argument("--dt", type=positive_float, default=1e-3, help="RK4 step in seconds (default 0.001)")
    return p


# --------------------------------------------------------------------------------- runner
def _model_settings(variant: Variant):
    """The identification settings of an NF variant (None for the other controllers)."""
    spec = CONTROLLERS[variant.controller]
    if not spec.needs_model:
        return None
    settings = dict(spec.variant["identify"])
    settings.update(variant.options.get("identify") or {})
    return settings


def identify_models(arm, variants, folder: Path) -> dict:
    """Identify (or read from the cache) the T-S model of every NF variant; save each into ``folder``.

    Returns ``{variant label: path}``; variants with the same settings share one file.
    """
    paths, by_key = {}, {}
    for v in variants:
        settings = _model_settings(v)
        if settings is None:
            continue
        key = json.dumps(settings, sort_keys=True, default=str)
        if key not in by_key:
            folder.mkdir(parents=True, exist_ok=True)
            safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in str(arm.name))[:40]
            path = folder / f"model-{safe}-{hashlib.sha256(key.encode()).hexdigest()[:10]}.npz"
            start = time.perf_counter()
            nf_model(arm, **settings).save(path)
            print(f"  T-S model {settings} -> {path.name} ({time.perf_counter() - start:.1f} s)", flush=True)
            by_key[key] = path
        paths[v.label] = by_key[key]
    return paths


def model_quality(arm, path: Path) -> dict:
    """How well a T-S model matches the arm along the desired trajectory (one 2 pi s period):
    ``||sum theta_i G_i^-1 - M(q)|| / ||M(q)||`` (mean, max), the G_i report, ``||W(0)||_F``."""
    model = load_model(path)
    t = np.linspace(0.0, 2 * np.pi, 300, endpoint=False)
    q, v, _ = paper_trajectory(arm).evaluate(t)
    err = model.g_inverse_vs_m(arm, np.hstack([q, v]))
    g = model.g_report()
    return {"file": path.name, "info": jsonable(getattr(model, "info", {}) or {}),
            "g_inverse_vs_m_mean": err.mean, "g_inverse_vs_m_max": err.max,
            "g_positive_definite_rules": int(np.sum(g.positive_definite_rules)), "rules": int(model.n_rules),
            "g_max_asymmetry": float(np.max(g.asymmetry)),
            "weights_norm": float(np.linalg.norm(model.controller_weights()))}


def run_variants(variants, *, arm: str = "two_link", scenarios=SCENARIOS, duration: float = DEFAULT_DURATION,
                 dt: float = 1e-3, jobs: int = 2, models_folder: Path | None = None) -> tuple[list, dict]:
    """Run every variant on every scenario through the one batch runner; returns ``(runs, model_quality)``.

    ``runs`` is a list of :class:`VariantRun` in (variant, scenario) order; ``model_quality`` maps
    the model file names to :func:`model_quality`.
    """
    labels = [v.label for v in variants]
    if len(set(labels)) != len(labels):
        raise ValueError(f"variant labels must be unique: {labels}")
    nominal = Arm.load(arm)
    folder = models_folder or (OUT_ROOT / "_models")
    models = identify_models(nominal, variants, folder)
    quality = {p.name: model_quality(nominal, p) for p in sorted(set(models.values()))}
    pairs = [(v, s) for v in variants for s in scenarios]
    batch = [Job(arm=arm, scenario=s, controller=v.controller, label=v.label, duration=duration, dt=dt,
                 options={k: val for k, val in v.options.items() if k != "identify"},
                 model=str(models[v.label]) if v.label in models else None) for v, s in pairs]
    start = time.perf_counter()

    def done(i: int, outcome) -> None:
        if isinstance(outcome, Failure):
            raise RuntimeError(f"{batch[i].scenario} {batch[i].name} failed: {outcome}")
        result = outcome.result
        state = f"diverged at {result.t[-1]:.3g} s" if result.diverged else f"{result.wall_s:.1f} s"
        print(f"  [{time.perf_counter() - start:6.1f} s] {batch[i].scenario} {batch[i].name}: {state}", flush=True)

    outcomes = run_batch([(j,) for j in batch], executor=ProcessExecutor(jobs), on_result=done)
    runs = [VariantRun(variant=v, scenario=s, metrics=o.metrics, result=o.result, parameters=o.parameters,
                       model=models[v.label].name if v.label in models else None)
            for (v, s), o in zip(pairs, outcomes)]
    return runs, quality


# --------------------------------------------------------------------------------- outputs
def _fmt(values) -> str:
    return "(" + ", ".join(f"{x:.3g}" for x in values) + ")"


def _cells(m, dt: float, window: float = 10.0) -> list[str]:
    """First-10 s and last-10 s cells of one run; "div. at t s" where a diverged run has no window."""
    if not m.diverged:
        return [_fmt(m.rms_first10), _fmt(m.rms_last10)]
    stop = f"div. at {m.steps * dt:.3g} s"
    return [_fmt(m.rms_first10) if m.steps * dt > window else stop, stop]


def metrics_table(rows, scenarios, *, dt: float = 1e-3, header: str = "variant") -> str:
    """A Markdown table: one row per label, first-10 s and last-10 s RMS |q - q_d| per joint (rad)
    for each scenario. ``rows`` is a list of ``(label, scenario, Metrics)``; a diverged run's
    cells say when it stopped (its first-10 s cell is kept when it ran past 10 s)."""
    labels = list(dict.fromkeys(label for label, _, _ in rows))
    idx = {(label, s): m for label, s, m in rows}
    head = f"| {header} | " + " | ".join(f"{s} first 10 s | {s} last 10 s" for s in scenarios) + " |"
    sep = "| --- |" + " --- | --- |" * len(scenarios)
    lines = [head, sep]
    for label in labels:
        cells = []
        for s in scenarios:
            m = idx.get((label, s))
            cells += ["-", "-"] if m is None else _cells(m, dt)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_variant_outputs(name: str, description: str, runs, quality: dict, out: Path, *, arm: str,
                          duration: float, dt: float, scenarios) -> list[Path]:
    """``comparison_<scenario>.png`` (``plot_comparison`` of every variant), ``results.json``,
    ``table.md``; returns the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for s in scenarios:
        series = {r.variant.label: r.result for r in runs if r.scenario == s}
        files.append(plot_variants(series, out / f"comparison_{s}.png", title=f"{name}: {s} on {arm}, {duration:g} s"))
    table = metrics_table([(r.variant.label, r.scenario, r.metrics) for r in runs], scenarios, dt=dt)
    files.append(Path(write_atomically(out / "table.md", f"# {name}\n\n{description}\n\nRMS |q - q_d| per joint "
                                       f"(rad), {arm}, {duration:g} s, RK4 {dt * 1e3:g} ms.\n\n{table}\n")))
    payload = {"experiment": name, "description": description, "arm": arm, "duration": duration, "dt": dt,
               "scenarios": list(scenarios), "variants": list({r.variant.label: r.variant.to_dict()
                                                               for r in runs}.values()),
               "models": quality, "runs": [r.to_dict() for r in runs]}
    files.append(Path(write_atomically(out / "results.json", dumps(payload))))
    return files


#: Line colours of the variants in an ablation figure (Paul Tol's "bright" scheme): variants of
#: one controller would otherwise share that controller's colour.
VARIANT_COLORS = ("#4477AA", "#EE6677", "#228833", "#CCBB44", "#66CCEE", "#AA3377", "#BBBBBB", "#000000")


def write_table(out: Path, stem: str, table: dict) -> Path:
    """``OUT/STEM.json`` with ``table`` (indented), written atomically; prints and returns its path."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{stem}.json"
    write_atomically(path, json.dumps(table, indent=1))
    print(f"wrote {path}")
    return path


def plot_variants(series: dict, path: Path, *, title: str) -> Path:
    """``plot_comparison`` of ``{label: result}`` with one colour per variant, saved as PNG."""
    with figure_style():
        fig = plot_comparison(series, None, title=title)
        ax = fig.axes[0]
        lines = [ln for ln in ax.get_lines() if not str(ln.get_label()).startswith("_")]
        for k, ln in enumerate(lines):
            ln.set_color(VARIANT_COLORS[k % len(VARIANT_COLORS)])
        ax.legend(loc="best")
        return Path(save_figure(fig, path))


def print_quality(quality: dict) -> None:
    for name, q in quality.items():
        print(f"  {name}: sum theta G_i^-1 vs M {100 * q['g_inverse_vs_m_mean']:.0f} % mean, "
              f"{100 * q['g_inverse_vs_m_max']:.0f} % max; G_i positive definite "
              f"{q['g_positive_definite_rules']} of {q['rules']}; ||W(0)||_F = {q['weights_norm']:.3g}")


# --------------------------------------------------------------------------------- entry points
def ablation_main(name: str, description: str, variants, argv=None, *, arm: str = "two_link") -> int:
    """``main()`` of an ablation script: run, print the table, write figures, table and JSON."""
    args = _resolve(parser(name, description, arm=arm).parse_args(argv), name, arm)
    arm = args.arm
    start = time.perf_counter()
    print(f"{name}: {len(variants)} variants x {len(args.scenarios)} scenarios, {args.duration:g} s each, "
          f"{args.jobs} workers -> {args.out}", flush=True)
    runs, quality = run_variants(variants, arm=arm, scenarios=tuple(args.scenarios), duration=args.duration,
                                 dt=args.dt, jobs=args.jobs, models_folder=args.out / "models")
    files = write_variant_outputs(name, description, runs, quality, args.out, arm=arm, duration=args.duration,
                                  dt=args.dt, scenarios=tuple(args.scenarios))
    print()
    print(metrics_table([(r.variant.label, r.scenario, r.metrics) for r in runs], tuple(args.scenarios), dt=args.dt))
    print()
    print_quality(quality)
    print(f"wrote {len(files)} files into {args.out}/ in {time.perf_counter() - start:.1f} s")
    return 0


def reproduce_main(name: str, description: str, argv=None, *, arm: str = "two_link", controllers=None,
                   scenarios=SCENARIOS, animate: bool = True) -> int:
    """``main()`` of a figure or n-DOF script: :func:`nf_pin.reproduce.reproduce` and the table."""
    p = parser(name, description, scenarios=tuple(scenarios), arm=arm)
    p.add_argument("--controllers", nargs="+", default=list(controllers or DEFAULT_CONTROLLERS), metavar="NAME",
                   help=f"controllers (default {' '.join(controllers or DEFAULT_CONTROLLERS)})")
    p.add_argument("--no-animation", action="store_true", help="skip the meshcat HTML animations")
    p.add_argument("--fps", type=float, default=30.0, help="animation frame rate (default 30)")
    args = _resolve(p.parse_args(argv), name, arm)
    arm = args.arm
    print(f"{name}: reproduce on {arm}, {' '.join(args.controllers)} x {' '.join(args.scenarios)}, "
          f"{args.duration:g} s -> {args.out}", flush=True)
    cfg = ReproduceConfig(out=args.out, duration=args.duration, arm=arm, controllers=tuple(args.controllers),
                          scenarios=tuple(args.scenarios), dt=args.dt, jobs=args.jobs,
                          animate=animate and not args.no_animation, fps=args.fps)
    res = reproduce(cfg, progress=True)
    metrics = [Metrics(**m) for m in res.metrics]
    table = metrics_table([(m.controller, m.scenario, m) for m in metrics], tuple(args.scenarios), dt=args.dt,
                          header="controller")
    print()
    print(table)
    print()
    nominal = Arm.load(arm)
    quality = {path.name: model_quality(nominal, path) for path in res.files if path.suffix == ".npz"}
    print_quality(quality)
    extra = [write_atomically(args.out / "table.md", f"# {name}\n\n{description}\n\nRMS |q - q_d| per joint (rad), "
                              f"{arm}, {args.duration:g} s, RK4 {args.dt * 1e3:g} ms.\n\n{table}\n")]
    if quality:
        extra.append(write_atomically(args.out / "model_quality.json", dumps(quality)))
    print(f"wrote {len(res.files) + len(extra)} files into {res.out}/ in {res.wall_s:.1f} s")
    return 0
