"""The paper's scenarios: Section 4 (Figures 5-10) and Section 5 (Figures 12-13), shipped as YAML files."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Literal

from vsform.config.load import load_scenario
from vsform.config.scenario import Scenario

CASES = (
    "kinematic-connected",
    "kinematic-disconnected",
    "dynamic-connected",
    "dynamic-disconnected",
    "experiment-coupled",
    "experiment-uncoupled",
)


def scenario_dir() -> Path:
    """Directory of the shipped scenario files (inside the installed package, or the source tree)."""
    packaged = resources.files("vsform") / "scenarios"
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[3] / "scenarios"


def scenario(case: str) -> Scenario:
    """The shipped scenario of one of the paper's cases (see :data:`CASES`)."""
    if case not in CASES:
        raise ValueError(f"unknown paper case {case!r}; expected one of {', '.join(CASES)}")
    return load_scenario(scenario_dir() / f"{case}.yaml")


def section4(law: Literal["kinematic", "dynamic"] = "kinematic",
             graph: Literal["connected", "disconnected"] = "connected") -> Scenario:
    """Section 4 simulation: ``law`` (16) or (36), ``graph`` of Figure 3(a) or 3(b)."""
    return scenario(f"{law}-{graph}")


def section5(coupled: bool = True) -> Scenario:
    """Section 5 experiment trajectory with ideal robots, coupled (Figure 3(a)) or uncoupled."""
    return scenario("experiment-coupled" if coupled else "experiment-uncoupled")
