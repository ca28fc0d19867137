"""Check a recording against the official Foxglove schemas (``meshdmp inspect --validate``
and the tests).

Every message of a ``foxglove.*`` schema is parsed into the official message definition,
Foxglove's own protobuf build of its schemas (PyPI ``foxglove-schemas-protobuf``), with
:func:`google.protobuf.json_format.ParseDict`: unknown fields, wrong JSON types, integers out
of range and bad base64 are refused there; beside it, every field the official definition has
must be present (Foxglove's JSON Schemas require them all) and every enum value must be one
the definition names. Foxglove's JSON encoding writes a time or a duration as
``{"sec", "nsec"}``, protobuf's JSON as a string: they are mapped (``nsec`` in 0..999999999,
``sec`` >= 0 for a time). Every message, of any schema (also ``meshdmp.JointState``), must
also satisfy the JSON Schema its channel declares in the file (``jsonschema``), and a
``foxglove.*`` schema declared in the file must list the official definition's fields.
"""

from __future__ import annotations

import importlib
import json
from typing import Any

from google.protobuf import json_format
from google.protobuf.duration_pb2 import Duration
from google.protobuf.message import Message
from google.protobuf.timestamp_pb2 import Timestamp
from jsonschema import Draft202012Validator
from jsonschema.exceptions import SchemaError

from meshdmp.protocol.recording import Recording

__all__ = ["foxglove_errors", "message_errors", "official", "schema_errors"]

_NSEC = 1_000_000_000


def official(schema: str) -> type[Message] | None:
    """The official message class of a ``foxglove.X`` schema name (None: not Foxglove's)."""
    package, _, name = schema.partition(".")
    if package != "foxglove" or not name.isidentifier():
        return None
    try:
        module = importlib.import_module(f"foxglove_schemas_protobuf.{name}_pb2")
    except ImportError:
        return None
    cls: type[Message] = getattr(module, name)
    return cls


def message_errors(schema: str, obj: Any) -> list[str]:
    """Why the JSON message ``obj`` is not a valid ``schema`` (a ``foxglove.X`` name)."""
    cls = official(schema)
    if cls is None:
        return [f"{schema!r} is not an official Foxglove schema"]
    errors: list[str] = []
    mapped = _to_protobuf_json(obj, cls.DESCRIPTOR, "$", errors)
    if not errors:
        try:
            json_format.ParseDict(mapped, cls())
        except json_format.ParseError as exc:
            errors.append(f"$: {exc}")
    return errors


def _to_protobuf_json(obj: Any, desc: Any, path: str, errors: list[str]) -> Any:
    """``obj`` with Foxglove's ``{sec, nsec}`` times mapped to protobuf's JSON; missing
    fields and unknown enum values of ``desc`` reported into ``errors``."""
    if not isinstance(obj, dict):
        errors.append(f"{path}: expected an object ({desc.full_name}), got "
                      f"{type(obj).__name__}")
        return obj
    for f in desc.fields:
        if f.name not in obj:
            errors.append(f"{path}: missing field {f.name!r} of {desc.full_name}")
    out = dict(obj)
    for f in desc.fields:
        if f.name not in obj:
            continue
        value, where = obj[f.name], f"{path}.{f.name}"
        if f.is_repeated and isinstance(value, list):
            out[f.name] = [_field(v, f, f"{where}[{i}]", errors) for i, v in enumerate(value)]
        else:
            out[f.name] = _field(value, f, where, errors)
    return out


def _field(value: Any, f: Any, path: str, errors: list[str]) -> Any:
    if f.enum_type is not None and type(value) is int \
            and value not in f.enum_type.values_by_number:
        errors.append(f"{path}: {value} is not a value of {f.enum_type.full_name} "
                      f"({', '.join(v.name for v in f.enum_type.values)})")
    if f.message_type is None:
        return value
    name = f.message_type.full_name
    if name in ("google.protobuf.Timestamp", "google.protobuf.Duration"):
        return _time(value, name == "google.protobuf.Timestamp", path, errors)
    return _to_protobuf_json(value, f.message_type, path, errors)


def _time(value: Any, is_time: bool, path: str, errors: list[str]) -> Any:
    """Foxglove's ``{"sec": s, "nsec": ns}`` as protobuf's JSON string."""
    if not (isinstance(value, dict) and set(value) == {"sec", "nsec"}
            and all(type(value[k]) is int for k in ("sec", "nsec"))):
        errors.append(f"{path}: expected {{\"sec\": int, \"nsec\": int}}, got {value!r}")
        return value
    if not 0 <= value["nsec"] < _NSEC or (is_time and value["sec"] < 0):
        errors.append(f"{path}: {value!r} out of range (nsec 0..999999999"
                      f"{', sec >= 0' if is_time else ''})")
        return value
    stamp = Timestamp() if is_time else Duration()
    stamp.FromNanoseconds(value["sec"] * _NSEC + value["nsec"])
    return stamp.ToJsonString()


def schema_errors(declared: dict[str, Any], desc: Any, path: str = "$") -> list[str]:
    """Where a JSON Schema a file declares for an official message departs from the official
    definition: at every level, the same fields, all of them required (as Foxglove's JSON
    Schemas have them)."""
    props = declared.get("properties", {})
    fields = {f.name: f for f in desc.fields}
    if sorted(props) != sorted(fields):
        return [f"{path}: declares fields {sorted(props)}, the official {desc.full_name} "
                f"has {sorted(fields)}"]
    errors = []
    if sorted(declared.get("required", [])) != sorted(fields):
        errors.append(f"{path}: requires {sorted(declared.get('required', []))}, the "
                      f"official {desc.full_name} has {sorted(fields)}")
    for name, f in fields.items():
        sub = props[name]
        if f.is_repeated and isinstance(sub, dict) and "items" in sub:
            sub = sub["items"]
        if f.message_type is not None and "properties" in sub and \
                not f.message_type.full_name.startswith("google.protobuf."):
            errors += schema_errors(sub, f.message_type, f"{path}.{name}")
    return errors


def foxglove_errors(rec: Recording, max_errors: int = 20) -> list[str]:
    """Every way ``rec``'s schemas and messages depart from the official Foxglove schemas
    (and from the JSON Schemas the file declares); empty: Foxglove reads it as written."""
    errors: list[str] = []
    validators: dict[int, tuple[str, Draft202012Validator]] = {}
    for sid, (name, enc, data) in rec.schemas.items():
        if enc != "jsonschema":
            errors.append(f"schema {name!r}: encoding {enc!r}, expected 'jsonschema'")
            continue
        try:
            declared = json.loads(data)
            Draft202012Validator.check_schema(declared)
        except (ValueError, SchemaError) as exc:
            errors.append(f"schema {name!r}: not a valid JSON Schema ({exc})")
            continue
        validators[sid] = (name, Draft202012Validator(declared))
        cls = official(name)
        if cls is not None:
            errors.extend(f"schema {name!r}: {e}" for e in schema_errors(declared,
                                                                         cls.DESCRIPTOR))
        elif name.startswith("foxglove."):
            errors.append(f"schema {name!r}: no such official Foxglove schema")
    for cid, _log, _pub, data in rec.messages:
        topic, enc, sid = rec.channels[cid]
        if enc != "json":
            errors.append(f"{topic}: message encoding {enc!r}, expected 'json'")
        elif sid in validators:
            name, validator = validators[sid]
            obj = json.loads(data)
            found = [f"{'$' + ''.join(f'[{p!r}]' for p in e.absolute_path)}: {e.message} "
                     "(declared schema)" for e in validator.iter_errors(obj)]
            if official(name) is not None:
                found += message_errors(name, obj)
            errors.extend(f"{topic}: {e}" for e in found)
        if len(errors) >= max_errors:
            return errors[:max_errors]
    return errors
