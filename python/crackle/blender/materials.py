"""The new object's material per look, built from its mesh attributes (crackle.blender.geometry)
as ordinary shader nodes, so that it can be edited in the node editor:

- ``mud``: earth whose plates differ a little in tone (White Noise of ``plate``), walls in the
  crack colour (``crack_wall``), rough;
- ``glaze``: ivory ceramic, mix(surface, crack, ``glaze``) under a glossy coat;
- ``glass``: clear glass (transmission) mixed with a white scatter by ``glaze``² · 0.9, walls white.

Colours come from :mod:`crackle.outputs.looks`, the same as ``crackle render``'s. Where frames
are asked for, a ``crack_progress`` value (keyframed by the operator) hides cracks whose
``crack_iteration`` is later.
"""

from __future__ import annotations

import bpy

from crackle.outputs import looks


def _attr(nodes, name: str, x: float, y: float):
    n = nodes.new("ShaderNodeAttribute")
    n.attribute_type = "GEOMETRY"
    n.attribute_name = name
    n.label = name
    n.location = (x, y)
    return n


def _sock(sockets, identifier: str):
    for s in sockets:
        if s.identifier == identifier:
            return s
    raise KeyError(identifier)


def _mix_rgb(nodes, links, fac, a, b, x: float, y: float):
    """A colour Mix node: a where fac = 0, b where fac = 1 (a, b: sockets or RGB tuples)."""
    m = nodes.new("ShaderNodeMix")
    m.data_type = "RGBA"
    m.location = (x, y)
    links.new(fac, _sock(m.inputs, "Factor_Float"))
    for ident, val in (("A_Color", a), ("B_Color", b)):
        if isinstance(val, tuple):
            _sock(m.inputs, ident).default_value = (*val, 1.0)
        else:
            links.new(val, _sock(m.inputs, ident))
    return _sock(m.outputs, "Result_Color")


def _math(nodes, links, op: str, a, b, x: float, y: float):
    m = nodes.new("ShaderNodeMath")
    m.operation = op
    m.location = (x, y)
    for i, val in enumerate((a, b)):
        if isinstance(val, (int, float)):
            m.inputs[i].default_value = float(val)
        else:
            links.new(val, m.inputs[i])
    return m.outputs[0]


def _crack_mask(nodes, links, fac, progress, x: float, y: float):
    """fac, hidden where the nearest crack opened after ``progress`` (an iteration count)."""
    if progress is None:
        return fac
    it = _attr(nodes, "crack_iteration", x - 400, y - 200).outputs["Fac"]
    shown = _math(nodes, links, "LESS_THAN", it, progress, x - 200, y - 200)
    return _math(nodes, links, "MULTIPLY", fac, shown, x, y)


def build(look: str, name: str, frames: bool = False) -> bpy.types.Material:
    """A new material for ``look`` (mud, glaze or glass) reading the object's attributes."""
    lk = looks.get(look)
    mat = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):  # from 5.0 every material has its node tree
        mat.use_nodes = True
    mat["crackle_look"] = look
    nt = mat.node_tree
    nodes, links = nt.nodes, nt.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    out.location = (900, 0)
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.location = (400, 0)
    progress = None
    if frames:
        val = nodes.new("ShaderNodeValue")
        val.name = val.label = "crack_progress"
        val.location = (-900, -400)
        val.outputs[0].default_value = 1e9
        progress = val.outputs[0]
    wall = _attr(nodes, "crack_wall", -700, 200).outputs["Fac"]
    bsdf.inputs["Roughness"].default_value = float(lk["roughness"])
    if look == "mud":
        plate = _attr(nodes, "plate", -900, -100).outputs["Fac"]
        noise = nodes.new("ShaderNodeTexWhiteNoise")
        noise.noise_dimensions = "1D"
        noise.location = (-700, -100)
        links.new(plate, noise.inputs["W"])
        tone = nodes.new("ShaderNodeMapRange")
        tone.location = (-500, -100)
        tone.inputs["To Min"].default_value = 0.92
        tone.inputs["To Max"].default_value = 1.08
        links.new(noise.outputs["Value"], tone.inputs["Value"])
        toned = nodes.new("ShaderNodeMix")
        toned.data_type = "RGBA"
        toned.blend_type = "MULTIPLY"
        toned.location = (-300, -100)
        _sock(toned.inputs, "Factor_Float").default_value = 1.0
        _sock(toned.inputs, "A_Color").default_value = (*lk["surface"], 1.0)
        links.new(tone.outputs["Result"], _sock(toned.inputs, "B_Color"))
        colour = _mix_rgb(nodes, links, _crack_mask(nodes, links, wall, progress, -300, 250),
                          _sock(toned.outputs, "Result_Color"), tuple(lk["crack"]), -100, 100)
        links.new(colour, bsdf.inputs["Base Color"])
        links.new(bsdf.outputs[0], out.inputs["Surface"])
    elif look == "glaze":
        glaze = _attr(nodes, "glaze", -700, -100).outputs["Fac"]
        fac = _math(nodes, links, "MAXIMUM", glaze, wall, -500, 0)
        colour = _mix_rgb(nodes, links, _crack_mask(nodes, links, fac, progress, -300, 0),
                          tuple(lk["surface"]), tuple(lk["crack"]), -100, 0)
        links.new(colour, bsdf.inputs["Base Color"])
        bsdf.inputs["Roughness"].default_value = 0.12
        bsdf.inputs["Coat Weight"].default_value = 0.6
        bsdf.inputs["Coat Roughness"].default_value = 0.05
        links.new(bsdf.outputs[0], out.inputs["Surface"])
    else:  # glass
        glaze = _attr(nodes, "glaze", -900, -100).outputs["Fac"]
        sq = _math(nodes, links, "POWER", glaze, 2.0, -700, -100)
        scatter = _math(nodes, links, "MULTIPLY", sq, 0.9, -500, -100)
        fac = _math(nodes, links, "MAXIMUM", scatter, wall, -300, -100)
        fac = _crack_mask(nodes, links, fac, progress, -100, -100)
        bsdf.inputs["Base Color"].default_value = (*lk["surface"], 1.0)
        bsdf.inputs["Transmission Weight"].default_value = 1.0
        bsdf.inputs["IOR"].default_value = 1.5
        bsdf.inputs["Roughness"].default_value = float(lk["roughness"])
        white = nodes.new("ShaderNodeBsdfDiffuse")
        white.location = (400, -350)
        white.inputs["Color"].default_value = (*lk["crack"], 1.0)
        mix = nodes.new("ShaderNodeMixShader")
        mix.location = (700, 0)
        links.new(fac, mix.inputs["Fac"])
        links.new(bsdf.outputs[0], mix.inputs[1])
        links.new(white.outputs[0], mix.inputs[2])
        links.new(mix.outputs[0], out.inputs["Surface"])
    return mat
