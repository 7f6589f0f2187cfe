"""vsform: distributed formation control of unicycle mobile robots.

Implements the virtual-structure approach with mutual coupling of

    A. Sadowska, T. van den Broek, H. Huijberts, N. van de Wouw, D. Kostić, H. Nijmeijer,
    "A virtual structure approach to formation control of unicycle mobile robots using mutual
    coupling", International Journal of Control 84(11), 1886-1902, 2011.

Quick use::

    import vsform
    sc = vsform.paper.section4(law="kinematic", graph="connected")
    res = vsform.simulate(sc)
    I = vsform.formation_index(res)
"""

from vsform import legacy, registry
from vsform.config.load import load_scenario, scenario_from_dict
from vsform.config.scenario import Scenario
from vsform.core.conditions import CheckReport
from vsform.core.extension import Law, LawContext, Metric, Plant
from vsform.core.metrics import decay_rate, time_below
from vsform.core.reference import Reference, ReferenceSample
from vsform.errors import ScenarioError, SimulationError, VsformError
from vsform.registry import register
from vsform.result import Result, formation_index, load_result, tracking_error_norm
from vsform.sim.check import check
from vsform.sim.integrate import SolverOptions
from vsform.sim.run import simulate
from vsform.studies import paper
from vsform.version import __version__ as __version__

CITATION = (
    "A. Sadowska, T. van den Broek, H. Huijberts, N. van de Wouw, D. Kostić, H. Nijmeijer, "
    "A virtual structure approach to formation control of unicycle mobile robots using mutual coupling, "
    "International Journal of Control 84(11), 1886-1902, 2011."
)

legacy.install()  # the module paths of 0.1 (vsform.scenario, vsform.system, ...), for one release

__all__ = [
    "CITATION",
    "CheckReport",
    "Law",
    "LawContext",
    "Metric",
    "Plant",
    "Reference",
    "ReferenceSample",
    "Result",
    "Scenario",
    "ScenarioError",
    "SimulationError",
    "SolverOptions",
    "VsformError",
    "check",
    "decay_rate",
    "formation_index",
    "load_result",
    "load_scenario",
    "paper",
    "register",
    "registry",
    "scenario_from_dict",
    "simulate",
    "time_below",
    "tracking_error_norm",
]
