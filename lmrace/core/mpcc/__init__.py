"""Model Predictive Contouring Control (Liniger et al. 2015) solved by real-time iteration.

* :mod:`.model`: the kinematic bicycle with progress, its linearisation, the contouring
  and lag errors, the friction bound and the car's speed loop;
* :mod:`.reference`: the centre line as a table of numbers (global track or local map);
* :mod:`.qp`: the QP of one SQP step, fixed sparsity, vectorised assembly;
* :mod:`.params`: horizon, weights, limits and solver settings;
* :mod:`.solver`: OSQP and the real-time-iteration loop (:class:`Mpcc`);
* :mod:`.driver`: from plans to commands, the fallbacks and the counters of a planner.

The planners ``global-mpcc`` and ``local-mpcc`` (:mod:`lmrace.core.planners.mpcc`) drive
the car with it.
"""

from lmrace.core.mpcc.params import MpccParams
from lmrace.core.mpcc.reference import Reference, RefSample
from lmrace.core.mpcc.solver import Mpcc, MpccSolution

__all__ = ["Mpcc", "MpccParams", "MpccSolution", "RefSample", "Reference"]
