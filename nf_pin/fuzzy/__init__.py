"""Sec. 2.4: the dynamic T-S fuzzy model of an arm and its identification from I/O data.

- :class:`TSModel`: Eqs. (6)-(9), (11) and the controller quantities of Eqs. (16)-(17);
- :func:`gustafson_kessel`: product-space clustering (Babuska & Verbruggen 1997);
- :func:`collect_data`: identification data from the one simulator (excited PD tracking);
- :func:`identify`: GK clustering, Eq. (12) premises, Eq. (10) least squares, and the checks.
"""

from nf_pin.fuzzy.clustering import GKResult, fuzzy_c_means, gustafson_kessel
from nf_pin.fuzzy.data import ExcitationController, IdentificationData, collect_data
from nf_pin.fuzzy.identify import (
    FreeRunResult,
    IdentificationResult,
    fit_consequents,
    free_run,
    identify,
    premise_parameters,
    vaf,
)
from nf_pin.fuzzy.ts_model import GInverseError, GReport, TSModel

__all__ = [
    "ExcitationController", "FreeRunResult", "GInverseError", "GKResult", "GReport", "IdentificationData",
    "IdentificationResult", "TSModel", "collect_data", "fit_consequents", "free_run", "fuzzy_c_means",
    "gustafson_kessel", "identify", "premise_parameters", "vaf",
]
