r"""Fuzzy clustering: Gustafson–Kessel (GK) and fuzzy c-means (FCM).

The GK algorithm partitions data into fuzzy clusters of different shape and
orientation by giving every cluster its own Mahalanobis-type norm, scaled so
that all norms enclose the same (or a prescribed) volume.  It is the product-
space clustering step used to build Takagi–Sugeno antecedents for the
neuro-fuzzy controller.

Formulation follows Babuška; the covariance safeguards follow Babuška, van der
Veen & Kaymak (2002):

* D. E. Gustafson and W. C. Kessel, "Fuzzy clustering with a fuzzy covariance
  matrix", *Proc. IEEE CDC*, 1979, pp. 761–766.
* R. Babuška and H. B. Verbruggen, "Constructing fuzzy models by product space
  clustering", in *Fuzzy Model Identification*, Springer, 1997, pp. 53–90.
* R. Babuška, *Fuzzy Modeling for Control*, Kluwer, 1998, ch. 4.
* R. Babuška, P. J. van der Veen and U. Kaymak, "Improved covariance estimation
  for Gustafson–Kessel clustering", *Proc. FUZZ-IEEE*, 2002, pp. 1081–1085.
* J. C. Bezdek, *Pattern Recognition with Fuzzy Objective Function
  Algorithms*, Plenum, 1981 (fuzzy c-means).

Modules, one concept each:

- :mod:`.result`: :class:`GKResult`, the result of both algorithms;
- :mod:`.checks`: argument checks (one :class:`~nf_pin.exceptions.InvalidInputError` line each);
- :mod:`.engine`: the shared numerics: the membership update, the blocked two-threaded passes over
  the data (moments, distances) and the alternating-optimisation loop;
- :mod:`.kernels`: GK's compiled pass (distances, memberships and moments in one sweep);
- :mod:`.reference`: GK written as the formulas in plain NumPy, the twin the compiled pass is
  tested against;
- :mod:`.initialisation`: k-means++ seeding, random and given initial partitions;
- :mod:`.gustafson_kessel`: GK with the improved covariance estimation (the ``1/d`` determinant
  exponent, the identity mixing and eigenvalue clipping of Babuška, van der Veen & Kaymak 2002);
- :mod:`.fuzzy_c_means`: FCM, the Euclidean-norm baseline.
"""

from nf_pin.fuzzy.clustering.fuzzy_c_means import fuzzy_c_means
from nf_pin.fuzzy.clustering.gustafson_kessel import gustafson_kessel
from nf_pin.fuzzy.clustering.initialisation import _initial_partition  # noqa: F401  (benchmarks/run.py)
from nf_pin.fuzzy.clustering.result import GKResult

__all__ = ["GKResult", "fuzzy_c_means", "gustafson_kessel"]
