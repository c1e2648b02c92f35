"""Controller settings as data: the declarative table, the JSON / TOML round trip, presets, the resolver."""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import fields

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nf_pin.arm import Arm
from nf_pin.controllers.gains import gain_rule, is_paper_arm, nf_gain_rule, paper_arm_dynamics
from nf_pin.controllers.nf_adaptive import (
    BIAS0_CHOICES,
    PREMISE_CHOICES,
    RATE_NORMS,
    W0_CHOICES,
    XHAT0_CHOICES,
    XHAT_DYNAMICS,
)
from nf_pin.controllers.presets import NF_DEFAULT, NF_PAPER, PRESETS
from nf_pin.controllers.registry import CONTROLLER_NAMES
from nf_pin.controllers.resolve import resolve
from nf_pin.controllers.settings import (
    FIELD_RULES,
    TERMS,
    IdentifySettings,
    NFSettings,
    PaperLaw,
    Rule,
    toml_text,
)
from nf_pin.exceptions import InvalidInputError
from nf_pin.fuzzy.fit import FIT_TARGETS, FITS, WIDTH_FORMULAS
from nf_pin.fuzzy.spd import CONSEQUENT_CONSTRAINTS
from nf_pin.fuzzy.ts_model import PREMISES
from nf_pin.identification.pipeline import CLUSTERING_SPACES, CONSEQUENT_WEIGHTS
from nf_pin.identification.prior import CONSEQUENT_PRIORS
from nf_pin.runner import make_controller
from nf_pin.simulation import SCENARIOS

SECTION_CLASSES = {"law": PaperLaw, "identify": IdentifySettings, **TERMS}


def test_the_table_covers_every_field_and_mirrors_the_choices_of_the_code():
    for section, cls in SECTION_CLASSES.items():
        assert set(FIELD_RULES[section]) == {f.name for f in fields(cls)}, section
    law, ident = FIELD_RULES["law"], FIELD_RULES["identify"]
    assert set(law["rate_norm"].values) == set(RATE_NORMS) and set(law["xhat_dynamics"].values) == set(XHAT_DYNAMICS)
    assert set(law["xhat0"].values) == set(XHAT0_CHOICES) and set(law["premise"].values) == set(PREMISE_CHOICES)
    assert set(law["W0"].values) == set(W0_CHOICES) and set(law["bias0"].values) == set(BIAS0_CHOICES)
    assert set(ident["fit"].values) == set(FITS) and set(ident["width_formula"].values) == set(WIDTH_FORMULAS)
    assert set(ident["fit_target"].values) == set(FIT_TARGETS)
    assert set(ident["consequent_constraint"].values) == set(CONSEQUENT_CONSTRAINTS)
    assert set(ident["consequent_prior"].values) == set(CONSEQUENT_PRIORS)
    assert set(ident["premise"].values) == set(PREMISES)
    assert set(ident["clustering_space"].values) == set(CLUSTERING_SPACES)
    assert set(ident["consequent_weights"].values) == set(CONSEQUENT_WEIGHTS)
    assert set(ident["scenario"].values) == set(SCENARIOS)


def _value(rule: Rule):
    """A hypothesis strategy of the values ``rule`` accepts."""
    lo = 0.0 if rule.low is None else rule.low
    hi = 1e6 if rule.high is None else rule.high
    num = st.floats(lo, hi, allow_nan=False, exclude_min=rule.strict)
    if rule.kind == "choice":
        base = st.sampled_from(rule.values)
    elif rule.kind == "bool":
        base = st.booleans()
    elif rule.kind == "whole":
        base = st.integers(int(rule.low or 0), 10 ** 6)
    elif rule.kind == "number":
        base = num
    elif rule.kind == "interval":
        base = st.tuples(st.floats(lo, 1e3), st.floats(1e-3, 1e3)).map(lambda ab: (ab[0], ab[0] + ab[1]))
    else:
        base = st.lists(num, min_size=rule.length or 1, max_size=rule.length or 7).map(tuple)
    return st.one_of(st.none(), base) if rule.optional else base


def _section(section: str):
    rules = FIELD_RULES[section]
    return st.fixed_dictionaries({k: _value(r) for k, r in rules.items()}).map(
        lambda d: SECTION_CLASSES[section](**d))


@st.composite
def nf_settings(draw):
    law = draw(_section("law"))
    terms = {name: draw(st.one_of(st.none(), _section(name))) for name in TERMS}
    if law.premise == "plant":
        terms["composite"] = None
    return NFSettings(controller=draw(st.sampled_from(("nf", "nf-paper"))), law=law,
                      identify=draw(_section("identify")), **terms)


@settings(max_examples=60, deadline=None)
@given(nf_settings())
def test_settings_round_trip_through_json_and_toml(s):
    d = s.to_dict()
    assert NFSettings.from_dict(d) == s
    assert NFSettings.from_dict(json.loads(json.dumps(d))) == s
    text = toml_text(d)
    assert NFSettings.from_dict(tomllib.loads(text)) == s
    # a preset file: controller + [settings] partial table, read back over the preset it names
    file_text = toml_text({"controller": s.controller, "settings": d})
    doc = tomllib.loads(file_text)
    assert doc["controller"] == s.controller
    assert PRESETS["nf"].override(doc["settings"], complete=True).to_dict() == {**d, "controller": "nf"}


def _bad_values(rule: Rule) -> list:
    bad: list = ["not-a-value", [], {"a": 1}]
    if rule.kind == "choice":
        bad += [3, True]
    elif rule.kind == "bool":
        bad += [1, "yes"]
    elif rule.kind == "whole":
        bad += [1.5, True, int(rule.low or 0) - 1]
    elif rule.kind == "number":
        bad += [math.nan, math.inf, True, (rule.low - 1.0) if rule.low is not None else math.nan]
        if rule.strict and rule.low is not None:
            bad.append(rule.low)
        if rule.high is not None:
            bad.append(rule.high + 1.0)
    elif rule.kind == "interval":
        bad += [(3.0, 1.0), (1.0,), (-1.0, 2.0), (0.0, math.nan)]
    else:
        bad += [("x",), (math.nan,), ((rule.low or 0.0) - 1.0,)]
        if rule.length:
            bad.append((1.0,) * (rule.length + 1))
    if not rule.optional:
        bad.append(None)
    return bad


@pytest.mark.parametrize("section", list(SECTION_CLASSES))
def test_every_field_refuses_bad_values_naming_the_field(section):
    cls = SECTION_CLASSES[section]
    for name, rule in FIELD_RULES[section].items():
        for bad in _bad_values(rule):
            with pytest.raises(InvalidInputError) as err:
                cls(**{name: bad})
            msg = str(err.value)
            assert f"{section}.{name}" in msg and "\n" not in msg, (name, bad, msg)
            assert rule.text() in msg


def test_unknown_settings_and_terms_are_one_line_errors_listing_the_names():
    with pytest.raises(InvalidInputError, match="unknown setting 'sigmaa' of nf.*sigma"):
        PRESETS["nf"].override({"sigmaa": 1.0})
    with pytest.raises(InvalidInputError, match=r"unknown setting composite\.nu: use one of lam"):
        PRESETS["nf"].override({"composite": {"nu": 0.5}})
    with pytest.raises(InvalidInputError, match="setting composite needs premise 'nf'"):
        PRESETS["nf"].override({"premise": "plant"})
    # a term off, on with its defaults, and a field of it changed
    s = PRESETS["nf"].override({"composite": False, "warmup": {"time": 2.0}})
    assert s.composite is None and s.warmup.time == 2.0 and s.warmup.phi0 == PRESETS["nf"].warmup.phi0
    assert PRESETS["nf-paper"].override({"warmup": True}).warmup == TERMS["warmup"]()


def test_presets_views_name_the_identification_method_and_the_readings():
    assert NF_PAPER["identify"] == {"rules": 8, "kappa": 9.8, "fit": "global", "bias": False,
                                    "consequent_weights": "gaussian", "width_formula": "printed",
                                    "fit_target": "forward", "excitation": 0.0, "excitation_signal": "multisine"}
    assert NF_PAPER["controller"] == {"rate_scale": 1.0, "rate_norm": "sup", "xhat_dynamics": "ts_model",
                                      "xhat0": "plant", "premise": "nf", "sigma": 1e-3, "W0": "initial",
                                      "bias0": "zero"}
    assert NF_DEFAULT["identify"]["kappa"] == 4.0 and NF_DEFAULT["identify"]["fit"] == "local"
    assert PRESETS["nf-paper"].terms == () and PRESETS["nf"].terms == tuple(TERMS)


def test_the_paper_arm_is_recognised_by_its_physics_not_its_name(two_link):
    by_path = Arm.load("urdf/two_link.urdf")
    assert by_path.builtin is None and is_paper_arm(two_link) and is_paper_arm(by_path)
    assert is_paper_arm(two_link.with_payload(4.0))  # Fig. 4: m2 = 10.25 kg, the same arm with its payload
    M, G = paper_arm_dynamics(np.array([0.0, 0.0]))
    assert M[0, 0] == pytest.approx(35.02) and M[1, 1] == pytest.approx(6.26) and G[1] == pytest.approx(6.25 * 9.81)


def test_an_edited_copy_of_the_paper_arm_follows_the_rule(tmp_path, two_link):
    src = Arm.load("urdf/two_link.urdf").source
    edited = tmp_path / "two_link_heavier.urdf"
    edited.write_text(src.read_text().replace('<mass value="6.25"/>', '<mass value="6.3125"/>'))
    arm = Arm.load(str(edited))
    assert arm.name == "two_link" and not is_paper_arm(arm)
    rule = gain_rule(arm)
    assert not rule.paper_arm and rule.K[0] != 100.0
    # the rule (no shipped preset: preset={}); the two-link arm's own default is its shipped preset
    s, p = resolve("nf", arm, preset={}), resolve("nf", two_link, preset={})
    assert resolve("nf", arm).source == "" and resolve("nf", two_link).source.startswith("preset nf-two_link")
    # one law on every arm: the same terms and law fields, only the gain rule's numbers differ
    assert s.terms == p.terms == tuple(TERMS) and s.law.rate_factors is None and s.law.sigma == p.law.sigma
    assert s.override({"K": p.law.K, "rates": p.law.rates}) == p
    assert 0.0 < s.law.K[0] / p.law.K[0] - 1.0 < 0.1  # the heavier m2: joint 1's inertia, and its K, grow


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_every_controller_resolves_the_same_settings_by_name_and_by_path(name, two_link):
    by_path = Arm.load("urdf/two_link.urdf")
    a, b = resolve(name, two_link), resolve(name, by_path)
    assert a == b and a.to_dict() == b.to_dict()
    assert json.loads(json.dumps(a.to_dict())) == a.to_dict()


def test_resolved_nf_settings_carry_the_arms_gains(two_link):
    ur5 = Arm.load("ur5")
    rule = nf_gain_rule(ur5)
    s = resolve("nf", ur5, preset={})  # the rule; without preset={} the shipped nf-ur5 (tuned factors on it)
    np.testing.assert_array_equal(s.law.K, rule.K)
    np.testing.assert_array_equal(s.law.rates, rule.rates)
    np.testing.assert_array_equal(s.law.rates, gain_rule(ur5).rates)  # the baselines' rule's rates
    assert s.law.r == (36.0,) * 6
    assert s.terms == PRESETS["nf"].terms and s.law.rate_factors is None  # the same law as on the paper's arm
    p = resolve("nf", two_link, preset={})
    free = nf_gain_rule(two_link)  # the rule, not the paper's (100, 80), on its own arm too
    assert p.law.K == pytest.approx((4 * 80.0 / 6.26 * 35.02, 320.0)) and p.law.K == tuple(free.K.tolist())
    assert p.law.rates == tuple(free.rates.tolist()) and p.composite == PRESETS["nf"].composite
    assert resolve("nf-paper", two_link).law.K == (100.0, 80.0)  # nf-paper keeps the paper's gains
    # a preset table, then the caller's options, field by field
    q = resolve("nf", two_link, preset={"sigma": 2e-3, "composite": {"kappa": 50.0}}, overrides={"rate_scale": 0.2})
    assert (q.law.sigma, q.law.rate_scale, q.composite.kappa, q.composite.lam) == (2e-3, 0.2, 50.0, 100.0)
    assert resolve("nf-paper", two_link, preset="nf-paper").law == PRESETS["nf-paper"].law.override(
        {"K": (100.0, 80.0), "r": (12.0, 12.0), "rates": (222.5, 221.3)})


def test_make_controller_refuses_unknown_options_listing_the_valid_names(two_link):
    with pytest.raises(InvalidInputError, match="unknown setting 'Kp' of pd: use one of K, r"):
        make_controller("pd", two_link, Kp=3.0)
    with pytest.raises(InvalidInputError, match="unknown setting 'lambda_' of slotine-li: use one of Lambda, K_D"):
        make_controller("slotine-li", two_link, lambda_=3.0)
    pd = make_controller("pd", two_link, K=3.0)
    assert pd.resolved_settings.to_dict() == {"controller": "pd", "K": 3.0, "r": [12.0, 12.0]}


def test_identify_takes_its_settings_as_one_object(two_link):
    from nf_pin.identification import identify

    s = IdentifySettings(rules=2, kappa=4.0, fit="local", bias=True, samples=120, excitation=0.1)
    a = identify(two_link, settings=s, free_run_check=False)
    b = identify(two_link, rules=2, kappa=4.0, fit="local", bias=True, samples=120, excitation=0.1,
                 free_run_check=False)
    for name in ("centers", "widths", "A_bar", "B_bar", "b_bar"):
        np.testing.assert_array_equal(getattr(a.model, name), getattr(b.model, name))
    assert a.settings["kappa"] == 4.0 and a.settings["samples"] == 120
    with pytest.raises(InvalidInputError, match="settings must be an IdentifySettings"):
        identify(two_link, settings={"rules": 2})
