"""Sec. 2.4: the dynamic T-S fuzzy model of an arm and its identification from I/O data.

- :class:`TSModel`: Eqs. (6)-(9), (11) and the controller quantities of Eqs. (16)-(17);
- :func:`gustafson_kessel`: product-space clustering (Babuska & Verbruggen 1997);
- :func:`collect_data`: identification data from the one simulator;
- :func:`identify`: GK clustering, Eq. (12) premises and Eq. (10) least squares.
"""

from nf_pin.fuzzy.clustering import GKResult, fuzzy_c_means, gustafson_kessel
from nf_pin.fuzzy.ts_model import GInverseError, GReport, TSModel

__all__ = ["GInverseError", "GKResult", "GReport", "TSModel", "fuzzy_c_means", "gustafson_kessel"]
