"""Issue 12 prototype: composite adaptation (Slotine & Li 1989) on the default ``nf``, on the ``evaluate`` path.

The NF structure claims ``u + d = M q'' + C q' + g = -W Y_p`` with the plant regressor
``Y_p = (theta (x) (-q''), theta (x) x, theta)`` (the order of Eq. (28)). Filtered by
``H = lambda / (s + lambda)`` (zero initial state) and with the premise ``theta`` at the NF state
``x-hat`` (``= x_d`` in the default), whose derivative is known, ``H[theta (x) q''] = lambda (P - F1) - F2``
with ``P = theta (x) q'``, ``F1' = lambda (P - F1)``, ``F1(0) = P(0)``, ``F2' = lambda (theta' (x) q' - F2)``,
``F2(0) = 0``. Then ``Y_f = (-(lambda (P - F1) - F2), H[theta (x) x], H[theta])`` and the torque prediction
error ``eps = H[u] + W-hat Y_f``; the law adds ``-kappa g_j eps_j (Gamma_c Y_f)^T / (1 + nu Y_f^T Gamma_c Y_f)``
to row ``j`` of ``W-hat'``.

Controller state: ``z = (x-hat, vec W-hat, F1, F2, F_x, F_theta, F_u)``.

    PYTHONPATH=. nice -n 10 .venv/bin/python experiments/composite_prototype.py --kappa 10 --lam 20 \
        [--scenarios fig2 fig3 fig4] [--duration 50] [--set key=value ...]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from nf_pin import Arm, make_controller, paper_scenario, simulate, tracking_metrics
from nf_pin.controllers.nf_adaptive import NFAdaptiveController, nf_law
from nf_pin.fuzzy.membership import firing_strengths


class CompositeNF(NFAdaptiveController):
    """The default ``nf`` plus the prediction-error term (module docstring), evaluated in numpy."""

    def setup(self, *, lam: float, kappa: float, nu: float = 0.0, gamma_c=None, eta_scaled: bool = True,
              kappa_joint=None, law_scale: float = 1.0, warm: bool = True) -> CompositeNF:
        self.lam, self.kappa, self.nu = float(lam), float(kappa), float(nu)
        self.gamma_c = self.gamma if isinstance(gamma_c, str) and gamma_c == "same" else gamma_c
        self.eta_scaled, self.law_scale, self.warm = eta_scaled, float(law_scale), warm
        self.kappa_joint = np.ones(self.n) if kappa_joint is None else np.asarray(kappa_joint, float)
        n, m = self.n, self.m
        self.sizes = (n * m, n * m, 2 * n * m, m, n)
        self.eps_log = []
        return self

    @property
    def state_size(self) -> int:
        return 2 * self.n + self.n * self.n_a + sum(self.sizes)

    def split_state(self, z):
        z = np.asarray(z)
        two_n = 2 * self.n
        return z[..., :two_n], z[..., two_n:two_n + self.n * self.n_a].reshape(z.shape[:-1] + (self.n, self.n_a))

    def _filters(self, z):
        off = 2 * self.n + self.n * self.n_a
        out = []
        for s in self.sizes:
            out.append(z[off:off + s])
            off += s
        return out

    def _premise(self, xhat, xhat_dot):
        n = self.n
        zf, zdot = (xhat[:n], xhat_dot[:n]) if self.premise_q_only else (xhat, xhat_dot)
        th = firing_strengths(zf, self.centers, self.inv_widths)
        # log mu_i = -sum_k ((z_k - c_ik) w_ik)^2; theta = softmax(log mu)
        lmu_dot = -2.0 * np.sum((zf - self.centers) * self.inv_widths ** 2 * zdot, axis=1)
        th_dot = th * (lmu_dot - th @ lmu_dot)
        return th, th_dot

    def initial_state(self, q0, v0, ref0):
        z0 = super().initial_state(q0, v0, ref0)
        xhat = z0[:2 * self.n]
        if self.xhat_dynamics != "reference":
            raise ValueError("prototype: xhat_dynamics='reference' only")
        n = self.n
        qh, vh = xhat[:n], xhat[n:]
        S0 = self.r * (qh - ref0.q) + (vh - ref0.v)
        hh = self.r * (vh - ref0.v) + self.r0 * S0 - ref0.a
        th, _ = self._premise(xhat, np.concatenate([vh, -hh]))
        F1 = np.outer(th, v0).ravel()
        rest = np.zeros(sum(self.sizes) - F1.size)
        return np.concatenate([z0, F1, rest])

    def evaluate(self, t, q, v, ref, z):
        n = self.n
        xhat, W = self.split_state(z)
        phi = self.rate_factor(t)
        u, xhat_dot, W_dot = nf_law(q, v, ref.q, ref.v, ref.a, xhat, W, self.W0, self.centers, self.inv_widths,
                                    self.r, self.r0, self.K, self.rate_scale * self.rates * self.rate_factors,
                                    self.sigma, self.premise == "plant", self.premise_q_only, self._learn, self.gamma,
                                    self.leak, phi, self.leak_side == "outside",
                                    self.emod_ref or 0.0, self.emod_floor,
                                    rate_norm=self.rate_norm, y_sup=self._y_sup, xhat_dynamics=self.xhat_dynamics)
        W_dot = self.law_scale * W_dot
        F1, F2, Fx, Fth, Fu = self._filters(z)
        th, th_dot = self._premise(xhat, xhat_dot)
        lam = self.lam
        P = np.outer(th, v).ravel()
        Yf = np.concatenate([-(lam * (P - F1) - F2), Fx, Fth])
        eps = Fu + W @ Yf
        GY = Yf if self.gamma_c is None else self.gamma_c @ Yf
        norm = 1.0 + self.nu * float(Yf @ GY)
        gain = self.kappa * self.kappa_joint / norm
        if self.eta_scaled:  # kappa times the law's eta_j (rates (37), rate factors, warm-up)
            Y = np.concatenate([np.outer(th, -xhat_dot[n:]).ravel(), np.outer(th, xhat).ravel(), th])  # Eq. (28)
            eta = self.rate_scale * self.rates * self.rate_factors / (np.max(np.abs(Y)) + 0.5)
            gain = gain * eta
        if self.warm:
            gain = gain * phi
        W_dot = W_dot - (gain * eps)[:, None] * GY[None, :]
        x = np.concatenate([q, v])
        dF = np.concatenate([lam * (P - F1), lam * (np.outer(th_dot, v).ravel() - F2),
                             lam * (np.outer(th, x).ravel() - Fx), lam * (th - Fth), lam * (u - Fu)])
        return u, np.concatenate([xhat_dot, W_dot.ravel(), dF])


def run(scenario: str, duration: float, opts: dict, ctrl_opts: dict, dt: float = 1e-3) -> dict:
    arm = Arm.load("two_link")
    sc = paper_scenario(scenario, arm, duration=duration)
    c = make_controller("nf", arm, scenario=sc, **ctrl_opts)
    c.__class__ = CompositeNF
    c.setup(**opts)
    start = time.perf_counter()
    res = simulate(sc, c, dt=dt)
    m = tracking_metrics(res)
    return {"scenario": scenario, "first": list(m.rms_first10), "last": list(m.rms_last10),
            "peak": np.max(np.abs(res.tau), axis=0).tolist(), "diverged": bool(res.diverged),
            "t_end": float(res.t[-1]), "wall": time.perf_counter() - start}


def _value(s: str):
    try:
        return json.loads(s)
    except json.JSONDecodeError:
        return s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--lam", type=float, default=20.0)
    ap.add_argument("--kappa", type=float, default=1.0)
    ap.add_argument("--nu", type=float, default=0.0)
    ap.add_argument("--gamma-c", default="same", help="same | identity")
    ap.add_argument("--no-eta", action="store_true")
    ap.add_argument("--law-scale", type=float, default=1.0)
    ap.add_argument("--duration", type=float, default=50.0)
    ap.add_argument("--scenarios", nargs="+", default=["fig2", "fig3", "fig4"])
    ap.add_argument("--set", nargs="*", default=[], help="controller options key=json")
    args = ap.parse_args()
    ctrl = {k: _value(v) for k, v in (s.split("=", 1) for s in args.set)}
    opts = {"lam": args.lam, "kappa": args.kappa, "nu": args.nu,
            "gamma_c": None if args.gamma_c == "identity" else "same", "eta_scaled": not args.no_eta,
            "law_scale": args.law_scale}
    for s in args.scenarios:
        r = run(s, args.duration, opts, ctrl)
        print(json.dumps({"opts": opts, "ctrl": ctrl, **r}), flush=True)


if __name__ == "__main__":
    main()
