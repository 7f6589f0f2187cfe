"""The module paths of vsform 0.1 before the redesign, kept as aliases for one release.

``from vsform.scenario import load_scenario``, ``from vsform.system import System`` and the other old
paths keep working: each old module name is registered in :data:`sys.modules` when :mod:`vsform` is
imported, either as the new module itself (a module that only moved) or as a small proxy module that
looks a name up in the modules its contents were split into (:data:`MOVED`). New code imports the new
paths (docs/architecture.md); nothing inside vsform imports this module's aliases.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import Any

from vsform.build import build_system
from vsform.config.scenario import Scenario
from vsform.core.closed_loop import System
from vsform.core.formation import Formation

MOVED: dict[str, tuple[str, ...]] = {
    "vsform.model": ("vsform.core.unicycle",),
    "vsform.reference": ("vsform.core.reference",),
    "vsform.formation": ("vsform.core.formation",),
    "vsform.tracking_error": ("vsform.core.tracking",),
    "vsform.graph": ("vsform.core.graph",),
    "vsform.control": ("vsform.core.law",),
    "vsform.system": ("vsform.core.closed_loop", "vsform.build"),
    "vsform.conditions": ("vsform.core.conditions", "vsform.sim.check"),
    "vsform.metrics": ("vsform.core.metrics", "vsform.result"),
    "vsform.profiles": ("vsform.config.profiles",),
    "vsform.realistic": ("vsform.sim.drive", "vsform.config.realistic"),
    "vsform.realistic.spec": ("vsform.config.realistic",),
    "vsform.realistic.drive": ("vsform.sim.drive",),
    "vsform.realistic.loop": ("vsform.sim.sampled", "vsform.core.unicycle"),
    "vsform.physics": ("vsform.sim.physics",),
    "vsform.simulate": ("vsform.sim.run", "vsform.sim.integrate", "vsform.timebase", "vsform.record"),
    "vsform.baselines": ("vsform.sim.baselines", "vsform.config.baselines", "vsform.config.resolve"),
    "vsform.network": ("vsform.sim.network", "vsform.config.network", "vsform.config.resolve", "vsform.core.graph",
                       "vsform.build", "vsform.sim.sampled"),
    "vsform.scenario": ("vsform.config.scenario", "vsform.config.load", "vsform.config.overrides",
                        "vsform.config.validation", "vsform.config.starter"),
    "vsform.paper": ("vsform.studies.paper",),
    "vsform.experiment": ("vsform.studies.experiment",),
    "vsform.plot": ("vsform.views.plot",),
    "vsform.animate": ("vsform.views.animate",),
    "vsform.report": ("vsform.views.report",),
    "vsform.docs": ("vsform.config.docs",),
}
"""Old module -> the modules its names now live in, searched in order."""

RENAMED: dict[tuple[str, str], str] = {
    ("vsform.network", "directed_links_of"): "directed_links",
}
"""Names that changed (old module, old name) -> new name, in the modules of :data:`MOVED`."""


class LegacySystem(System):
    """``vsform.system.System``: the closed loop with its old constructor :meth:`from_scenario`."""

    @classmethod
    def from_scenario(cls, sc: Scenario, *, formation: Formation | None = None) -> System:
        """Old name of :func:`vsform.build.build_system` (kept for one release)."""
        return build_system(sc, formation=formation)


class _Alias(types.ModuleType):
    """A proxy module for an old path whose names were split over several new modules."""

    def __init__(self, name: str, targets: tuple[str, ...]) -> None:
        super().__init__(name, f"Alias of {', '.join(targets)} (old path, kept for one release).")
        self.__targets = targets

    def __getattr__(self, attr: str) -> Any:
        if attr == "System" and self.__name__ == "vsform.system":
            return LegacySystem
        attr_new = RENAMED.get((self.__name__, attr), attr)
        for target in self.__targets:
            module = importlib.import_module(target)
            if hasattr(module, attr_new):
                return getattr(module, attr_new)
        raise AttributeError(f"module {self.__name__!r} (now {', '.join(self.__targets)}) has no attribute {attr!r}")

    def __dir__(self) -> list[str]:
        names: set[str] = set()
        for target in self.__targets:
            names.update(n for n in dir(importlib.import_module(target)) if not n.startswith("_"))
        return sorted(names)


def install() -> None:
    """Register every old module path in :data:`sys.modules` (idempotent)."""
    for old, targets in MOVED.items():
        if old in sys.modules:
            continue
        if len(targets) == 1 and old != "vsform.system":
            sys.modules[old] = importlib.import_module(targets[0])
        else:
            sys.modules[old] = _Alias(old, targets)
