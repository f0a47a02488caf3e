"""flexarm: simulation and control of robot manipulators with elastic, friction-laden joints
(harmonic drives, belts), rotor coupling, LuGre friction and flexible links.

Units are SI throughout: angles in rad, velocities in rad/s, torques in N·m, lengths in m,
times in s.

>>> import numpy as np, flexarm
>>> model = flexarm.Model.from_urdf("urdf/trlfj_appII.urdf")
>>> sim = flexarm.Simulator(model, coupling="full", integrator="rk4", dt=1e-4)
>>> tr = sim.rollout(sim.rest_state(), np.tile([0.3, 0.1], (100, 1)))
>>> tr["q"].shape
(101, 2)
"""

from ._flexarm import Error, Model, RunResult, Scenario, Simulator, State, batch, sweep

__all__ = [
    "Error",
    "Model",
    "RunResult",
    "Scenario",
    "Simulator",
    "State",
    "batch",
    "sweep",
]
__version__ = "0.1.0"
