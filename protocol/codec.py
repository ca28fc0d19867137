"""The JSON codec every control message of the protocol shares, on msgspec.

A message type is a :class:`msgspec.Struct` whose annotations state what the wire carries
(JSON types, required fields, :class:`msgspec.Meta` limits); :func:`decode` reads one
message into it in a single pass and turns whatever is wrong (not UTF-8, not JSON,
NaN/Infinity, not an object, a wrong type, a missing or unknown field, a value out of
range, an oversized payload, another version) into a :class:`meshdmp.errors.ProtocolError`
whose message names the message and the JSON path of the field, e.g.
``plan request: Expected `float` <= 600.0 - at `$.duration```, so a server can send it back
as a structured error (``bad_request``, ``too_large``, ``unsupported_version``).
"""

from __future__ import annotations

import json
import re
from typing import Annotated, Any, TypeVar

import msgspec
import msgspec.inspect as mi
import numpy as np

from meshdmp.errors import MessageTooLargeError, ProtocolError, UnsupportedVersionError

from .keys import ID_PATTERN

#: the protocol version spoken by this package (``"version"`` of every message)
PROTOCOL_VERSION = 1

#: largest JSON control message accepted anywhere, bytes (requests have their own limits)
MAX_JSON_BYTES = 16 * 1024 * 1024
#: largest magnitude of an array entry (coordinates in m, times in s): beyond it squared
#: distances lose all precision or overflow, and no workpiece is that large
MAX_ABS_VALUE = 1e6

#: a coordinate or a time in an array or a point (m, s): a finite JSON number (integer or
#: not; never a boolean) of magnitude <= MAX_ABS_VALUE
Coord = Annotated[float, msgspec.Meta(ge=-MAX_ABS_VALUE, le=MAX_ABS_VALUE)]
#: ``[x, y, z]`` on the wire
XYZ = tuple[Coord, Coord, Coord]

T = TypeVar("T")

Payload = bytes | bytearray | memoryview | str


def envelope(required: tuple[str, ...] = ()) -> msgspec.json.Decoder[Any]:
    """A decoder of what is checked before the message itself: ``version`` (an integer) and
    the fields a message must carry on the wire (``required``; their values are skipped).

    Checking the version first makes ``unsupported_version`` win over any other complaint
    about a message of another version.
    """
    fields: list[tuple[str, type]] = [("version", int), *((n, msgspec.Raw) for n in required)]
    return msgspec.json.Decoder(msgspec.defstruct("Envelope", fields))


_ENVELOPE = envelope()


def decode(payload: Payload, decoder: msgspec.json.Decoder[T], *, what: str,
           max_bytes: int, first: msgspec.json.Decoder[Any] = _ENVELOPE) -> T:
    """Decode one JSON message: size, then ``first`` (the :func:`envelope`), then the type.

    Parameters
    ----------
    payload : bytes or str
        The zenoh payload.
    decoder : msgspec.json.Decoder
        Of the message's type.
    what : str
        Name of the message, used in error messages (e.g. ``"stream header"``).
    max_bytes : int
        Size limit; larger payloads are refused before parsing.
    first : msgspec.json.Decoder
        The envelope decoder (``version`` and the wire-required fields).

    Raises
    ------
    MessageTooLargeError, UnsupportedVersionError, ProtocolError
        Naming the message and the JSON path of the offending field.
    """
    data = payload.encode("utf-8") if isinstance(payload, str) else payload
    if len(data) > max_bytes:
        raise MessageTooLargeError(
            f"{what}: payload is {len(data)} bytes, over the limit of {max_bytes} bytes; "
            "send less data per message (e.g. a shorter demonstration or duration)")
    try:
        version = first.decode(data).version
        if version != PROTOCOL_VERSION:
            raise UnsupportedVersionError(f"{what}: unsupported protocol version {version}; "
                                          f"this side speaks version {PROTOCOL_VERSION}")
    except (msgspec.ValidationError, msgspec.DecodeError, RecursionError) as exc:
        raise refusal(exc, data, what, decoder.type) from None
    try:
        return decoder.decode(data)
    except msgspec.ValidationError as exc:
        if "got `null`" not in str(exc):
            raise refusal(exc, data, what, decoder.type) from None
        try:  # `null` for a member: absent, i.e. its default, as version 1 always read it
            value: T = msgspec.convert(_without_nulls(msgspec.json.decode(data)), decoder.type)
            return value
        except (msgspec.ValidationError, RecursionError) as again:
            raise refusal(again, data, what, decoder.type) from None
    except (msgspec.DecodeError, RecursionError) as exc:
        raise refusal(exc, data, what, decoder.type) from None


def _without_nulls(obj: Any) -> Any:
    """``obj`` with every object member whose value is ``null`` left out (at any depth;
    array entries are kept, so a ``null`` coordinate is still refused): version 1 has always
    read a ``null`` field as an absent one, i.e. its default."""
    if isinstance(obj, dict):
        return {k: _without_nulls(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list):
        return [_without_nulls(v) for v in obj]
    return obj


def convert(obj: Any, tp: type[T], *, what: str) -> T:
    """:func:`msgspec.convert` of already decoded JSON values, refusals as in :func:`decode`."""
    try:
        return msgspec.convert(obj, tp)
    except msgspec.ValidationError as exc:
        raise refusal(exc, b"", what, tp) from None


_AT_BYTE = re.compile(r"\(byte (\d+)\)")


def refusal(exc: Exception, data: bytes | bytearray | memoryview, what: str,
            tp: Any = None) -> ProtocolError:
    """The ProtocolError for a msgspec refusal of ``data`` as type ``tp``: msgspec's message
    with its JSON path (e.g. ``$.dt``), plus what is allowed there for an unknown field or
    a value outside a set of choices."""
    if isinstance(exc, msgspec.ValidationError):
        return ProtocolError(f"{what}: {describe(exc, tp)}")
    if isinstance(exc, RecursionError):
        return ProtocolError(f"{what}: JSON nested too deeply")
    raw = bytes(data)
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as bad:
        return ProtocolError(f"{what}: payload is not UTF-8 text ({bad.reason} at byte "
                             f"{bad.start}); send a UTF-8 JSON object")
    near = ""
    at = _AT_BYTE.search(str(exc))
    if at is not None:  # show where: e.g. near 'NaN}' (NaN/Infinity are not JSON)
        i = int(at.group(1))
        near = f" near {raw[i:i + 12].decode('utf-8', 'replace')!r}"
    return ProtocolError(f"{what}: payload is not valid JSON ({exc}{near}); send one JSON "
                         "object with finite numbers")


def describe(exc: msgspec.ValidationError, tp: Any = None) -> str:
    """msgspec's refusal with its JSON path, plus what is allowed there (the fields of an
    object for an unknown field, the choices for a bad value) when ``tp`` is the type."""
    text = str(exc).replace(f"matching regex {ID_PATTERN!r}",
                            "of 1 to 64 characters from A-Z a-z 0-9 _ - (an id)")
    return text + _hint(text, tp)


_PATH = re.compile(r" - at `\$(.*)`$")
_STEP = re.compile(r"\.(\w+)|\[\d+\]")


def _hint(message: str, tp: Any) -> str:
    """``; allowed: ...`` for msgspec's unknown-field and bad-choice refusals at a path."""
    unknown, choice = "unknown field" in message, "Invalid enum value" in message
    if tp is None or not (unknown or choice):
        return ""
    at = _PATH.search(message)
    node: Any = mi.type_info(tp)
    for step in _STEP.finditer(at.group(1) if at else ""):
        node = _inner(node, mi.StructType if step.group(1) else (mi.ListType, mi.TupleType))
        if isinstance(node, mi.StructType) and step.group(1):
            node = next((f.type for f in node.fields if f.encode_name == step.group(1)), None)
        elif isinstance(node, (mi.ListType, mi.TupleType)) and not step.group(1):
            node = node.item_type if isinstance(node, mi.ListType) else node.item_types[0]
    node = _inner(node)
    if unknown and isinstance(node, mi.StructType):
        names = [f.encode_name for f in node.fields] + ([node.tag_field] if node.tag_field
                                                        else [])
        return f"; allowed: {', '.join(sorted(names))}"
    if choice and isinstance(node, mi.LiteralType):
        return f"; expected one of: {', '.join(map(str, node.values))}"
    return ""


def _inner(node: Any, kind: Any = object) -> Any:
    """The member of a union a path step goes through: the one of ``kind``, else the one
    non-null member (``T | None`` -> ``T``)."""
    if isinstance(node, mi.UnionType):
        kinds = [t for t in node.types if not isinstance(t, mi.NoneType)]
        return next((t for t in kinds if isinstance(t, kind)), kinds[0] if kinds else node)
    return node


def enc_hook(obj: Any) -> Any:
    """msgspec's hook for what it does not encode itself: numpy arrays and scalars."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise NotImplementedError(f"cannot encode {type(obj).__name__} as JSON")


_ENCODER = msgspec.json.Encoder(enc_hook=enc_hook)


def encode(obj: msgspec.Struct) -> bytes:
    """A message (a Struct; numpy arrays as JSON arrays) as compact UTF-8 JSON."""
    return _ENCODER.encode(obj)


def to_builtins(obj: msgspec.Struct) -> dict[str, Any]:
    """A message as the JSON object it encodes to (plain dicts, lists, numbers)."""
    out: dict[str, Any] = msgspec.to_builtins(obj, enc_hook=enc_hook)
    return out


def dumps(obj: dict[str, Any]) -> bytes:
    """Encode a reply object as compact UTF-8 JSON (NaN/Infinity refused).

    Raises
    ------
    ProtocolError
        If the object holds a non-finite float or a value JSON cannot carry.
    """
    try:
        return json.dumps(obj, separators=(",", ":"), allow_nan=False,
                          default=enc_hook).encode("utf-8")
    except (TypeError, ValueError, NotImplementedError) as exc:
        raise ProtocolError(f"cannot encode message as JSON: {exc}") from None


__all__ = ["Coord", "MAX_ABS_VALUE", "MAX_JSON_BYTES", "PROTOCOL_VERSION", "Payload", "XYZ",
           "convert", "decode", "describe", "dumps", "enc_hook", "encode", "envelope", "refusal",
           "to_builtins"]
