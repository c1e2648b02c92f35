"""``nf-pin config``: the resolved settings, the same object ``simulate --json`` records; ``--preset FILE``."""

from __future__ import annotations

import json
import tomllib

import pytest

from nf_pin.cli.main import main
from nf_pin.controllers.presets import PRESETS
from nf_pin.controllers.registry import CONTROLLER_NAMES
from nf_pin.controllers.resolve import SHIPPED_PRESETS_DIR


def _json(capsys, argv) -> dict:
    capsys.readouterr()
    code = main(argv)
    out = capsys.readouterr().out
    assert code in (0, 1), (argv, code)
    return json.loads(out)


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_config_prints_the_same_settings_by_name_and_by_path(capsys, name):
    a = _json(capsys, ["config", "two_link", "--controller", name, "--json"])
    b = _json(capsys, ["config", "urdf/two_link.urdf", "--controller", name, "--json"])
    assert a == b and a["controller"] == name


def test_config_toml_is_a_preset_file_that_reads_back(capsys, tmp_path):
    capsys.readouterr()
    assert main(["config", "two_link", "--controller", "nf", "--toml"]) == 0
    text = capsys.readouterr().out
    doc = tomllib.loads(text)
    # the two-link arm's default is the shipped preset nf-two_link (matched by the arm's dynamics)
    shipped = tomllib.loads((SHIPPED_PRESETS_DIR / "nf-two_link.toml").read_text())
    kappa = doc["settings"]["composite"]["kappa"]
    assert doc["controller"] == "nf" and kappa == shipped["settings"]["composite"]["kappa"]
    assert doc["settings"]["composite"]["kappa"] != PRESETS["nf"].composite.kappa
    path = tmp_path / "nf.toml"
    path.write_text(text)
    whole = _json(capsys, ["config", "two_link", "--controller", "nf", "--json"])
    whole.pop("source", None)  # a matched shipped preset says so; the file's settings are its values
    assert _json(capsys, ["config", "two_link", "--preset", str(path), "--json"]) == whole
    # a partial preset: one field of one term changed over the controller's own default (a preset file is read
    # over nf's generic default, not over the shipped preset the arm's dynamics match), the rest as without it
    path.write_text('controller = "nf"\n')
    generic = _json(capsys, ["config", "two_link", "--preset", str(path), "--json"])
    assert generic["composite"]["kappa"] == PRESETS["nf"].composite.kappa and "source" not in generic
    path.write_text('controller = "nf"\n\n[settings.composite]\nkappa = 50.0\n')
    part = _json(capsys, ["config", "two_link", "--preset", str(path), "--json"])
    assert part["composite"]["kappa"] == 50.0 and {**part, "composite": generic["composite"]} == generic


@pytest.mark.parametrize("text, message", [
    ('controller = "nf"\n[settings]\nsigmaa = 1.0\n', "unknown setting 'sigmaa' of nf"),
    ('controller = "nf"\n[settings.warmup]\nphi0 = 2.0\n', "setting warmup.phi0 must be a number > 0 and <= 1"),
    ('controller = "pd"\n[settings]\nKp = 1.0\n', "unknown setting 'Kp' of pd: use one of K, r"),
    ('controller = "nff"\n', "unknown controller 'nff'"),
    ('[settings]\nK = 1.0\n', "needs a top-level `controller"),
    ('controller = "nf"\nsigma = 1.0\n', "unknown key 'sigma'"),
    ('controller = "nf"\n[settings\n', "is not valid TOML"),
])
def test_bad_preset_files_are_one_line_errors(capsys, tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    capsys.readouterr()
    assert main(["config", "two_link", "--preset", str(path), "--json"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err


def test_simulate_json_settings_are_the_config_object_and_a_preset_runs(capsys, tmp_path):
    config = _json(capsys, ["config", "two_link", "--controller", "pd", "--json"])
    run = _json(capsys, ["simulate", "two_link", "--controller", "pd", "--duration", "0.2", "--json"])
    assert run["settings"] == config
    path = tmp_path / "pd.toml"
    path.write_text('controller = "pd"\n[settings]\nK = [50.0, 40.0]\n')
    run = _json(capsys, ["simulate", "two_link", "--preset", str(path), "--duration", "0.2", "--json"])
    assert run["controller"] == "pd" and run["settings"]["K"] == [50.0, 40.0] and run["parameters"]["K"] == [50.0, 40.0]
    assert main(["simulate", "two_link", "--controller", "slotine-li", "--preset", str(path), "--duration", "0.2"]) == 2


@pytest.mark.slow  # two 8 s NF runs (identification cached)
def test_nf_by_name_and_by_path_give_the_same_run_to_the_last_digit(capsys):
    argv = ["--scenario", "fig4", "--duration", "8", "--json"]
    a = _json(capsys, ["simulate", "two_link", *argv])
    b = _json(capsys, ["simulate", "urdf/two_link.urdf", *argv])
    assert a["settings"] == b["settings"] == _json(capsys, ["config", "two_link", "--controller", "nf", "--json"])
    assert a["rms_last10"] == b["rms_last10"] and a["tau_max"] == b["tau_max"]
    # both loads match the shipped preset nf-two_link by the arm's dynamics; measured on 8 s of fig4 (the last
    # window holds the initial transient): (0.05522188250327407, 0.034279861739450745) rad
    assert a["settings"]["source"] == "preset nf-two_link: the arm's dynamics match"
    assert a["rms_last10"][0] == pytest.approx(0.0552, abs=2e-3)
    assert a["rms_last10"][1] == pytest.approx(0.0343, abs=2e-3)


def test_a_readings_preset_sits_between_the_paper_and_each_reading():
    from nf_pin.readings import PAPER, _reading_options

    preset = {"sigma": 2e-3, "identify": {"kappa": 5.0}}
    paper = _reading_options("paper", preset)
    assert paper["sigma"] == 2e-3 and paper["identify"]["kappa"] == 5.0
    assert paper["rate_norm"] == PAPER["controller"]["rate_norm"] and paper["identify"]["fit"] == "global"
    one = _reading_options("rate_norm=l2", preset)  # the reading's own change wins over the preset
    assert one["rate_norm"] == "l2" and one["sigma"] == 2e-3
    assert _reading_options("sigma=0", preset)["sigma"] == 0.0
    assert _reading_options("paper") == {"identify": PAPER["identify"], **PAPER["controller"]}


def test_reproduce_takes_presets_per_controller_and_refuses_one_it_does_not_run(tmp_path):
    from nf_pin.exceptions import InvalidInputError
    from nf_pin.reproduce import ReproduceConfig, _options

    cfg = ReproduceConfig(out=tmp_path / "r", controllers=("nf", "pd"), seed=3, presets={"pd": {"K": [50.0, 40.0]}})
    cfg.validate()
    assert _options(cfg, "pd") == {"K": [50.0, 40.0]} and _options(cfg, "nf") == {"identify": {"seed": 3}}
    with pytest.raises(InvalidInputError, match="a preset is for 'slotine-li', which is not among"):
        ReproduceConfig(out=tmp_path / "r", controllers=("nf", "pd"), presets={"slotine-li": {}}).validate()


def test_animate_runs_a_preset_and_says_which_settings_it_used(capsys, tmp_path):
    path = tmp_path / "pd.toml"
    path.write_text('controller = "pd"\n[settings]\nK = [50.0, 40.0]\n')
    capsys.readouterr()
    assert main(["animate", "two_link", "--preset", str(path), "--duration", "0.2", "--fps", "5",
                 "--out", str(tmp_path / "a.html")]) == 0
    err = capsys.readouterr().err
    line = next(x for x in err.splitlines() if x.startswith("settings: "))
    assert json.loads(line.removeprefix("settings: ")) == {"controller": "pd", "K": [50.0, 40.0], "r": [12.0, 12.0]}


def test_a_shipped_preset_is_read_by_name_wherever_presets_are(capsys):
    """``--preset pd-two_link`` names ``nf_pin/presets/pd-two_link.toml``: one reader for config, simulate, bench."""
    import tomllib

    from nf_pin.cli.main import main
    from nf_pin.controllers.resolve import SHIPPED_PRESETS, SHIPPED_PRESETS_DIR, load_preset_file, preset_path
    from nf_pin.league import preset_path as league_preset_path

    assert league_preset_path is preset_path and "pd-two_link" in SHIPPED_PRESETS
    shipped = tomllib.loads((SHIPPED_PRESETS_DIR / "pd-two_link.toml").read_text())
    assert load_preset_file("pd-two_link").controller == "pd"
    assert main(["config", "two_link", "--preset", "pd-two_link", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["controller"] == "pd"
    assert printed["K"] == shipped["settings"]["K"] and printed["r"] == shipped["settings"]["r"]
