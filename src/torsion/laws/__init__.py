"""Control laws of the bench (ROS-free): each a small class with explicit
state, ``reset()`` and ``step(measurement, reference, dt_s) -> command``.

    p        P / PD on th_a                       torsion.laws.p
    notch    P + notch at w_r (+-4 %)             torsion.laws.notch
    lowpass  P + 4th-order Butterworth            torsion.laws.lowpass
    re       resonance equalization (Rizzo)       torsion.laws.re
    smc      sliding mode with boundary layer     torsion.laws.smc
    modal    Whalley & Ebrahimi output feedback   torsion.laws.modal

Linear laws also give ``lti(dt_s)`` for :mod:`torsion.laws.closed_loop`.
"""
from torsion.laws.base import Law, LawLTI, LinearLaw, Measurement, Reference
from torsion.laws.config import LAW_KEYS, LAWS, NODE_KEYS, build_law, read_node_yaml

__all__ = ["Law", "LawLTI", "LinearLaw", "Measurement", "Reference", "LAW_KEYS", "LAWS", "NODE_KEYS",
           "build_law", "read_node_yaml"]
