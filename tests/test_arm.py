"""The arm model against the two-link arm's closed form, and its input checking.

The closed form is the one of ``urdf/two_link.urdf``: point masses m1 at the end of link 1 and m2
at the tip of link 2 (l1 = l2 = 1), each with a centroidal inertia I = 0.01 about the joint axes,
in the vertical plane, q = 0 horizontal.
"""

import numpy as np
import pytest

from nf_pin.arm import Arm
from nf_pin.exceptions import InvalidInputError, NfPinError, UnknownArmError, URDFError

M1, M2, L1, L2, INERTIA, GRAVITY = 10.0, 6.25, 1.0, 1.0, 0.01, 9.81
PAYLOAD = 4.0  # the paper's Fig. 4 case: m2 = 10.25 kg
SAMPLES = 25


# ---------------------------------------------------------------------- closed form


def mass_closed_form(q, m2=M2):
    c2 = np.cos(q[1])
    m11 = M1 * L1**2 + m2 * (L1**2 + L2**2 + 2 * L1 * L2 * c2) + 2 * INERTIA
    m12 = m2 * (L2**2 + L1 * L2 * c2) + INERTIA
    m22 = m2 * L2**2 + INERTIA
    return np.array([[m11, m12], [m12, m22]])


def coriolis_closed_form(q, v, m2=M2):
    h = -m2 * L1 * L2 * np.sin(q[1])
    return np.array([[h * v[1], h * (v[0] + v[1])], [-h * v[0], 0.0]])


def gravity_closed_form(q, m2=M2):
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    return np.array([(M1 + m2) * GRAVITY * L1 * c1 + m2 * GRAVITY * L2 * c12, m2 * GRAVITY * L2 * c12])


def tool_closed_form(q):
    return np.array([L1 * np.cos(q[0]) + L2 * np.cos(q[0] + q[1]), 0.0,
                     L1 * np.sin(q[0]) + L2 * np.sin(q[0] + q[1])])


def viscous_coulomb(q, v):
    return 3.0 * v + 0.7 * np.tanh(50 * v)


@pytest.fixture(params=[0.0, PAYLOAD], ids=["nominal", "payload_4kg"], scope="module")
def arm_and_m2(request):
    arm = Arm.load("two_link")
    if request.param:
        arm = arm.with_payload(request.param)
    return arm, M2 + request.param


def states(seed, count=SAMPLES):
    """Seeded random (q, v, a, tau) within the two-link's limits."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5, 5, 2), rng.uniform(-10, 10, 2),
               rng.uniform(-300, 300, 2))


# ---------------------------------------------------------------------- dynamics, Eq. (3)


def test_mass_matrix(arm_and_m2):
    arm, m2 = arm_and_m2
    for q, *_ in states(1):
        np.testing.assert_allclose(arm.mass_matrix(q), mass_closed_form(q, m2), rtol=1e-12, atol=1e-12,
                                   err_msg=f"M(q) at q={q}")


def test_coriolis_matrix(arm_and_m2):
    arm, m2 = arm_and_m2
    for q, v, *_ in states(2):
        np.testing.assert_allclose(arm.coriolis_matrix(q, v), coriolis_closed_form(q, v, m2), rtol=1e-12, atol=1e-11,
                                   err_msg=f"C(q, v) at q={q}, v={v}")


def test_gravity(arm_and_m2):
    arm, m2 = arm_and_m2
    for q, *_ in states(3):
        np.testing.assert_allclose(arm.gravity(q), gravity_closed_form(q, m2), rtol=1e-12, atol=1e-10,
                                   err_msg=f"G(q) at q={q}")


def test_forward_dynamics_is_aba_of_closed_form(arm_and_m2):
    arm, m2 = arm_and_m2
    for q, v, _, tau in states(4):
        rhs = tau - coriolis_closed_form(q, v, m2) @ v - gravity_closed_form(q, m2)
        expected = np.linalg.solve(mass_closed_form(q, m2), rhs)
        np.testing.assert_allclose(arm.forward_dynamics(q, v, tau), expected, rtol=1e-10, atol=1e-9,
                                   err_msg=f"ABA at q={q}, v={v}, tau={tau}")


def test_inverse_dynamics_is_rnea_of_closed_form(arm_and_m2):
    arm, m2 = arm_and_m2
    for q, v, a, _ in states(5):
        expected = mass_closed_form(q, m2) @ a + coriolis_closed_form(q, v, m2) @ v + gravity_closed_form(q, m2)
        np.testing.assert_allclose(arm.inverse_dynamics(q, v, a), expected, rtol=1e-11, atol=1e-9,
                                   err_msg=f"RNEA at q={q}, v={v}, a={a}")
        np.testing.assert_allclose(arm.nonlinear_effects(q, v), expected - mass_closed_form(q, m2) @ a,
                                   rtol=1e-11, atol=1e-9, err_msg=f"C v + G at q={q}, v={v}")


def test_forward_and_inverse_dynamics_are_inverse(arm_and_m2):
    arm, _ = arm_and_m2
    for q, v, a, _ in states(6, 10):
        np.testing.assert_allclose(arm.forward_dynamics(q, v, arm.inverse_dynamics(q, v, a)), a, rtol=1e-9, atol=1e-9)


def test_payload_is_a_point_mass_at_the_tip(two_link):
    heavy = two_link.with_payload(PAYLOAD)
    assert heavy.payload == PAYLOAD and two_link.payload == 0.0
    q = np.array([0.3, -1.1])
    np.testing.assert_allclose(two_link.mass_matrix(q), mass_closed_form(q, M2), rtol=1e-12)  # original untouched
    np.testing.assert_allclose(heavy.mass_matrix(q), mass_closed_form(q, M2 + PAYLOAD), rtol=1e-12)


def test_friction_enters_eq3(two_link):
    arm = two_link.with_friction(viscous_coulomb)
    for q, v, a, tau in states(7, 10):
        M, C, G, F = mass_closed_form(q), coriolis_closed_form(q, v), gravity_closed_form(q), viscous_coulomb(q, v)
        np.testing.assert_allclose(arm.forward_dynamics(q, v, tau), np.linalg.solve(M, tau - C @ v - G - F),
                                   rtol=1e-10, atol=1e-9, err_msg=f"ABA with friction at q={q}, v={v}")
        np.testing.assert_allclose(arm.inverse_dynamics(q, v, a), M @ a + C @ v + G + F, rtol=1e-11, atol=1e-9,
                                   err_msg=f"RNEA with friction at q={q}, v={v}")
    assert arm.with_friction(None).friction is None
    np.testing.assert_allclose(arm.external_torque(q, v), viscous_coulomb(q, v))


def test_state_derivative(two_link):
    arm = two_link.with_friction(viscous_coulomb)
    for q, v, _, tau in states(8, 10):
        xdot = arm.state_derivative(np.concatenate([q, v]), tau)
        np.testing.assert_array_equal(xdot[:2], v)  # Eq. (5): the A x part is (q', 0)
        M, C, G = mass_closed_form(q), coriolis_closed_form(q, v), gravity_closed_form(q)
        np.testing.assert_allclose(xdot[2:], np.linalg.solve(M, tau - C @ v - G - viscous_coulomb(q, v)),
                                   rtol=1e-10, atol=1e-9, err_msg=f"x' at q={q}, v={v}")


def test_tool_position(two_link):
    for q, *_ in states(9):
        np.testing.assert_allclose(two_link.tool_position(q), tool_closed_form(q), atol=1e-12, err_msg=f"q={q}")
    np.testing.assert_allclose(two_link.tool_position([0.0, 0.0]), [2.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(two_link.tool_position([np.pi / 2, 0.0]), [0.0, 0.0, 2.0], atol=1e-12)  # raised


def test_two_link_description(two_link):
    assert two_link.n == 2
    assert two_link.joint_names == ["joint1", "joint2"]
    assert two_link.is_revolute.tolist() == [True, True]
    lo, hi = two_link.position_limits
    np.testing.assert_allclose([lo, hi], [[-np.pi] * 2, [np.pi] * 2])
    Q = two_link.random_configurations(50, np.random.default_rng(0))
    assert Q.shape == (50, 2) and np.all((Q >= lo) & (Q <= hi))


# ---------------------------------------------------------------------- other arms


@pytest.mark.parametrize("name, n", [("ur5", 6), ("panda", 7)])
def test_example_robot_data_arms_load(name, n):
    arm = Arm.load(name)
    assert arm.n == n and len(arm.joint_names) == n
    assert not any("finger" in j for j in arm.joint_names)  # panda's fingers are locked
    q = arm.random_configurations(1, np.random.default_rng(0))[0]
    M = arm.mass_matrix(q)
    assert M.shape == (n, n) and np.linalg.eigvalsh(M)[0] > 0
    assert arm.tool_position(q).shape == (3,)


def test_prismatic_arm_loads(prismatic_urdf):
    arm = Arm.load(str(prismatic_urdf))
    assert arm.n == 2 and arm.is_revolute.tolist() == [True, False]
    # M11 = I1 + I2 + m1 0.5^2 + m2 (0.5 + q2)^2, M22 = m2: polynomial in the slider coordinate
    for d in (0.0, 0.4, 0.8):
        M = arm.mass_matrix([0.7, d])
        np.testing.assert_allclose(M, [[0.06 + 0.75 + 2.0 * (0.5 + d) ** 2, 0.0], [0.0, 2.0]], atol=1e-12)


# ---------------------------------------------------------------------- bad input


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.urdf"
    with pytest.raises(URDFError, match="not found") as err:
        Arm.from_urdf(path)
    assert str(path) in str(err.value)
    with pytest.raises(URDFError, match="not found"):
        Arm.load(str(path))


@pytest.mark.parametrize("filename, message", [("not_xml.urdf", "not a URDF: not well-formed XML"),
                                               ("not_a_robot.urdf", "root element is <sdf>")])
def test_file_that_is_not_urdf(data_dir, filename, message):
    with pytest.raises(URDFError, match=message):
        Arm.from_urdf(data_dir / filename)


def test_joint_with_undefined_child_link(data_dir):
    with pytest.raises(URDFError, match="joint 'joint2' has child link 'link2', which is not defined"):
        Arm.from_urdf(data_dir / "missing_child_link.urdf")


def test_unknown_builtin_name():
    with pytest.raises(UnknownArmError, match="unknown arm 'no_such_arm'.*two_link, ur5, panda"):
        Arm.load("no_such_arm")


@pytest.mark.parametrize("bad, message", [
    ([0.1], r"q must have 2 entries .*got shape \(1,\)"),
    ([0.1, 0.2, 0.3], r"q must have 2 entries"),
    ([[0.1, 0.2]], r"q must have 2 entries"),
    ([0.1, np.nan], "q has non-finite entries"),
    ([np.inf, 0.0], "q has non-finite entries"),
    (["a", "b"], "q must be a vector of 2 numbers"),
])
def test_bad_configuration(two_link, bad, message):
    with pytest.raises(InvalidInputError, match=message):
        two_link.mass_matrix(bad)
    with pytest.raises(InvalidInputError, match=message):
        two_link.forward_dynamics(bad, [0.0, 0.0], [0.0, 0.0])


@pytest.mark.parametrize("bad, message", [([1.0], "v must have 2 entries"), ([1.0, np.inf], "v has non-finite")])
def test_bad_velocity(two_link, bad, message):
    with pytest.raises(InvalidInputError, match=message):
        two_link.coriolis_matrix([0.0, 0.0], bad)
    with pytest.raises(InvalidInputError, match=message):
        two_link.inverse_dynamics([0.0, 0.0], bad, [0.0, 0.0])


def test_bad_state_and_torque(two_link):
    with pytest.raises(InvalidInputError, match="state x must have 4 entries"):
        two_link.state_derivative([0.0, 0.0, 0.0], [0.0, 0.0])
    with pytest.raises(InvalidInputError, match="tau must have 2 entries"):
        two_link.forward_dynamics([0.0, 0.0], [0.0, 0.0], [1.0])


@pytest.mark.parametrize("mass, message", [(-1.0, "payload mass must be >= 0"), (np.nan, "must be a finite number"),
                                           ("heavy", "must be a number")])
def test_bad_payload(two_link, mass, message):
    with pytest.raises(InvalidInputError, match=message):
        two_link.with_payload(mass)


def test_bad_friction(two_link):
    with pytest.raises(InvalidInputError, match="friction must be a callable"):
        two_link.with_friction(3.0)
    arm = two_link.with_friction(lambda q, v: np.zeros(3))
    with pytest.raises(InvalidInputError, match="must return 2 torques"):
        arm.forward_dynamics([0.0, 0.0], [0.0, 0.0], [0.0, 0.0])


def test_errors_are_value_errors(two_link):
    for cls in (InvalidInputError, URDFError, UnknownArmError):
        assert issubclass(cls, NfPinError) and issubclass(cls, ValueError)
    with pytest.raises(ValueError):
        two_link.with_payload(-1.0)


def test_shipped_urdfs_are_package_data():
    """The arms loaded by name live inside the package and match pyproject's package-data globs (a wheel,
    not only an editable install, carries them); the repository's urdf/ links to the same files."""
    import fnmatch
    import tomllib
    from pathlib import Path

    import nf_pin
    from nf_pin.arm.model import SHIPPED_URDFS

    root = Path(nf_pin.__file__).resolve().parent
    globs = tomllib.loads((root.parent / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["nf_pin"]
    for name, path in SHIPPED_URDFS.items():
        rel = path.resolve().relative_to(root).as_posix()  # raises if the file is outside the package
        assert any(fnmatch.fnmatch(rel, g) for g in globs), (name, rel, globs)
        link = root.parent / "urdf" / path.name
        assert link.resolve() == path.resolve(), f"urdf/{path.name} must link to {rel}"


def test_a_folder_named_like_an_arm_does_not_shadow_its_name(tmp_path, monkeypatch):
    """``Arm.load("z1")`` from a directory holding a folder ``z1`` (a user's output folder) is the built-in z1."""
    (tmp_path / "ur5").mkdir()
    monkeypatch.chdir(tmp_path)
    arm = Arm.load("ur5")
    assert arm.n == 6 and arm.effort_limits[0] == pytest.approx(150.0)
