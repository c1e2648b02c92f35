"""Big arms and big files: refused in one line above a documented size, and quick below it.

- a URDF over :data:`~nf_pin.limits.URDF_BYTES` (a valid file with an 11 MB comment, over the XML
  parser's 10 MB text-node cap that used to surface as "defines no <link>") or over
  :data:`~nf_pin.limits.URDF_LINKS` (1,001 fixed links) is refused before it is parsed further;
- ``verify`` on a chain over :data:`~nf_pin.limits.VERIFY_JOINTS` joints is refused; below it the
  refinement's cost grows as n^2, not n^3 (counted in evaluations, not timed).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_reliability_escaping import SHIPPED

from nf_pin import Arm
from nf_pin.cli.main import main
from nf_pin.exceptions import SizeLimitError
from nf_pin.limits import URDF_BYTES, URDF_LINKS, VERIFY_JOINTS
from nf_pin.properties import verify as verify_module
from nf_pin.properties import verify_properties


def chain_urdf(n: int, fixed: int = 0) -> str:
    """A serial chain of ``n`` revolute joints (axes alternating z, y) ending in ``fixed`` fixed links."""
    inertia = '<inertia ixx="0.01" iyy="0.01" izz="0.005" ixy="0" ixz="0" iyz="0"/>'
    lines = ['<?xml version="1.0"?>', f'<robot name="chain{n}">',
             f'<link name="base"><inertial><mass value="1"/>{inertia}</inertial></link>']
    parent = "base"
    for i in range(n):
        axis = "0 0 1" if i % 2 == 0 else "0 1 0"
        lines.append(f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
                     f'<origin xyz="0 0 0.1"/><axis xyz="{axis}"/>'
                     '<limit lower="-3" upper="3" effort="100" velocity="2"/></joint>')
        lines.append(f'<link name="l{i}"><inertial><origin xyz="0 0 0.05"/><mass value="{1 / (1 + 0.02 * i):.4f}"/>'
                     f'{inertia}</inertial></link>')
        parent = f"l{i}"
    for i in range(fixed):
        lines.append(f'<joint name="f{i}" type="fixed"><parent link="{parent}"/><child link="fl{i}"/></joint>'
                     f'<link name="fl{i}"/>')
        parent = f"fl{i}"
    return "\n".join([*lines, "</robot>"])


def _one_line(capsys, argv) -> tuple[int, str]:
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return code, lines[0]


def test_a_urdf_with_a_huge_comment_is_refused_naming_the_size(tmp_path, capsys):
    text = SHIPPED.read_text()
    at = text.index(">", text.index("<robot")) + 1
    big = tmp_path / "comment.urdf"
    big.write_text(text[:at] + "<!--" + "x" * 11_000_000 + "-->" + text[at:])
    code, line = _one_line(capsys, ["verify", big])
    assert code == 2 and "bytes of URDF text" in line and "10,000,000" in line and URDF_BYTES.env in line, line
    assert "defines no" not in line


def test_a_urdf_with_too_many_links_is_refused(tmp_path, capsys):
    path = tmp_path / "fixed.urdf"
    path.write_text(chain_urdf(2, fixed=URDF_LINKS.default))  # base + 2 + 1,000 links
    code, line = _one_line(capsys, ["verify", path])
    assert code == 2 and "1,003 links in one URDF" in line and URDF_LINKS.env in line, line


def test_verify_refuses_an_arm_over_the_joint_limit(tmp_path, capsys, monkeypatch):
    path = tmp_path / "chain.urdf"
    path.write_text(chain_urdf(5))
    monkeypatch.setenv(VERIFY_JOINTS.env, "4")  # the same check as 65 joints against 64, on a small arm
    code, line = _one_line(capsys, ["verify", path])
    assert code == 2 and "5 joints to check" in line and "limit of 4" in line, line
    with pytest.raises(SizeLimitError, match="chain5"):
        verify_properties(Arm.load(str(path)), samples=5)


def test_largest_singular_value_matches_the_svd():
    """The Gram-matrix route of _largest_singular_value against numpy's SVD, on random and scaled stacks."""
    rng = np.random.default_rng(3)
    for n in (1, 2, 5, 9):
        for scale in (1e-150, 1e-8, 1.0, 1e8, 1e150):
            stack = scale * rng.standard_normal((7, n, n, n))
            want = np.linalg.svd(stack.reshape(7, n, -1), compute_uv=False)[:, 0]
            assert verify_module._largest_singular_value(stack) == pytest.approx(want, rel=1e-9)
    stack = rng.standard_normal((3, 2, 2, 2))
    stack[1, 0, 0, 0] = np.inf
    stack[2, 0, 0, 0] = np.nan
    got = verify_module._largest_singular_value(stack)
    assert np.isfinite(got[0]) and got[1] == np.inf and np.isnan(got[2])


def test_the_refinement_budget_grows_as_n_not_n_squared():
    """Evaluations per refinement: 300 n up to 12 joints (unchanged), then falling as 1/n; each evaluation costs
    ~n^2, so a refinement costs O(n) past 12 joints instead of O(n^3)."""
    budget = verify_module._refine_budget
    assert [budget(n) for n in (1, 2, 6, 12)] == [300, 600, 1800, 3600]
    assert budget(16) == 1350 and budget(60) == 360 and budget(64) == 337
    assert all(budget(n) * n ** 2 <= 21_600 * n for n in range(13, 65))


@pytest.mark.slow  # ~10 s of CPU on a 60-joint chain (it used to give no answer in minutes)
def test_verify_on_a_60_joint_chain_answers(tmp_path, capsys):
    path = tmp_path / "chain60.urdf"
    path.write_text(chain_urdf(60))
    code = main(["verify", str(path), "--json"])
    assert code == 0, capsys.readouterr().err
