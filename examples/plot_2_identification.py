"""
Identification and its verdict
==============================

Sec. 2.4 of the paper on the two-link arm: 400 samples every 0.02 s of PD tracking,
Gustafson–Kessel clustering, Gaussian premises, consequents by least squares. The same call
with two settings: the paper's, read literally (``CONTROLLERS["nf-paper"]``), and those of the
default ``nf`` controller (local fit, κ = 4, offsets fitted, 10 % excitation). The verdict asks
whether the model is usable by the NF controller: every Gᵢ positive definite, Σθᵢ Gᵢ⁻¹ within
25 % of M(q), VAF ≥ 0.9. ``nf-pin identify`` prints the same and exits 1 when it is not.
"""

# %%
from nf_pin import CONTROLLERS, Arm, identify
from nf_pin.identification.verdict import model_verdict

arm = Arm.load("two_link")
paper = identify(arm, **CONTROLLERS["nf-paper"].variant["identify"])
print(paper.summary())
print(model_verdict(paper).line())

# %%
# The settings the default controller identifies with.
default = identify(arm, **CONTROLLERS["nf"].variant["identify"])
print(default.summary())
print(model_verdict(default).line())

# %%
# What the two models predict: q̈ of joint 1 on the validation run (not used for fitting),
# against the simulator's q̈.
import numpy as np

from nf_pin.visual import figure_style, new_figure

with figure_style():
    fig, axes = new_figure(2, 1, height=4.5, sharex=True)
    for ax, (label, result) in zip(axes[:, 0], (("paper's settings", paper), ("nf's settings", default))):
        data = result.validation if result.validation is not None else result.data
        n = arm.n
        predicted = result.model.acceleration(data.x, data.u)
        measured = data.xdot[:, n:]
        for j in range(n):
            ax.plot(data.t, measured[:, j], color="0.6", lw=2.0, label=f"q̈{j + 1} simulated" if j == 0 else None)
            ax.plot(data.t, predicted[:, j], lw=0.9, label=f"q̈{j + 1} T-S model")
        vaf = result.vaf_validation if result.vaf_validation is not None else result.vaf_train
        ax.set_title(f"{label}: VAF {', '.join(f'{v:.3f}' for v in np.atleast_1d(vaf))}")
        ax.set_ylabel("rad/s²")
        ax.legend(ncols=3)
    axes[-1, 0].set_xlabel("t (s)")
