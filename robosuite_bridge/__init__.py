"""robosuite_bridge: the paper's robosuite Lift task as finite, exact catmdp MDPs.

Discretize robosuite arm states into cells (``discretize``), estimate exact count
models from stored simulator samples (``samples``), build the zig-zag
reach <- reached -> lift with catmdp and solve it compositionally (``model``), and
run the stitched policy closed-loop in the simulator (``loop``, ``cli``).  Section 4.2's
other tasks (Stack, Nut, Can; baseline, reuse, recycle): ``tasks``, ``study``; diagnostics
of finished runs: ``diagnose``.  Only
``env`` imports robosuite, lazily.  See docs/robosuite.md.
"""

from .discretize import BridgeConfig, Grid, LiftDiscretizer, ReachDiscretizer
from .samples import EpisodeSamples, Estimate, SampleStore, estimate

__all__ = ["BridgeConfig", "EpisodeSamples", "Estimate", "Grid", "LiftDiscretizer", "ReachDiscretizer",
           "SampleStore", "estimate"]
