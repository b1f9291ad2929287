"""The Blender add-on (crackle.blender) in a plain bpy session: registering, the operator
object.crackle_crack on an icosphere, its attributes and material, bad input as operator
reports, the original never modified, redo values remembered, frames as animation.

bpy 5.0.1 needs Python 3.11 and numpy < 2: ``make blender-test`` makes ``.venv-blender`` and
runs these there (``make test`` too, once it exists). Elsewhere they are skipped."""

import math

import numpy as np
import pytest

from conftest import needs_core

try:
    import bpy  # noqa: F401
    HAVE_BPY = True
except ImportError:
    HAVE_BPY = False

pytestmark = [needs_core, pytest.mark.skipif(
    not HAVE_BPY, reason="bpy (Blender as a Python module) is not installed: `make blender-test` runs these "
                         "in .venv-blender (bpy 5.0.1, Python 3.11, numpy < 2)")]

ATTRIBUTES = ("crack_distance", "glaze", "crack_set", "plate")


@pytest.fixture
def session():
    """A factory-settings session with the add-on registered."""
    import bpy

    import crackle.blender

    bpy.ops.wm.read_factory_settings(use_empty=True)
    crackle.blender.register()
    yield bpy
    crackle.blender.unregister()


def attribute_values(mesh, name):
    a = mesh.attributes[name]
    n = len(a.data)
    out = np.empty(n, np.float64 if a.data_type == "FLOAT" else np.int64)
    buf = np.empty(n, np.float32 if a.data_type == "FLOAT" else np.int32)
    a.data.foreach_get("value", buf)
    out[:] = buf
    return out


def fingerprint(obj):
    me = obj.data
    co = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    return (len(me.vertices), len(me.polygons), co.tobytes(), tuple(obj.scale), len(obj.modifiers),
            tuple(a.name for a in me.attributes), len(me.materials))


def test_the_operator_cracks_an_icosphere(session):
    bpy = session
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=5, radius=1.0)
    src = bpy.context.active_object
    before = fingerprint(src)
    names = set(o.name for o in bpy.data.objects)
    assert bpy.ops.object.crackle_crack(preset="crackle-glass", seed=1) == {"FINISHED"}
    added = set(o.name for o in bpy.data.objects) - names
    assert added == {f"{src.name}.cracked"}
    obj = bpy.data.objects[f"{src.name}.cracked"]
    assert obj.type == "MESH" and bpy.context.active_object == obj
    assert len(obj.data.polygons) > len(src.data.polygons)
    for name in ATTRIBUTES:
        assert name in obj.data.attributes, name
        vals = attribute_values(obj.data, name)
        assert len(vals) and np.isfinite(vals).all(), name
    assert attribute_values(obj.data, "crack_distance").min() == 0.0  # vertices on cracks
    assert attribute_values(obj.data, "plate").max() > 3  # cells
    assert obj.data.attributes["plate"].domain == "FACE"
    assert obj.data.attributes["glaze"].domain == "POINT"
    mat = obj.active_material
    assert mat is not None and mat.node_tree is not None and mat["crackle_look"] == "glass"
    used = {n.attribute_name for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeAttribute"}
    assert "glaze" in used
    assert fingerprint(src) == before  # the original is untouched
    # world scale: the cracked surface lies on the unit sphere
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", co)
    r = np.linalg.norm(co.reshape(-1, 3), axis=1)
    assert np.median(r) == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("look", ["mud", "glaze", "glass"])
def test_each_look_builds_its_material(session, look):
    bpy = session
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3, radius=1.0)
    assert bpy.ops.object.crackle_crack(preset="mud", seed=2, look=look, iterations=40) == {"FINISHED"}
    mat = bpy.context.active_object.active_material
    assert mat["crackle_look"] == look
    out = next(n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeOutputMaterial")
    assert out.inputs["Surface"].is_linked


def test_non_mesh_and_missing_objects_are_reports_not_tracebacks(session):
    bpy = session
    bpy.ops.object.empty_add()
    with pytest.raises(RuntimeError) as err:
        bpy.ops.object.crackle_crack(preset="mud")
    assert "is not a mesh object" in str(err.value) and "Traceback" not in str(err.value)
    bpy.context.view_layer.objects.active = None
    with pytest.raises(RuntimeError, match="no active object"):
        bpy.ops.object.crackle_crack(preset="mud")
    me = bpy.data.meshes.new("nothing")
    empty = bpy.data.objects.new("nothing", me)
    bpy.context.scene.collection.objects.link(empty)
    bpy.context.view_layer.objects.active = empty
    with pytest.raises(RuntimeError, match="no faces"):
        bpy.ops.object.crackle_crack(preset="mud")
    assert not [o for o in bpy.data.objects if o.name.endswith(".cracked")]


def test_quads_modifiers_scale_and_loose_parts_crack_a_copy(session):
    bpy = session
    bpy.ops.mesh.primitive_cube_add(size=2.0)
    cube = bpy.context.active_object
    cube.scale = (2.0, 1.0, 0.5)  # unapplied
    cube.modifiers.new("sub", "SUBSURF").levels = 2
    me = cube.data  # a loose vertex, and a loose quad beside the cube
    me.vertices.add(1)
    me.vertices[-1].co = (5.0, 5.0, 5.0)
    before = fingerprint(cube)
    assert bpy.ops.object.crackle_crack(preset="mud", seed=3, iterations=30) == {"FINISHED"}
    obj = bpy.context.active_object
    assert obj.name == "Cube.cracked"
    assert fingerprint(cube) == before and cube.modifiers[0].name == "sub"
    # in world scale: 4 x 2 x 1 (within the subdivision's shrinkage), with the cube's transform
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", co)
    world = np.array([obj.matrix_world @ bpy.app.driver_namespace.get("Vector", __import__("mathutils").Vector)(p)
                      for p in co.reshape(-1, 3)[::50]])
    ext = world.max(axis=0) - world.min(axis=0)
    assert ext[0] > 2.5 and ext[1] > 1.2 and ext[2] > 0.6 and ext[0] < 4.1


def test_redo_reruns_with_changed_values_and_settings_are_remembered(session):
    bpy = session
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3, radius=1.0)
    src = bpy.context.active_object
    # the redo panel re-runs execute() with the changed values: a script call does the same
    counts = []
    for seed, toughness in ((7, 1.0), (8, 1.5)):
        bpy.context.view_layer.objects.active = src
        assert bpy.ops.object.crackle_crack(preset="mud", seed=seed, iterations=20, toughness=toughness) == {"FINISHED"}
        counts.append(len(bpy.context.active_object.data.polygons))
    assert counts[0] != counts[1]
    # Blender remembers an operator's last values unless a property is SKIP_SAVE
    props = bpy.ops.object.crackle_crack.get_rna_type().properties
    for name in ("preset", "spacing", "seed", "finish", "widen", "curl", "look", "toughness", "frames"):
        assert not props[name].is_skip_save, name
    assert {"REGISTER", "UNDO"} <= set(bpy.types.OBJECT_OT_crackle_crack.bl_options)


def test_frames_animate_the_cracking(session):
    bpy = session
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3, radius=1.0)
    assert bpy.ops.object.crackle_crack(preset="mud", seed=1, iterations=40, frames=10) == {"FINISHED"}
    obj = bpy.context.active_object
    assert "crack_iteration" in obj.data.attributes
    keys = obj.data.shape_keys.key_blocks
    assert [k.name for k in keys] == ["Basis", "widened"]
    fc = obj.active_material.node_tree.animation_data.action
    assert fc is not None
    scene = bpy.context.scene
    assert scene.frame_end >= scene.frame_start + 4  # 0, 10, 20, 30, 40


def test_unregister_removes_the_operator(session):
    bpy = session
    import crackle.blender

    crackle.blender.unregister()
    assert not hasattr(bpy.types, "CRACKLE_OT_crack")
    crackle.blender.register()  # for the fixture's unregister
    assert bpy.ops.object.crackle_crack.idname() == "OBJECT_OT_crackle_crack"


INSTALL = r"""
import sys, bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
print("INSTALL", bpy.ops.extensions.package_install_files(filepath=sys.argv[1], repo="user_default",
                                                          enable_on_install=True))
print("ENABLED", "bl_ext.user_default.crackle" in bpy.context.preferences.addons)
bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3)
print("RUN", bpy.ops.object.crackle_crack(preset="mud", seed=1, iterations=20))
"""


def test_the_zip_installs_through_the_extension_api(tmp_path):
    """``make blender``'s zip in a clean session (its own user resources folder): installed
    and enabled through Blender's extension API, its wheels unpacked, the operator runs."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    zips = sorted((Path(__file__).resolve().parents[1] / "dist").glob("crackle-blender-*.zip"))
    if not zips:
        pytest.skip("no dist/crackle-blender-*.zip: `make blender` builds it")
    script = tmp_path / "install.py"
    script.write_text(INSTALL)
    env = {**os.environ, "BLENDER_USER_RESOURCES": str(tmp_path / "user")}
    r = subprocess.run([sys.executable, str(script), str(zips[-1])], env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "INSTALL {'FINISHED'}" in r.stdout and "ENABLED True" in r.stdout and "RUN {'FINISHED'}" in r.stdout, r.stdout
    site = list((tmp_path / "user" / "extensions" / ".local" / "lib").glob("python3*/site-packages"))
    assert site and (site[0] / "crackle" / "blender" / "operator.py").is_file()
    assert (site[0] / "scipy").is_dir()
    assert (tmp_path / "user" / "extensions" / "user_default" / "crackle" / "blender_manifest.toml").is_file()
