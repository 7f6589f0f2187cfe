"""Result of a run: time-first arrays (never squeezed) and the resolved scenario; save/load; CSV; a long
pandas table (:meth:`Result.to_pandas`) beside the xarray Dataset; the
metrics of :mod:`vsform.core.metrics` applied to a result (:func:`formation_index`, :func:`tracking_error_norm`,
:func:`first_perturbation`).

A saved result carries a checksum of its content (:func:`content_checksum`, the attribute
``vsform_checksum``), verified by :func:`load_result`: a truncated, overwritten or bit-flipped file is
told as damaged (:class:`~vsform.errors.DamagedFileError`), never read as if it were the run.

Writing is streamed: :meth:`Result.save` writes netCDF-3 itself, variable by variable in blocks of time
samples (never a second copy of an array), and :meth:`Result.write_csv` formats ``trajectory.csv`` a block of
rows at a time, so that a run of 10^5 robots is written in the memory its result already holds
(docs/large-formations.md). The formation indices of a run are computed once (:func:`run_index`) and
passed to what shows them."""

from __future__ import annotations

import hashlib
import json
import math
import struct
import threading
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vsform.core.metrics import (
    EDGE_INDEX_FROM,
    edge_formation_index_of,
    formation_index_of,
    pair_count,
    position_error_norm,
)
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
        """Write the result as netCDF-3 (64-bit offsets, the file xarray's scipy engine writes and reads),
        atomically (temporary file, flushed to the disk, then renamed), with the checksum of its content
        (:func:`content_checksum`) set last, as the attribute ``vsform_checksum`` (format 2).

        Streamed: the arrays go to the file in blocks of time samples (:data:`WRITE_BLOCK` bytes at a time),
        so saving needs no copy of the result (xarray's own writer holds a big-endian copy of every array
        until the file is closed); ``xarray.open_dataset`` reads the file as the Dataset of :meth:`to_xarray`."""
        path = Path(path)
        ds = self.to_xarray()
        ds.attrs["vsform_format"] = CHECKSUM_FORMAT
        ds.attrs[CHECKSUM_ATTR] = content_checksum(ds)  # last: it covers everything above
        with atomic_path(path) as tmp:
            write_netcdf3(ds, tmp)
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

    def write_csv(self, directory: str | Path, index: RunIndex | None = None) -> None:
        """Write ``trajectory.csv`` (the rows of :meth:`trajectory_table`) and ``index.csv`` into ``directory``.

        ``index.csv``: ``t,I`` (I of Eq. (43)); with ``index`` (:func:`run_index`, computed once for the run)
        its columns are ``t``, then ``I`` where (43) was computed and ``I_E`` (the index over the graph's
        edges) where that was. ``trajectory.csv`` is formatted a block of rows at a time (the numbers of
        :func:`vsform.io.write_table`, byte for byte), never the whole table at once."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        self._write_trajectory(directory / "trajectory.csv")
        index = index if index is not None else RunIndex(formation_index(self), None)
        cols, values = ["t"], [self.t]
        for name, series in (("I", index.full), ("I_E", index.edges)):
            if series is not None:
                cols.append(name)
                values.append(series)
        write_table(directory / "index.csv", cols, np.column_stack(values))

    def _write_trajectory(self, path: Path, block_rows: int = 65536) -> None:
        """``trajectory.csv``, streamed: blocks of at most ``block_rows`` rows (whole time samples, or a
        range of robots of one sample when a sample has more rows), each formatted column by column (``repr``
        of every float: the shortest round trip) and written."""
        cols = ["t", "robot", "x", "y", "theta", "v", "omega", "xe", "ye", "thetae"]
        n_t, n = self.n_t, self.n_robots
        per, width = (max(1, block_rows // max(n, 1)), n) if n <= block_rows else (1, block_rows)
        with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as f:
            f.write(",".join(cols) + "\n")
            for a in range(0, n_t, per):
                b = min(n_t, a + per)
                for lo in range(0, n, width):
                    hi = min(n, lo + width)
                    robots = [str(k) for k in range(lo + 1, hi + 1)]
                    columns: list[list[str]] = [
                        [text for text in _float_texts(self.t[a:b]) for _ in range(hi - lo)], robots * (b - a)]
                    for array, k in ((self.pose, 3), (self.velocity, 2), (self.error, 3)):
                        for c in range(k):
                            columns.append(_float_texts(array[a:b, lo:hi, c].reshape(-1)))
                    f.write("\n".join(map(",".join, zip(*columns, strict=True))) + "\n")


def _float_texts(values: np.ndarray) -> list[str]:
    """``repr`` of every value as a Python float (:func:`vsform.io.float_text`), in one call over the list."""
    values = np.asarray(values, dtype=float).reshape(-1)
    if values.size == 0:
        return []
    return repr(values.tolist())[1:-1].split(", ")


FULL_INDEX_MAX_PAIR_SAMPLES = 5 * 10**8
"""From :data:`vsform.core.metrics.EDGE_INDEX_FROM` robots on, (43) is computed beside the edge index only
while the run has at most this many (sample, pair) values, n_t N(N-1)/2 (about 2 s with the compiled kernel,
30 s with numpy; :func:`vsform.core.metrics.index_seconds`); a larger run reports the edge index alone."""


@dataclass(frozen=True)
class RunIndex:
    """The formation indices of one run, computed once (:func:`run_index`) and passed to everything that shows
    them (summary.json, index.csv, the index figure, the console line).

    Attributes
    ----------
    full : (n_t,) I(t) of Eq. (43) [m^2], or None where it was not computed (a large run, see
        :data:`FULL_INDEX_MAX_PAIR_SAMPLES`)
    edges : (n_t,) I_E(t), the index over the graph's edges
        (:func:`vsform.core.metrics.edge_formation_index_of`) [m^2], or None below
        :data:`vsform.core.metrics.EDGE_INDEX_FROM` robots
    n_edges : the graph's undirected edges I_E runs over (0 without ``edges``)
    """

    full: np.ndarray | None
    edges: np.ndarray | None
    n_edges: int = 0

    @property
    def shown(self) -> tuple[str, np.ndarray]:
        """(symbol, values) of the index a one-line summary shows: I_E where it was computed, else I (43)."""
        if self.edges is not None:
            return "I_E", self.edges
        assert self.full is not None
        return "I", self.full


def run_index(result: Result, edges: np.ndarray | None = None) -> RunIndex:
    """The formation indices of a run, each computed once: (43) below
    :data:`vsform.core.metrics.EDGE_INDEX_FROM` robots; from there on, given the graph's ``edges`` ((E, 2)
    0-based), the edge index I_E, and (43) beside it while it is cheap (:data:`FULL_INDEX_MAX_PAIR_SAMPLES`)."""
    n, n_t = result.n_robots, result.n_t
    large = edges is not None and n >= EDGE_INDEX_FROM
    full = None
    if not large or pair_count(n) * n_t <= FULL_INDEX_MAX_PAIR_SAMPLES:
        full = formation_index_of(result.pose[..., :2], result.place)
    if not large:
        return RunIndex(full, None)
    assert edges is not None
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    series = edge_formation_index_of(result.pose[..., :2], result.place, e)
    return RunIndex(full, series, int(len(np.unique(np.sort(e, axis=1), axis=0))) if len(e) else 0)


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


# ------------------------------------------------------------------------------------------- netCDF-3 writer
# The classic format with 64-bit offsets (CDF-2), written directly so that the arrays can be streamed: a
# header (dimensions, global attributes, variables with their attributes, types, sizes and offsets), then
# each variable's values, big-endian, padded to 4 bytes. The encoding is xarray's own for netCDF-3 (what
# ``to_netcdf(engine="scipy")`` writes): float64 as doubles with ``_FillValue`` NaN, integers as int32,
# text as characters over a ``string<n>`` dimension with ``_Encoding: utf-8``, and the non-dimension
# coordinates named in each data variable's ``coordinates`` attribute; xarray reads it back as the Dataset.

WRITE_BLOCK = 1 << 23
"""Bytes of an array converted and written at a time by :meth:`Result.save`."""

_NC_DIMENSION, _NC_VARIABLE, _NC_ATTRIBUTE = 10, 11, 12
_NC_CHAR, _NC_INT, _NC_DOUBLE = 2, 4, 6
_INT32 = (-(2**31), 2**31 - 1)
_VSIZE_MAX = 2**32 - 4


def _pad(n: int) -> bytes:
    return b"\0" * (-n % 4)


def _nc_name(name: str) -> bytes:
    data = name.encode("utf-8")
    return struct.pack(">i", len(data)) + data + _pad(len(data))


def _nc_attribute(name: str, value: Any) -> bytes:
    value = plain_data(value)
    if isinstance(value, list) and len(value) == 1:
        value = value[0]
    if isinstance(value, str | bytes):
        data = value.encode("utf-8") if isinstance(value, str) else value
        kind, count = _NC_CHAR, len(data)
    elif isinstance(value, bool | int):
        if not _INT32[0] <= int(value) <= _INT32[1]:
            raise ValueError(f"netCDF-3 attribute {name!r}: {value} does not fit in an int32")
        data, kind, count = struct.pack(">i", int(value)), _NC_INT, 1
    elif isinstance(value, float):
        data, kind, count = struct.pack(">d", value), _NC_DOUBLE, 1
    else:
        raise ValueError(f"netCDF-3 attribute {name!r}: cannot write a {type(value).__name__}")
    return _nc_name(name) + struct.pack(">ii", kind, count) + data + _pad(len(data))


def _nc_attributes(attrs: dict[str, Any]) -> bytes:
    if not attrs:
        return struct.pack(">ii", 0, 0)
    return struct.pack(">ii", _NC_ATTRIBUTE, len(attrs)) + b"".join(_nc_attribute(k, v) for k, v in attrs.items())


@dataclass
class _NcVariable:
    name: str
    dims: tuple[str, ...]
    kind: int
    values: np.ndarray  # float64, int32 or S1, in the shape of ``dims``
    attrs: dict[str, Any]

    @property
    def nbytes(self) -> int:
        return int(math.prod(self.values.shape)) * {_NC_CHAR: 1, _NC_INT: 4, _NC_DOUBLE: 8}[self.kind]


def _nc_variables(ds: Any) -> tuple[dict[str, int], list[_NcVariable]]:
    """The dimensions and the variables of a Dataset, encoded for netCDF-3 as xarray encodes them."""
    dims: dict[str, int] = {}
    out: list[_NcVariable] = []
    nondim = [str(c) for c in ds.coords if c not in ds.dims]
    for name in ds.variables:
        var = ds.variables[name]
        values = np.asarray(var.values)
        vdims = tuple(str(d) for d in var.dims)
        attrs: dict[str, Any] = {}
        if values.dtype.kind == "f":
            kind = _NC_DOUBLE
            values = values.astype(np.float64, copy=False)
            attrs["_FillValue"] = float("nan")
        elif values.dtype.kind in "iub":
            kind = _NC_INT
            if values.size and (values.min() < _INT32[0] or values.max() > _INT32[1]):
                raise ValueError(f"netCDF-3 variable {name!r}: values do not fit in int32")
            values = values.astype(np.int32)
        elif values.dtype.kind in "USO":
            kind = _NC_CHAR
            raw = [v if isinstance(v, bytes) else str(v).encode("utf-8") for v in values.reshape(-1).tolist()]
            width = max([1, *map(len, raw)])
            values = np.array(raw, dtype=f"S{width}").reshape(values.shape).view("S1").reshape(*values.shape, width)
            vdims = (*vdims, f"string{width}")
            attrs["_Encoding"] = "utf-8"
        else:
            raise ValueError(f"netCDF-3 variable {name!r}: cannot write values of dtype {values.dtype}")
        if str(name) not in ds.coords:
            names = [c for c in nondim if set(ds.variables[c].dims) <= set(var.dims)]
            if names:
                attrs["coordinates"] = " ".join(names)
        for d, size in zip(vdims, values.shape, strict=True):
            if dims.setdefault(d, int(size)) != int(size):
                raise ValueError(f"netCDF-3 dimension {d!r}: sizes {dims[d]} and {size}")
        out.append(_NcVariable(str(name), vdims, kind, values, attrs))
    return dims, out


def write_netcdf3(ds: Any, path: str | Path) -> None:
    """Write an xarray Dataset as a netCDF-3 file (64-bit offsets) that ``xarray.open_dataset`` reads back as
    the same Dataset, the arrays streamed in blocks of :data:`WRITE_BLOCK` bytes (see the comment above)."""
    dims, variables = _nc_variables(ds)
    index = {d: k for k, d in enumerate(dims)}
    for v in variables:
        if v.nbytes > _VSIZE_MAX:
            raise ValueError(f"netCDF-3 variable {v.name!r}: {v.nbytes} bytes, more than netCDF-3 allows a variable "
                             f"({_VSIZE_MAX} bytes)")
    head = b"CDF\x02" + struct.pack(">i", 0)
    head += (struct.pack(">ii", _NC_DIMENSION, len(dims)) + b"".join(_nc_name(d) + struct.pack(">i", n)
                                                                     for d, n in dims.items())
             if dims else struct.pack(">ii", 0, 0))
    head += _nc_attributes({str(k): v for k, v in ds.attrs.items()})
    parts = []
    for v in variables:
        parts.append(_nc_name(v.name) + struct.pack(">i", len(v.dims)) + b"".join(struct.pack(">i", index[d])
                                                                                  for d in v.dims)
                     + _nc_attributes(v.attrs) + struct.pack(">ii", v.kind, v.nbytes + len(_pad(v.nbytes))))
    size = len(head) + 8 + sum(len(p) + 8 for p in parts)  # each begin: 8 bytes (64-bit offsets)
    body = []
    for p, v in zip(parts, variables, strict=True):
        body.append(p + struct.pack(">q", size))
        size += v.nbytes + len(_pad(v.nbytes))
    with open(path, "wb") as f:
        f.write(head + (struct.pack(">ii", _NC_VARIABLE, len(variables)) if variables else struct.pack(">ii", 0, 0)))
        f.write(b"".join(body))
        for v in variables:
            values = v.values
            big = {_NC_DOUBLE: ">f8", _NC_INT: ">i4", _NC_CHAR: "S1"}[v.kind]
            rows = values.reshape(values.shape[0], -1) if values.ndim else values.reshape(1, 1)
            per = max(1, WRITE_BLOCK // max(1, rows.shape[1] * rows.itemsize))
            for a in range(0, rows.shape[0], per):
                f.write(np.ascontiguousarray(rows[a:a + per], dtype=big).tobytes())
            f.write(_pad(v.nbytes))


