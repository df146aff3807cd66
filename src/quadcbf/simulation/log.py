"""The flight log: every signal a metric or a plot needs, saved as one .npz file."""

from __future__ import annotations

import json
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit

from quadcbf.atomic_files import atomic_path
from quadcbf.control.geometric import REF_WIDTH
from quadcbf.dynamics.state import STATE_SIZE
from quadcbf.input_files import InputFileError, open_regular_file, size_text
from quadcbf.safety.kernel import N_FLAGS
from quadcbf.safety.obstacles import LEGACY_PACKED_WIDTH, PACKED_WIDTH
from quadcbf.scenarios.limits import MAX_LOG_BYTES

# Columns of FlightLog.command.
CMD_ROTOR_SPEEDS, CMD_THRUSTS, CMD_COLLECTIVE, CMD_MOMENTS, CMD_V_NOM, CMD_V_CMD, CMD_SLACK = 0, 4, 8, 9, 12, 15, 18
CMD_THRUSTS_NOM = 19
CMD_WIDTH = 23
LOG_ARRAYS = ("time_s", "state", "reference", "command", "barrier", "active", "flags", "filter_time_us", "obstacles")
"""The arrays every saved log has, beside its JSON ``meta``."""
OPTIONAL_ARRAYS = ("estimate", "wind", "obstacles_believed")
"""Arrays of logs from this version on; a log saved before them reads as a perfect, calm world."""
_READ_ERRORS = (ValueError, EOFError, OSError, KeyError, zipfile.BadZipFile, zlib.error, NotImplementedError)
"""What numpy and zipfile raise on a damaged archive (truncated, a flipped byte, a foreign format)."""


@njit(cache=True)
def write_command(row, rotor_cmd, thrusts, f, M, v_nom, v_cmd, slack, thrusts_nom):
    """Fill one FlightLog.command row (used by both flight loops)."""
    row[CMD_ROTOR_SPEEDS:CMD_ROTOR_SPEEDS + 4] = rotor_cmd
    row[CMD_THRUSTS:CMD_THRUSTS + 4] = thrusts
    row[CMD_COLLECTIVE] = f
    for a in range(3):  # M an array or a 3-tuple
        row[CMD_MOMENTS + a] = M[a]
    row[CMD_V_NOM:CMD_V_NOM + 3] = v_nom
    row[CMD_V_CMD:CMD_V_CMD + 3] = v_cmd
    row[CMD_SLACK] = slack
    row[CMD_THRUSTS_NOM:CMD_THRUSTS_NOM + 4] = thrusts_nom


@dataclass(eq=False)
class FlightLog:
    """Signals sampled at every control tick t_k (state before the command of that tick).

    time_s (n,); state (n, 22) (see dynamics/state.py); reference (n, 18) (control/geometric.py);
    command (n, CMD_WIDTH): rotor speed command (rad/s), rotor thrusts applied (N), collective (N),
    moments (N m), nominal and commanded velocity (m/s), QP slack, and the nominal controller's rotor
    thrusts (N) before a rotor-level filter (equal to the applied ones otherwise); barrier (n, m) h per obstacle
    (NaN without a filter, and at ticks where a plug-in filter returned no outcome);
    active (n, m) rows active at the solution; flags (n, 4) changed/infeasible/tie-break/inside;
    filter_time_us (n,) wall time of each filter call. ``meta`` holds names and settings.
    ``state`` is the truth; ``estimate`` (n, 22) what the controller and the filter saw (the state itself
    for a perfect estimator), ``wind`` (n, 3) the wind at the vehicle (world, m/s), ``obstacles`` the true
    obstacles and ``obstacles_believed`` where the filter thought they were.
    """

    time_s: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    command: np.ndarray
    barrier: np.ndarray
    active: np.ndarray
    flags: np.ndarray
    filter_time_us: np.ndarray
    obstacles: np.ndarray
    meta: dict = field(default_factory=dict)
    estimate: np.ndarray | None = None
    wind: np.ndarray | None = None
    obstacles_believed: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.estimate is None:
            self.estimate = self.state
        if self.wind is None:
            self.wind = np.zeros((len(self.time_s), 3))
        if self.obstacles_believed is None:
            self.obstacles_believed = self.obstacles

    @property
    def position(self) -> np.ndarray:
        return self.state[:, 0:3]

    @property
    def position_estimate(self) -> np.ndarray:
        return self.estimate[:, 0:3]

    @property
    def velocity(self) -> np.ndarray:
        return self.state[:, 3:6]

    @property
    def rotation(self) -> np.ndarray:
        return self.state[:, 6:15].reshape(-1, 3, 3)

    @property
    def v_nominal(self) -> np.ndarray:
        return self.command[:, CMD_V_NOM:CMD_V_NOM + 3]

    @property
    def v_commanded(self) -> np.ndarray:
        return self.command[:, CMD_V_CMD:CMD_V_CMD + 3]

    @property
    def thrusts(self) -> np.ndarray:
        """Rotor thrusts applied (N), (n, 4)."""
        return self.command[:, CMD_THRUSTS:CMD_THRUSTS + 4]

    @property
    def thrusts_nominal(self) -> np.ndarray | None:
        """The nominal controller's rotor thrusts (N), (n, 4); None for a log saved before they were logged."""
        if self.command.shape[1] < CMD_THRUSTS_NOM + 4:
            return None
        return self.command[:, CMD_THRUSTS_NOM:CMD_THRUSTS_NOM + 4]

    def save(self, path: str | Path) -> Path:
        """Write atomically (temporary file, then rename), so a crash never leaves half a file."""
        path = Path(path)
        arrays = {name: getattr(self, name) for name in (*LOG_ARRAYS, *OPTIONAL_ARRAYS)}
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez_compressed(fh, meta=np.array(json.dumps(self.meta, allow_nan=False)), **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> FlightLog:
        """Read a log written by ``save``; ValueError naming the file if it is not one.

        Only a regular file of at most limits.MAX_LOG_BYTES, unpacking to at most as many bytes, is read;
        a damaged or foreign file (empty, truncated, corrupted, another .npz, wrong shapes) is a
        ValueError ``"{path}: not a quadcbf flight log (...)"``. A missing or unreadable file is the
        OSError ``open`` would raise."""
        try:
            fh = open_regular_file(path, max_bytes=MAX_LOG_BYTES, what="flight log")
        except InputFileError as exc:
            raise ValueError(f"{path}: {exc.reason}") from None
        with fh:
            try:
                data = np.load(fh, allow_pickle=False)
            except _READ_ERRORS as exc:  # neither .npy nor .npz (numpy would need pickle to read it), or damaged
                raise ValueError(f"{path}: not a quadcbf flight log ({type(exc).__name__}: {exc})") from None
            if not isinstance(data, np.lib.npyio.NpzFile):
                raise ValueError(f"{path}: not a quadcbf flight log (a single .npy array, not an .npz archive)")
            with data:
                return cls._from_npz(path, data)

    @classmethod
    def _from_npz(cls, path: str | Path, data) -> FlightLog:
        """The log in an open .npz archive, every array and the meta checked (see ``load``)."""
        def refuse(why: str) -> ValueError:
            return ValueError(f"{path}: not a quadcbf flight log ({why})")

        missing = [name for name in ("meta", *LOG_ARRAYS) if name not in data.files]
        if missing:
            raise refuse(f"missing arrays: {', '.join(missing)}")
        unpacked = sum(info.file_size for info in data.zip.infolist())
        if unpacked > MAX_LOG_BYTES:
            raise ValueError(f"{path}: unpacks to {size_text(unpacked)}, more than the {size_text(MAX_LOG_BYTES)} "
                             f"a flight log may hold")
        try:
            arrays = {name: data[name] for name in LOG_ARRAYS}
            optional = {name: data[name] for name in OPTIONAL_ARRAYS if name in data.files}
            meta_text = str(data["meta"])
        except _READ_ERRORS as exc:
            raise refuse(f"{type(exc).__name__}: {exc}") from None
        try:
            meta = json.loads(meta_text)
        except json.JSONDecodeError as exc:
            raise refuse(f"meta is not JSON: {exc}") from None
        if not isinstance(meta, dict):
            raise refuse("meta is not a JSON object")
        problem = _shape_problem(arrays | optional)
        if problem:
            raise refuse(problem)
        return cls(meta=meta, **arrays, **optional)


def _shape_problem(arrays: dict[str, np.ndarray]) -> str | None:
    """What is wrong with the shapes or types of a loaded log's arrays, or None."""
    for name, arr in arrays.items():
        if arr.dtype.kind not in "biuf":
            return f"{name} holds {arr.dtype} values, not numbers"
    n = arrays["time_s"].shape[0] if arrays["time_s"].ndim == 1 else -1
    m = arrays["obstacles"].shape[0] if arrays["obstacles"].ndim == 2 else -1
    expected = {"time_s": (n,), "state": (n, STATE_SIZE), "reference": (n, REF_WIDTH), "barrier": (n, m),
                "active": (n, m), "flags": (n, N_FLAGS), "filter_time_us": (n,), "estimate": (n, STATE_SIZE),
                "wind": (n, 3), "obstacles_believed": arrays["obstacles"].shape}
    if n < 1:
        return f"time_s has shape {arrays['time_s'].shape}, expected (ticks,) with at least one tick"
    for name, shape in expected.items():
        if name in arrays and arrays[name].shape != shape:
            return f"{name} has shape {arrays[name].shape}, expected {shape}"
    if m < 0 or arrays["obstacles"].shape[1] < LEGACY_PACKED_WIDTH:
        return f"obstacles has shape {arrays['obstacles'].shape}, expected (obstacles, {PACKED_WIDTH})"
    command = arrays["command"]
    if command.ndim != 2 or command.shape[0] != n or command.shape[1] not in (CMD_THRUSTS_NOM, CMD_WIDTH):
        return f"command has shape {command.shape}, expected ({n}, {CMD_WIDTH})"
    return None
