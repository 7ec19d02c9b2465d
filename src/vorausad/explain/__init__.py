"""When and where a cycle is anomalous: the paper's temporal analysis, attribution, localisation.

- ``curves``: per-step curves of a fitted detector: its ``score_timesteps`` and, for the torch
  detectors (MVT-Flow, CAE, LSTM-VAE, GANF), the paper's input gradient (the gradient of the
  cycle's summed per-step score with respect to the standardised input, l1 over signals);
  per-step, per-signal maps for the attribution;
- ``attribution``: l1 over time of a per-signal map within a window around the curve's peak,
  per signal and per signal group (``axis1`` ... ``axis6``, ``robot``);
- ``localise``: the onset error of a curve's peak and of its first crossing of a threshold set
  on training normals, hit rates, the top-attributed axis; the localisation table;
- ``figure``: the paper's figure per cycle (signals and their nearest normal training cycle
  above, the curves below, the ground-truth event shaded);
- ``run``: everything for a set of cycles of a dataset, written to a folder (``vorausad explain``).

Dependencies: ``explain`` imports ``models``, ``data`` and ``schema``; nothing imports ``explain``
except ``cli`` and ``benchmarks/localisation.py`` (``report`` reads its tables as files).
"""

from vorausad.explain.attribution import group_attribution, peak_window, signal_attribution, top_axis
from vorausad.explain.curves import curve_kinds, input_gradient, per_step_curves, signal_map, step_gradient
from vorausad.explain.localise import localisation_markdown, localisation_rows, step_threshold

__all__ = [
    "curve_kinds",
    "group_attribution",
    "input_gradient",
    "localisation_markdown",
    "localisation_rows",
    "peak_window",
    "per_step_curves",
    "signal_attribution",
    "signal_map",
    "step_gradient",
    "step_threshold",
    "top_axis",
]
