"""Every controller by name: the one registry that ``waterborne simulate --controller``, the
main job's ``--controller`` (leg followers), ``waterborne sweep`` and the CLI help read.

Entries name their factory by module and attribute, so reading the registry (for ``--help``
or to check a name before anything is computed) imports no solver library.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import import_module

from waterborne.errors import WaterborneError


@dataclass(frozen=True)
class ControllerEntry:
    """A controller: what it is, its factory ``module:attr(scenario, *args)`` for ``waterborne
    simulate``, and (where it can sail the legs of the ch. 7 main job) its leg-follower factory."""

    name: str
    summary: str
    factory: tuple[str, str, tuple]
    leg_follower: tuple[str, str, tuple] | None = None

    def build(self, scenario):
        """The controller for ``scenario`` (``waterborne simulate``)."""
        return _call(self.factory, scenario)

    def build_leg_follower(self, scenario):
        """The leg follower for the main job on ``scenario``."""
        if self.leg_follower is None:
            raise WaterborneError(f"controller {self.name!r} cannot sail the legs of the main job; expected one of "
                                  f"{', '.join(LEG_FOLLOWERS)}")
        return _call(self.leg_follower, scenario)


def _call(spec: tuple[str, str, tuple], scenario):
    module, attr, args = spec
    return getattr(import_module(module), attr)(scenario, *args)


_V, _F, _R = "waterborne.control.vessel", "waterborne.control.fleet", "waterborne.control.robust"
_LEGS = (f"{_F}.leg_follower", "make_leg_follower")

#: name -> entry, in the order the CLI help lists them
CONTROLLERS: dict[str, ControllerEntry] = {e.name: e for e in (
    ControllerEntry("los", "line-of-sight guidance with PID heading / PI speed (the baseline)",
                    (f"{_V}.los", "make_controller", ()), (f"{_V}.los", "make_controller", ())),
    ControllerEntry("replay", "a recorded force table applied to the plant (model validation)",
                    (f"{_V}.replay", "make_controller", ())),
    ControllerEntry("ppf-ata", "predictive path following with arrival-time awareness (ch. 4)",
                    (f"{_V}.ppf_ata", "make_controller", ())),
    ControllerEntry("central", "centralized fleet MPC of each coupled subgraph (ch. 5 reference)",
                    (f"{_F}.controller", "make_controller", ("central",)), (*_LEGS, ("central",))),
    ControllerEntry("dppf-ata-admm", "distributed fleet MPC coordinated by ADMM (ch. 5.3)",
                    (f"{_F}.controller", "make_controller", ("admm",)), (*_LEGS, ("admm",))),
    ControllerEntry("dppf-ata-fast", "distributed fleet MPC coordinated by fast ADMM (ch. 5.4)",
                    (f"{_F}.controller", "make_controller", ("fast",)), (*_LEGS, ("fast",))),
    ControllerEntry("rdmpc", "cost-effective robust distributed MPC: tubes and SOS1 branch & bound (ch. 6)",
                    (f"{_R}.rdmpc", "make_controller", ())),
)}

#: the controllers that can sail the main job's legs; the first is its default
LEG_FOLLOWERS: tuple[str, ...] = ("dppf-ata-fast", "dppf-ata-admm", "central", "los")
assert all(CONTROLLERS[n].leg_follower is not None for n in LEG_FOLLOWERS)


def check_controller(name: str, option: str = "--controller", leg_follower: bool = False) -> ControllerEntry:
    """The entry of ``name``; an unknown name (or one that cannot follow legs, when asked) is a
    :class:`~waterborne.errors.WaterborneError` listing the valid ones — checked before computing."""
    valid = LEG_FOLLOWERS if leg_follower else tuple(CONTROLLERS)
    if name not in valid:
        what = "leg follower for the main job" if leg_follower else "controller"
        raise WaterborneError(f"{option}: unknown {what} {name!r}; expected one of {', '.join(valid)}")
    return CONTROLLERS[name]


def help_text(leg_follower: bool = False) -> str:
    """``a | b | c`` with the default first, for the CLI help."""
    return " | ".join(LEG_FOLLOWERS if leg_follower else CONTROLLERS)
