"""``object.crackle_crack`` (Object ▸ Crack Surface, and the sidebar's Crackle panel).

On the active mesh object: its evaluated mesh (modifiers applied, on a copy) in world scale,
triangulated, is cracked in-process by crackle's Python API; one new object ``<name>.cracked``
is added with the original's transform, the attributes of :mod:`crackle.blender.geometry` and a
material of :mod:`crackle.blender.materials`. The original object is never modified.

From the UI (INVOKE_DEFAULT) the run is modal: one iteration after another on a timer, the
progress in the status bar, Esc cancels. From a script (EXEC_DEFAULT) and from the redo panel
(F9) it runs to completion and returns {'FINISHED'}. Problems (no active object, not a mesh, no
faces, a singular transform, crackle's own errors) are operator reports that name them.
"""

from __future__ import annotations

import time

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty

from crackle.blender import geometry

#: longest a modal step may keep the UI busy (seconds)
MODAL_SLICE = 0.05


def _preset_items(self, context):
    from crackle.config import presets

    items = []
    for i, name in enumerate(presets.names()):
        items.append((name, name, f"crackle's {name} preset", i))
    _preset_items.cache = items  # Blender needs the strings kept alive
    return items


_LOOKS = [("AUTO", "From Preset", "The preset's look (mud, glaze or glass)"),
          ("mud", "Mud", "Earthy plates with dark crack walls"),
          ("glaze", "Glaze", "Ivory ceramic with dark fuzzy cracks"),
          ("glass", "Glass", "Clear glass whose cracks scatter white")]


def _triangles(obj, context) -> tuple[np.ndarray, np.ndarray, bool, list[str]]:
    """(world vertices, triangles, smooth?, notes) of the object's evaluated mesh."""
    depsgraph = context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(depsgraph)
    me = ev.to_mesh()
    try:
        notes = []
        if any(len(p.vertices) > 3 for p in me.polygons[:1000]) or len(me.loop_triangles) != len(me.polygons):
            notes.append("triangulated")
        n = len(me.vertices)
        co = np.empty(n * 3, np.float32)
        me.vertices.foreach_get("co", co)
        me.calc_loop_triangles()
        tri = np.empty(len(me.loop_triangles) * 3, np.int32)
        me.loop_triangles.foreach_get("vertices", tri)
        smooth = np.empty(len(me.polygons), bool)
        me.polygons.foreach_get("use_smooth", smooth)
        is_smooth = bool(smooth.any()) if len(smooth) else False
    finally:
        ev.to_mesh_clear()
    M = np.array(obj.matrix_world, dtype=np.float64)
    v = co.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]
    if obj.modifiers:
        notes.append(f"{len(obj.modifiers)} modifiers applied to a copy")
    return v, tri.reshape(-1, 3).astype(np.int64), is_smooth, notes


def check_object(obj) -> str | None:
    """Why ``obj`` cannot be cracked, or None."""
    if obj is None:
        return "no active object: select a mesh object to crack"
    if obj.type != "MESH":
        return f"'{obj.name}' is not a mesh object (it is {obj.type.lower()}): crack a mesh"
    if abs(np.linalg.det(np.array(obj.matrix_world)[:3, :3])) < 1e-12:
        return f"'{obj.name}' has a zero scale on some axis: its surface has no area"
    return None


def add_object(context, source, data: dict, look: str, smooth: bool, frames: int, iterations: int):
    """The new ``<name>.cracked`` object (module doc), linked beside ``source`` and made active."""
    from crackle.blender import materials

    M = np.array(source.matrix_world, dtype=np.float64)
    Minv = np.linalg.inv(M)
    local = data["vertices"] @ Minv[:3, :3].T + Minv[:3, 3]
    f = data["faces"]
    me = bpy.data.meshes.new(f"{source.name}.cracked")
    me.vertices.add(len(local))
    me.vertices.foreach_set("co", local.astype(np.float32).ravel())
    me.loops.add(f.size)
    me.loops.foreach_set("vertex_index", f.astype(np.int32).ravel())
    me.polygons.add(len(f))
    me.polygons.foreach_set("loop_start", np.arange(0, f.size, 3, dtype=np.int32))
    me.update(calc_edges=True)
    me.polygons.foreach_set("use_smooth", (data["smooth"] & smooth).astype(bool))
    for name, arr in data["point"].items():
        kind = "INT" if arr.dtype.kind in "iu" else "FLOAT"
        a = me.attributes.new(name, kind, "POINT")
        a.data.foreach_set("value", arr.astype(np.int32 if kind == "INT" else np.float32))
    for name, arr in data["face"].items():
        kind = "INT" if arr.dtype.kind in "iu" else "FLOAT"
        a = me.attributes.new(name, kind, "FACE")
        a.data.foreach_set("value", arr.astype(np.int32 if kind == "INT" else np.float32))
    me.validate(clean_customdata=False)
    obj = bpy.data.objects.new(me.name, me)
    obj.matrix_world = source.matrix_world.copy()
    for coll in source.users_collection or [context.scene.collection]:
        coll.objects.link(obj)
    obj.data.materials.append(materials.build(look, f"{obj.name}.{look}", frames=bool(frames)))
    if frames:
        _animate(obj, data, frames, iterations)
    for o in context.view_layer.objects.selected:
        o.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj
    return obj


def _animate(obj, data: dict, frames: int, iterations: int) -> None:
    """The cracking as an animation: the material's ``crack_progress`` (iteration) keyed every
    ``frames`` iterations, one timeline frame each, and a shape key ``widened`` from the closed
    surface (``rest``) to the open gaps over the last frame."""
    scene = bpy.context.scene
    start = scene.frame_start
    keys = list(range(0, iterations + 1, max(1, int(frames))))
    if keys[-1] != iterations:
        keys.append(iterations)
    node = obj.active_material.node_tree.nodes["crack_progress"]
    sock = node.outputs[0]
    for k, it in enumerate(keys):
        sock.default_value = float(it)
        sock.keyframe_insert("default_value", frame=start + k)
    M = np.linalg.inv(np.array(obj.matrix_world, dtype=np.float64))
    rest = data["rest"] @ M[:3, :3].T + M[:3, 3]
    basis = obj.shape_key_add(name="Basis", from_mix=False)
    basis.data.foreach_set("co", rest.astype(np.float32).ravel())
    opened = obj.shape_key_add(name="widened", from_mix=False)
    opened.data.foreach_set("co", np.array([v.co for v in obj.data.vertices], np.float32).ravel())
    end = start + len(keys) - 1
    opened.value = 0.0
    opened.keyframe_insert("value", frame=max(start, end - 1))
    opened.value = 1.0
    opened.keyframe_insert("value", frame=end)
    scene.frame_end = max(scene.frame_end, end)


class CRACKLE_OT_crack(bpy.types.Operator):
    """Grow a stress-driven crack network on the active mesh (crackle; the original stays as it is)"""

    bl_idname = "object.crackle_crack"
    bl_label = "Crack Surface"
    bl_options = {"REGISTER", "UNDO"}

    preset: EnumProperty(name="Preset", items=_preset_items, description="crackle's preset: the material that cracks")
    spacing: FloatProperty(name="Spacing", default=0.0, min=0.0, subtype="DISTANCE", unit="LENGTH",
                           description="Mean crack spacing in model units (0: the preset's, a fraction of √area)")
    seed: IntProperty(name="Seed", default=0, min=0, description="Random seed")
    finish: BoolProperty(name="Finish", default=False, description="Crack tips run on to a crack or the boundary (§6.4)")
    widen: BoolProperty(name="Widen", default=True, description="Open the cracks into gaps with walls (§6.2)")
    curl: BoolProperty(name="Curl", default=False, description="Curl the crack rims (§6.3)")
    look: EnumProperty(name="Look", items=_LOOKS, default="AUTO", description="The material built from the attributes")
    toughness: FloatProperty(name="Toughness ×", default=1.0, min=0.05, max=20.0,
                             description="Scales the preset's toughness: tougher, fewer cracks")
    shrinkage: FloatProperty(name="Shrinkage ×", default=1.0, min=0.0, max=20.0,
                             description="Scales the preset's initial shrinkage: the stress that cracks it")
    iterations: IntProperty(name="Iterations", default=0, min=0, max=100000,
                            description="Iterations of the run (0: the preset's)")
    frames: IntProperty(name="Frames", default=0, min=0, max=100000,
                        description="Animate the cracking: a timeline frame every N iterations (0: none)")

    @classmethod
    def poll(cls, context):
        return context.mode == "OBJECT"

    # -- the run
    def _prepare(self, context):
        """Checks and starts the run; returns an error message or None."""
        obj = context.active_object
        why = check_object(obj)
        if why:
            return why
        try:
            v, f, smooth, notes = _triangles(obj, context)
            if len(f) == 0:
                return f"'{obj.name}' has no faces to crack"
            v, f, more = geometry.clean_triangles(v, f)
            config = geometry.settings(self.preset, self.spacing, {"toughness": self.toughness,
                                                                   "shrinkage": self.shrinkage,
                                                                   "iterations": self.iterations}, self.finish)
            self._sim = geometry.start(v, f, config, self.seed)
        except (ValueError, RuntimeError) as exc:  # crackle's errors are ValueErrors; the core's too
            return f"'{obj.name}': {exc}"
        self._source = obj
        self._smooth = smooth
        self._notes = notes + more
        self._total = geometry.total_iterations(self._sim)
        self._t0 = time.perf_counter()
        return None

    def _complete(self, context):
        from crackle.outputs import looks

        sim = self._sim
        try:
            if self.finish:
                sim.finish()
            res = sim.result()
            look = looks.look_for(res.config) if self.look == "AUTO" else self.look
            data = geometry.object_mesh(res, res.config, widen=self.widen, curl=self.curl)
            obj = add_object(context, self._source, data, look, self._smooth, self.frames,
                             int(res.counts.get("iterations", self._total)))
        except (ValueError, RuntimeError) as exc:
            self.report({"ERROR"}, f"'{self._source.name}': {exc}")
            return {"CANCELLED"}
        finally:
            self._sim = None
        secs = time.perf_counter() - self._t0
        note = f" ({'; '.join(self._notes)})" if self._notes else ""
        self.report({"INFO"}, f"{obj.name}: {res.counts.get('crack_edges', 0)} crack edges, "
                              f"{len(data['faces'])} faces, {look} look, {secs:.1f} s{note}")
        return {"FINISHED"}

    def execute(self, context):
        why = self._prepare(context)
        if why:
            self.report({"ERROR"}, why)
            return {"CANCELLED"}
        try:
            self._sim.run(progress=False)
        except (ValueError, RuntimeError) as exc:
            self.report({"ERROR"}, f"'{self._source.name}': {exc}")
            return {"CANCELLED"}
        return self._complete(context)

    # -- modal, from the UI
    def invoke(self, context, event):
        why = self._prepare(context)
        if why:
            self.report({"ERROR"}, why)
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0, max(1, self._total))
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        self._status(context, 0)
        return {"RUNNING_MODAL"}

    def _status(self, context, it):
        if context.workspace is not None:
            context.workspace.status_text_set(f"crackle: {self.preset}, iteration {it}/{self._total} (Esc to cancel)")

    def _end_modal(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)

    def modal(self, context, event):
        if event.type == "ESC":
            self._end_modal(context)
            self._sim = None
            self.report({"WARNING"}, "crackle: cancelled, nothing added")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        t = time.perf_counter()
        alive = True
        try:
            while alive and time.perf_counter() - t < MODAL_SLICE:
                alive = self._sim.step()
        except (ValueError, RuntimeError) as exc:
            self._end_modal(context)
            self.report({"ERROR"}, f"'{self._source.name}': {exc}")
            return {"CANCELLED"}
        it = int(self._sim.iteration)
        context.window_manager.progress_update(it)
        self._status(context, it)
        if alive:
            return {"RUNNING_MODAL"}
        self._end_modal(context)
        return self._complete(context)

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        for name in ("preset", "spacing", "seed", "look", "toughness", "shrinkage", "iterations",
                     "finish", "widen", "curl", "frames"):
            layout.prop(self, name)


class CRACKLE_PT_panel(bpy.types.Panel):
    bl_label = "Crackle"
    bl_idname = "CRACKLE_PT_panel"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Crackle"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        why = check_object(obj)
        if why:
            layout.label(text=why, icon="INFO")
        col = layout.column()
        col.enabled = why is None
        col.operator(CRACKLE_OT_crack.bl_idname, icon="MOD_EXPLODE")
        if obj is not None and obj.name.endswith(".cracked") and obj.type == "MESH":
            layout.label(text="attributes: crack_distance, glaze, crack_set, plate")


def menu_func(self, context):
    self.layout.operator(CRACKLE_OT_crack.bl_idname, icon="MOD_EXPLODE")


CLASSES = (CRACKLE_OT_crack, CRACKLE_PT_panel)
