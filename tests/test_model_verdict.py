"""Issue 13: the verdict of `nf-pin identify`, the SPD-constrained consequents, the n-DOF design.

The verdict is tested through the command (exit code and JSON), on models whose quality is known
from docs/identification.md: the two-link default settings (local, b, kappa 4: every G_i PD,
G^-1 9 % off M, VAF 0.98) and two deliberately bad ones. The SPD fit is tested on a random
problem where the unconstrained local fit is indefinite, against an independent eigenvalue check.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from nf_pin import Arm
from nf_pin.exceptions import InvalidInputError
from nf_pin.fuzzy.fit import fit_consequents
from nf_pin.fuzzy.spd import fit_spd_consequents, project_spd
from nf_pin.identification import identify
from nf_pin.identification.design import NDOF_DESIGN, PAPER_ARM_DESIGN, design_for
from nf_pin.identification.verdict import model_verdict


def _run_cli(argv, capsys):
    from nf_pin.cli import identify as cli

    parser = argparse.ArgumentParser(prog="nf-pin identify")
    cli.add_arguments(parser)
    code = cli.run(parser.parse_args(argv))
    return code, json.loads(capsys.readouterr().out)


# ------------------------------------------------------------------ verdict and exit code
@pytest.mark.slow  # an identification through the CLI (2 s); the paper-method verdict run stays fast
def test_usable_two_link_model_exits_0(tmp_path, capsys):
    code, s = _run_cli(["two_link", "--out", str(tmp_path / "m.npz"), "--json", "--for", "nf"], capsys)
    v = s["verdict"]
    assert code == 0 and v["usable"] and v["reasons"] == []
    assert v["checks"]["g_positive_definite"]["value"] == 8
    assert 0.0 < v["checks"]["g_inverse_vs_m"]["value"] < 0.25  # 9 % in docs/identification.md
    assert min(v["checks"]["vaf"]["value"]) >= 0.9


@pytest.mark.slow  # 5-6 s: the fast tier keeps its minute (the full suite runs it)
def test_paper_method_two_link_exits_1_with_reasons(tmp_path, capsys):
    # the paper's own settings (global LS, b = 0, kappa 9.8): 1 of 8 G_i PD, G^-1 133 % off M
    code, s = _run_cli(["two_link", "--out", str(tmp_path / "m.npz"), "--json", "--for", "nf-paper"], capsys)
    v = s["verdict"]
    assert code == 1 and not v["usable"]
    assert any("not positive definite" in r for r in v["reasons"])
    assert any("off M(q)" in r for r in v["reasons"])
    assert v["checks"]["g_inverse_vs_m"]["value"] > 0.5
    assert (tmp_path / "m.npz").is_file()  # the model is still written


@pytest.mark.slow
def test_two_samples_per_parameter_exits_1(tmp_path, capsys):
    # global fit with b: 8 x 7 = 56 parameters per joint; 112 samples = 2 per parameter
    code, s = _run_cli(["two_link", "--out", str(tmp_path / "m.npz"), "--json", "--for", "nf-paper", "--bias",
                        "--samples", "112"],
                       capsys)
    assert code == 1 and not s["verdict"]["usable"] and s["verdict"]["reasons"]


@pytest.mark.slow  # the paper-method run again, for its text output (its JSON verdict stays fast)
def test_text_output_names_the_verdict(tmp_path, capsys):
    from nf_pin.cli import identify as cli

    parser = argparse.ArgumentParser(prog="nf-pin identify")
    cli.add_arguments(parser)
    code = cli.run(parser.parse_args(["two_link", "--out", str(tmp_path / "m.npz"), "--for", "nf-paper"]))
    out = capsys.readouterr().out
    assert code == 1 and "verdict" in out and "NOT usable" in out and "not positive definite" in out


# ------------------------------------------------------------------ SPD-constrained consequents
def _random_problem(seed: int, n: int = 3, m: int = 3, N: int = 60):
    """Noisy data of a random local-linear system with few samples per rule: LS overfits."""
    rng = np.random.default_rng(seed)
    theta = rng.dirichlet(np.ones(m) * 0.3, size=N)
    x = rng.normal(size=(N, 2 * n))
    u = rng.normal(size=(N, n))
    L = rng.normal(size=(n, n))
    G_true = L @ L.T / n + 0.05 * np.eye(n)
    y = u @ G_true.T + x @ rng.normal(size=(2 * n, n)) + 3.0 * rng.normal(size=(N, n))
    return theta, x, u, y


def _min_eigs(B):
    sym = 0.5 * (B + np.swapaxes(B, 1, 2))
    return np.linalg.eigvalsh(sym)[:, 0], np.linalg.norm(B - np.swapaxes(B, 1, 2), axis=(1, 2))


@pytest.mark.parametrize("seed", range(6))
def test_spd_fit_is_spd_where_the_free_fit_is_not(seed):
    theta, x, u, y = _random_problem(seed)
    _, B_free, _ = fit_consequents(theta, x, u, y, fit="local", bias=True)
    _, B_spd, _ = fit_spd_consequents(theta, x, u, y, bias=True)
    lam_free, asym_free = _min_eigs(B_free)
    lam_spd, asym_spd = _min_eigs(B_spd)
    assert np.all(lam_spd > 0) and np.all(asym_spd < 1e-9)
    assert np.all(np.linalg.eigvals(B_spd).real > 0)  # independent: eigenvalues of B itself
    # the unconstrained fit of the same data is not symmetric, and (on these seeds) not PD somewhere
    assert np.all(asym_free > 1e-3)
    if seed < 3:
        assert np.any(lam_free <= 0), lam_free


def test_spd_fit_recovers_an_exact_spd_system():
    rng = np.random.default_rng(7)
    n, N = 3, 300
    x, u = rng.normal(size=(N, 2 * n)), rng.normal(size=(N, n))
    L = rng.normal(size=(n, n))
    G = L @ L.T + np.eye(n)
    A = rng.normal(size=(n, 2 * n))
    y = u @ G.T + x @ A.T + 0.5
    A_f, B_f, b_f = fit_spd_consequents(np.ones((N, 1)), x, u, y, bias=True)
    assert np.allclose(B_f[0], G, atol=1e-8) and np.allclose(A_f[0], A, atol=1e-8) and np.allclose(b_f[0], 0.5)


def test_project_spd_against_closed_form():
    M = np.array([[2.0, 3.0], [1.0, -1.0]])  # symmetric part [[2, 2], [2, -1]]: eigenvalues 3, -2
    P = project_spd(M, 0.1)
    w, V = np.linalg.eigh(np.array([[2.0, 2.0], [2.0, -1.0]]))
    assert np.allclose(w, [-2.0, 3.0])
    assert np.allclose(P, V @ np.diag([0.1, 3.0]) @ V.T)


def test_spd_fit_rejects_bad_settings():
    theta, x, u, y = _random_problem(0)
    with pytest.raises(InvalidInputError, match="prior"):
        fit_spd_consequents(theta, x, u, y, prior=-1)
    with pytest.raises(InvalidInputError, match="eig_floor"):
        fit_spd_consequents(theta, x, u, y, eig_floor=0)
    with pytest.raises(InvalidInputError, match="form"):
        fit_spd_consequents(theta, x, u, y, form="sideways")


# ------------------------------------------------------------------ the design per arm
def test_design_paper_arm_keeps_the_paper_settings():
    assert design_for(Arm.load("two_link")) is PAPER_ARM_DESIGN
    assert design_for(None) is PAPER_ARM_DESIGN
    assert PAPER_ARM_DESIGN.excitation == 0.1 and PAPER_ARM_DESIGN.clustering_space == "product"
    assert PAPER_ARM_DESIGN.consequent_constraint == "none"


def test_identify_refuses_spd_with_a_global_fit():
    with pytest.raises(InvalidInputError, match="needs fit='local'"):
        identify(Arm.load("two_link"), fit="global", consequent_constraint="spd", free_run_check=False)


@pytest.mark.slow
def test_ndof_design_on_ur3_in_a_band():
    """UR3 with the nf default settings: the n-DOF design's grey-box model passes the checks.

    Measured (docs/identification.md "n-DOF arms"): excitation 0.1 chosen on the selection run, prior weight
    0.003, 8 of 8 PD, G^-1 vs M 14 %, smallest VAF 0.987. Without the prior (``consequent_prior="none"``, the
    design before): excitation 1.0, the SPD fit, G^-1 vs M 30 %, smallest VAF 0.93, not usable. The bands
    allow for BLAS rounding, not for a different method. The unconstrained local fit is not PD.
    """
    arm = Arm.load("ur3")
    assert design_for(arm) is NDOF_DESIGN
    res = identify(arm, rules=8, kappa=4.0, fit="local", bias=True, free_run_check=False)
    assert res.settings["design"] == "n-dof" and res.settings["consequent_prior"] == "nominal"
    assert res.g_report.positive_definite and res.settings["excitation"] == 0.1
    assert 0.05 < res.g_inverse_vs_m.mean < 0.25 and np.min(res.vaf_validation) > 0.95
    assert set(res.settings["excitation_selection"]) == {"1", "0.3", "0.1"}
    assert model_verdict(res).usable
    old = identify(arm, rules=8, kappa=4.0, fit="local", bias=True, free_run_check=False, consequent_prior="none")
    assert old.settings["spd_fit"] and old.settings["excitation"] == 1.0 and old.g_report.positive_definite
    # 0.58 and 0.89 since the paper trajectory asks at most half of the UR3's velocity limits (0.30, 0.93 before)
    assert 0.2 < old.g_inverse_vs_m.mean < 0.7 and 0.85 < np.min(old.vaf_validation) < 0.97
    assert not model_verdict(old).usable
    free = identify(arm, rules=8, kappa=4.0, fit="local", bias=True, free_run_check=False,
                    excitation=old.settings["excitation"], consequent_constraint="none", consequent_prior="none")
    assert not free.g_report.positive_definite
