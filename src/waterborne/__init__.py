"""waterborne: scheduling and predictive control of waterborne AGV fleets for inter-terminal transport.

Layers (each imports only those below it): vessel, port, fleet, guidance, control,
schedule, sim, scenario, report, cli. See DESIGN notes in docs/ and the README.
"""

__version__ = "0.1.0"
