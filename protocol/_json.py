"""JSON plumbing shared by every control message of the protocol.

Every JSON message is an object with an integer ``"version"``; decoders here
turn anything else (bytes that are not UTF-8, not JSON, NaN/Infinity, a wrong
type, a missing field, an unknown version, an oversized payload) into a
:class:`meshdmp.errors.ProtocolError` whose message names the message and the
field, so a server can send it back as a structured error.
"""

from __future__ import annotations

import json
import math
from typing import Any

from meshdmp.errors import MessageTooLargeError, ProtocolError, UnsupportedVersionError

#: the protocol version spoken by this package (``"version"`` of every message)
PROTOCOL_VERSION = 1

#: largest JSON control message accepted anywhere, bytes (requests have their own limits)
MAX_JSON_BYTES = 16 * 1024 * 1024
#: largest magnitude of an array entry (coordinates in m, times in s): beyond it squared
#: distances lose all precision or overflow, and no workpiece is that large
MAX_ABS_VALUE = 1e6

_MISSING = object()

#: JSON kind -> (exact Python type, description); bool is not an int here
_KINDS = {"int": (int, "an integer"), "str": (str, "a string"), "bool": (bool, "true or false"),
          "dict": (dict, "an object"), "list": (list, "an array")}


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not valid JSON (send finite numbers only)")


def dumps(obj: dict[str, Any]) -> bytes:
    """Encode a message as compact UTF-8 JSON (NaN/Infinity refused).

    Raises
    ------
    ProtocolError
        If the message holds a non-finite float or a value JSON cannot carry.
    """
    try:
        return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode("utf-8")
    except (TypeError, ValueError) as exc:
        raise ProtocolError(f"cannot encode message as JSON: {exc}") from None


def loads(payload: bytes | bytearray | memoryview | str, *, what: str,
          max_bytes: int = MAX_JSON_BYTES) -> dict[str, Any]:
    """Decode one JSON message and check its ``"version"``.

    Parameters
    ----------
    payload : bytes or str
        The zenoh payload.
    what : str
        Name of the message, used in error messages (e.g. ``"stream header"``).
    max_bytes : int
        Size limit; larger payloads are refused before parsing.

    Returns
    -------
    dict
        The decoded object; ``"version"`` equals :data:`PROTOCOL_VERSION`.
    """
    if isinstance(payload, str):
        payload = payload.encode("utf-8")
    size = len(payload)
    if size > max_bytes:
        raise MessageTooLargeError(
            f"{what}: payload is {size} bytes, over the limit of {max_bytes} bytes; "
            "send less data per message (e.g. a shorter demonstration or duration)")
    try:
        text = bytes(payload).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ProtocolError(f"{what}: payload is not UTF-8 text ({exc.reason} at byte "
                            f"{exc.start}); send a UTF-8 JSON object") from None
    try:
        obj = json.loads(text, parse_constant=_refuse_constant)
    except RecursionError:
        raise ProtocolError(f"{what}: JSON nested too deeply") from None
    except ValueError as exc:
        raise ProtocolError(f"{what}: payload is not valid JSON: {exc}") from None
    if not isinstance(obj, dict):
        raise ProtocolError(f"{what}: expected a JSON object, got {type(obj).__name__}")
    check_version(obj, what=what)
    return obj


def check_version(obj: dict[str, Any], *, what: str) -> None:
    """Refuse a message whose ``"version"`` is missing, not an integer, or unknown."""
    if "version" not in obj:
        raise ProtocolError(f"{what}: field 'version' is missing; every message carries "
                            f'"version": {PROTOCOL_VERSION}')
    version = obj["version"]
    if type(version) is not int:
        raise ProtocolError(f"{what}: field 'version' must be an integer, got "
                            f"{type(version).__name__}")
    if version != PROTOCOL_VERSION:
        raise UnsupportedVersionError(f"{what}: unsupported protocol version {version}; this side "
                            f"speaks version {PROTOCOL_VERSION}")


def check_fields(obj: dict[str, Any], allowed: set[str] | frozenset[str], *, what: str) -> None:
    """Refuse unknown fields (catches typos such as ``"duraton"`` in requests)."""
    unknown = sorted(set(obj) - set(allowed))
    if unknown:
        raise ProtocolError(f"{what}: unknown field(s) {', '.join(map(repr, unknown))}; "
                            f"allowed: {', '.join(sorted(allowed))}")


def get(obj: dict[str, Any], name: str, kind: str, *, what: str, default: Any = _MISSING,
        minimum: float | None = None, maximum: float | None = None,
        max_len: int | None = None) -> Any:
    """Fetch and type-check one field of a decoded message.

    Parameters
    ----------
    kind : {"int", "number", "str", "bool", "dict", "list", "any"}
        Expected JSON type; ``"number"`` accepts int or float (finite), returned as float.
    default
        Returned when the field is absent (or ``null``); without it the field is required.
    minimum, maximum : float, optional
        Inclusive bounds for numbers.
    max_len : int, optional
        Upper bound on the length of strings and lists.
    """
    value = obj.get(name)
    if value is None:
        if default is _MISSING:
            raise ProtocolError(f"{what}: field {name!r} is missing")
        return default
    if kind == "number":
        if type(value) not in (int, float):
            raise ProtocolError(f"{what}: field {name!r} must be a number, "
                                f"got {type(value).__name__}")
        try:
            value = float(value)
        except OverflowError:  # an integer beyond the float range
            raise ProtocolError(f"{what}: field {name!r} is too large for a 64-bit "
                                "float") from None
        if not math.isfinite(value):
            raise ProtocolError(f"{what}: field {name!r} must be finite")
    elif kind != "any":
        expected, label = _KINDS[kind]
        if type(value) is not expected:
            raise ProtocolError(f"{what}: field {name!r} must be {label}, "
                                f"got {type(value).__name__}")
    if minimum is not None and value < minimum:
        raise ProtocolError(f"{what}: field {name!r} = {value} is below the minimum {minimum}")
    if maximum is not None and value > maximum:
        raise ProtocolError(f"{what}: field {name!r} = {value} is above the maximum {maximum}")
    if max_len is not None and len(value) > max_len:
        raise ProtocolError(f"{what}: field {name!r} has length {len(value)}, over the "
                            f"limit of {max_len}")
    return value


def array(obj: dict[str, Any], name: str, width: int | None, *, what: str,
          max_rows: int, min_rows: int = 1, default: Any = _MISSING) -> Any:
    """Fetch a numeric array field: a list of numbers (``width=None``) or of ``width``-lists.

    Returns
    -------
    ndarray, shape (n,) or (n, width), float64, all finite, magnitudes <= MAX_ABS_VALUE
        Or ``default`` when the field is absent and a default is given.

    Raises
    ------
    MessageTooLargeError
        More than ``max_rows`` rows.
    ProtocolError
        Wrong type, ragged rows, non-numbers, non-finite values or magnitudes over
        :data:`MAX_ABS_VALUE`, fewer than ``min_rows``.
    """
    import numpy as np

    value = obj.get(name)
    if value is None:
        if default is _MISSING:
            raise ProtocolError(f"{what}: field {name!r} is missing")
        return default
    if not isinstance(value, list):
        raise ProtocolError(f"{what}: field {name!r} must be an array, got "
                            f"{type(value).__name__}")
    if len(value) > max_rows:
        raise MessageTooLargeError(f"{what}: field {name!r} has {len(value)} entries, over "
                                   f"the limit of {max_rows}")
    if len(value) < min_rows:
        raise ProtocolError(f"{what}: field {name!r} has {len(value)} entries, at least "
                            f"{min_rows} needed")
    shape = "numbers" if width is None else f"[{', '.join(['x', 'y', 'z', 'w'][:width])}] rows"
    for i, row in enumerate(value):  # reject bools/strings/nesting before numpy coerces them
        items = [row] if width is None else row
        if width is not None and (not isinstance(row, list) or len(row) != width):
            raise ProtocolError(f"{what}: field {name!r} entry {i} must be a list of {width} "
                                f"numbers ({shape}), got {_short(row)}")
        for x in items:
            if type(x) not in (int, float):
                raise ProtocolError(f"{what}: field {name!r} entry {i} holds {_short(x)}, "
                                    "expected numbers")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except OverflowError:
        raise ProtocolError(f"{what}: field {name!r} holds an integer too large for a "
                            "64-bit float") from None
    if width is not None:
        arr = arr.reshape(len(value), width)
    if not np.isfinite(arr).all():
        i = int(np.flatnonzero(~np.isfinite(arr.reshape(len(value), -1)).all(axis=1))[0])
        raise ProtocolError(f"{what}: field {name!r} entry {i} is not finite")
    big = np.abs(arr.reshape(len(value), -1)) > MAX_ABS_VALUE
    if big.any():
        i = int(np.flatnonzero(big.any(axis=1))[0])
        raise ProtocolError(f"{what}: field {name!r} entry {i} has a magnitude over "
                            f"{MAX_ABS_VALUE:g} (coordinates in m, times in s); send values "
                            "in the mesh's own units and frame")
    return arr


def point(obj: dict[str, Any], name: str, *, what: str, default: Any = _MISSING) -> Any:
    """Fetch a ``[x, y, z]`` field as a float64 array of shape (3,)."""
    value = obj.get(name)
    if value is None:
        if default is _MISSING:
            raise ProtocolError(f"{what}: field {name!r} is missing")
        return default
    return array({name: [value]}, name, 3, what=what, max_rows=1)[0]


def _short(value: Any) -> str:
    text = json.dumps(value) if isinstance(value, (list, dict, str, bool)) or value is None \
        else repr(value)
    return text if len(text) <= 40 else text[:37] + "..."
