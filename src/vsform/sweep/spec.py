"""The sweep file: its schema (:class:`Sweep` and its parts, data and validation only) and
:func:`load_sweep`, which reads it with its base scenario's data.

The file's keys are described in :mod:`vsform.sweep`.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from vsform.config.load import read_scenario_data
from vsform.config.validation import format_validation_error
from vsform.errors import ScenarioError

DEFAULT_BATCH = 256
"""Most runs per batch when ``engine.batch`` is not given (bounds what an interruption loses)."""

_FLOAT_TEXT = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def coerce_number(value: Any) -> Any:
    """A text that is a finite number written with a point or an exponent (``1.0e5``, ``1e-3``, ``.5``) as
    that float; anything else unchanged.

    YAML 1.1 (PyYAML) reads ``1.0e5`` and ``1e5`` as text (its floats need a point and a signed
    exponent); the scenario's validators accept such text for a number, but a sweep's grid values are
    also the table's columns, which should be numbers. Whole numbers in quotes (``"3"``: a robot's name?)
    stay text.
    """
    if isinstance(value, str):
        text = value.strip()
        if _FLOAT_TEXT.fullmatch(text) and ("." in text or "e" in text.lower()):
            number = float(text)
            if math.isfinite(number):
                return number
    return value


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


class Distribution(_Spec):
    """One random choice: exactly one of the keys."""

    uniform: tuple[float, float] | None = Field(None, description="uniform on [a, b)")
    loguniform: tuple[float, float] | None = Field(None, description="log-uniform on [a, b), 0 < a < b")
    normal: tuple[float, float] | None = Field(None, description="normal (mean, standard deviation)")
    integers: tuple[int, int] | None = Field(None, description="whole numbers a..b, both included")
    choice: list[Any] | None = Field(None, min_length=1, description="one of these values, equally likely")

    @field_validator("choice", mode="after")
    @classmethod
    def _numbers(cls, v: list[Any] | None) -> list[Any] | None:
        return None if v is None else [coerce_number(x) for x in v]

    @model_validator(mode="after")
    def _exactly_one(self) -> Distribution:
        given = [k for k in type(self).model_fields if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"expected exactly one of uniform, loguniform, normal, integers, choice; got "
                             f"{', '.join(given) or 'none'}")
        if self.loguniform is not None and not (0 < self.loguniform[0] < self.loguniform[1]):
            raise ValueError(f"loguniform: expected 0 < a < b; got {list(self.loguniform)}")
        for key in ("uniform", "integers"):
            v = getattr(self, key)
            if v is not None and v[1] < v[0]:
                raise ValueError(f"{key}: expected a <= b; got {list(v)}")
        return self

    def draw(self, rng: np.random.Generator) -> Any:
        """One value drawn from ``rng``."""
        if self.uniform is not None:
            return float(rng.uniform(*self.uniform))
        if self.loguniform is not None:
            return float(math.exp(rng.uniform(math.log(self.loguniform[0]), math.log(self.loguniform[1]))))
        if self.normal is not None:
            return float(rng.normal(*self.normal))
        if self.integers is not None:
            return int(rng.integers(self.integers[0], self.integers[1], endpoint=True))
        assert self.choice is not None  # _exactly_one: the one key left
        return self.choice[int(rng.integers(len(self.choice)))]


class Samples(_Spec):
    """``n`` random points; each key drawn from its distribution, in the order given."""

    n: int = Field(ge=1, description="number of random points")
    keys: dict[str, Distribution] = Field(min_length=1, description="scenario key path -> distribution")


class MetricOptions(_Spec):
    """How the response to a perturbation is measured."""

    after: float | None = Field(None, ge=0, description="start of the response [s] (default: the first "
                                "perturbation's time, else 0)")
    recovery_fraction: float = Field(0.05, gt=0, lt=1, description="recovered once I - I_pre stays below this "
                                     "fraction of its peak")
    baseline_window: float = Field(1.0, ge=0, description="I_pre is the mean of I over this long before 'after' [s]")


class EngineSpec(_Spec):
    """Which simulator runs the sweep's runs: the rule is in :mod:`vsform.sweep` ('Engines')."""

    kind: Literal["auto", "adaptive", "ensemble"] = Field(
        "auto", description="auto: the fixed-step engine for the runs it implements when a step is given, else "
        "simulate; adaptive: simulate for every run; ensemble: the fixed-step engine for every run (an error if "
        "one does not fit)")
    step: float | None = Field(None, gt=0, description="RK4 step of the fixed-step engine [s]; the duration, output "
                               "step and perturbation times must be multiples of it. null: no fixed-step runs")
    law_evaluation: Literal["stage", "hold"] = Field(
        "stage", description="stage: the law at every RK4 stage (the continuous loop); hold: once per step")
    backend: Literal["auto", "numpy", "numba"] = Field("auto", description="auto: numba when installed, else numpy")
    batch: int | None = Field(None, ge=1, description=f"most runs per batch (default {DEFAULT_BATCH}, fewer when "
                              "their output is large, and split so that every worker gets one)")

    @model_validator(mode="after")
    def _step_for_ensembles(self) -> EngineSpec:
        if self.kind == "ensemble" and self.step is None:
            raise ValueError("step: required with kind: ensemble (the fixed-step engine's RK4 step [s]); got none")
        return self

    @property
    def fixed(self) -> bool:
        """Whether any run may go to the fixed-step engine."""
        return self.kind != "adaptive" and self.step is not None


class Sweep(_Spec):
    """A parameter study (see :mod:`vsform.sweep`)."""

    name: str = Field("sweep", description="name of the study")
    description: str = Field("", description="free text")
    base: str | dict[str, Any] = Field(description="the base scenario: a file (relative to the sweep file) or "
                                       "a mapping")
    set: dict[str, Any] = Field({}, description="overrides applied to every run, key path -> value")
    cases: dict[str, dict[str, Any]] = Field({}, description="named sets of overrides, crossed with the grid")
    grid: dict[str, list[Any]] = Field({}, description="key path -> values; all combinations are run")
    samples: Samples | None = Field(None, description="random points, crossed with the grid")
    repeats: int = Field(1, ge=1, description="runs of each point, under derived seeds")
    seed: int = Field(0, description="root of every seed of the sweep")
    metrics: MetricOptions = Field(MetricOptions(), description="how the metrics are measured")
    engine: EngineSpec = Field(EngineSpec(), description="which simulator runs the runs, and batching (see "
                               "vsform.sweep, 'Engines')")

    @field_validator("grid", mode="after")
    @classmethod
    def _numbers(cls, v: dict[str, list[Any]]) -> dict[str, list[Any]]:
        return {k: [coerce_number(x) for x in vals] for k, vals in v.items()}

    @model_validator(mode="after")
    def _non_empty(self) -> Sweep:
        for k, v in self.grid.items():
            if not v:
                raise ValueError(f"grid.{k}: expected at least one value; got []")
        return self


def load_sweep(path: str | Path) -> tuple[Sweep, dict[str, Any], str]:
    """Read a sweep file and its base scenario's data.

    Returns
    -------
    (sweep, base scenario data, base source name)

    Raises
    ------
    ScenarioError
        Naming the file, the field path and the rule.
    """
    p = Path(path)
    data = read_scenario_data(p)
    try:
        sweep = Sweep.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(format_validation_error(exc, str(path), model=Sweep, data=data)) from None
    if isinstance(sweep.base, str):
        base_path = (p.parent / sweep.base) if not Path(sweep.base).is_absolute() else Path(sweep.base)
        try:
            return sweep, read_scenario_data(base_path), str(base_path)
        except ScenarioError as exc:
            raise ScenarioError(f"{path}: base: {exc}") from None
    return sweep, dict(sweep.base), f"{path}: base"
