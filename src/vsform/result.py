"""Result of a run: time-first arrays (never squeezed) and the resolved scenario; save/load; CSV; a long
pandas table (:meth:`Result.to_pandas`) beside the xarray Dataset; the
metrics of :mod:`vsform.core.metrics` applied to a result (:func:`formation_index`, :func:`tracking_error_norm`,
:func:`first_perturbation`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vsform.core.metrics import formation_index_of, position_error_norm
from vsform.errors import ScenarioError
from vsform.io import atomic_path as atomic_path  # re-exported from their old home, for one release
from vsform.io import plain_data as plain_data
from vsform.io import umask as umask
from vsform.io import write_table as write_table


@dataclass(frozen=True)
class Result:
    """Everything recorded along a run, on the output time grid.

    Attributes
    ----------
    t : (n_t,) times [s]
    pose : (n_t, N, 3) poses (x, y, theta) [m, m, rad]; theta integrated, not wrapped
    velocity : (n_t, N, 2) (v, omega) [m/s, rad/s]: the inputs of (10) / the velocity states of (29)
    desired : (n_t, N, 3) desired poses (x_d, y_d, theta_d), Eq. (12)-(13)
    desired_velocity : (n_t, N, 2) (v_d, omega_d), Eq. (13)
    error : (n_t, N, 3) (xe, ye, thetae), Eq. (14)
    place : (n_t, N, 2) places p_i(t) in the VC frame [m]
    force : (n_t, N, 2) or None: (F, tau) of Eq. (36) [N, N m] (dynamic law)
    velocity_error : (n_t, N, 2) or None: (ve, omegae), Eq. (31) (dynamic law)
    names : robot names
    law : 'kinematic' or 'dynamic'
    scenario : the resolved scenario as plain data (re-running it reproduces the run)
    info : solver statistics and other metadata
    """

    t: np.ndarray
    pose: np.ndarray
    velocity: np.ndarray
    desired: np.ndarray
    desired_velocity: np.ndarray
    error: np.ndarray
    place: np.ndarray
    force: np.ndarray | None
    velocity_error: np.ndarray | None
    names: tuple[str, ...]
    law: str
    scenario: dict[str, Any] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_robots(self) -> int:
        return self.pose.shape[1]

    @property
    def n_t(self) -> int:
        return self.t.size

    def to_xarray(self) -> Any:
        """An ``xarray.Dataset`` with dims (time, robot, component)."""
        import xarray as xr  # heavy (pandas); on purpose here: only saving and loading need it

        coords = {"time": self.t, "robot": np.arange(1, self.n_robots + 1)}
        data = {
            "pose": (("time", "robot", "pose_component"), self.pose),
            "velocity": (("time", "robot", "velocity_component"), self.velocity),
            "desired": (("time", "robot", "pose_component"), self.desired),
            "desired_velocity": (("time", "robot", "velocity_component"), self.desired_velocity),
            "error": (("time", "robot", "error_component"), self.error),
            "place": (("time", "robot", "place_component"), self.place),
        }
        if self.force is not None:
            data["force"] = (("time", "robot", "force_component"), self.force)
        if self.velocity_error is not None:
            data["velocity_error"] = (("time", "robot", "velocity_component"), self.velocity_error)
        ds = xr.Dataset(data, coords=coords)
        ds = ds.assign_coords(
            pose_component=["x", "y", "theta"],
            velocity_component=["v", "omega"],
            error_component=["xe", "ye", "thetae"],
            place_component=["px", "py"],
            robot_name=("robot", list(self.names)),
        )
        if self.force is not None:
            ds = ds.assign_coords(force_component=["F", "tau"])
        ds.attrs["law"] = self.law
        ds.attrs["scenario_yaml"] = yaml.safe_dump(self.scenario, sort_keys=False)
        ds.attrs["info_yaml"] = yaml.safe_dump(plain_data(self.info), sort_keys=False)
        ds.attrs["vsform_format"] = 1
        return ds

    def quantities(self) -> dict[str, np.ndarray]:
        """Every recorded per-robot quantity as an (n_t, N) array, by the column name of
        :meth:`to_pandas` (x, y, theta, v, omega, x_d, y_d, theta_d, v_d, omega_d, xe, ye, thetae, px, py,
        and F, tau, ve, omegae where the run has them)."""
        out: dict[str, np.ndarray] = {}
        groups: list[tuple[np.ndarray | None, tuple[str, ...]]] = [
            (self.pose, ("x", "y", "theta")),
            (self.velocity, ("v", "omega")),
            (self.desired, ("x_d", "y_d", "theta_d")),
            (self.desired_velocity, ("v_d", "omega_d")),
            (self.error, ("xe", "ye", "thetae")),
            (self.place, ("px", "py")),
            (self.force, ("F", "tau")),
            (self.velocity_error, ("ve", "omegae")),
        ]
        for array, names in groups:
            if array is not None:
                for k, name in enumerate(names):
                    out[name] = array[..., k]
        return out

    def to_pandas(self) -> Any:
        """A long ``pandas.DataFrame``: one row per (time, robot), time-major, with the columns ``t`` [s],
        ``robot`` (its name), ``robot_number`` (1..N, as in trajectory.csv) and every recorded quantity of
        :meth:`quantities` (units as in the attributes of :class:`Result`). The formation index (43), one
        number per time, is :func:`formation_index`."""
        import pandas as pd  # heavy; on purpose here: only this export needs it

        n_t, n = self.n_t, self.n_robots
        columns: dict[str, Any] = {
            "t": np.repeat(self.t, n),
            "robot": pd.Categorical(np.tile(np.asarray(self.names, dtype=object), n_t),
                                    categories=list(dict.fromkeys(self.names))),
            "robot_number": np.tile(np.arange(1, n + 1), n_t),
        }
        columns.update({name: a.reshape(n_t * n) for name, a in self.quantities().items()})
        return pd.DataFrame(columns)

    @classmethod
    def from_xarray(cls, ds: Any) -> Result:
        def arr(name: str) -> np.ndarray | None:
            return np.asarray(ds[name].values, dtype=float) if name in ds else None

        names = tuple(str(n) for n in ds["robot_name"].values)
        return cls(
            t=np.asarray(ds["time"].values, dtype=float),
            pose=arr("pose"), velocity=arr("velocity"), desired=arr("desired"),  # type: ignore[arg-type]
            desired_velocity=arr("desired_velocity"), error=arr("error"), place=arr("place"),  # type: ignore[arg-type]
            force=arr("force"), velocity_error=arr("velocity_error"), names=names, law=str(ds.attrs["law"]),
            scenario=yaml.safe_load(ds.attrs.get("scenario_yaml", "{}")) or {},
            info=yaml.safe_load(ds.attrs.get("info_yaml", "{}")) or {},
        )

    def save(self, path: str | Path) -> Path:
        """Write the result as netCDF (through xarray), atomically (temporary file, then rename)."""
        path = Path(path)
        ds = self.to_xarray()
        with atomic_path(path) as tmp:
            ds.to_netcdf(tmp, engine=_engine())
        return path

    def trajectory_table(self) -> tuple[list[str], np.ndarray]:
        """Rows ``t,robot,x,y,theta,v,omega,xe,ye,thetae`` (robot 1..N), time-major."""
        n_t, n = self.n_t, self.n_robots
        cols = ["t", "robot", "x", "y", "theta", "v", "omega", "xe", "ye", "thetae"]
        table = np.empty((n_t, n, len(cols)))
        table[..., 0] = self.t[:, None]
        table[..., 1] = np.arange(1, n + 1)[None, :]
        table[..., 2:5] = self.pose
        table[..., 5:7] = self.velocity
        table[..., 7:10] = self.error
        return cols, table.reshape(n_t * n, len(cols))

    def write_csv(self, directory: str | Path) -> None:
        """Write ``trajectory.csv`` and ``index.csv`` (t, I of Eq. (43)) into ``directory``."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        cols, table = self.trajectory_table()
        write_table(directory / "trajectory.csv", cols, table, int_columns={1})
        write_table(directory / "index.csv", ["t", "I"], np.column_stack([self.t, formation_index(self)]))


def formation_index(result: Result) -> np.ndarray:
    """Formation geometry maintenance index, Eq. (43), of a run: (n_t,) [m^2]
    (:func:`vsform.core.metrics.formation_index_of` of its positions and places)."""
    return formation_index_of(result.pose[..., :2], result.place)


def tracking_error_norm(result: Result) -> np.ndarray:
    """Per-robot position error ||(xe, ye)|| of Eq. (14) of a run: (n_t, N) [m] (equal to ||r_d - r||)."""
    return position_error_norm(result.error)


def first_perturbation(result: Result) -> tuple[float, int]:
    """(time [s], 0-based robot) of the first perturbation of the run's scenario (robot by number or name)."""
    p = result.scenario["perturbations"][0]
    robot = p["robot"]
    return float(p["time"]), (robot - 1 if isinstance(robot, int) else list(result.names).index(robot))


def load_result(path: str | Path) -> Result:
    """Read a result written by :meth:`Result.save`."""
    import xarray as xr  # heavy (pandas); on purpose here: only saving and loading need it

    path = Path(path)
    if not path.exists():
        raise ScenarioError(f"{path}: no such result file")
    try:
        with xr.open_dataset(path, engine=_engine()) as ds:
            ds.load()
            return Result.from_xarray(ds)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ScenarioError(f"{path}: not a vsform result ({exc})") from None


def _engine() -> str:
    return "scipy"


