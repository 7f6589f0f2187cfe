"""The ``leader_follower:`` scenario key (the baseline of Desai et al. 2001, :mod:`vsform.sim.baselines`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from pydantic import BaseModel, ConfigDict, Field

from vsform.config.resolve import leader_of

if TYPE_CHECKING:
    from vsform.config.scenario import Scenario

RobotRef = int | str


class LeaderFollower(BaseModel):
    """The leader-follower baseline (Desai et al. 2001, see :mod:`vsform.sim.baselines`) instead of the coupled law."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)

    leader: RobotRef = Field(1, description="the leader every robot follows, unless leaders says otherwise")
    leaders: list[RobotRef | None] | None = Field(
        None, description="each robot's leader, in robot order (null: a leader, which tracks its own trajectory); "
        "default: every robot follows leader",
    )
    k_l: float = Field(1.0, gt=0, description="gain of the separation l [1/s]")
    k_psi: float = Field(1.0, gt=0, description="gain of the bearing psi [1/s]")
    offset: float = Field(0.1, gt=0, description="distance d of the controlled point ahead of the axle [m]")
    predict: bool = Field(False, description="dead-reckon the leader's pose over the age of its message")


def check_leader_follower(sc: Scenario) -> None:
    """Cross-field rules of ``leader_follower`` (called by the Scenario validator)."""
    if sc.leader_follower is None:
        return
    if sc.law != "kinematic":
        raise ValueError(f"leader_follower: implemented for the kinematic law (16) only; got law: {sc.law}")
    if sc.tracking_only:
        raise ValueError("leader_follower: a baseline of its own; it cannot be combined with tracking_only: true")
    leader_of(sc)
