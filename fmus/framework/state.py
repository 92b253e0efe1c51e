"""Serialized FMU states as data: an explicit, versioned format (no pickle).

fmi2SerializeFMUstate of a PortSlave writes, and fmi2DeSerializeFMUstate
reads, exactly this (little-endian):

    offset  size  field
    0       8     magic b"HGFMUST\\0"
    8       2     format version (uint16, FORMAT = 1)
    10      2     reserved, 0
    12      4     payload length in bytes (uint32)
    16      32    SHA-256 of the payload
    48      n     payload: UTF-8 JSON object
                  {"model": class name, "guid": the FMU's GUID (or null),
                   "layout": SHA-256 of (class name, ports, state_names),
                   "ports": {port name: value}, "state": {state name: value}}

Every value is a tagged JSON array, so that the decoder builds nothing but
these types:

    ["f", "3ff0000000000000"]   float: its IEEE-754 binary64 bits, big-endian hex
                                (bit-exact, NaN payloads and -0.0 included)
    ["i", 3]                    int (|i| < 2**63)
    ["b", true]                 bool
    ["n"]                       None
    ["s", "text"]               str
    ["t", [v, ...]]             tuple
    ["l", [v, ...]]             list
    ["r", "module.Qualname", {"field": v, ...}]
                                a named record (NamedTuple); decoded only into a
                                record type the FMU allows (see PortSlave)

The header is checked first (magic, version, length, digest), then the JSON,
then every name and type against the FMU that reads it: a pickle, a zeroed,
truncated or foreign state is refused with one line saying why
(StateError), before any value of it reaches the FMU.
"""
from __future__ import annotations

import hashlib
import json
import math
import struct

MAGIC = b"HGFMUST\x00"
FORMAT = 1
HEADER = struct.Struct("<8sHHI32s")
MAX_PAYLOAD = 64 << 20  # bytes: far above any of our states (a few kB)
MAX_DEPTH = 32  # nesting of tuples/lists/records
INT_LIMIT = 1 << 63
_DOUBLE = struct.Struct(">d")


class StateError(ValueError):
    """A serialized state that is damaged, crafted or of another FMU."""


def is_record(value) -> bool:
    """A named record: a NamedTuple (tuple subclass with _fields and _make)."""
    return isinstance(value, tuple) and type(value) is not tuple \
        and hasattr(type(value), "_fields") and hasattr(type(value), "_make")


def record_name(kind: type) -> str:
    return f"{kind.__module__}.{kind.__qualname__}"


# ----- encoding ------------------------------------------------------------------------
def encode_value(value, where: str, depth: int = 0):
    """The tagged JSON form of value; StateError for a type outside the allow-list."""
    if depth > MAX_DEPTH:
        raise StateError(f"state {where} is nested deeper than {MAX_DEPTH}")
    kind = type(value)
    if kind is float:
        return ["f", _DOUBLE.pack(value).hex()]
    if kind is bool:
        return ["b", value]
    if kind is int:
        if not -INT_LIMIT < value < INT_LIMIT:
            raise StateError(f"state {where} = {value} is too large an integer")
        return ["i", value]
    if value is None:
        return ["n"]
    if kind is str:
        return ["s", value]
    if kind is tuple:
        return ["t", [encode_value(v, where, depth + 1) for v in value]]
    if kind is list:
        return ["l", [encode_value(v, where, depth + 1) for v in value]]
    if is_record(value):
        fields = {f: encode_value(v, f"{where}.{f}", depth + 1)
                  for f, v in zip(kind._fields, value)}
        return ["r", record_name(kind), fields]
    raise StateError(f"state {where} holds a {kind.__module__}.{kind.__qualname__}, which "
                     "the FMU state format does not store (floats, ints, bools, None, str, "
                     "tuples, lists, NamedTuples)")


def encode(model: str, guid: str | None, layout: str, ports: dict, state: dict) -> bytes:
    payload = json.dumps({
        "model": model, "guid": guid, "layout": layout,
        "ports": {n: encode_value(v, n) for n, v in ports.items()},
        "state": {n: encode_value(v, n) for n, v in state.items()},
    }, separators=(",", ":"), allow_nan=False).encode("utf-8")
    return HEADER.pack(MAGIC, FORMAT, 0, len(payload), hashlib.sha256(payload).digest()) \
        + payload


# ----- decoding ------------------------------------------------------------------------
def read_payload(data) -> dict:
    """The payload's JSON object after checking the header; StateError otherwise."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise StateError(f"the state is a {type(data).__name__}, not bytes")
    data = bytes(data)
    if not data:
        raise StateError("the state is empty (0 bytes)")
    if data[:len(MAGIC)] != MAGIC:
        what = "a Python pickle" if data[:1] == b"\x80" else \
            "zeroed" if not data.strip(b"\x00") else "damaged or of another format"
        raise StateError(f"the state does not start with {MAGIC[:7].decode()} "
                         f"(it is {what}): not a state this FMU wrote")
    if len(data) < HEADER.size:
        raise StateError(f"the state is {len(data)} bytes, shorter than its "
                         f"{HEADER.size}-byte header (truncated)")
    magic, version, _, length, digest = HEADER.unpack_from(data)
    if version != FORMAT:
        raise StateError(f"state format version {version} is not {FORMAT}")
    if length > MAX_PAYLOAD or len(data) - HEADER.size != length:
        raise StateError(f"the state's header announces {length} bytes of payload, "
                         f"{len(data) - HEADER.size} follow (truncated or damaged)")
    payload = data[HEADER.size:]
    if hashlib.sha256(payload).digest() != digest:
        raise StateError("the state's SHA-256 does not match its payload (damaged)")
    try:
        tree = json.loads(payload.decode("utf-8"), parse_constant=_no_constant)
    except (ValueError, RecursionError) as e:
        raise StateError(f"the state's payload is not valid JSON ({e})") from None
    if not isinstance(tree, dict) or set(tree) != {"model", "guid", "layout", "ports", "state"}:
        raise StateError("the state's payload lacks or adds top-level fields")
    for key in ("ports", "state"):
        if not isinstance(tree[key], dict):
            raise StateError(f"the state's {key} is not an object")
    return tree


def _no_constant(name):
    raise ValueError(f"{name} is not allowed")


def decode_value(node, where: str, records: dict[str, type], depth: int = 0):
    """The value of a tagged JSON node; only the allowed types are built."""
    if depth > MAX_DEPTH:
        raise StateError(f"state {where} is nested deeper than {MAX_DEPTH}")
    if not isinstance(node, list) or not node or not isinstance(node[0], str):
        raise StateError(f"state {where} is not a tagged value")
    tag, args = node[0], node[1:]
    if tag == "n" and not args:
        return None
    if len(args) == 1:
        (arg,) = args
        if tag == "f" and isinstance(arg, str) and len(arg) == 16:
            try:
                return _DOUBLE.unpack(bytes.fromhex(arg))[0]
            except ValueError:
                pass
        elif tag == "i" and type(arg) is int and -INT_LIMIT < arg < INT_LIMIT:
            return arg
        elif tag == "b" and type(arg) is bool:
            return arg
        elif tag == "s" and type(arg) is str:
            return arg
        elif tag in ("t", "l") and type(arg) is list:
            items = [decode_value(v, where, records, depth + 1) for v in arg]
            return tuple(items) if tag == "t" else items
    elif tag == "r" and len(args) == 2 and isinstance(args[0], str) \
            and isinstance(args[1], dict):
        name, fields = args
        kind = records.get(name)
        if kind is None:
            raise StateError(f"state {where} is a record {name!r}, which is not a record "
                             "type of this FMU's state")
        if list(fields) != list(kind._fields):
            raise StateError(f"state {where}: record {name} has the fields "
                             f"{', '.join(fields)}, not {', '.join(kind._fields)}")
        return kind._make(decode_value(v, f"{where}.{f}", records, depth + 1)
                          for f, v in fields.items())
    raise StateError(f"state {where} is a malformed {tag!r} value")


def layout_digest(model: str, ports, state_names) -> str:
    """SHA-256 over what the state's names and types depend on."""
    text = json.dumps([model, [[p.name, p.type, p.causality, p.variability] for p in ports],
                       list(state_names)], separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def check_port_value(name: str, type_name: str, value, causality: str | None = None) -> None:
    """A port's value of the right type; an input's or a parameter's Real finite (an
    output may be NaN or inf: the FMU computed it so and recomputes it)."""
    kind = type(value)
    ok = {"Real": kind is float or kind is int,
          "Integer": kind is int,
          "Boolean": kind is bool or (kind is int and value in (0, 1))}.get(type_name, False)
    if not ok:
        raise StateError(f"state port {name} holds a {kind.__name__}, not a {type_name}")
    if kind is float and causality in ("input", "parameter") and not math.isfinite(value):
        raise StateError(f"state port {name} (an {causality}) holds {value!r}, not a finite "
                         "number")


def check_finite(where: str, value) -> None:
    """Every float in value is finite (StateError naming the first that is not)."""
    pending = [(where, value)]
    while pending:
        where, value = pending.pop()
        if type(value) is float:
            if not math.isfinite(value):
                raise StateError(f"state {where} holds {value!r}, not a finite number")
        elif isinstance(value, (tuple, list)):
            fields = getattr(type(value), "_fields", None) if is_record(value) else None
            pending.extend((f"{where}.{fields[i]}" if fields else f"{where}[{i}]", v)
                           for i, v in reversed(list(enumerate(value))))


def shape_of(value):
    """What a restored value must look like where the FMU's own is value: None
    (anything: not computed yet), "bool", "number", "str", "list" (a list may
    grow), or (type, item shapes) for a tuple or a record (its type and length)."""
    kind = type(value)
    if value is None:
        return None
    if kind is bool:
        return "bool"
    if kind in (int, float):
        return "number"
    if kind is str:
        return "str"
    if kind is list:
        return "list"
    if isinstance(value, tuple):
        return (kind, tuple(shape_of(v) for v in value))
    return None


def check_shape(where: str, value, shape) -> None:
    """StateError unless value has the shape (shape_of) of the FMU's own value;
    None on either side is not compared."""
    if value is None or shape is None:
        return
    kind = type(value)
    if isinstance(shape, tuple):
        want, items = shape
        if kind is not want or len(value) != len(items):
            have = f"a {kind.__name__}" + (f" of {len(value)}" if isinstance(
                value, (tuple, list)) else "")
            raise StateError(f"state {where} is {have}, not a {want.__name__} of "
                             f"{len(items)} (misshapen)")
        fields = getattr(want, "_fields", None) if is_record(value) else None
        for i, (v, s) in enumerate(zip(value, items)):
            check_shape(f"{where}.{fields[i]}" if fields else f"{where}[{i}]", v, s)
        return
    ok = {"bool": kind is bool, "number": kind in (int, float), "str": kind is str,
          "list": kind is list}[shape]
    if not ok:
        want = {"bool": "a bool", "number": "a number", "str": "a str", "list": "a list"}[shape]
        raise StateError(f"state {where} is a {kind.__name__}, not {want} (misshapen)")
