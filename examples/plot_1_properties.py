"""
Property report of a URDF
=========================

The assumptions the paper's proof rests on, checked on an arm: Property 1 (M(q) symmetric,
positive definite and bounded), Property 2 (Ṁ − 2C skew-symmetric, the Christoffel identity,
the bound on C), Remark 2 (the bound on Ṁ, and whether M(q) depends on q only through
trigonometric functions) and G⁻¹ = M, on random states of the arm. The same checks run as
``nf-pin verify URDF``.
"""

# %%
# The shipped two-link arm, loaded from its URDF file.
import nf_pin
from nf_pin import Arm

arm = Arm.load("two_link")
print(arm.summary())

# %%
# Every property, one line each: which holds, with the sampled worst case.
report = nf_pin.verify(arm, samples=100, seed=0)
print(report.summary())

# %%
# The prismatic arm shipped beside it: M(q) of a prismatic joint is not made of trigonometric
# functions of q, so that line of Remark 2 does not hold, and the report says so.
from nf_pin.arm.model import SHIPPED_URDF_DIR

prismatic = Arm.load(SHIPPED_URDF_DIR / "prismatic_arm.urdf")
print(nf_pin.verify(prismatic, samples=100, seed=0).summary())

# %%
# Property 1 in a picture: the extreme eigenvalues of M(q) of the two-link arm over q₂ (M does
# not depend on q₁). The proof's bound (A.6) needs the smallest one, λ_min, bounded away from 0.
import numpy as np

from nf_pin.visual import figure_style, new_figure

q2 = np.linspace(-np.pi, np.pi, 181)
eig = np.array([np.linalg.eigvalsh(arm.mass_matrix([0.0, b])) for b in q2])
with figure_style():
    fig, axes = new_figure(1, 1)
    ax = axes[0, 0]
    ax.plot(q2, eig[:, 0], label="λ_min(M)")
    ax.plot(q2, eig[:, -1], label="λ_max(M)")
    ax.set_xlabel("q₂ (rad)")
    ax.set_ylabel("eigenvalue of M(q) (kg m²)")
    ax.set_yscale("log")
    ax.legend()
