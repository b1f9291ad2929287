"""Layer 4: everything a run writes: the output folder, post-processing, exports, crack map,
renderer, textures, animation, looks."""
