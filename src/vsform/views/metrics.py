"""A run's own metrics: the registered :class:`~vsform.core.extension.Metric` objects that a scenario lists
under ``metrics: [KEY, ...]``, computed from a :class:`~vsform.result.Result` by one function,
:func:`user_metrics`, which every output uses -- the ``metrics`` block of ``summary.json`` (``vsform run``,
``vsform launch``: :func:`metric_block`), the report's "Run metrics" table and a sweep's table (a column
per key, :func:`vsform.sweep.run_metrics`).

The rule, the same everywhere: a metric returns one finite real number (a Python or numpy int or float,
or a 0-d array). Anything else is a :class:`MetricError` naming the metric and what it did -- an
exception raised by the metric (its type and text, on one line), a value that is not one number (None, a
text, a bool, an array of several values), NaN or an infinity. Nothing becomes NaN on the way: a metric
that does not apply to a run says so by raising, and the output that asked for it (the run's directory,
the report, the sweep) is refused with that line rather than written with a hole in it. (The built-in
columns of a sweep's table keep their NaN for "does not apply", as documented there.)

Here, in :mod:`vsform.views`, because it is the lowest layer that every output reads from (the command
line and the sweep sit above it) and it needs the registry's objects (:mod:`vsform.config.extensions`).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from vsform.config.extensions import make_metrics
from vsform.core.extension import Metric
from vsform.errors import ScenarioError, short_repr

__all__ = ["MetricError", "metric_block", "metric_keys", "metric_objects", "user_metrics"]


class MetricError(ScenarioError):
    """A run metric that raised or returned something other than one finite number. The message is one
    line and names the metric's key; ``key`` holds it. Exit status 2 on the command line (like a law's
    parameters that do not fit, it is the user's code or input to fix, not the run)."""

    def __init__(self, message: str, key: str = "") -> None:
        super().__init__(message)
        self.key = key

    def __reduce__(self) -> tuple[Any, ...]:  # crosses a sweep's process pool with its key
        return (type(self), (str(self), self.key))


def metric_keys(result: Any) -> list[str]:
    """The keys a run's scenario lists under ``metrics`` (``result.scenario``; [] when it lists none)."""
    keys = (getattr(result, "scenario", None) or {}).get("metrics") or []
    return [str(k) for k in keys]


def metric_objects(keys: Sequence[str], where: str = "metrics") -> dict[str, Metric]:
    """The registered metrics of ``keys``, by key (:func:`vsform.config.extensions.make_metrics`).

    Raises
    ------
    ScenarioError
        ``metrics[K]: no run metric is registered as 'KEY'; known: ...`` (also when the key was registered in
        another process only: a metric registered from Python must be registered where it is computed).
    """
    try:
        return make_metrics(list(keys), where)
    except ScenarioError:
        raise
    except ValueError as exc:  # make_metrics speaks to the schema's validators in ValueErrors
        raise ScenarioError(str(exc)) from None


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _number(key: str, value: Any) -> float:
    """``value`` as a float, or a :class:`MetricError` saying why it is not one finite number."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        value = value.item()
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise MetricError(f"the run metric {key!r} must return one number; got {short_repr(value)}", key)
    x = float(value)
    if not math.isfinite(x):
        raise MetricError(f"the run metric {key!r} returned {x!r}: a run metric is a finite number (a metric that "
                          "does not apply to a run raises, naming why)", key)
    return x


def user_metrics(result: Any, keys: Sequence[str] | None = None, *,
                 metrics: Mapping[str, Metric] | None = None) -> dict[str, float]:
    """The one computation of a run's own metrics: {key: value} of each registered metric called on ``result``.

    Parameters
    ----------
    result : a :class:`~vsform.result.Result` (anything with its attributes, as the metric reads them)
    keys : the metrics' keys; None: those of ``result.scenario['metrics']`` (:func:`metric_keys`)
    metrics : the metric objects by key, when already built (then ``keys`` is not read)

    Raises
    ------
    ScenarioError
        If a key is not registered in this process (:func:`metric_objects`).
    MetricError
        Naming the metric, if one raises or returns anything but one finite number (see the module).
    """
    if metrics is None:
        metrics = metric_objects(metric_keys(result) if keys is None else keys)
    out: dict[str, float] = {}
    for key, metric in metrics.items():
        try:
            value = metric(result)
        except Exception as exc:  # the user's code: any failure is named, on one line
            raise MetricError(f"the run metric {key!r} failed: {type(exc).__name__}: {_one_line(str(exc))}",
                              key) from exc
        out[key] = _number(key, value)
    return out


def metric_block(result: Any, keys: Sequence[str] | None = None, *,
                 failures: list[MetricError] | None = None) -> dict[str, dict[str, Any]]:
    """``summary.json``'s ``metrics`` block: {key: {"value", "unit", "description"}}, the values those of
    :func:`user_metrics` (empty when the scenario lists no metric). Raises as it does -- unless
    ``failures`` is given: then a failing metric is kept in the block as ``{"value": None, "error": ...}``
    and its :class:`MetricError` appended there, so that a run's other outputs are not lost to it."""
    objects = metric_objects(metric_keys(result) if keys is None else keys)
    out: dict[str, dict[str, Any]] = {}
    for key, m in objects.items():
        entry: dict[str, Any] = {"unit": str(getattr(m, "unit", "") or ""),
                                 "description": str(getattr(m, "description", "") or "")}
        try:
            entry["value"] = user_metrics(result, metrics={key: m})[key]
        except MetricError as exc:
            if failures is None:
                raise
            failures.append(exc)
            entry.update(value=None, error=str(exc))
        out[key] = {"value": entry.pop("value"), **entry}
    return out
