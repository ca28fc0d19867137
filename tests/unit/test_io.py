"""Reading mesh files: every supported format, clear errors for bad files, the shared meshes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import meshdmp
from meshdmp.errors import (
    DisconnectedMeshError,
    InvalidMeshError,
    MeshFileError,
    MeshTooLargeError,
    NonManifoldError,
    NonOrientableError,
)
from meshdmp.io import SUPPORTED_FORMATS, load_mesh, read_mesh_arrays


@pytest.fixture(scope="module")
def ball():
    return trimesh.creation.icosphere(subdivisions=2)


@pytest.mark.parametrize("ext", ["stl", "obj", "ply", "off", "glb", "STL", "Obj"])
def test_every_format_reads_and_loads(tmp_path, ball, ext):
    path = tmp_path / f"ball.{ext}"
    ball.export(path, file_type=ext.lower())
    V, F = read_mesh_arrays(path)
    assert V.dtype == np.float64 and F.dtype == np.int64 and F.shape == (len(ball.faces), 3)
    # an STL stores three vertices per face; the others share them
    assert len(V) == (3 * len(ball.faces) if ext.lower() == "stl" else len(ball.vertices))
    mesh = load_mesh(path)
    assert mesh.name == "ball"
    assert (len(mesh.vertices), len(mesh.faces)) == (len(ball.vertices), len(ball.faces))
    np.testing.assert_allclose(
        np.sort(mesh.vertices, axis=0), np.sort(ball.vertices, axis=0), atol=1e-6
    )
    assert mesh.report.closed and mesh.report.euler_characteristic == 2


def test_package_level_load_mesh_and_kwargs(tmp_path, ball):
    path = tmp_path / "ball.off"
    ball.export(path)
    mesh = meshdmp.load_mesh(str(path), name="sphere")
    assert mesh.name == "sphere"
    with pytest.raises(MeshTooLargeError, match=f"^{path}: "):
        load_mesh(path, max_faces=10)


def test_glb_scene_is_flattened_and_its_parts_are_checked(tmp_path):
    big = trimesh.creation.icosphere(subdivisions=1)
    small = trimesh.creation.box(extents=(0.2, 0.2, 0.2))
    small.apply_translation([3, 0, 0])
    path = tmp_path / "scene.glb"
    trimesh.Scene([big, small]).export(path)
    V, F = read_mesh_arrays(path)
    assert len(F) == len(big.faces) + len(small.faces)
    with pytest.raises(DisconnectedMeshError, match=f"^{path}: 2 connected components"):
        load_mesh(path)
    assert len(load_mesh(path, repair=True).faces) == len(big.faces)


def test_textured_obj_with_missing_material_and_uv_seams_is_welded(tmp_path):
    # a square of two triangles whose shared edge carries different texture coordinates
    text = "\n".join(
        [
            "mtllib nowhere.mtl",
            "usemtl painted",
            "v 0 0 0",
            "v 1 0 0",
            "v 1 1 0",
            "v 0 1 0",
            "vt 0 0",
            "vt 1 0",
            "vt 1 1",
            "vt 0 1",
            "vt 0.5 0.5",
            "vt 0.2 0.2",
            "f 1/1 2/2 3/3",
            "f 1/6 3/5 4/4",
        ]
    )
    path = tmp_path / "tile.obj"
    path.write_text(text + "\n")
    mesh = load_mesh(path)
    assert (len(mesh.vertices), len(mesh.faces)) == (4, 2)
    assert mesh.report.n_boundary_loops == 1


def test_obj_polygons_are_triangulated(tmp_path):
    path = tmp_path / "quad.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    V, F = read_mesh_arrays(path)
    assert F.shape == (2, 3) and len(V) == 4


def _write(path, data):
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data)
    return path


RNG_BYTES = np.random.default_rng(11).integers(0, 256, size=1000, dtype=np.uint8).tobytes()

BAD_FILES = {
    "garbage.stl": (RNG_BYTES, "not a valid STL"),
    "garbage.obj": (RNG_BYTES, "not a valid OBJ"),
    "garbage.ply": (RNG_BYTES, "could not read it as PLY"),
    "garbage.glb": (RNG_BYTES, "could not read it as GLB"),
    "header.off": ("OFF\n100000000000 1 0\n0 0 0\n", "could not read it as OFF"),
    "words.off": ("OFF\n3 1 0\n0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n", "could not read it as OFF"),
    "empty.obj": ("", "no triangles"),
    "empty.stl": (b"", "no triangles"),
    "empty.ply": ("", "could not read it as PLY"),
    "lines.obj": ("v 0 0 0\nv 1 0 0\nl 1 2\n", "no triangles (a point cloud, polylines"),
    "cloud.ply": (
        "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n0 0 0\n1 0 0\n",
        "holds no triangles",
    ),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_file_gets_a_clear_error(tmp_path, name):
    data, expected = BAD_FILES[name]
    path = _write(tmp_path / name, data)
    with pytest.raises(MeshFileError) as info:
        load_mesh(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: ") and expected in msg
    assert isinstance(info.value, InvalidMeshError) and isinstance(info.value, ValueError)


def test_truncated_binary_stl_gets_a_clear_error(tmp_path, ball):
    full = tmp_path / "full.stl"
    ball.export(full)
    cut = _write(tmp_path / "cut.stl", full.read_bytes()[:500])
    with pytest.raises(MeshFileError, match="not a valid STL"):
        read_mesh_arrays(cut)


def test_missing_file_unknown_extension_and_directory(tmp_path):
    with pytest.raises(MeshFileError, match="no such file"):
        read_mesh_arrays(tmp_path / "absent.ply")
    formats = r"unsupported mesh format '\.dae'.*\.stl, \.obj, \.ply, \.off, \.glb"
    with pytest.raises(MeshFileError, match=formats):
        read_mesh_arrays(_write(tmp_path / "model.dae", "<xml/>"))
    with pytest.raises(MeshFileError, match="no extension"):
        read_mesh_arrays(_write(tmp_path / "model", "v 0 0 0\n"))
    (tmp_path / "dir.obj").mkdir()
    with pytest.raises(MeshFileError, match="not a regular file"):
        read_mesh_arrays(tmp_path / "dir.obj")
    assert sorted(SUPPORTED_FORMATS) == ["glb", "obj", "off", "ply", "stl"]


def test_mesh_errors_name_the_file(tmp_path):
    # a Moebius strip of 2n triangles: a_k, b_k on either side of the centre line
    n = 16
    t = 2 * np.pi * np.arange(n) / n
    side = np.array([[+0.3], [-0.3]])  # (2, 1): half-widths of the two rims
    r = 2 + side * np.cos(t / 2)
    V = np.stack([r * np.cos(t), r * np.sin(t), side * np.sin(t / 2)], axis=-1).reshape(-1, 3)
    ia, ib = np.arange(n), n + np.arange(n)
    ia1, ib1 = np.roll(ia, -1), np.roll(ib, -1)
    ia1[-1], ib1[-1] = ib[0], ia[0]  # the half twist
    F = np.vstack([np.stack([ia, ib, ia1], 1), np.stack([ib, ib1, ia1], 1)])
    path = tmp_path / "strip.obj"
    trimesh.Trimesh(V, F, process=False).export(path)
    with pytest.raises(NonOrientableError) as info:
        load_mesh(path)
    assert str(info.value).startswith(f"{path}: the surface is not orientable")
    assert "<arrays>" not in str(info.value) and "strip: " not in str(info.value)


# --------------------------------------------------------------------------------------
# the shared meshes: raw counts as SOURCES.md states them (trimesh, process=False)

RAW_COUNTS = {
    "small/noether_wavy_mesh_with_hole.ply": (757, 1347),
    "small/paper_torus_simple.off": (1000, 2000),
    "small/paper_bunny_simple.off": (2002, 4000),
    "small/igl_bunny.off": (3485, 6966),
    "small/npm_bunny.obj": (1839, 3674),
    "small/c3d_spot.obj": (3225, 5856),  # split at UV seams: 2930 once welded
    "small/trimesh_torus.STL": (26100, 8700),
    "bench/paper_torus.off": (24003, 48006),
    "bench/c3d_stanford-bunny.obj": (34834, 69451),
    "bench/noether_raw_mesh.ply": (29768, 56884),
    "broken/trimesh_soup.stl": (300, 100),
    "broken/trimesh_bunny.ply": (8171, 16301),
}


@pytest.mark.shared_meshes
@pytest.mark.parametrize("name", sorted(RAW_COUNTS))
def test_shared_mesh_raw_arrays(shared_meshes, name):
    V, F = read_mesh_arrays(shared_meshes / name)
    assert (len(V), len(F)) == RAW_COUNTS[name]
    assert np.isfinite(V).all() and F.min() >= 0 and F.max() < len(V)


@pytest.mark.shared_meshes
@pytest.mark.parametrize(
    "name",
    ["small/c3d_spot.obj", "small/trimesh_torus.STL", "small/noether_wavy_mesh_with_hole.ply"],
)
def test_shared_small_meshes_load_as_mesh(shared_meshes, name):
    mesh = load_mesh(shared_meshes / name)
    assert mesh.name == (shared_meshes / name).stem
    info = mesh.info()
    assert info["report"]["n_components"] == 1 and info["n_faces"] == RAW_COUNTS[name][1]


@pytest.mark.shared_meshes
def test_scanned_car_panel_loads_with_repair(shared_meshes):
    path = shared_meshes / "bench/noether_raw_mesh.ply"
    with pytest.raises(NonManifoldError, match=f"^{path}: 65 pinched vertices"):
        load_mesh(path)
    mesh = load_mesh(path, repair=True)
    assert len(mesh.faces) > 56800 and mesh.report.repairs


# -- units (issue 19) --------------------------------------------------------------------------

def test_units_scale_the_file_to_metres(tmp_path):
    import trimesh

    from meshdmp.io import UNITS, extent_warning, load_mesh, mesh_extent

    box = trimesh.creation.box(extents=(1432.0, 1149.0, 330.0))   # a hood, in millimetres
    path = tmp_path / "hood.stl"
    box.export(path)
    as_m = load_mesh(path)
    as_mm = load_mesh(path, units="mm")
    np.testing.assert_allclose(as_mm.vertices * 1000.0, as_m.vertices)
    assert mesh_extent(as_mm.vertices) == pytest.approx(1.432)
    assert extent_warning(mesh_extent(as_mm.vertices), "mm") is None
    w = extent_warning(mesh_extent(as_m.vertices), "m", what=str(path))
    assert w is not None and "1432 m" in w and "millimetres" in w and "--units mm" in w
    assert set(UNITS) == {"m", "cm", "mm", "in"}
    assert load_mesh(path, units="in").diagonal == pytest.approx(as_m.diagonal * 0.0254)


def test_tiny_extent_names_a_larger_unit():
    from meshdmp.io import extent_warning

    w = extent_warning(0.0015, "mm")   # 1.5 m read as millimetres
    assert w is not None and "smaller than a plausible workpiece" in w and "'m'" in w


def test_unknown_unit_is_a_clear_error(tmp_path):
    from meshdmp.errors import InvalidMeshError, UnitsError
    from meshdmp.io import load_mesh, unit_scale

    with pytest.raises(UnitsError, match=r"unknown length unit 'mmm'.*m, cm, mm, in"):
        unit_scale("mmm")
    with pytest.raises(InvalidMeshError):
        load_mesh(tmp_path / "x.stl", units="feet")
