"""Defaults matched by physics: the arm fingerprint, shipped presets applied when their ``[arm]`` matches, the one
``nf`` law on every arm, and ``nf-identified`` (gains from the identified model, never from the arm's ``M(q)``)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

import nf_pin.controllers.resolve as resolve_module
from nf_pin.arm import Arm
from nf_pin.cli.main import main
from nf_pin.controllers.gains import (
    arm_fingerprint,
    fingerprint_matches,
    model_gain_rule,
    nf_gain_rule,
    paper_arm_dynamics,
)
from nf_pin.controllers.presets import PRESETS
from nf_pin.controllers.resolve import load_preset_file, matched_preset, resolve
from nf_pin.controllers.search_space import Factor, Switch, search_space
from nf_pin.controllers.trajectory import paper_trajectory
from nf_pin.exceptions import InvalidInputError
from nf_pin.identification import load_model
from nf_pin.tuning import resolved_defaults, task_job, write_preset
from nf_pin.tuning.tasks import train_tasks

DATA = Path(__file__).parent / "data"
REASON = "preset {}: the arm's dynamics match"


def _copy(tmp_path, m2: str | None = None, name: str = "copy.urdf") -> Arm:
    """The two-link URDF copied under ``tmp_path`` (``m2`` replacing the second link's 6.25 kg)."""
    text = Arm.load("urdf/two_link.urdf").source.read_text()
    if m2 is not None:
        text = text.replace('<mass value="6.25"/>', f'<mass value="{m2}"/>')
        assert m2 in text
    path = tmp_path / name
    path.write_text(text)
    return Arm.load(str(path))


@pytest.fixture
def shipped(tmp_path, monkeypatch):
    """An empty folder standing for nf_pin/presets/ (the resolver reads its module's SHIPPED_PRESETS_DIR)."""
    folder = tmp_path / "presets"
    folder.mkdir()
    monkeypatch.setattr(resolve_module, "SHIPPED_PRESETS_DIR", folder)
    return folder


def test_the_fingerprint_is_the_arms_physics_not_its_name(tmp_path, two_link):
    fp = arm_fingerprint(two_link)
    assert fp["joints"] == 2 and len(fp["probes"]) == 3
    for q, M, G in zip(fp["probes"], fp["mass_matrix"], fp["gravity"]):  # an independent computation of M, G
        M_ref, G_ref = paper_arm_dynamics(np.array(q))
        np.testing.assert_allclose(M, M_ref, rtol=1e-12)
        np.testing.assert_allclose(G, G_ref, rtol=1e-12, atol=1e-9)
    assert fingerprint_matches(_copy(tmp_path), fp) and fingerprint_matches(two_link, fp)
    assert fingerprint_matches(_copy(tmp_path, "6.2500000001", "tiny.urdf"), fp)  # 1.6e-11 of the mass: rounding
    assert not fingerprint_matches(_copy(tmp_path, "6.2501", "heavier.urdf"), fp)  # 1.6e-5 of it: another arm
    assert not fingerprint_matches(two_link.with_payload(0.5), fp)  # the payload is physics too
    ur5 = Arm.load("ur5")
    assert not fingerprint_matches(ur5, fp) and not fingerprint_matches(two_link, arm_fingerprint(ur5))
    lo, hi = ur5.position_limits
    probes = np.array(arm_fingerprint(ur5)["probes"])
    assert np.all(probes > lo) and np.all(probes < hi) and len({tuple(p) for p in probes}) == 3
    assert not fingerprint_matches(two_link, {"joints": 2, "probes": [[0.0]]})  # malformed: no match


def test_the_preset_format_round_trips_with_its_arm(tmp_path, two_link):
    fp = arm_fingerprint(two_link)
    settings = {"K": [400.0, 90.0], "sigma": 2e-6, "gamma": False, "composite": {"kappa": 70.5}}
    path = write_preset(tmp_path / "nf-mine.toml", "nf", settings, ["made by a test"], arm=fp)
    text = path.read_text()
    assert text.startswith("# made by a test\n") and "\n[arm]\njoints = 2\n" in text
    pf = load_preset_file(path)
    assert pf.controller == "nf" and dict(pf.settings) == settings and pf.arm == fp  # floats written exactly
    assert tomllib.loads(pf.text()) == pf.to_dict() == {"controller": "nf", "settings": settings, "arm": fp}
    assert fingerprint_matches(two_link, pf.arm)
    no_arm = load_preset_file(write_preset(tmp_path / "old.toml", "nf", settings))
    assert no_arm.arm is None and "arm" not in no_arm.to_dict()
    bad = tmp_path / "bad.toml"
    bad.write_text('controller = "nf"\n[settings]\n[arm]\njoints = 2\n')
    with pytest.raises(InvalidInputError, match=r"`arm` must be a table with joints, probes"):
        load_preset_file(bad)


def test_a_shipped_preset_of_the_same_physics_is_the_default_and_another_arms_is_not(shipped, tmp_path, two_link):
    ur5 = Arm.load("ur5")
    write_preset(shipped / "nf-two_link.toml", "nf", {"sigma": 2e-6, "rate_scale": 0.05, "composite": {"kappa": 70.0}},
                 arm=arm_fingerprint(two_link))
    write_preset(shipped / "nf-ur5.toml", "nf", {"sigma": 5e-6}, arm=arm_fingerprint(ur5))
    write_preset(shipped / "nf-old.toml", "nf", {"sigma": 9e-6})  # no [arm]: never matched
    write_preset(shipped / "nf-identified-two_link.toml", "nf-identified", {"sigma": 7e-6},
                 arm=arm_fingerprint(two_link))
    write_preset(shipped / "pd-two_link.toml", "pd", {"K": [1.0, 1.0]}, arm=arm_fingerprint(two_link))
    s = resolve("nf", two_link)
    assert (s.law.sigma, s.law.rate_scale, s.composite.kappa) == (2e-6, 0.05, 70.0)
    assert s.source == REASON.format("nf-two_link") and s.to_dict()["source"] == s.source
    assert s.composite.lam == PRESETS["nf"].composite.lam and s.law.K == tuple(nf_gain_rule(two_link).K)
    assert resolve("nf", _copy(tmp_path)) == s  # a URDF copy: the same default
    heavier = resolve("nf", _copy(tmp_path, "6.2501", "heavier.urdf"))
    assert heavier.source == "" and heavier.law.sigma == PRESETS["nf"].law.sigma and "source" not in heavier.to_dict()
    u = resolve("nf", ur5)
    assert u.law.sigma == 5e-6 and u.source == REASON.format("nf-ur5")
    assert resolve("nf", Arm.load("panda")).source == ""
    assert resolve("nf-identified", two_link).law.sigma == 7e-6  # its own file, not nf's (nor nf's its)
    assert matched_preset("nf", two_link).name == "nf-two_link"
    # the caller's options go over the matched preset; a preset given (even {}) replaces it
    o = resolve("nf", two_link, overrides={"sigma": 3e-6})
    assert (o.law.sigma, o.law.rate_scale, o.source) == (3e-6, 0.05, s.source)
    e = resolve("nf", two_link, preset={})
    assert e.source == "" and e.law.sigma == PRESETS["nf"].law.sigma and e.composite.kappa == 135.0
    # nf-paper and the baselines keep their gain-rule defaults
    assert list(resolve("pd", two_link).options["K"]) == [100.0, 80.0]
    assert resolve("nf-paper", two_link).source == ""


def test_config_says_which_preset_set_the_defaults(shipped, tmp_path, capsys, two_link):
    write_preset(shipped / "nf-two_link.toml", "nf", {"sigma": 2e-6}, arm=arm_fingerprint(two_link))
    capsys.readouterr()
    assert main(["config", "urdf/two_link.urdf", "--controller", "nf"]) == 0
    out = capsys.readouterr().out
    assert "# defaults from preset nf-two_link: the arm's dynamics match" in out and "sigma = 2e-06" in out
    assert main(["config", str(_copy(tmp_path, "7.0", "h.urdf").source), "--controller", "nf"]) == 0
    assert "no shipped preset matches this arm's dynamics" in capsys.readouterr().out


def test_the_tuner_tunes_over_the_controllers_own_default_not_a_shipped_preset(shipped, two_link):
    write_preset(shipped / "nf-two_link.toml", "nf", {"sigma": 2e-6, "gamma": False}, arm=arm_fingerprint(two_link))
    d = resolved_defaults("nf", two_link, search_space("nf"))
    assert d["sigma"] == PRESETS["nf"].law.sigma and d["gamma"] is True and d["composite"] is True
    task = train_tasks(two_link, split="train", n=1, seed=0, duration=10.0)[0]
    assert task_job(task, "two_link", "nf", {"sigma": 1e-5}).options == {"preset": {"sigma": 1e-5}}
    assert task_job(task, "two_link", "pd", {"K": 1.0}).options == {"K": 1.0}


@pytest.mark.parametrize("name", ["nf", "nf-identified"])
def test_the_nf_search_space_switches_its_terms_and_scales_sigma_on_every_arm(name):
    space = {f.option: f for f in search_space(name)}
    assert isinstance(space["composite"], Switch) and isinstance(space["gamma"], Switch)
    assert isinstance(space["sigma"], Factor) and (space["sigma"].low, space["sigma"].high) == (0.1, 10.0)
    d = resolved_defaults("nf", Arm.load("ur5"), search_space("nf"))  # the terms are on off the paper's arm too
    assert d["composite"] is True and d["gamma"] is True and d["sigma"] == PRESETS["nf"].law.sigma
    assert "composite.kappa" in d


def test_nf_is_one_law_on_every_arm(two_link):
    shapes = {}
    for arm in (two_link, Arm.load("ur5"), Arm.load("panda")):
        s = resolve("nf", arm, preset={})
        rule = nf_gain_rule(arm)
        assert s.law.K == tuple(rule.K.tolist()) and s.law.rates == tuple(rule.rates.tolist())
        assert s.law.rate_factors is None
        shapes[arm.name] = s.override({"K": (1.0,), "r": (1.0,), "rates": (1.0,)})
    assert len(set(shapes.values())) == 1  # the same settings but the gain rule's numbers
    assert resolve("nf", two_link, preset={}).law.K[0] == pytest.approx(4 * 80.0 / 6.26 * 35.02)  # not the paper's 100


@pytest.mark.filterwarnings("ignore:the T-S model has no arm fingerprint")
def test_nf_identified_reads_no_inertia_of_the_arm(tmp_path, two_link):
    from nf_pin.runner import make_controller

    heavier = _copy(tmp_path, "9.0", "heavier.urdf")
    # the law's values: none from the arm's M(q) (the shipped preset nf-identified-two_link is chosen by the
    # arm's dynamics, which arm this is, and holds tuned values; preset={} is the rule without it)
    a, b = resolve("nf-identified", two_link, preset={}), resolve("nf-identified", heavier)
    assert a == b and a.law.K is None and a.law.rates is None and a.initial_weights is None
    assert resolve("nf-identified", two_link).source.startswith("preset nf-identified-two_link")
    assert resolve("nf", two_link, preset={}).law.K != resolve("nf", heavier).law.K  # nf's do change
    model = load_model(DATA / "reference_nf_model.npz")
    ga, gb = model_gain_rule(model, two_link), model_gain_rule(model, heavier)
    np.testing.assert_array_equal(ga.K, gb.K)
    np.testing.assert_array_equal(ga.rates, gb.rates)
    # independently: the model's inertia is the inverse of sum_i theta_i(x_h) B_bar_i at home
    q_h = np.asarray(paper_trajectory(two_link).offset, float)
    theta = model.firing(model.premise_of(np.concatenate([q_h, 0 * q_h])))
    inv_m = np.einsum("i,ijk->jk", theta, model.B_bar)
    np.testing.assert_allclose(ga.inertia, np.diag(np.linalg.inv(0.5 * (inv_m + inv_m.T))), rtol=1e-10)
    true = np.diag(two_link.mass_matrix(q_h))
    assert np.all(np.abs(ga.inertia / true - 1.0) < 0.15) and not np.allclose(ga.inertia, true, rtol=1e-3)
    c = make_controller("nf-identified", two_link, model=model, force=True, preset={})
    assert c.resolved_settings.law.K == tuple(ga.K.tolist()) and c.resolved_settings.law.rates == tuple(
        ga.rates.tolist())
    np.testing.assert_allclose(c.parameters()["K"], ga.K, rtol=1e-12)


@pytest.mark.slow
def test_a_preset_nf_pin_tune_writes_is_the_default_on_a_copy_of_its_arm_only(shipped, tmp_path, capsys, two_link):
    """7 s: a real two-trial tune writes [arm]; the resolver applies it on the arm and a URDF copy, not a heavier."""
    out = shipped / "nf-two_link.toml"
    assert main(["tune", "nf", "two_link", "--trials", "2", "--split", "train", "--n", "1", "--duration", "10",
                 "--out", str(out)]) == 0
    pf = load_preset_file(out)
    assert pf.arm == arm_fingerprint(two_link)
    s = resolve("nf", _copy(tmp_path))
    assert s.source == REASON.format("nf-two_link") and s == resolve("nf", two_link)
    given = resolve("nf", two_link, preset=dict(pf.settings)).to_dict()  # the file's values, given explicitly
    assert given == {k: v for k, v in s.to_dict().items() if k != "source"}
    assert s.law.K == tuple(pf.settings["K"])
    assert resolve("nf", _copy(tmp_path, "6.3", "heavier.urdf")).source == ""
