"""A CDI data set file (``safehrc train dataset``) as the training reads it: the windows, their
labels, biases, groups and split, checked against the CDI contract on load."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from safehrc.codes import COLLISION, CONTACT, FREE
from safehrc.errors import ConfigError


# ---------------------------------------------------------------- data set
@dataclass(frozen=True)
class Dataset:
    """A loaded data set file (CDI contract) with its features."""

    path: str
    sha256: str
    windows: NDArray[np.float32]
    label: NDArray[np.int8]
    bias_ms: NDArray[np.int16]
    group: NDArray[np.int32]
    split: NDArray[np.int8]
    meta: dict[str, Any]
    hard: NDArray[np.int8] | None = None
    """1 for the hard free windows (``training.windows.hard_free``); None in older data sets."""
    run: NDArray[np.int32] | None = None
    """Each window's run index (``meta["runs"][i]``); None in older data sets."""

    @property
    def hard_free(self) -> NDArray[np.bool_]:
        if self.hard is None:
            return np.zeros(self.label.shape, dtype=bool)
        return (self.hard == 1) & (self.label == FREE)

    @property
    def window(self) -> int:
        return int(self.windows.shape[1])

    @property
    def n_joints(self) -> int:
        return int(self.windows.shape[2])

    @property
    def training_window(self) -> NDArray[np.bool_]:
        """b = l event windows and free windows (SPEC §3)."""
        return (self.label == FREE) | (self.bias_ms == self.window)

    @property
    def event(self) -> NDArray[np.bool_]:
        return self.label != FREE


def dataset_signal(meta: dict[str, Any]) -> str:
    """The signal a data set's windows were cut from: ``meta.signal`` (estimate | sensor); data
    sets that named it otherwise hold the observer's estimate."""
    signal = meta.get("signal")
    return signal if signal in ("estimate", "sensor") else "estimate"


def load_dataset(path: str | Path) -> Dataset:
    """Read and check a data set .npz (ConfigError: file, key, expected, got)."""
    name = str(path)
    if not Path(path).is_file():
        raise ConfigError(
            name, "", "an existing CDI data set (.npz, safehrc train dataset)", "no such file"
        )
    raw = Path(path).read_bytes()
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: np.asarray(data[k]) for k in data.files}
    except (OSError, ValueError) as exc:
        raise ConfigError(name, "", "a data set .npz without pickles", str(exc)) from None
    for key in ("windows", "label", "bias_ms", "group", "split", "meta"):
        if key not in arrays:
            raise ConfigError(name, key, "this array (CDI contract, data set file)", "missing")
    w = arrays["windows"]
    if w.ndim != 3 or w.shape[0] == 0:
        raise ConfigError(name, "windows", "an (N, L, n_joints) array", w.shape)
    n = w.shape[0]
    for key in ("label", "bias_ms", "group", "split", "hard", "run"):
        if key in arrays and arrays[key].shape != (n,):
            raise ConfigError(name, key, f"one entry per window ({n})", arrays[key].shape)
    try:
        meta = json.loads(str(arrays["meta"]))
    except json.JSONDecodeError as exc:
        raise ConfigError(name, "meta", "a JSON string", str(exc)) from None
    if not set(np.unique(arrays["label"]).tolist()) <= {COLLISION, CONTACT, FREE}:
        raise ConfigError(name, "label", "class codes 0, 1, 2", np.unique(arrays["label"]))
    if meta.get("window", w.shape[1]) != w.shape[1]:
        raise ConfigError(
            name, "meta.window", f"the windows' length {w.shape[1]}", meta.get("window")
        )
    ds = Dataset(
        path=name,
        sha256=hashlib.sha256(raw).hexdigest(),
        windows=w,
        label=arrays["label"].astype(np.int8),
        bias_ms=arrays["bias_ms"].astype(np.int16),
        group=arrays["group"].astype(np.int32),
        split=arrays["split"].astype(np.int8),
        meta=meta,
        hard=arrays["hard"].astype(np.int8) if "hard" in arrays else None,
        run=arrays["run"].astype(np.int32) if "run" in arrays else None,
    )
    for split, what in ((0, "train"), (1, "test")):
        present = set(np.unique(ds.label[ds.training_window & (ds.split == split)]).tolist())
        if present != {COLLISION, CONTACT, FREE}:
            raise ConfigError(
                name, "label", f"all three classes in the {what} split", sorted(present)
            )
    return ds
