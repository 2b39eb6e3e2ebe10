"""The numerical core (no ROS: the import layers keep it so).

Importing it first registers the kernels' cache stamp
(:mod:`attitude_predictor.core.machine_code`), before any kernel is defined.
"""

from attitude_predictor.core import machine_code as _machine_code

_machine_code.register()
