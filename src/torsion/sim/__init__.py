"""The plant kernel, ROS-free: one stepper, one measurement, the injection points
(the command gate is :mod:`torsion.gate`, shared with the rig driver).

- :mod:`plant`: :class:`PlantSim`, the chain stepped by exact ZOH (enabled / disabled), and its
  ``measurement()``; every simulation of the plant (the plant node, the lockstep loops of
  ``torsion.laws.simulate`` and ``torsion.fr.simulate``, the multisine check, the rig emulator's
  plant) is a PlantSim.
- :mod:`signals`: :class:`Measurement` (what the plant measures) and :class:`Reference` (what a controller
  is asked), the inputs of every law's ``step``.
- :mod:`injection`: :class:`Injection`, where a sweep's excitation enters and which signals its
  response is (plant input, controller reference, controller output), for the core simulations,
  the closed-loop matrix, the analyzer node and the offline recomputation.
"""
from torsion.sim.injection import CONTROLLER_OUTPUT, INJECTIONS, PLANT_INPUT, REFERENCE, Injection, injection
from torsion.sim.plant import PlantSim, signal_getter
from torsion.sim.signals import Measurement, Reference

__all__ = ["PlantSim", "signal_getter", "Measurement", "Reference", "Injection", "INJECTIONS", "PLANT_INPUT",
           "REFERENCE", "CONTROLLER_OUTPUT", "injection"]
