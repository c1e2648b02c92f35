"""`nf-pin sweep`: spec validation, a 2-worker LocalCluster sweep, resume, a killed worker, failures.

Short simulations (0.5-1.5 s) and the PD baselines keep this module well under a minute; one NF
point runs the NF path (its T-S model identified once, on the client).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import logging
import math
import os
import signal
import threading
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nf_pin import Arm, TSModel, make_controller
from nf_pin.exceptions import InvalidInputError, NfPinError, OutputError
from nf_pin.sweep import SweepSpecError, load_spec, run_sweep
from nf_pin.sweep.spec import (
    CONTROLLER_NAMES,
    CONTROLLER_PARAMETERS,
    MODEL_CONTROLLERS,
    OPTION_NAMES,
    PLANT_PARAMETERS,
    SweepSpec,
)

distributed = pytest.importorskip("distributed")

GRID = """
arm = "two_link"
scenario = "fig3"
duration = {duration}
controllers = ["pd", "pd-gravity"]

[parameters]
payload = [0.0, 4.0]
disturbance = {{start = 0.0, stop = 100.0, num = 2}}
onset = 0.5
"""


def _write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _cli_run(argv: list[str]) -> int:
    """`nf-pin sweep ...` through the module's own parser (as nf_pin.cli.main will call it)."""
    from nf_pin.cli import sweep

    parser = argparse.ArgumentParser(prog="nf-pin sweep")
    sweep.add_arguments(parser)
    return sweep.run(parser.parse_args(argv))


@pytest.fixture(scope="module")
def client():
    """A 2-worker LocalCluster (one process per core, one thread each), shared by the module."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  silence_logs=logging.ERROR) as cluster, distributed.Client(cluster) as cl:
        yield cl


# ---------------------------------------------------------------------- spec
def test_points_are_deterministic_with_stable_ids(tmp_path):
    spec = load_spec(_write(tmp_path, GRID.format(duration=1.0)))
    points = spec.points()
    assert len(points) == 2 * 2 * 2  # payload x disturbance x controllers
    again = load_spec(_write(tmp_path, "# a comment\n" + GRID.format(duration=1.0), "other.toml")).points()
    assert [p.point_id for p in points] == [p.point_id for p in again]
    assert len({p.point_id for p in points}) == len(points)
    assert points[0].parameters == {"payload": 0.0, "disturbance": 0.0, "onset": 0.5}
    longer = load_spec(_write(tmp_path, GRID.format(duration=2.0), "longer.toml"))
    assert not {p.point_id for p in points} & {p.point_id for p in longer.points()}
    assert spec.spec_hash != longer.spec_hash


def test_random_mode_is_seeded(tmp_path):
    text = ('arm = "two_link"\nscenario = "fig2"\nduration = 1.0\ncontrollers = ["pd"]\nmode = "random"\n'
            'samples = 5\nseed = 3\n[parameters]\npayload = {low = 0.0, high = 8.0}\n'
            'K = {low = 10.0, high = 1000.0, log = true}\n')
    a, b = (load_spec(_write(tmp_path, text, f"{i}.toml")).points() for i in range(2))
    assert [p.parameters for p in a] == [p.parameters for p in b] and len(a) == 5
    assert all(0.0 <= p.parameters["payload"] <= 8.0 and 10.0 <= p.parameters["K"] <= 1000.0 for p in a)


@pytest.mark.parametrize("change, words", [
    (("payload = [0.0, 4.0]", "payloadd = [0.0, 4.0]"), ["parameters.payloadd", "unknown parameter", "payload"]),
    (("payload = [0.0, 4.0]", "payload = []"), ["parameters.payload", "empty range"]),
    (("num = 2", "num = 0"), ["parameters.disturbance", "empty range"]),
    (('arm = "two_link"', 'arm = "no_such_arm"'), ["arm", "no_such_arm"]),
    (('"pd-gravity"]', '"pd-gravit"]'), ["controllers", "pd-gravit", "pd-gravity"]),
    (("onset = 0.5", 'onset = "soon"'), ["parameters.onset", "number"]),
    (("payload = [0.0, 4.0]", "payload = [-1.0]"), ["parameters.payload", ">= 0"]),
    (("duration = 1.0", "duration = 1.0\nsamples = 3"), ["samples", "random"]),
    (("onset = 0.5", "onset = {low = 0.0, high = 1.0}"), ["parameters.onset", "random"]),
])
def test_malformed_spec_is_rejected_before_any_point_runs(tmp_path, change, words):
    path = _write(tmp_path, GRID.format(duration=1.0).replace(*change))
    out = tmp_path / "out"
    with pytest.raises(SweepSpecError) as info:
        _cli_run([str(path), "--out", str(out), "--serial"])
    message = str(info.value)
    assert "\n" not in message and str(path) in message, message
    for w in words:
        assert w in message, message
    assert not out.exists()  # nothing ran, nothing was written


def test_bad_toml_and_missing_file(tmp_path):
    with pytest.raises(SweepSpecError, match="invalid TOML"):
        load_spec(_write(tmp_path, "arm = \n"))
    with pytest.raises(SweepSpecError, match="does not exist"):
        load_spec(tmp_path / "nope.toml")


# ---------------------------------------------------------------------- spec: declarative checks, property tests
#: GRID as a parsed document (the spec the mutations start from).
VALID = {"arm": "two_link", "scenario": "fig3", "duration": 1.0, "controllers": ["pd", "pd-gravity"],
         "parameters": {"payload": [0.0, 4.0], "disturbance": {"start": 0.0, "stop": 100.0, "num": 2}, "onset": 0.5}}
_TEXT = st.text(min_size=0, max_size=8)
_NOT_A_NUMBER = st.one_of(_TEXT, st.booleans(), st.lists(st.integers(), max_size=2), st.just({"a": 1}))
_NEGATIVE = st.floats(max_value=-1e-9, allow_nan=False) | st.integers(max_value=-1)
_NON_POSITIVE = st.floats(max_value=0.0, allow_nan=False) | st.integers(max_value=0)
_NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])


def _bad_mutations():
    """(path into the document, a wrong value, the key the error must name)."""
    def at(path, values, key=None):
        return values.map(lambda v: (path, v, key or ".".join(path)))

    def payload_entry(i):
        return _NEGATIVE.map(lambda v: (("parameters", "payload"), [0.0, 4.0][:i] + [v], f"parameters.payload[{i}]"))

    return st.one_of(
        at(("duration",), _NOT_A_NUMBER | _NON_POSITIVE | _NON_FINITE),
        at(("dt",), _NOT_A_NUMBER | _NON_POSITIVE | _NON_FINITE),
        at(("dt",), st.floats(min_value=1.001, max_value=1e6)),  # longer than the duration
        at(("scenario",), _TEXT.filter(lambda s: s not in ("fig2", "fig3", "fig4")) | st.integers()),
        at(("mode",), _TEXT.filter(lambda s: s not in ("grid", "random"))),
        at(("arm",), st.integers() | st.just("") | st.booleans()),
        at(("samples",), st.integers(min_value=1, max_value=9)),  # only with mode = 'random'
        at(("controllers",), st.just([]) | st.just(["pd", "pd"]), "controllers"),
        at(("controllers",), st.lists(st.integers(), min_size=1, max_size=2), "controllers[0]"),
        at(("name",), st.integers() | st.booleans() | st.lists(_TEXT, max_size=1)),
        at(("parameters",), _TEXT | st.booleans() | st.lists(st.integers(), max_size=2)),
        at(("parameters", "onset"), _NEGATIVE | _TEXT | _NON_FINITE | st.booleans()),
        at(("parameters", "disturbance", "num"), st.integers(max_value=0), "parameters.disturbance"),
        at(("parameters", "disturbance", "num"), st.floats(allow_nan=False) | _TEXT, "parameters.disturbance.num"),
        at(("parameters", "disturbance", "start"), _TEXT | st.booleans(), "parameters.disturbance.start"),
        at(("parameters", "K"), _NON_POSITIVE | _TEXT),
        at(("parameters", "K"), st.lists(st.floats(1.0, 1e3), min_size=3, max_size=4).map(lambda v: [v]),
           "parameters.K[0]"),  # a per-joint value with the wrong number of joints
        at(("parameters", "sigma"), st.floats(0.0, 1.0)),  # used by neither PD controller
        at(("parameters", "identification_seed"), st.integers(0, 9)),  # nor this one
        at(("parameters", "payloadd"), st.floats(0.0, 1.0)),  # unknown parameter
        at(("identification", "rules"), st.integers(1, 9), "identification"),  # no NF controller
        at(("options", "pd", "payload"), st.floats(0.0, 1.0)),  # a plant parameter is not an option
        at(("options", "pd", "K"), st.just({"a": 1}) | st.lists(_TEXT, min_size=1, max_size=2)),
        at(("figure", "x"), _TEXT.filter(lambda s: s not in VALID["parameters"]) | st.integers()),
        at(("bogus_key",), st.integers(), "bogus_key"),
        st.integers(0, 1).flatmap(payload_entry),
    )


def _set(doc: dict, path: tuple, value) -> dict:
    doc = copy.deepcopy(doc)
    node = doc
    for k in path[:-1]:
        node = node.setdefault(k, {})
    node[path[-1]] = value
    return doc


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_bad_mutations())
def test_a_wrong_field_is_one_line_naming_it(mutation):
    path, value, key = mutation
    with pytest.raises(SweepSpecError) as info:
        SweepSpec.from_dict(_set(VALID, path, value), source="mutated.toml")
    message = str(info.value)
    assert "\n" not in message, message
    assert message.startswith(f"mutated.toml: {key}: "), (path, value, message)
    assert len(message) > len(f"mutated.toml: {key}: ") + 10, message  # the rule, not just the key


@settings(max_examples=40, deadline=None)
@given(payload=st.lists(st.floats(0.0, 20.0), min_size=1, max_size=4, unique=True),
       onset=st.floats(0.0, 0.9), duration=st.floats(0.5, 3.0), dt=st.sampled_from([1e-3, 2e-3, 5e-3]))
def test_valid_values_are_kept(payload, onset, duration, dt):
    doc = _set(_set(_set(_set(VALID, ("parameters", "payload"), payload), ("parameters", "onset"), onset),
                    ("duration",), duration), ("dt",), dt)
    spec = SweepSpec.from_dict(doc)
    assert spec.parameters["payload"].values == tuple(payload) and spec.parameters["onset"].values == (onset,)
    assert (spec.duration, spec.dt) == (duration, dt)
    assert len(spec.points()) == len(payload) * 2 * 2  # payload x disturbance x controllers


def test_parameter_lists_match_what_the_controllers_accept():
    """CONTROLLER_PARAMETERS and OPTION_NAMES come from the registry: each controller really takes
    exactly its listed parameters (under its own option name), built through make_controller."""
    arm = Arm.load("two_link")
    model = TSModel.load(Path(__file__).parent / "data" / "reference_nf_model.npz")
    assert set(CONTROLLER_PARAMETERS) == set(CONTROLLER_NAMES)
    assert set(MODEL_CONTROLLERS) < set(CONTROLLER_NAMES)
    assert PLANT_PARAMETERS == ("payload", "disturbance", "onset", "noise", "friction_viscous", "friction_coulomb")
    values = {"K": 50.0, "r": 6.0, "r0": 2.0, "rate_scale": 0.5, "sigma": 0.01}
    for ctrl in CONTROLLER_NAMES:
        for name, value in values.items():
            option = OPTION_NAMES.get(ctrl, {}).get(name, name)
            # the reference model was identified for nf: marked for the variant under test (else refused)
            kwargs = {"model": dataclasses.replace(model, info={**model.info, "for": ctrl})} \
                if ctrl in MODEL_CONTROLLERS else {}
            if name in CONTROLLER_PARAMETERS[ctrl]:
                make_controller(ctrl, arm, **kwargs, **{option: value})
            else:
                with pytest.raises(InvalidInputError):
                    make_controller(ctrl, arm, **kwargs, **{option: value})
    assert all(("identification_seed" in CONTROLLER_PARAMETERS[c]) == (c in MODEL_CONTROLLERS)
               for c in CONTROLLER_NAMES)


# ---------------------------------------------------------------------- cluster, resume
@pytest.mark.slow
def test_sweep_on_cluster_writes_table_and_resumes(tmp_path, client, capsys):
    path = _write(tmp_path, GRID.format(duration=1.0))
    out = tmp_path / "out"
    # an interrupted first run (only 5 points), on the cluster through --scheduler
    assert _cli_run([str(path), "--out", str(out), "--scheduler", client.scheduler_info()["address"], "--limit", "5",
                     "--quiet"]) == 0
    assert "points/min" in capsys.readouterr().out
    assert len(list((out / "parts").glob("*.parquet"))) == 5
    first = {r["point_id"]: r["finished_at"] for r in pq.read_table(out / "results.parquet").to_pylist()}

    spec = load_spec(path)
    report = run_sweep(spec, out, client=client, csv=True, progress=False)
    assert (report.reused, report.computed, report.failed, report.pending) == (5, 3, 0, 0)
    table = pq.read_table(out / "results.parquet")
    rows = table.to_pylist()
    assert [r["point_id"] for r in rows] == [p.point_id for p in spec.points()]
    assert all(r["status"] == "ok" and r["rms_last10_norm"] > 0 for r in rows)
    workers = set(client.scheduler_info()["workers"])
    assert {r["worker"] for r in rows} <= workers
    for r in rows:  # the 5 points of the first run were not computed again
        if r["point_id"] in first:
            assert r["finished_at"] == first[r["point_id"]]
    assert (out / "results.csv").read_text().count("\n") == 9
    assert (out / "summary.png").stat().st_size > 0

    again = run_sweep(spec, out, client=client, progress=False)
    assert (again.reused, again.computed) == (8, 0)
    assert [r["finished_at"] for r in pq.read_table(out / "results.parquet").to_pylist()] == \
           [r["finished_at"] for r in rows]


def test_other_spec_is_refused_unless_forced(tmp_path):
    out = tmp_path / "out"
    a = load_spec(_write(tmp_path, GRID.format(duration=0.3), "a.toml"))
    run_sweep(a, out, serial=True, progress=False, figure=False, limit=1)
    b = load_spec(_write(tmp_path, GRID.format(duration=0.4), "b.toml"))
    with pytest.raises(OutputError) as info:
        run_sweep(b, out, serial=True, progress=False)
    assert "different spec" in str(info.value) and "--force" in str(info.value) and "\n" not in str(info.value)
    report = run_sweep(b, out, serial=True, progress=False, figure=False, force=True, limit=1)
    assert report.computed == 1 and report.reused == 0


def test_failed_and_diverged_points_are_rows(tmp_path):
    text = GRID.format(duration=1.0) + "\n[options.pd]\nK = -5.0\n[options.pd-gravity]\nK = 0.001\n"
    text = text.replace("stop = 100.0", "stop = 4000.0").replace("onset = 0.5", "onset = 0.0")
    spec = load_spec(_write(tmp_path, text))
    out = tmp_path / "out"
    report = run_sweep(spec, out, serial=True, progress=False)
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert len(rows) == 8 and report.failed == 4
    pd_rows = [r for r in rows if r["controller"] == "pd"]
    assert all(r["status"] == "failed" and "K must be positive" in r["message"] for r in pd_rows)
    heavy = [r for r in rows if r["controller"] == "pd-gravity" and r["disturbance"] == 4000.0]
    assert heavy and all(r["status"] == "diverged" and "diverged" in r["message"] for r in heavy)
    # the verdict and the effort check of each run are columns (an ok point may still not be a usable result)
    limits = Arm.load("two_link").effort_limits
    for r in (r for r in rows if r["status"] != "failed"):
        assert r["tracking"] == ("diverged" if r["status"] == "diverged" else "not judged")  # 1 s: too short to judge
        assert r["effort_ratio_max"] == pytest.approx(max(t / lim for t, lim in zip(r["tau_max"], limits)))
        assert r["effort_ratio_after1_max"] is None  # a 1 s run has no sample at t >= 1 s: unknown, not 0
    assert report.not_tracking == 0 and report.over_effort == 0
    assert "effort_ratio_after1_max" in pq.read_schema(out / "results.parquet").names  # stored, not dropped
    # a re-run retries the failed points only
    again = run_sweep(spec, out, serial=True, progress=False, figure=False)
    assert (again.reused, again.computed, again.failed) == (4, 4, 4)
    assert len(pq.read_table(out / "results.parquet")) == 8


@pytest.mark.slow
def test_own_local_cluster(tmp_path):
    text = GRID.format(duration=0.5).replace("payload = [0.0, 4.0]", "payload = 0.0")
    spec = load_spec(_write(tmp_path, text))
    report = run_sweep(spec, tmp_path / "out", workers=1, progress=False, figure=False)
    assert report.mode == "local-cluster" and report.workers == 1 and report.computed == 4 and report.failed == 0


@pytest.mark.slow  # the first point on the 2-worker cluster: the workers import nf-pin and identify (7 s)
def test_one_nf_point(tmp_path, client):
    text = 'arm = "two_link"\nscenario = "fig2"\nduration = 0.5\ncontrollers = ["nf"]\n'
    spec = load_spec(_write(tmp_path, text))
    out = tmp_path / "out"
    report = run_sweep(spec, out, client=client, progress=False, figure=False)
    assert report.computed == 1 and report.failed == 0, pq.read_table(out / "results.parquet").to_pylist()
    [row] = pq.read_table(out / "results.parquet").to_pylist()
    assert row["status"] == "ok" and row["neurons"] and row["worker"] in client.scheduler_info()["workers"]
    assert len(list((out / "models").glob("*.npz"))) == 1  # identified once, on the client


@pytest.mark.slow
def test_killed_worker_loses_and_duplicates_nothing(tmp_path, client):
    """SIGKILL a worker while it runs a point: the point runs again elsewhere, one row per point."""
    spec = load_spec(_write(tmp_path, GRID.format(duration=1.5)))
    killed: dict = {}
    lock = threading.Lock()

    def kill_a_busy_worker(row):
        with lock:
            if killed:
                return
            busy = {w: keys for w, keys in client.processing().items() if keys}
            if not busy:
                return
            addr, keys = next(iter(busy.items()))
            pid = client.run(os.getpid, workers=[addr])[addr]
            os.kill(pid, signal.SIGKILL)
            killed.update(addr=addr, keys=set(keys))

    out = tmp_path / "out"
    report = run_sweep(spec, out, client=client, progress=False, figure=False, on_row=kill_a_busy_worker)
    assert killed, "no worker was busy to be killed"
    rows = pq.read_table(out / "results.parquet").to_pylist()
    ids = [r["point_id"] for r in rows]
    assert sorted(ids) == sorted(p.point_id for p in spec.points()) and len(set(ids)) == len(ids)
    assert all(r["status"] == "ok" for r in rows), [r["message"] for r in rows if r["status"] != "ok"]
    assert report.computed == len(rows) and report.failed == 0
    assert killed["addr"] not in client.scheduler_info()["workers"]  # it died (its nanny started another)
    assert len(list((out / "parts").glob("*.parquet"))) == len(rows)


def test_spec_dataclass_round_trip(tmp_path):
    spec = load_spec(_write(tmp_path, GRID.format(duration=1.0)))
    assert isinstance(spec, SweepSpec) and spec.to_dict()["parameters"]["disturbance"] == {"values": [0.0, 100.0]}
    with pytest.raises(NfPinError):
        SweepSpec.from_dict({"duration": 1.0, "controllers": ["pd"], "parameters": {"sigma": 0.1}})


def test_per_joint_values_are_list_columns(tmp_path):
    text = ('arm = "two_link"\nscenario = "fig2"\nduration = 0.2\ncontrollers = ["pd", "computed-torque"]\n'
            '[parameters]\nK = [[100.0, 80.0], 50.0]\nr = [6.0, 12.0]\n')
    spec = load_spec(_write(tmp_path, text))
    assert len(spec.points()) == 2 * 2 + 2  # computed torque ignores K: one point per r
    out = tmp_path / "out"
    run_sweep(spec, out, serial=True, progress=False)
    table = pq.read_table(out / "results.parquet")
    assert str(table.schema.field("K").type) == "list<element: double>"
    ks = [r["K"] for r in table.to_pylist() if r["controller"] == "pd"]
    assert [100.0, 80.0] in ks and [50.0, 50.0] in ks
    assert all(r["K"] is None for r in table.to_pylist() if r["controller"] == "computed-torque")
    assert (out / "summary.png").stat().st_size > 0
