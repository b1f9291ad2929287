"""crackle's Blender extension: the add-on itself lives in the bundled crackle wheel
(crackle.blender), so that it can also be registered from a plain bpy session."""


def register():
    from crackle import blender

    blender.register()


def unregister():
    from crackle import blender

    blender.unregister()
