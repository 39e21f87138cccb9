"""Identify a coupled drive from a measured frequency response (``torsion fit``), ROS-free.

- :mod:`data`: the measured points (a bag recomputed as ``torsion bode`` does, or a bode.json), weights
- :mod:`space`: the parameters of a structure (two-inertia, chain:M, motor electrics, drive pole, delay)
- :mod:`response`: the sampled model response (exact ZOH at dt_s, fractional input delay)
- :mod:`initial`: starting values from w_ar, w_r and the low-frequency asymptote (closed form / Cauer)
- :mod:`solve`: weighted least squares (scipy.optimize.least_squares), standard errors, identifiability
- :mod:`report`: fit.json, the parameter YAML, fit.png, report.md
"""
from torsion.fit.data import FrequencyData, from_json, from_points, load
from torsion.fit.errors import FitError
from torsion.fit.solve import FitResult, fit
from torsion.fit.space import Space, parse_structure

__all__ = ["FrequencyData", "from_json", "from_points", "load", "FitError", "FitResult", "fit", "Space",
           "parse_structure"]
