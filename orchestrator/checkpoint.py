"""Whole-system checkpoints: the state of every FMU and of the master at one time.

A checkpoint is a zip file:

    checkpoint.json       time, step index, step, algorithm (name), parameter set,
                          parameters, --set values, components (GUIDs, FMU
                          SHA-256), each state's length and SHA-256
    arrays/<Type>.npy     the master's value arrays (outputs and inputs)
    states/<name>.bin     each FMU's serialized FMU state (fmi2SerializeFMUstate)

Resuming builds and initialises the same system, then overwrites every FMU's
state and the master's arrays and step index: the steps that follow compute
exactly what the uninterrupted run computed. Everything is checked first:
checkpoint.json's fields and types, that the run is the checkpoint's (FMUs,
parameters, algorithm, step, a time inside (start, stop)), every array's
shape and type (numpy without pickles) and every state's length and SHA-256:
a damaged file gives a one-line error naming it before any byte of it
reaches an FMU, and what an FMU refuses (a crafted state) is reported the same
way.
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import os
import stat
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .archive import digest
from .errors import CheckpointError, FMUCallError

FORMAT = 2
READ_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError,
               NotImplementedError)
NUMBER = (int, float)
# checkpoint.json: key -> the types its value may have
SCHEMA = {
    "format": int, "time": NUMBER, "step_index": int, "start": NUMBER, "step": NUMBER,
    "algorithm": str, "step_multiples": dict, "components": dict,
    "parameter_set": (str, type(None)), "parameters": dict, "overrides": dict,
    "watches": dict, "variables": dict, "states": dict,
}


def fmu_digest(path: Path) -> str | None:
    path = Path(path)
    return digest(path) if path.is_file() else None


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
        "algorithm": master.algorithm.name,
        "step_multiples": {n: s.step_multiple for n, s in master.slaves.items()},
        "components": {n: {"guid": s.interface.guid, "model": s.interface.model_name,
                           "sha256": fmu_digest(master.plan.components[n].fmu_path)}
                       for n, s in master.slaves.items()},
        "parameter_set": master.plan.parameter_set,
        "parameters": master.plan.parameters,
        "overrides": master.plan.overrides,
        "watches": {w.variable: w.last for w in master.watches},
        "variables": master.names,
    }
    states = {name: slave.get_state(master.time) for name, slave in master.slaves.items()}
    meta["states"] = {name: {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
                      for name, data in states.items()}
    tmp = path.with_name(path.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("checkpoint.json", json.dumps(meta, indent=2))
        for kind, array in master.arrays.items():
            buffer = io.BytesIO()
            np.save(buffer, array, allow_pickle=False)
            zf.writestr(f"arrays/{kind}.npy", buffer.getvalue())
        for name, data in states.items():
            zf.writestr(f"states/{name}.bin", data)
    tmp.replace(path)
    return path


def read_meta(path: Path) -> dict:
    """checkpoint.json, checked field by field (CheckpointError naming the file)."""
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except OSError:
        mode = None  # reported by ZipFile below
    if mode is not None and not stat.S_ISREG(mode):
        raise CheckpointError(f"checkpoint {path} is not a regular file")
    try:
        with zipfile.ZipFile(path) as zf:
            text = read_member(zf, path, "checkpoint.json", MAX_META)
    except FileNotFoundError:
        raise CheckpointError(f"checkpoint {path} not found") from None
    except READ_ERRORS as e:
        raise CheckpointError(f"not a checkpoint: {path} ({e})") from None
    try:
        meta = json.loads(text.decode("utf-8"))
    except (ValueError, RecursionError) as e:
        raise CheckpointError(f"checkpoint {path}: checkpoint.json is not valid JSON "
                              f"(cut short?): {e}") from None
    if not isinstance(meta, dict):
        raise CheckpointError(f"checkpoint {path}: checkpoint.json is not an object")
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {path}: format {meta.get('format')!r} is not "
                              f"{FORMAT} (written by another version)")
    for key, kinds in SCHEMA.items():
        if key not in meta:
            raise CheckpointError(f"checkpoint {path}: checkpoint.json lacks {key!r}")
        value = meta[key]
        if not isinstance(value, kinds) or (isinstance(value, bool) and kinds is not bool):
            raise CheckpointError(f"checkpoint {path}: {key!r} in checkpoint.json has the "
                                  f"wrong type ({type(value).__name__})")
    for key in ("time", "start", "step"):
        if not math.isfinite(meta[key]):
            raise CheckpointError(f"checkpoint {path}: {key} {meta[key]} is not finite")
    for name, entry in meta["components"].items():
        if not (isinstance(entry, dict) and isinstance(entry.get("guid"), str)):
            raise CheckpointError(f"checkpoint {path}: component {name!r} in checkpoint.json "
                                  "lacks its GUID")
    for name, entry in meta["states"].items():
        if not (isinstance(entry, dict) and type(entry.get("bytes")) is int
                and isinstance(entry.get("sha256"), str)):
            raise CheckpointError(f"checkpoint {path}: the state of {name!r} in "
                                  "checkpoint.json lacks its length or SHA-256")
    return meta


def flat(parameters: dict) -> dict:
    """{instance: {variable: v}} -> {"instance.variable": v}, as JSON gives it back."""
    out = {}
    for instance, values in json.loads(json.dumps(parameters)).items():
        if not isinstance(values, dict):
            return {instance: values}
        out.update({f"{instance}.{k}": v for k, v in values.items()})
    return out


def differences(theirs: dict, mine: dict, limit: int = 3) -> str:
    def show(values, key):
        return f"= {values[key]!r}" if key in values else "unset"

    keys = sorted(set(theirs) | set(mine), key=str)
    diff = [f"{k} {show(theirs, k)} in the checkpoint, {show(mine, k)} in this run"
            for k in keys if k not in theirs or k not in mine or theirs[k] != mine[k]]
    more = f" (and {len(diff) - limit} more)" if len(diff) > limit else ""
    return "; ".join(diff[:limit]) + more


def check_fits(master, meta: dict, path: Path | str = "") -> None:
    """Refuse a checkpoint of another system, FMU, parameter, step, algorithm or time."""
    where = f"checkpoint {path}: " if path else "checkpoint: "

    def refuse(message, component=None):
        raise CheckpointError(where + message, component)

    if meta.get("format") != FORMAT:
        refuse(f"format {meta.get('format')} is not {FORMAT}")
    theirs = meta["components"]
    if set(theirs) != set(master.slaves):
        refuse(f"components {sorted(theirs)} are not the system's {sorted(master.slaves)}")
    for name, slave in master.slaves.items():
        if theirs[name]["guid"] != slave.interface.guid:
            refuse("it is of another FMU (GUID differs)", name)
        mine = fmu_digest(master.plan.components[name].fmu_path)
        if theirs[name].get("sha256") != mine:
            refuse("it is of another FMU file (SHA-256 differs)", name)
    if meta["parameter_set"] != master.plan.parameter_set:
        refuse(f"it was taken with the parameter set {meta['parameter_set']!r}, this run "
               f"uses {master.plan.parameter_set!r}")
    if flat(meta["overrides"]) != flat(master.plan.overrides):
        refuse("it was taken with other --set parameters: "
               + differences(flat(meta["overrides"]), flat(master.plan.overrides)))
    if flat(meta["parameters"]) != flat(master.plan.parameters):
        refuse("it was taken with other parameters: "
               + differences(flat(meta["parameters"]), flat(master.plan.parameters)))
    for key, mine in (("step", master.h), ("start", master.start),
                      ("algorithm", master.algorithm.name)):
        if meta[key] != mine:
            refuse(f"{key} {meta[key]!r} differs from this run's {mine!r}")
    if meta["variables"] != master.names:
        refuse("it holds other variables than this run reads (a different record selection?)")
    multiples = {n: s.step_multiple for n, s in master.slaves.items()}
    if meta["step_multiples"] != multiples:
        refuse(f"step multiples {meta['step_multiples']} differ from {multiples}")
    k, time = meta["step_index"], meta["time"]
    if k < 0 or master.start + k * master.h != time:
        refuse(f"its time {time!r} is not its step {k} of {master.h!r} from {master.start!r}")
    stop = master.stop
    if not (master.start < time and (stop is None or time < stop)):
        refuse(f"its time {time!r} is outside this run ({master.start!r}, {stop!r})")
    if set(meta["states"]) != set(master.slaves):
        refuse(f"it holds the states of {sorted(meta['states'])}, not of "
               f"{sorted(master.slaves)}")


# Caps on a checkpoint's members (chosen): checkpoint.json holds names, parameters
# and digests (kB for a system of hundreds of variables), a state what an FMU
# serialized (fmus.framework.state caps ours far lower); the arrays: their own size.
MAX_META = 16 << 20     # bytes of checkpoint.json
MAX_MEMBER = 256 << 20  # bytes of one FMU state


def read_member(zf: zipfile.ZipFile, path: Path, name: str, limit: int | None = None) -> bytes:
    """A member's bytes; refused before decompressing if it declares more than
    limit, and while decompressing past limit (declared sizes can lie)."""
    limit = MAX_MEMBER if limit is None else limit
    try:
        size = zf.getinfo(name).file_size
        if size > limit:
            raise CheckpointError(f"checkpoint {path}: {name} is {size} bytes, more than the "
                                  f"{limit} it can be (damaged or crafted)")
        with zf.open(name) as f:
            data = f.read(limit + 1)
    except KeyError:
        raise CheckpointError(f"checkpoint {path}: it lacks {name}") from None
    except READ_ERRORS as e:
        raise CheckpointError(f"checkpoint {path}: {name} is damaged ({e})") from None
    if len(data) > limit:
        raise CheckpointError(f"checkpoint {path}: {name} unpacks to more than the {limit} "
                              "bytes it can be (damaged or crafted)")
    return data


def read_contents(master, path: Path, meta: dict) -> tuple[dict, dict]:
    """The arrays and the states, each checked against the system and checkpoint.json."""
    arrays, states = {}, {}
    try:
        zf = zipfile.ZipFile(path)
    except READ_ERRORS as e:
        raise CheckpointError(f"not a checkpoint: {path} ({e})") from None
    with zf:
        for kind, array in master.arrays.items():
            member = f"arrays/{kind}.npy"
            data = read_member(zf, path, member, array.nbytes + (1 << 16))
            try:
                saved = np.load(io.BytesIO(data), allow_pickle=False)
            except READ_ERRORS as e:
                raise CheckpointError(f"checkpoint {path}: {member} is not a .npy array "
                                      f"({e})") from None
            if not isinstance(saved, np.ndarray) or saved.shape != array.shape \
                    or saved.dtype != array.dtype:
                raise CheckpointError(f"checkpoint {path}: {member} does not fit this system "
                                      f"(shape or type differs)")
            check_finite_sources(master, path, member, kind, saved)
            arrays[kind] = saved
        for name in master.slaves:
            member = f"states/{name}.bin"
            data = read_member(zf, path, member)
            expected = meta["states"][name]
            if len(data) != expected["bytes"]:
                raise CheckpointError(f"checkpoint {path}: {member} is {len(data)} bytes, "
                                      f"checkpoint.json says {expected['bytes']} (truncated "
                                      "or damaged)", name)
            if hashlib.sha256(data).hexdigest() != expected["sha256"]:
                raise CheckpointError(f"checkpoint {path}: {member} does not match its "
                                      "SHA-256 in checkpoint.json (damaged)", name)
            states[name] = data
    return arrays, states


def check_finite_sources(master, path: Path, member: str, kind: str, saved) -> None:
    """The connected outputs in a saved array are finite: the next step passes each
    on to an FMU input, which would refuse it under the input's name. Other outputs
    may be NaN or inf as their FMU computed them (they are only recorded)."""
    if saved.dtype.kind != "f":
        return
    index = master.index[kind]
    for start in dict.fromkeys(c.start for c in master.plan.connections):
        i = index.get(start)
        if i is not None and not math.isfinite(saved[i]):
            component = start.partition(".")[0]
            raise CheckpointError(f"checkpoint {path}: {member} holds {start} = {float(saved[i])!r}, "
                                  "not a finite number (a connected output)", component)


def restore_checkpoint(master, path: Path) -> dict:
    """Overwrite an initialised master with the checkpoint's states."""
    path = Path(path)
    meta = read_meta(path)
    check_fits(master, meta, path)
    check_can_checkpoint(master)
    arrays, states = read_contents(master, path, meta)
    for kind, array in master.arrays.items():
        array[:] = arrays[kind]
    for name, slave in master.slaves.items():
        try:
            slave.set_state(states[name], meta["time"])
        except FMUCallError as e:
            raise CheckpointError(f"checkpoint {path}: the FMU refused states/{name}.bin: "
                                  f"{e.message}", name) from None
    master.k = meta["step_index"]
    master.events.clear()
    master.stopped_by = None
    for w in master.watches:
        w.last = bool(meta["watches"].get(w.variable, False))
    master.buffer.rows = 0
    master.buffer.append(master.time, master.recorded)
    return meta
