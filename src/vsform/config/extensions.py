"""Scenario keys that name a user's own law, plant, reference or metric (:mod:`vsform.registry`).

``controller: {type: KEY, parameters: {...}}`` replaces the paper's law (16)/(36) by a registered
:class:`~vsform.core.extension.Law` of the same ``law`` kind; ``plant: {type: KEY, parameters: {...}}`` a
registered :class:`~vsform.core.extension.Plant`; ``reference: {type: KEY, parameters: {...}}`` a
registered :class:`~vsform.core.reference.Reference`; ``metrics: [KEY, ...]`` adds registered
:class:`~vsform.core.extension.Metric` values to a run's outputs. A bare string is short for
``{type: KEY}``. Validation looks every key up and builds the object once, so a missing key, a
misspelt parameter or a kind that does not fit the scenario's ``law`` is an error naming the field.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

from pydantic import Field, model_validator

from vsform import registry
from vsform.config.model import Model
from vsform.core.extension import Law, Metric, Plant
from vsform.core.reference import Reference
from vsform.errors import ScenarioError

if TYPE_CHECKING:
    from vsform.config.scenario import Scenario


class Extension(Model):
    """A registered law, plant or reference: its key and the keyword parameters of its factory."""

    type: str = Field(description="the registered key (vsform.register, or an installed entry point)")
    parameters: dict[str, Any] = Field({}, description="keyword arguments of the factory (docs/extending.md)")

    @model_validator(mode="before")
    @classmethod
    def _from_name(cls, data: Any) -> Any:
        return {"type": data} if isinstance(data, str) else data


class Controller(Extension):
    """A control law of your own in place of (16)/(36): a registered :class:`~vsform.core.extension.Law`."""


class RegisteredCentre(Extension):
    """A virtual centre of your own: a registered :class:`~vsform.core.reference.Reference` (exact
    derivatives to order 3)."""

    union_tag: ClassVar[str] = "registered"  # its tag in the scenario's reference union (not a user's key)
    registry_group: ClassVar[str] = registry.REFERENCES


def _fail(where: str, message: str) -> None:
    raise ValueError(f"{where}: {message}")


def _build(group: str, spec: Extension, where: str) -> Any:
    try:
        return registry.instantiate(group, spec.type, spec.parameters, where)
    except ScenarioError as exc:
        raise ValueError(str(exc)) from None


def make_law(sc: Scenario) -> Law | None:
    """The scenario's ``controller`` built, or None for the paper's law."""
    return None if sc.controller is None else _build(registry.LAWS, sc.controller, "controller")


def make_plant(sc: Scenario) -> Plant | None:
    """The scenario's registered plant built, or None for the ideal unicycle or mujoco."""
    if sc.plant.type in registry.RESERVED[registry.PLANTS]:
        return None
    return _build(registry.PLANTS, Extension(type=sc.plant.type, parameters=sc.plant.parameters), "plant")


def make_reference(sc: Scenario) -> Reference | None:
    """The scenario's registered reference built, or None for a unicycle (44) or a path (45)-(46)."""
    ref = sc.reference
    return _build(registry.REFERENCES, ref, "reference") if isinstance(ref, RegisteredCentre) else None


def make_metrics(keys: list[str], where: str = "metrics") -> dict[str, Metric]:
    """The registered metrics of ``keys``, by key."""
    return {key: _build(registry.METRICS, Extension(type=key), f"{where}[{k + 1}]") for k, key in enumerate(keys)}


def check_extensions(sc: Scenario) -> None:
    """Cross-field rules of the extension keys (called by the Scenario validator): every key registered,
    its parameters accepted, a law of the scenario's ``law`` kind and a plant driven by that law's outputs.

    Raises
    ------
    ValueError
        With the field path and the rule.
    """
    law = make_law(sc)
    if law is not None:
        assert sc.controller is not None
        key = sc.controller.type
        kind = getattr(law, "kind", None)
        if kind not in ("kinematic", "dynamic"):
            _fail("controller", f"the law {key!r} must say its kind ('kinematic': it returns (v, omega); "
                  f"'dynamic': (F, tau)); got kind = {kind!r}")
        if kind != sc.law:
            _fail("controller", f"the law {key!r} is a {kind} law; the scenario's law is {sc.law} "
                  f"(set law: {kind})")
        if not callable(law):
            _fail("controller", f"the law {key!r} built a {type(law).__name__}, which cannot be called")
        if sc.leader_follower is not None:
            _fail("controller", "the leader-follower baseline has its own law; give controller or leader_follower")
    plant = make_plant(sc)
    if plant is not None:
        wanted = "velocity" if sc.law == "kinematic" else "force"
        got = getattr(plant, "input", None)
        if got != wanted:
            _fail("plant.type", f"the plant {sc.plant.type!r} takes {got!r} inputs; law: {sc.law} gives {wanted!r} "
                  "((v, omega) for kinematic, (F, tau) for dynamic)")
        k = getattr(plant, "state_size", 0)
        if not isinstance(k, int) or k < 3:
            _fail("plant.type", f"the plant {sc.plant.type!r}: state_size must be an integer >= 3 (x, y, theta first); "
                  f"got {k!r}")
    elif sc.plant.parameters:
        _fail("plant.parameters", f"only a registered plant takes parameters; plant.type is {sc.plant.type}")
    ref = make_reference(sc)
    if ref is not None and not isinstance(ref, Reference):
        _fail("reference.type", f"the reference {sc.reference.type!r} built a {type(ref).__name__}; expected a "
              "vsform.core.reference.Reference (sample(t) -> ReferenceSample)")
    make_metrics(sc.metrics)


def named_extensions(sc: Scenario) -> list[tuple[str, str, str]]:
    """(field, registry group, key) of every law, plant, reference and metric of your own that ``sc`` names:
    ``controller``, ``plant.type``, ``reference.type``, ``metrics[k]`` (what a process that starts others
    -- a sweep's pool, ``vsform launch`` -- must be able to hand them)."""
    out = []
    if sc.controller is not None:
        out.append(("controller", registry.LAWS, sc.controller.type))
    if sc.plant.type not in registry.RESERVED[registry.PLANTS]:
        out.append(("plant.type", registry.PLANTS, sc.plant.type))
    if isinstance(sc.reference, RegisteredCentre):
        out.append(("reference.type", registry.REFERENCES, sc.reference.type))
    out += [(f"metrics[{k + 1}]", registry.METRICS, key) for k, key in enumerate(sc.metrics)]
    return out
