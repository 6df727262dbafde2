"""waterborne.fleet: who is coupled with whom (ch. 3.1.2).

Working set (3.7), communication range D_c, coupling edges and the connected
subgraphs on which the fleet controllers solve coupled problems.
"""

from waterborne.fleet.coupling import communication_range, coupling_edges, subgraphs, working_set

__all__ = ["communication_range", "coupling_edges", "subgraphs", "working_set"]
