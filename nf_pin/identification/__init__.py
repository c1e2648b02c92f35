"""Identifying an arm (Sec. 2.4, 4.1): data from the simulator, the T-S fit, its checks, the model store.

- :func:`collect_data`: identification data from the one simulator (excited PD tracking);
- :func:`identify`: GK clustering, Eq. (12) premises, Eq. (10) least squares, and the checks
  (VAF, the G_i report, sum theta_i G_i^-1 vs M, free runs);
- :func:`load_model`, :func:`nf_model`: the one model loader and the identification cache;
- :func:`closed_loop_run`: the model in the loop of its data run (a :class:`ModelPlant` on the
  one simulator).

It sits above the simulator (it simulates the arm to get data, and free-runs the model with the
one simulator and RK4) and below the controller factory (which needs models).
"""

from nf_pin.identification.closed_loop import ModelPlant, closed_loop_run
from nf_pin.identification.data import ExcitationController, IdentificationData, collect_data
from nf_pin.identification.models import cache_dir, load_model, nf_model
from nf_pin.identification.pipeline import FreeRunResult, IdentificationResult, free_run, identify

__all__ = ["ExcitationController", "FreeRunResult", "IdentificationData", "IdentificationResult", "ModelPlant",
           "cache_dir", "closed_loop_run", "collect_data", "free_run", "identify", "load_model", "nf_model"]
