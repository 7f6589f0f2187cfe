"""Result of a run: time-first arrays (never squeezed) and the resolved scenario; save/load; CSV; a long
pandas table (:meth:`Result.to_pandas`) beside the xarray Dataset; the
metrics of :mod:`vsform.core.metrics` applied to a result (:func:`formation_index`, :func:`tracking_error_norm`,
:func:`first_perturbation`).

A saved result carries a checksum of its content (:func:`content_checksum`, the attribute
``vsform_checksum``), verified by :func:`load_result`: a truncated, overwritten or bit-flipped file is
told as damaged (:class:`~vsform.errors.DamagedFileError`), never read as if it were the run."""

from __future__ import annotations

import hashlib
import json
import threading
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vsform.core.metrics import formation_index_of, position_error_norm
from vsform.errors import DamagedFileError, ScenarioError, short_repr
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
        ds.attrs["vsform_format"] = 1  # :meth:`save` makes it 2, with the checksum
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
        """Write the result as netCDF (through xarray), atomically (temporary file, flushed to the disk,
        then renamed), with the checksum of its content (:func:`content_checksum`) set last, as the
        attribute ``vsform_checksum`` (format 2)."""
        path = Path(path)
        ds = self.to_xarray()
        ds.attrs["vsform_format"] = CHECKSUM_FORMAT
        ds.attrs[CHECKSUM_ATTR] = content_checksum(ds)  # last: it covers everything above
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


CHECKSUM_ATTR = "vsform_checksum"
"""The netCDF attribute holding a saved result's checksum, ``sha256:<64 hex digits>``."""

CHECKSUM_FORMAT = 2
"""``vsform_format`` of results saved with a checksum (format 1, before it, has none)."""

_HASH_BLOCK = 1 << 23  # bytes of an array hashed at a time: memory bounded for large runs


def content_checksum(ds: Any) -> str:
    """The checksum of a result's content: SHA-256 over every variable and every global attribute of the
    Dataset (but ``vsform_checksum`` itself), as ``sha256:HEX``.

    Variables in name order, each as its name, its dimensions, its kind and shape, then its values: numbers
    as little-endian float64 (one NaN for every NaN: the netCDF fill value decodes to it) or int64, text as
    JSON (text that reads back as bytes counts as different). Attributes in name order, each as its name
    and its value in JSON. The form does not depend on how netCDF stores a type (int64 as int32, text as
    characters), so the checksum computed before writing is the one of the file read back, on any machine.
    """
    h = hashlib.sha256(b"vsform result content v1\0")

    def put(text: str) -> None:
        data = text.encode("utf-8")
        h.update(len(data).to_bytes(8, "little") + data)

    for name in sorted(map(str, ds.variables)):
        var = ds.variables[name]
        values = np.asarray(var.values)
        kind = {"f": "float", "i": "int", "u": "int", "b": "int"}.get(values.dtype.kind, "text")
        put(json.dumps([name, [str(d) for d in var.dims], kind, list(values.shape)]))
        if kind == "float":
            flat = values.reshape(-1)
            step = max(1, _HASH_BLOCK // 8)
            for start in range(0, flat.size, step):
                block = np.ascontiguousarray(flat[start:start + step], dtype="<f8")
                if np.isnan(block).any():
                    block = np.where(np.isnan(block), np.nan, block).astype("<f8")
                h.update(block.tobytes())
        elif kind == "int":
            h.update(np.ascontiguousarray(values.reshape(-1), dtype="<i8").tobytes())
        else:  # text; bytes (text netCDF did not decode) told apart from it
            put(json.dumps([f"b:{v.hex()}" if isinstance(v, bytes) else f"s:{v}" for v in values.reshape(-1).tolist()]))
    for key in sorted(map(str, ds.attrs)):
        if key != CHECKSUM_ATTR:
            put(json.dumps([key, _attr_value(ds.attrs[key])]))
    return "sha256:" + h.hexdigest()


def _attr_value(value: Any) -> Any:
    """An attribute as JSON-ready data, the same whether it was just set or read back from netCDF."""
    value = plain_data(value)
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, list) and len(value) == 1:  # netCDF keeps a number attribute as a 1-vector
        return value[0]
    return value


def load_result(path: str | Path) -> Result:
    """Read a result written by :meth:`Result.save`, verifying its checksum.

    A file saved with a checksum (``vsform_format`` 2) is read only if its content is the one written;
    a file of format 1 (before checksums) is read without that verification, its structure checked.

    Raises
    ------
    ScenarioError
        If there is no such file.
    DamagedFileError
        If the file cannot be read as a vsform result: truncated, overwritten, bit-flipped, failing its
        checksum, not netCDF, or not a result (one line: the file and what is wrong).
    """
    import xarray as xr  # heavy (pandas); on purpose here: only saving and loading need it

    path = Path(path)
    if not path.exists():
        raise ScenarioError(f"{path}: no such result file")
    if path.is_dir():
        raise ScenarioError(f"{path}: is a directory, not a result file")
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if head[:3] != b"CDF" or head[3:4] not in (b"\x01", b"\x02"):
        what = "it is empty" if not head else f"it starts with {head!r}, not the netCDF-3 signature b'CDF'"
        raise DamagedFileError(path, f"not a vsform result (netCDF-3) file: {what}")
    caught: list[warnings.WarningMessage] = []
    try:
        # read, not mapped (a file truncated while mapped is SIGBUS); a damaged header makes xarray warn too:
        # its warnings are said only if the file is sound
        with _held_warnings(caught), xr.open_dataset(path, engine=_engine(), mmap=False) as ds:
            ds.load()
            _verify(ds)
            result = _from_dataset(ds)
    except _DamageError as exc:
        raise DamagedFileError(path, str(exc)) from None
    except MemoryError:
        raise DamagedFileError(path, "its header declares arrays larger than this machine's memory (a damaged "
                                     "header, or a result too large to load here)") from None
    except Exception as exc:  # a parser fed a damaged file fails in any way (IndexError...): all are damage
        raise DamagedFileError(path, f"truncated or corrupt, it cannot be parsed as netCDF ({_short(exc)})") from None
    for w in caught:  # the file is sound: what xarray said while reading it is for the user
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return result


@contextmanager
def _held_warnings(caught: list[warnings.WarningMessage]) -> Iterator[None]:
    """Record the warnings of the block into ``caught`` (in the main thread only: ``catch_warnings`` changes
    the process's filters, which other threads would see)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            caught.extend(got)


class _DamageError(Exception):
    """What is wrong with a result file being read (:func:`load_result` names the file)."""


def _verify(ds: Any) -> None:
    """Compare the checksum a result was saved with to the one of what was read (format 2 needs one)."""
    stored = ds.attrs.get(CHECKSUM_ATTR)
    fmt = ds.attrs.get("vsform_format", 1)
    if stored is None:
        if _attr_value(fmt) != 1:
            raise _DamageError(f"its checksum ({CHECKSUM_ATTR}) is missing, and its vsform_format "
                          f"({_short(fmt)}) is not 1, the only one without")
        return  # format 1: written before checksums, read without this verification
    if not isinstance(stored, str) or content_checksum(ds) != stored:
        raise _DamageError("its content fails its checksum: the arrays or the metadata read are not "
                      "those written (truncated, overwritten or bit-flipped)")


def _from_dataset(ds: Any) -> Result:
    """:meth:`Result.from_xarray`, with the structure of the Dataset checked first (shapes, the law, the
    scenario and information as YAML mappings), so that a damaged file of format 1 is told as such."""
    for name in ("pose", "velocity", "desired", "desired_velocity", "error", "place", "robot_name"):
        if name not in ds.variables:
            raise _DamageError(f"not a vsform result: the variable {name!r} is missing")
    if "law" not in ds.attrs:
        raise _DamageError("not a vsform result: the attribute 'law' is missing")
    for key in ("scenario_yaml", "info_yaml"):
        text = ds.attrs.get(key, "{}")
        try:
            data = yaml.safe_load(text) if isinstance(text, str) else None
        except yaml.YAMLError as exc:
            raise _DamageError(f"its {key} attribute is not valid YAML ({_short(exc)})") from None
        if data is not None and not isinstance(data, dict):
            raise _DamageError(f"its {key} attribute is not a mapping")
    result = Result.from_xarray(ds)
    n_t, n = result.t.size, len(result.names)
    widths = {"pose": 3, "velocity": 2, "desired": 3, "desired_velocity": 2, "error": 3, "place": 2,
              "force": 2, "velocity_error": 2}
    for name, k in widths.items():
        a = getattr(result, name)
        if a is not None and a.shape != (n_t, n, k):
            raise _DamageError(f"not a vsform result: {name} has the shape {a.shape}, expected {(n_t, n, k)}")
    if result.law not in ("kinematic", "dynamic"):
        raise _DamageError(f"not a vsform result: its law is {short_repr(result.law)}")
    return result


def _short(exc: Any) -> str:
    """An exception (or a value) in a few words on one line: its type and the start of its message."""
    if isinstance(exc, BaseException):
        text = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    else:
        text = repr(exc)
    text = " ".join(text.split())
    return text if len(text) <= 120 else text[:117] + "..."


def _engine() -> str:
    return "scipy"


