"""Whole-system checkpoints: the state of every FMU and of the master at one time.

A checkpoint is a zip file:

    checkpoint.json       time, step index, step, algorithm, components (GUIDs)
    arrays/<Type>.npy     the master's value arrays (outputs and inputs)
    states/<name>.bin     each FMU's serialized FMU state (fmi2SerializeFMUstate)

Resuming builds and initialises the same system, then overwrites every FMU's
state and the master's arrays and step index: the steps that follow compute
exactly what the uninterrupted run computed.
"""
from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np

from .errors import CheckpointError

FORMAT = 1


def check_can_checkpoint(master) -> None:
    unable = [n for n, s in master.slaves.items() if not s.interface.can_serialize_state]
    if unable:
        raise CheckpointError("cannot checkpoint: canSerializeFMUstate is false for "
                              + ", ".join(unable), unable[0], time=master.time)


def save_checkpoint(master, path: Path) -> Path:
    check_can_checkpoint(master)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "format": FORMAT,
        "time": master.time,
        "step_index": master.k,
        "start": master.start,
        "step": master.h,
        "algorithm": master.algorithm,
        "step_multiples": {n: s.step_multiple for n, s in master.slaves.items()},
        "components": {n: {"guid": s.interface.guid, "model": s.interface.model_name}
                       for n, s in master.slaves.items()},
        "parameters": master.plan.parameters,
        "watches": {w.variable: w.last for w in master.watches},
        "variables": master.names,
    }
    tmp = path.with_name(path.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("checkpoint.json", json.dumps(meta, indent=2))
        for kind, array in master.arrays.items():
            buffer = io.BytesIO()
            np.save(buffer, array, allow_pickle=False)
            zf.writestr(f"arrays/{kind}.npy", buffer.getvalue())
        for name, slave in master.slaves.items():
            zf.writestr(f"states/{name}.bin", slave.get_state(master.time))
    tmp.replace(path)
    return path


def read_meta(path: Path) -> dict:
    try:
        with zipfile.ZipFile(path) as zf:
            return json.loads(zf.read("checkpoint.json"))
    except (FileNotFoundError, KeyError, zipfile.BadZipFile) as e:
        raise CheckpointError(f"not a checkpoint: {path} ({e})") from None


def check_fits(master, meta: dict) -> None:
    """Refuse a checkpoint of another system, step or algorithm."""
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint format {meta.get('format')} is not {FORMAT}")
    theirs = meta["components"]
    if set(theirs) != set(master.slaves):
        raise CheckpointError(f"checkpoint components {sorted(theirs)} are not the "
                              f"system's {sorted(master.slaves)}")
    for name, slave in master.slaves.items():
        if theirs[name]["guid"] != slave.interface.guid:
            raise CheckpointError("checkpoint is of another FMU (GUID differs)", name)
    for key, mine in (("step", master.h), ("start", master.start),
                      ("algorithm", master.algorithm)):
        if meta[key] != mine:
            raise CheckpointError(f"checkpoint {key} {meta[key]!r} differs from this run's "
                                  f"{mine!r}")
    if "variables" in meta and meta["variables"] != master.names:
        raise CheckpointError("checkpoint holds other variables than this run reads "
                              "(a different record selection?)")
    multiples = {n: s.step_multiple for n, s in master.slaves.items()}
    if meta["step_multiples"] != multiples:
        raise CheckpointError(f"checkpoint step multiples {meta['step_multiples']} differ "
                              f"from {multiples}")


def restore_checkpoint(master, path: Path) -> dict:
    """Overwrite an initialised master with the checkpoint's states."""
    path = Path(path)
    meta = read_meta(path)
    check_fits(master, meta)
    check_can_checkpoint(master)
    with zipfile.ZipFile(path) as zf:
        for kind, array in master.arrays.items():
            saved = np.load(io.BytesIO(zf.read(f"arrays/{kind}.npy")), allow_pickle=False)
            if saved.shape != array.shape or saved.dtype != array.dtype:
                raise CheckpointError(f"checkpoint {kind} values do not fit this system")
            array[:] = saved
        for name, slave in master.slaves.items():
            slave.set_state(zf.read(f"states/{name}.bin"), meta["time"])
    master.k = int(meta["step_index"])
    master.events.clear()
    master.stopped_by = None
    for w in master.watches:
        w.last = bool(meta.get("watches", {}).get(w.variable, False))
    master.buffer.rows = 0
    master.buffer.append(master.time, master.recorded)
    return meta
