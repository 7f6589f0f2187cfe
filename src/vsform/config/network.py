"""The ``network:`` scenario keys (pydantic schemas) and their cross-field rules.

What the keys mean and how the channels behave: :mod:`vsform.sim.network` and docs/network.md.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Literal

from pydantic import Field, SerializerFunctionWrapHandler, model_serializer, model_validator

from vsform.config.model import Model
from vsform.config.resolve import directed_links, selected_pairs
from vsform.core.graph import TOPOLOGIES, topology_edges

if TYPE_CHECKING:
    from vsform.config.scenario import Scenario

TopologyName = Literal["none", "path", "ring", "complete", "star", "grid", "random_geometric"]
assert set(TopologyName.__args__) == set(TOPOLOGIES)  # type: ignore[attr-defined]
RobotRef = int | str
TimeoutPolicy = Literal["drop_both", "drop_one", "hold"]
_EPS = 1e-9


_Spec = Model


# ------------------------------------------------------------------------------------------------- schema
class GilbertElliott(_Spec):
    """Bursty loss (Gilbert-Elliott): a two-state Markov chain per link, advanced once per message.

    The chain starts in the good state. Stationary probability of the bad state
    pi_B = p_good_bad / (p_good_bad + p_bad_good); long-run loss rate pi_G loss_good + pi_B loss_bad;
    a bad spell lasts 1 / p_bad_good messages on average.
    """

    p_good_bad: float = Field(0.05, ge=0, le=1, description="probability of going from good to bad, per message")
    p_bad_good: float = Field(0.5, gt=0, le=1, description="probability of going from bad to good, per message")
    loss_good: float = Field(0.0, ge=0, le=1, description="loss probability in the good state")
    loss_bad: float = Field(1.0, ge=0, le=1, description="loss probability in the bad state")

    @property
    def stationary_bad(self) -> float:
        """pi_B, the long-run fraction of messages sent in the bad state."""
        return self.p_good_bad / (self.p_good_bad + self.p_bad_good)

    @property
    def loss_rate(self) -> float:
        """Long-run loss rate pi_G loss_good + pi_B loss_bad."""
        b = self.stationary_bad
        return (1.0 - b) * self.loss_good + b * self.loss_bad


class Channel(_Spec):
    """What one directed link does to a message: delay, jitter, loss."""

    delay: float = Field(0.0, ge=0, description="fixed delay of every message [s]")
    jitter: float = Field(0.0, ge=0, description="random extra delay: its bound (uniform) or mean (exponential) [s]")
    jitter_distribution: Literal["uniform", "exponential"] = Field(
        "uniform",
        description="distribution of the extra delay: uniform between 0 and jitter, or exponential of mean jitter",
    )
    loss: float = Field(0.0, ge=0, lt=1, description="probability that a message is lost (Bernoulli, independent)")
    burst: GilbertElliott | None = Field(None, description="bursty loss (Gilbert-Elliott) instead of loss")

    @model_validator(mode="after")
    def _one_loss_model(self) -> Channel:
        if self.burst is not None and self.loss > 0:
            raise ValueError(f"loss: give either loss (Bernoulli) or burst (Gilbert-Elliott), not both; got "
                             f"loss {self.loss:g} and a burst model")
        return self

    def channel(self) -> Channel:
        """The plain channel part of this model."""
        return Channel(**{k: getattr(self, k) for k in Channel.model_fields})


class _LinkSelector(_Spec):
    between: tuple[RobotRef, RobotRef] | None = Field(None, description="both directions between two robots")
    sender: RobotRef | None = Field(None, description="the sending robot of one directed link")
    receiver: RobotRef | None = Field(None, description="the receiving robot of one directed link")

    @model_validator(mode="after")
    def _one_form(self) -> _LinkSelector:
        directed = self.sender is not None or self.receiver is not None
        if (self.between is None) == (not directed) or (directed and (self.sender is None or self.receiver is None)):
            raise ValueError("expected either between: [i, j] (both directions) or sender: i and receiver: j")
        return self


class LinkChannel(Channel, _LinkSelector):
    """Channel of some links, overriding the network's defaults key by key (keys not given keep them)."""

    @model_serializer(mode="wrap")
    def _only_given(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        """Dump only the keys given: a key not given means "the network's value", and writing the
        class default instead would change the run when a resolved scenario is read back."""
        data = handler(self)
        return {k: v for k, v in data.items() if k in self.model_fields_set}


class LinkFailure(_LinkSelector):
    """A link down from ``start`` to ``end``: every message sent meanwhile is lost."""

    start: float = Field(ge=0, description="time the link goes down [s]")
    end: float | None = Field(None, description="time it recovers [s] (null: never)")

    @model_validator(mode="after")
    def _order(self) -> LinkFailure:
        if self.end is not None and self.end <= self.start:
            raise ValueError(f"end: expected a time after start {self.start:g} s; got {self.end:g}")
        return self


class GraphSwitch(_Spec):
    """From ``time`` on, the communication graph has these edges (until the next switch)."""

    time: float = Field(ge=0, description="time of the switch [s]")
    topology: TopologyName = Field("none", description="named topology over the robots in their order")
    edges: list[tuple[RobotRef, RobotRef]] = Field([], description="explicit edges [i, j] (added to the topology)")
    rows: int | None = Field(None, gt=0, description="grid topology: number of rows")
    radius: float = Field(0.3, gt=0, description="random_geometric: connection radius in the unit square")
    seed: int | None = Field(None, ge=0, description="random_geometric: seed (default: the scenario's seed)")
    center: RobotRef = Field(1, description="star topology: the hub robot")


class Network(Channel):
    """Communication between the robots (see :mod:`vsform.sim.network`). Needs ``sample_period``.

    The channel keys (delay, jitter, jitter_distribution, loss, burst) are the default of every
    directed link; ``links`` overrides them for some.
    """

    period: float | None = Field(None, gt=0, description="send period of every robot, a multiple of sample_period "
                                 "[s] (default: sample_period)")
    links: list[LinkChannel] = Field([], description="channels of particular links, overriding the defaults above")
    failures: list[LinkFailure] = Field([], description="scheduled link failures and recoveries")
    schedule: list[GraphSwitch] = Field([], description="switching topologies: the graph from each time on")
    timeout: float = Field(1.0, gt=0, description="a neighbour silent longer than this is timed out [s]")
    on_timeout: TimeoutPolicy = Field("drop_both", description="drop_both | drop_one | hold (see vsform.sim.network)")


def check_network(sc: Scenario) -> None:
    """Cross-field rules of ``network`` (called by the Scenario validator).

    Raises
    ------
    ValueError
        With the field path, the rule and the value received.
    """
    net = sc.network
    if net is None:
        return
    if sc.sample_period is None:
        raise ValueError("network: needs sample_period (messages are sent and used at the control instants); got none")
    h = float(sc.sample_period)
    if net.period is not None:
        m = round(net.period / h)
        if m < 1 or abs(m * h - net.period) > _EPS * max(1.0, net.period):
            raise ValueError(f"network.period: expected a whole multiple of sample_period {h:g} s; got {net.period:g}")
    for k, sw in enumerate(net.schedule):
        if sw.time > sc.duration:
            raise ValueError(f"network.schedule[{k + 1}].time: expected a time within the duration {sc.duration:g} s; "
                             f"got {sw.time:g}")
        m = round(sw.time / h)
        if abs(m * h - sw.time) > _EPS * max(1.0, sw.time):
            raise ValueError(f"network.schedule[{k + 1}].time: expected a control instant, a whole multiple of "
                             f"sample_period {h:g} s (the graph changes when the law runs); got {sw.time:g}")
        for m_, e in enumerate(sw.edges):
            i, j = (sc.robot_index(r, f"network.schedule[{k + 1}].edges[{m_ + 1}]") for r in e)
            if i == j:
                raise ValueError(f"network.schedule[{k + 1}].edges[{m_ + 1}]: an edge joins two different robots; "
                                 f"got robot {i + 1} twice")
        if sw.topology == "star":
            sc.robot_index(sw.center, f"network.schedule[{k + 1}].center")
        try:
            topology_edges(sw.topology, sc.n_robots, rows=sw.rows, radius=sw.radius,
                           seed=sw.seed if sw.seed is not None else sc.seed)
        except Exception as exc:  # the graph module's own message names the rule
            raise ValueError(f"network.schedule[{k + 1}]: {exc}") from None
    links = set(map(tuple, directed_links(sc).pairs().tolist()))
    for name, items in (("links", net.links), ("failures", net.failures)):
        for k, item in enumerate(items):
            for i, j in selected_pairs(sc, item, f"network.{name}[{k + 1}]"):
                if (i, j) not in links:
                    raise ValueError(f"network.{name}[{k + 1}]: no link from robot {i + 1} to robot {j + 1} (links "
                                     "join the neighbours of the graph, its schedule, or a leader and its followers)")
    for k, ch in [(0, net), *((k + 1, c) for k, c in enumerate(net.links))]:
        delay = ch.delay if k == 0 or "delay" in ch.model_fields_set else net.delay
        # A message is used at the first control instant at or after its arrival: its age then is the
        # delay rounded up to the control grid.
        used_at = math.ceil(delay / h - 1e-9) * h
        if net.on_timeout != "hold" and (delay >= net.timeout or used_at > net.timeout + _EPS):
            where = "network.timeout" if k == 0 else f"network.links[{k}].delay"
            raise ValueError(f"{where}: the timeout {net.timeout:g} s must exceed the link delay {delay:g} s, rounded "
                             f"up to the control grid ({used_at:g} s: a message is used at the first control instant "
                             "after it arrives), or every message would be stale when used; raise the timeout or use "
                             "on_timeout: hold")
        gap = used_at + (float(net.period) if net.period is not None else h) - h  # age of the latest message, at worst
        if net.on_timeout != "hold" and gap > net.timeout + _EPS:
            where = "network.timeout" if k == 0 else f"network.links[{k}]"
            raise ValueError(f"{where}: the timeout {net.timeout:g} s is shorter than the delay plus the send period "
                             f"less one sample ({gap:g} s): the coupling would drop between messages even without "
                             "loss; raise the timeout or use on_timeout: hold")


