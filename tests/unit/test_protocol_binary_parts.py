"""Binary plan parts and mesh geometry (protocol/binary_parts.py): round trips, bad input,
and the plan handler's binary reply equal, bit for bit, to its JSON reply."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from meshdmp import surfaces
from meshdmp.errors import ProtocolError, UnsupportedVersionError
from meshdmp.protocol import binary_parts
from meshdmp.protocol import messages
from meshdmp.server import handlers, workers
from meshdmp.server.config import ServerConfig, mesh_spec


def _samples(n, rng, *, orientations=True, centres=False):
    q = rng.normal(size=(n, 4))
    nrm = rng.normal(size=(n, 3))
    return dict(t=np.arange(n) * 1e-3, positions=rng.normal(size=(n, 3)),
                orientations=q / np.linalg.norm(q, axis=1, keepdims=True) if orientations
                else None, normals=nrm / np.linalg.norm(nrm, axis=1, keepdims=True),
                velocities=rng.normal(size=(n, 3)), hit_boundary=rng.random(n) < 0.1,
                centres=rng.normal(size=(n, 3)) if centres else None)


@pytest.mark.parametrize("orientations,centres", [(True, False), (False, True)])
def test_plan_parts_round_trip_in_any_order(orientations, centres):
    rng = np.random.default_rng(2235)
    s = _samples(2501, rng, orientations=orientations, centres=centres)
    blobs = binary_parts.encode_plan_parts(**s, part_samples=1000)
    assert [len(b) for b in blobs] == [32 + 144 * c for c in (1000, 1000, 501)]
    a = binary_parts.assemble_plan([binary_parts.decode_plan_part(b) for b in reversed(blobs)])
    for name in ("t", "positions", "normals", "velocities", "hit_boundary"):
        assert np.array_equal(getattr(a, name), s[name]), name
    assert (a.orientations is None) == (not orientations)
    assert (a.centres is None) == (not centres)
    if orientations:
        assert np.array_equal(a.orientations, s["orientations"])
    if centres:
        assert np.array_equal(a.centres, s["centres"])


def test_plan_parts_refuse_what_does_not_fit():
    rng = np.random.default_rng(1)
    blobs = binary_parts.encode_plan_parts(**_samples(30, rng), part_samples=10)
    with pytest.raises(ProtocolError, match="magic"):
        binary_parts.decode_plan_part(b"MDSP" + blobs[0][4:])
    with pytest.raises(UnsupportedVersionError, match="version"):
        binary_parts.decode_plan_part(blobs[0][:4] + struct.pack("<H", 2) + blobs[0][6:])
    with pytest.raises(ProtocolError, match="needs"):
        binary_parts.decode_plan_part(blobs[0][:-1])
    with pytest.raises(ProtocolError, match="shorter"):
        binary_parts.decode_plan_part(blobs[0][:20])
    with pytest.raises(ProtocolError, match="join up"):
        binary_parts.assemble_plan([binary_parts.decode_plan_part(b) for b in (blobs[0], blobs[2])])
    with pytest.raises(ProtocolError, match="join up"):
        binary_parts.assemble_plan([binary_parts.decode_plan_part(b) for b in (blobs[0], blobs[0], blobs[1])])
    with pytest.raises(ProtocolError, match="shape"):
        binary_parts.encode_plan_parts(np.zeros(3), np.zeros((3, 2)), None, np.zeros((3, 3)),
                             np.zeros((3, 3)), np.zeros(3, bool))


def test_geometry_round_trip_and_hash():
    mesh = surfaces.builtin("plane")
    payload = binary_parts.encode_geometry(mesh.vertices, mesh.faces)
    V, F, digest = binary_parts.decode_geometry(payload)
    assert np.array_equal(V, mesh.vertices) and np.array_equal(F, mesh.faces)
    assert digest == binary_parts.mesh_hash(mesh.vertices, mesh.faces)
    moved = mesh.vertices.copy()
    moved[0, 2] += 1e-12  # any change of the part changes its hash
    assert binary_parts.mesh_hash(moved, mesh.faces) != digest
    with pytest.raises(ProtocolError, match="need"):
        binary_parts.decode_geometry(payload[:-4])
    bad = bytearray(payload)
    bad[-4:] = struct.pack("<I", len(V))  # a face index past the vertices
    with pytest.raises(ProtocolError, match="face index"):
        binary_parts.decode_geometry(bytes(bad))


@pytest.fixture(scope="module")
def catalog(tmp_path_factory):
    db = tmp_path_factory.mktemp("skills") / "skills.sqlite"
    config = ServerConfig(server_id="unit", meshes=[mesh_spec("plane")], skills_db=str(db),
                          worker_nice=0)
    return workers.build_catalog(config)


@pytest.mark.parametrize("moving", [False, True])
def test_binary_plan_reply_equals_the_json_reply_bit_for_bit(catalog, moving):
    skill = handlers.handle_fit(catalog, "plane", messages.FitRequest())["skill"]["id"]
    centre = catalog.mesh("plane").mesh.vertices.mean(axis=0)
    extra = {"centre_path": {"t": [0.0, 1.0], "points": [centre.tolist(),
                                                        (centre + [0.05, 0, 0]).tolist()]}} \
        if moving else {}
    base = {"version": 1, "skill": skill, "duration": 2.5, **extra}
    json_parts = workers_plan(catalog, {**base})
    binary = workers_plan(catalog, {**base, "encoding": "binary"})
    head, blobs = json.loads(binary[0]), binary[1:]
    assert head["encoding"] == "binary" and head["parts"] == len(blobs) == 1
    parts = [json.loads(p) for p in json_parts]
    assert len(parts) == 2 and head["n"] == parts[0]["n"] == 2501
    a = binary_parts.assemble_plan([binary_parts.decode_plan_part(b) for b in blobs])
    for name, attr in (("t", "t"), ("positions", "positions"), ("velocities", "velocities"),
                       ("normals", "normals"), ("orientations", "orientations"),
                       ("hit_boundary", "hit_boundary"), ("centres", "centres")):
        j = [x for p in parts for x in (p[name] or [])]
        got = getattr(a, attr)
        if not j:
            assert got is None, name
            continue
        assert np.asarray(j).tobytes() == np.asarray(got, dtype=np.asarray(j).dtype).tobytes(), name
    for k in ("peaks", "limits", "tool_orientation", "time_scaling"):
        assert head[k] == parts[0][k]


def workers_plan(catalog, request):
    """The encoded reply payloads of a plan request, as a worker returns them."""
    workers._CATALOG = catalog
    try:
        return workers.run_plan("plane", json.dumps(request).encode())
    finally:
        workers._CATALOG = None


def test_geometry_handler_and_the_meshes_hash(catalog):
    head, body = handlers.handle_geometry(catalog, "plane", messages.GeometryRequest())
    V, F, digest = binary_parts.decode_geometry(body)
    entry = catalog.mesh("plane")
    assert head["hash"] == digest == entry.info()["hash"]
    assert head["units"] == "m" and head["n_vertices"] == len(V) == len(entry.mesh.vertices)
    assert np.array_equal(F, entry.mesh.faces)


def test_the_client_recognises_a_server_that_predates_the_encoding_field():
    """An older server refuses the unknown field as any strict decoder does (here the
    stream-start request, which has no ``encoding``): Client.plan then asks in JSON."""
    from meshdmp.client.client import _refused_field

    with pytest.raises(ProtocolError) as refused:
        messages.StreamStartRequest.decode(b'{"version": 1, "skill": "sk_a", "encoding": "binary"}')
    reply = messages.error_reply_for("old-server", refused.value)
    assert _refused_field(reply, "encoding")
    assert not _refused_field(reply, "duration")
    assert not _refused_field(messages.error_reply("s", messages.INVALID, "unknown field `encoding`"),
                              "encoding")
