"""
An animation, embedded offline
==============================

:func:`nf_pin.visual.export_animation` writes a run as one self-contained meshcat HTML page:
the arm along q(t), a ghost along q_d(t), the tip's trail, on simulated time, with every script
inlined (no network request). Here the page of a 4-s NF run on fig3 is embedded below in an
``iframe`` (its ``srcdoc``, so this page stays one offline file too). Drag to turn the view; the
overlay shows the time, ‖q − q_d‖ and whether the disturbance acts.
"""

# %%
import html
import tempfile
from pathlib import Path

from nf_pin import CONTROLLERS, Arm, identify, make_controller, paper_scenario, simulate
from nf_pin.visual import export_animation, plot_tracking_error

arm = Arm.load("two_link")
scenario = paper_scenario("fig3", arm, duration=4.0)
model = identify(arm, **CONTROLLERS["nf"].variant["identify"])
result = simulate(scenario, make_controller("nf", arm, scenario=scenario, model=model))

with tempfile.TemporaryDirectory() as folder:
    page = export_animation(arm, result, Path(folder) / "run.html", disturbance=scenario.disturbance)
    animation_html = page.read_text(encoding="utf-8")
print(f"{len(animation_html) / 1e6:.2f} MB of HTML, self-contained")

# %%
# The tracking error of the same run, in the paper's layout.
tracking = plot_tracking_error(result, onset=3.0)


# %%
# The page itself, inline.
class Embedded:
    """An HTML page shown in an iframe of its own (``srcdoc``: no file, no network)."""

    def __init__(self, page: str, height: int = 480):
        self.page, self.height = page, height

    def _repr_html_(self) -> str:
        return (f'<iframe srcdoc="{html.escape(self.page, quote=True)}" width="100%" '
                f'height="{self.height}" style="border: 1px solid #ccc" loading="lazy"></iframe>')


Embedded(animation_html)
