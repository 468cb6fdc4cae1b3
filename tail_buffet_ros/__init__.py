"""tail_buffet_ros: SIL suite for piezoelectric vertical-tail buffeting alleviation.

The numerical core (structure, aero, buffet, control, simulation) imports no ROS; the nodes are
thin
adapters over it. Equation numbers in docstrings refer to [1].

References
----------
[1] Active Control of Vertical Tail Buffeting by Piezoelectric Actuators, J. Aircraft,
    DOI 10.2514/1.39464.
"""

__version__ = "0.1.0"
