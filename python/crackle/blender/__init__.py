"""crackle inside Blender (4.2+; tested with bpy 5.0.1): the add-on.

    import bpy, crackle.blender
    crackle.blender.register()
    bpy.ops.object.crackle_crack(preset="mud", seed=1)   # on the active mesh object

:func:`register` adds the operator ``object.crackle_crack`` (Object ▸ Crack Surface, and the
sidebar's Crackle tab); :func:`unregister` removes it. The extension built by ``make blender``
(``dist/crackle-blender-<version>.zip``, Blender's "Install from Disk") calls the same two.
The parts: :mod:`crackle.blender.geometry` (arrays, no Blender), :mod:`.materials`,
:mod:`.operator`. Importing this package needs no ``bpy``; registering does.
"""

from __future__ import annotations


def register() -> None:
    import bpy

    from crackle.blender import operator

    if getattr(operator.CRACKLE_OT_crack, "is_registered", False):  # again (e.g. after factory settings)
        unregister()
    for cls in operator.CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.VIEW3D_MT_object.append(operator.menu_func)


def unregister() -> None:
    import bpy

    from crackle.blender import operator

    bpy.types.VIEW3D_MT_object.remove(operator.menu_func)
    for cls in reversed(operator.CLASSES):
        bpy.utils.unregister_class(cls)
