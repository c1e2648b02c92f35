"""A fresh install compiles each NF kernel function once: the two NF stages share the law's plain part
(its functions take the parameter fields they read, so both kernels call them with one set of types).

Run in a subprocess with numba's cache in an empty folder, so that every function is compiled (a
function loaded from the cache does not compile its callees, and other tests of this process may
have compiled other specialisations).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

_PROBE = r"""
import json
import numba as nb
import numpy as np
from nf_pin.controllers.kernels import nf

# the simulator's types (nf_pin.simulation.simulator._entry): ints, its float buffers, no dynamics,
# the packed parameters (nf.nf_pack)
sig = tuple(nb.typeof(v) for v in (0, 0, np.zeros(8), np.zeros((3, 4, 2)), None, np.zeros(8)))
nf.nf_stage.compile(sig)
nf.nf_plain_stage.compile(sig)
print(json.dumps({name: [str(s) for s in getattr(nf, name).overloads]
                  for name in ("nf_plain_law_into", "_law29_into", "_signals_into", "_ts_model_into", "_mat", "_vec",
                               "nf_law_into", "_law_rows_into", "nf_composite_into")}))
"""


@pytest.mark.slow
def test_both_nf_stages_compile_the_plain_law_once(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    p = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    overloads = json.loads(p.stdout.strip().splitlines()[-1])
    for name in ("nf_plain_law_into", "_law29_into", "_signals_into", "_ts_model_into"):
        assert len(overloads[name]) == 1, f"{name} compiled for {len(overloads[name])} types: {overloads[name]}"
    # the packed parameters' field views are inlined where they are read, not compiled per field index
    assert overloads["_mat"] == [] and overloads["_vec"] == []
    # the law and its two parts are inlined where they are called (kernels/nf.py: nf_stage inlines the parts apart),
    # not compiled on their own
    for name in ("nf_law_into", "_law_rows_into", "nf_composite_into"):
        assert overloads[name] == [], f"{name} compiled on its own: {overloads[name]}"
