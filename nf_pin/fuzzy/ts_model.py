r"""The dynamic Takagi-Sugeno fuzzy model of an n-joint arm, Eqs. (6)-(9) and (11).

Rule i (Eq. (6)), premise variables ``z`` (by default ``z = x = (q, q')``, p = 2n):

.. math::
    \text{IF } z_1 \text{ is } F_{i1}, \dots, z_p \text{ is } F_{ip}
    \text{ THEN } \dot x = \bar A x + \bar A_i x + \bar B_i u + \bar b_i

with Gaussian membership functions (Eq. (11)) and product inference (Eq. (9))

.. math::
    \mu_i(z) = \prod_j \exp\{-(z_j - c_{ij})^2 / \delta_{ij}^2\}, \qquad
    \theta_i(z) = \mu_i(z) / \sum_k \mu_k(z).

**Only the lower block is stored.** The robot's state equation (5) has the upper block
``d/dt q = q'`` exactly: ``\bar A = [[0, I], [0, 0]]`` carries it, and the paper's
2n x 2n ``\bar A_i``, 2n x n ``\bar B_i`` and 2n ``\bar b_i`` of a model of a robot have zero
upper blocks. So this class stores the lower (acceleration) block of each consequent,

.. math:: \text{rule } i:\; \ddot q = \bar A_i x + \bar B_i u + \bar b_i,

``A_bar[i]`` (n x 2n), ``B_bar[i]`` (n x n), ``b_bar[i]`` (n), and the full state derivative
of Eq. (7) is ``x' = ([0 I] x, sum_i theta_i (A_bar_i x + B_bar_i u + b_bar_i))``.

Controller quantities, Eqs. (14)-(17) with ``C = [r, I]``: since the upper block of
``\bar B_i`` is 0, ``G_i = C \bar B_i = B_bar[i]``, independent of ``r``; likewise
``C \bar A_i = A_bar[i]`` and ``C \bar b_i = b_bar[i]``, so ``A_i = G_i^{-1} A_bar[i]`` and
``b_i = G_i^{-1} b_bar[i]``. For the real robot ``G = M^{-1}(q)`` and the blended
``sum_i theta_i G_i^{-1}`` should approximate ``M(q)`` (the Appendix's ``G^{-1} = M``).

File format (:meth:`TSModel.save`): a NumPy ``.npz`` archive (no pickles) holding the arrays
``centers`` (m, p), ``widths`` (m, p), ``A_bar`` (m, n, 2n), ``B_bar`` (m, n, n),
``b_bar`` (m, n) and ``meta``, a 0-d string array holding JSON with ``format`` =
``"nf-pin-ts-model"``, ``format_version`` (currently 1), ``n``, ``n_rules``, ``premise`` and
``info`` (arm name, kappa, fit, training description, ...).
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nf_pin.atomic import write_atomically
from nf_pin.exceptions import InvalidInputError, ModelFileError, OutputError
from nf_pin.fuzzy.membership import firing_strengths, log_memberships
from nf_pin.serialize import dumps

__all__ = ["TSModel", "GReport", "GInverseDeviation", "PREMISES", "FORMAT_NAME", "FORMAT_VERSION"]

FORMAT_NAME = "nf-pin-ts-model"
FORMAT_VERSION = 1
#: Premise variables z: ``"x"`` = (q, q') (p = 2n, the paper's Sec. 4.1 "if x is about cen_i"),
#: or ``"q"`` = joint positions only (p = n).
PREMISES = ("x", "q")
#: Default tolerance on the relative asymmetry ||G - G^T||_F / ||G||_F to call G_i symmetric.
SYMMETRY_TOL = 0.05


@dataclass
class GReport:
    """Is each ``G_i = C B_bar_i`` symmetric and positive definite? (Sec. 3.1, after Eq. (15)).

    Attributes
    ----------
    asymmetry : (m,) array
        Relative asymmetry ``||G_i - G_i^T||_F / ||G_i||_F``.
    min_eig_symmetric : (m,) array
        Smallest eigenvalue of the symmetric part ``(G_i + G_i^T) / 2``; > 0 iff
        ``v^T G_i v > 0`` for every ``v != 0``.
    min_eig_real : (m,) array
        Smallest real part of the eigenvalues of ``G_i`` itself.
    condition : (m,) array
        2-norm condition number of ``G_i``.
    tol : float
        Asymmetry tolerance used for :attr:`symmetric`.
    """

    asymmetry: np.ndarray
    min_eig_symmetric: np.ndarray
    min_eig_real: np.ndarray
    condition: np.ndarray
    tol: float = SYMMETRY_TOL

    @property
    def symmetric_rules(self) -> np.ndarray:
        """Per rule: ``G_i`` symmetric within :attr:`tol`, (m,) bool."""
        return self.asymmetry <= self.tol

    @property
    def positive_definite_rules(self) -> np.ndarray:
        """Per rule: ``G_i``'s symmetric part positive definite and its eigenvalues of positive real part, (m,) bool."""
        return (self.min_eig_symmetric > 0) & (self.min_eig_real > 0)

    @property
    def symmetric(self) -> bool:
        """Every G_i symmetric within :attr:`tol`."""
        return bool(np.all(self.symmetric_rules))

    @property
    def positive_definite(self) -> bool:
        """Every G_i has a positive definite symmetric part and eigenvalues with positive real part."""
        return bool(np.all(self.positive_definite_rules))

    def to_dict(self) -> dict:
        """The report as JSON-ready values.

        Returns
        -------
        dict
            The two verdicts, the tolerance, and every per-rule array as a list.
        """
        return {
            "symmetric": self.symmetric, "positive_definite": self.positive_definite,
            "tol": self.tol, "asymmetry": self.asymmetry.tolist(),
            "max_asymmetry": float(np.max(self.asymmetry)),
            "min_eig_symmetric": self.min_eig_symmetric.tolist(),
            "min_eig_real": self.min_eig_real.tolist(), "condition": self.condition.tolist(),
            "symmetric_rules": self.symmetric_rules.tolist(),
            "positive_definite_rules": self.positive_definite_rules.tolist(),
        }


@dataclass
class GInverseDeviation:
    """``||sum_i theta_i G_i^{-1} - M(q)||_F / ||M(q)||_F`` along a set of states.

    Attributes
    ----------
    errors : (N,) array
        Relative Frobenius error at each state.
    """

    errors: np.ndarray

    @property
    def mean(self) -> float:
        """Mean relative error over the states."""
        return float(np.mean(self.errors))

    @property
    def max(self) -> float:
        """Largest relative error over the states."""
        return float(np.max(self.errors))

    @property
    def median(self) -> float:
        """Median relative error over the states."""
        return float(np.median(self.errors))

    def to_dict(self) -> dict:
        """The deviation as JSON-ready values.

        Returns
        -------
        dict
            ``mean``, ``median``, ``max`` and the number of ``samples``.
        """
        return {"mean": self.mean, "median": self.median, "max": self.max, "samples": int(self.errors.size)}


@dataclass(eq=False)
class TSModel:
    """Dynamic T-S fuzzy model of an n-joint arm, Eqs. (6)-(9), lower (acceleration) block.

    Attributes
    ----------
    centers : (m, p) array
        Membership-function centres ``c_ij`` (Eq. (11)).
    widths : (m, p) array
        Membership-function widths ``delta_ij`` (Eq. (11)), positive. The paper's Eq. (34)
        writes the same Gaussian as ``exp(-(z - cen_i)^T M_i^{-1} (z - cen_i))`` with
        ``M_i = diag(delta_i1^2, ..., delta_ip^2)``.
    A_bar : (m, n, 2n) array
        Lower block of the paper's ``\\bar A_i`` (the upper block is 0).
    B_bar : (m, n, n) array
        Lower block of ``\\bar B_i`` (the upper block is 0).
    b_bar : (m, n) array
        Lower block of ``\\bar b_i`` (the paper leaves it out, Sec. 4.2: zeros).
    premise : str
        ``"x"`` (z = (q, q'), default) or ``"q"`` (z = q).
    info : dict
        JSON-ready description (arm, kappa, fit, training data, ...), saved with the model.

    The derived arrays (``G_inv``, the stacked consequents, ``1/widths``) are computed at
    construction; after changing a parameter array in place call ``_refresh()``, or build a
    new model (the controller keeps its own weights and does not modify the model).
    """

    centers: np.ndarray
    widths: np.ndarray
    A_bar: np.ndarray
    B_bar: np.ndarray
    b_bar: np.ndarray = None  # type: ignore[assignment]  # None: zeros (set in __post_init__)
    premise: str = "x"
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.A_bar = _float_array(self.A_bar, "A_bar", 3)
        m, n, two_n = self.A_bar.shape
        if m < 1 or n < 1 or two_n != 2 * n:
            raise InvalidInputError(f"A_bar must have shape (m, n, 2n) with m, n >= 1, got {self.A_bar.shape}")
        self.B_bar = _float_array(self.B_bar, "B_bar", 3)
        if self.B_bar.shape != (m, n, n):
            raise InvalidInputError(f"B_bar must have shape {(m, n, n)}, got {self.B_bar.shape}")
        self.b_bar = _float_array(np.zeros((m, n)) if self.b_bar is None else self.b_bar, "b_bar", 2)
        if self.b_bar.shape != (m, n):
            raise InvalidInputError(f"b_bar must have shape {(m, n)}, got {self.b_bar.shape}")
        if self.premise not in PREMISES:
            raise InvalidInputError(f"premise must be one of {', '.join(PREMISES)}, got {self.premise!r}")
        p = 2 * n if self.premise == "x" else n
        self.centers = _float_array(self.centers, "centers", 2)
        self.widths = _float_array(self.widths, "widths", 2)
        for label, arr in (("centers", self.centers), ("widths", self.widths)):
            if arr.shape != (m, p):
                raise InvalidInputError(
                    f"{label} must have shape {(m, p)} (rules x premise variables), got {arr.shape}")
        if np.any(self.widths <= 0):
            raise InvalidInputError("membership widths must be positive")
        self.info = dict(self.info or {})
        self._refresh()

    def __repr__(self) -> str:
        i = self.info
        what = ", ".join(f"{k} {i[k]}" for k in ("kappa", "fit") if k in i)
        where = f", identified on {i['arm']!r}" if i.get("arm") else ""
        suits = f", for {i['for']}" if i.get("for") else ""
        return (f"TSModel({self.n_rules} rules, n={self.n}, premise {self.premise}"
                f"{', ' + what if what else ''}{where}{suits})")

    def _refresh(self) -> None:
        """Recompute the derived quantities (call after changing any parameter array in place)."""
        self._inv_widths = 1.0 / self.widths
        self._stacked = np.concatenate([self.A_bar, self.B_bar, self.b_bar[:, :, None]], axis=2).reshape(
            self.n_rules * self.n, 3 * self.n + 1)
        try:
            self._G_inv = np.linalg.inv(self.B_bar)
        except np.linalg.LinAlgError:
            self._G_inv = np.full_like(self.B_bar, np.nan)
            for i, Gi in enumerate(self.B_bar):
                try:
                    self._G_inv[i] = np.linalg.inv(Gi)
                except np.linalg.LinAlgError:
                    pass

    # ------------------------------------------------------------------ sizes
    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.A_bar.shape[1])

    @property
    def n_rules(self) -> int:
        """Number of rules m."""
        return int(self.A_bar.shape[0])

    @property
    def p(self) -> int:
        """Number of premise variables."""
        return int(self.centers.shape[1])

    @property
    def neurons(self) -> int:
        """Basis functions of the NF controller, Eq. (28): (3n + 1) m (56 for n = 2, m = 8)."""
        return (3 * self.n + 1) * self.n_rules

    # ------------------------------------------------------------------ premise, Eqs. (9), (11)
    def premise_of(self, x) -> np.ndarray:
        """The premise variables z of states: the state itself, or its q part (:attr:`premise`).

        Parameters
        ----------
        x : (2n,) or (N, 2n) array_like
            State(s) ``(q, q')``.

        Returns
        -------
        (p,) or (N, p) array

        Raises
        ------
        InvalidInputError
            ``x`` does not have 2n entries.
        """
        x = np.asarray(x, dtype=float)
        if x.shape[-1] != 2 * self.n:
            raise InvalidInputError(f"state x must have {2 * self.n} entries (q then q'), got shape {x.shape}")
        return x if self.premise == "x" else x[..., : self.n]

    def log_memberships(self, z) -> np.ndarray:
        """Log memberships ``log mu_i(z) = -sum_j (z_j - c_ij)^2 / delta_ij^2`` of Eq. (9).

        Parameters
        ----------
        z : (p,) or (N, p) array_like
            Premise variables (:meth:`premise_of`).

        Returns
        -------
        (m,) or (N, m) array

        Raises
        ------
        InvalidInputError
            ``z`` is not of shape (p,) or (N, p).
        """
        return log_memberships(self._premise_array(z), self.centers, self._inv_widths)

    def memberships(self, z) -> np.ndarray:
        """Unnormalised rule memberships ``mu_i(z)`` of Eq. (9) (they may underflow to 0 far away).

        Parameters
        ----------
        z : (p,) or (N, p) array_like
            Premise variables (:meth:`premise_of`).

        Returns
        -------
        (m,) or (N, m) array

        Raises
        ------
        InvalidInputError
            ``z`` is not of shape (p,) or (N, p).
        """
        return np.exp(self.log_memberships(z))

    def firing(self, z) -> np.ndarray:
        """Normalised firing strengths ``theta_i(z)`` of Eq. (9), a softmax of the log memberships.

        Never 0/0: far from every centre the nearest rule (in the width-scaled norm) wins.

        Parameters
        ----------
        z : (p,) or (N, p) array_like
            Premise variables (:meth:`premise_of`).

        Returns
        -------
        (m,) or (N, m) array
            Non-negative, summing to 1 over the rules.

        Raises
        ------
        InvalidInputError
            ``z`` is not of shape (p,) or (N, p).
        """
        return firing_strengths(self._premise_array(z), self.centers, self._inv_widths)

    def _premise_array(self, z) -> np.ndarray:
        z = np.asarray(z, dtype=float)
        if z.shape[-1:] != (self.p,) or z.ndim not in (1, 2):
            raise InvalidInputError(f"premise z must have shape ({self.p},) or (N, {self.p}), got {z.shape}")
        return z

    # ------------------------------------------------------------------ the model, Eq. (7)
    def acceleration(self, x, u) -> np.ndarray:
        """Predicted acceleration ``q'' = sum_i theta_i(z) (A_bar_i x + B_bar_i u + b_bar_i)``, Eq. (7).

        Parameters
        ----------
        x : (2n,) or (N, 2n) array_like
            State(s) ``(q, q')``.
        u : (n,) or (N, n) array_like
            Joint torques, one row per state.

        Returns
        -------
        (n,) or (N, n) array

        Raises
        ------
        InvalidInputError
            The shapes of ``x`` and ``u`` do not match the model or each other.
        """
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        n = self.n
        if x.shape == (2 * n,) and u.shape == (n,):  # fast path for one state
            theta = self.firing(x if self.premise == "x" else x[:n])
            xu1 = np.concatenate([x, u, (1.0,)])
            return theta @ (self._stacked @ xu1).reshape(self.n_rules, n)
        if u.shape[-1] != self.n or u.shape[:-1] != x.shape[:-1]:
            raise InvalidInputError(f"u must have shape {x.shape[:-1] + (self.n,)} to match x, got {u.shape}")
        theta = self.firing(self.premise_of(x))
        per_rule = (np.einsum("ijk,...k->...ij", self.A_bar, x) + np.einsum("ijk,...k->...ij", self.B_bar, u)
                    + self.b_bar)
        return np.einsum("...i,...ij->...j", theta, per_rule)

    def state_derivative(self, x, u) -> np.ndarray:
        """Eq. (7): ``x' = (q', q'')`` with ``q''`` from :meth:`acceleration`.

        Parameters
        ----------
        x : (2n,) or (N, 2n) array_like
            State(s) ``(q, q')``.
        u : (n,) or (N, n) array_like
            Joint torques.

        Returns
        -------
        (2n,) or (N, 2n) array

        Raises
        ------
        InvalidInputError
            The shapes of ``x`` and ``u`` do not match the model or each other.
        """
        x = np.asarray(x, dtype=float)
        return np.concatenate([x[..., self.n:], self.acceleration(x, u)], axis=-1)

    # ------------------------------------------------------------------ controller quantities
    @property
    def G(self) -> np.ndarray:
        """``G_i = C B_bar_i = B_bar_i`` (m, n, n), Eq. (16); independent of r."""
        return self.B_bar

    @property
    def G_inv(self) -> np.ndarray:
        """``G_i^{-1}`` (m, n, n); NaN for a singular G_i."""
        return self._G_inv

    @property
    def A(self) -> np.ndarray:
        """``A_i = G_i^{-1} C A_bar_i = G_i^{-1} A_bar_i`` (m, n, 2n), Eq. (17)."""
        return self._G_inv @ self.A_bar

    @property
    def b(self) -> np.ndarray:
        """``b_i = G_i^{-1} C b_bar_i = G_i^{-1} b_bar_i`` (m, n), Eq. (17)."""
        return np.einsum("ijk,ik->ij", self._G_inv, self.b_bar)

    def controller_weights(self) -> np.ndarray:
        """The NF controller's weights W, Eqs. (28), (35).

        Returns
        -------
        (n, (3n+1) m) array
            Column blocks ``[G_1^{-1} ... G_m^{-1} | A_1 ... A_m | b_1 ... b_m]``:
            ``W[:, i n:(i+1) n] = G_inv[i]``, ``W[:, m n + 2n i: m n + 2n (i+1)] = A[i]``,
            ``W[:, 3 n m + i] = b[i]``.
        """
        m = self.n_rules
        blocks = [self.G_inv[i] for i in range(m)] + [self.A[i] for i in range(m)]
        return np.concatenate(blocks + [self.b.T], axis=1)

    def g_report(self, tol: float = SYMMETRY_TOL) -> GReport:
        """Check the paper's claim that every ``G_i`` is symmetric and positive definite.

        Parameters
        ----------
        tol : float
            Largest relative asymmetry ``||G_i - G_i^T||_F / ||G_i||_F`` read as symmetric.

        Returns
        -------
        GReport
        """
        G = self.G
        norm = np.linalg.norm(G, axis=(1, 2))
        asym = np.linalg.norm(G - np.swapaxes(G, 1, 2), axis=(1, 2)) / np.where(norm > 0, norm, 1.0)
        sym = 0.5 * (G + np.swapaxes(G, 1, 2))
        min_sym = np.linalg.eigvalsh(sym)[:, 0]
        min_re = np.linalg.eigvals(G).real.min(axis=1)
        sv = np.linalg.svd(G, compute_uv=False)
        cond = np.where(sv[:, -1] > 0, sv[:, 0] / np.where(sv[:, -1] > 0, sv[:, -1], 1.0), np.inf)
        return GReport(asymmetry=asym, min_eig_symmetric=min_sym, min_eig_real=min_re, condition=cond,
                       tol=float(tol))

    def g_inverse(self, x) -> np.ndarray:
        """Blended ``G^{-1}(z) = sum_i theta_i(z) G_i^{-1}``, Eq. (19).

        Parameters
        ----------
        x : (2n,) or (N, 2n) array_like
            State(s) ``(q, q')``.

        Returns
        -------
        (n, n) or (N, n, n) array

        Raises
        ------
        InvalidInputError
            ``x`` does not have 2n entries.
        """
        theta = self.firing(self.premise_of(x))
        return np.einsum("...i,ijk->...jk", theta, self.G_inv)

    def g_inverse_vs_m(self, arm, X) -> GInverseDeviation:
        """Relative error ``||G^{-1}(z) - M(q)||_F / ||M(q)||_F`` along states.

        The Appendix uses ``G^{-1} = M(q)`` "from (5)"; this measures how far the identified
        model is from it.

        Parameters
        ----------
        arm : Arm
            The arm whose ``M(q)`` the model is compared with.
        X : (N, 2n) array_like
            States ``(q, q')``.

        Returns
        -------
        GInverseDeviation

        Raises
        ------
        InvalidInputError
            ``X`` is not of shape (N, 2n), or the arm has another number of joints.
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.ndim != 2 or X.shape[1] != 2 * self.n:
            raise InvalidInputError(f"states X must have shape (N, {2 * self.n}), got {X.shape}")
        if arm.n != self.n:
            raise InvalidInputError(f"arm '{arm.name}' has {arm.n} joints, the model {self.n}")
        Ginv = self.g_inverse(X)
        M = np.stack([arm.mass_matrix(q) for q in X[:, : self.n]])
        err = np.linalg.norm(Ginv - M, axis=(1, 2)) / np.linalg.norm(M, axis=(1, 2))
        return GInverseDeviation(errors=err)

    # ------------------------------------------------------------------ I/O
    def to_dict(self, *, parameters: bool = False) -> dict:
        """A JSON-ready summary of the model.

        Parameters
        ----------
        parameters : bool
            Also give every consequent array (``A_bar``, ``B_bar``, ``b_bar``) as nested lists.

        Returns
        -------
        dict
        """
        out = {
            "n": self.n, "n_rules": self.n_rules, "premise": self.premise, "p": self.p,
            "neurons": self.neurons, "centers": self.centers.tolist(), "widths": self.widths.tolist(),
            "has_bias": bool(np.any(self.b_bar != 0)), "info": self.info,
        }
        if parameters:
            out.update(A_bar=self.A_bar.tolist(), B_bar=self.B_bar.tolist(), b_bar=self.b_bar.tolist())
        return out

    def save(self, path) -> Path:
        """Write the model to a ``.npz`` file (format in the module docstring), atomically.

        Parameters
        ----------
        path : str or Path
            The file to write.

        Returns
        -------
        Path
            ``path``.

        Raises
        ------
        InvalidInputError
            The model's ``info`` is not JSON-serialisable.
        OutputError
            The file cannot be written.
        """
        path = Path(path)
        meta = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION, "n": self.n, "n_rules": self.n_rules,
                "premise": self.premise, "info": self.info}
        try:
            meta_json = dumps(meta, indent=None)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"model info is not JSON-serialisable: {exc}") from None

        def _write(fh) -> None:
            np.savez(fh, centers=self.centers, widths=self.widths, A_bar=self.A_bar, B_bar=self.B_bar,
                     b_bar=self.b_bar, meta=np.array(meta_json))

        try:
            write_atomically(path, _write)
        except OutputError as exc:
            raise OutputError(f"cannot write the model: {exc}") from None
        return path

    @classmethod
    def load(cls, path) -> TSModel:
        """Read a model written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            The ``.npz`` file.

        Returns
        -------
        TSModel

        Raises
        ------
        ModelFileError
            The file is missing, corrupt, of another format version, or inconsistent.
        """
        path = Path(path)
        if not path.is_file():
            raise ModelFileError(
                f"T-S model file {path} does not exist (write one with `nf-pin identify ARM --out {path}`)")
        try:
            with np.load(path, allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ModelFileError(
                f"{path} is not a readable nf-pin T-S model file ({type(exc).__name__}: {exc})") from None
        if "meta" not in arrays:
            raise ModelFileError(f"{path} is not an nf-pin T-S model file (no 'meta' entry)")
        try:
            meta = json.loads(str(arrays["meta"]))
        except ValueError:
            raise ModelFileError(f"{path}: the model's metadata is not valid JSON") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
            raise ModelFileError(f"{path} is not an nf-pin T-S model file (format {meta.get('format')!r})"
                                 if isinstance(meta, dict) else f"{path}: metadata is not a JSON object")
        if meta.get("format_version") != FORMAT_VERSION:
            raise ModelFileError(f"{path} has T-S model format version {meta.get('format_version')!r}; this nf-pin "
                                 f"reads version {FORMAT_VERSION}: identify the model again")
        missing = [k for k in ("centers", "widths", "A_bar", "B_bar", "b_bar") if k not in arrays]
        if missing:
            raise ModelFileError(f"{path} lacks the arrays {', '.join(missing)}")
        try:
            model = cls(centers=arrays["centers"], widths=arrays["widths"], A_bar=arrays["A_bar"],
                        B_bar=arrays["B_bar"], b_bar=arrays["b_bar"], premise=meta.get("premise", "x"),
                        info=meta.get("info") or {})
        except InvalidInputError as exc:
            raise ModelFileError(f"{path} holds an inconsistent T-S model: {exc}") from None
        if model.n != meta.get("n") or model.n_rules != meta.get("n_rules"):
            raise ModelFileError(f"{path}: metadata says n = {meta.get('n')}, rules = {meta.get('n_rules')}, "
                                 f"the arrays n = {model.n}, rules = {model.n_rules}")
        return model


def _float_array(value, label: str, ndim: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{label} must be an array of numbers") from None
    if arr.ndim != ndim:
        raise InvalidInputError(f"{label} must be a {ndim}-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{label} has non-finite entries")
    return arr
