"""The camera and the upright world: intrinsics and depth, the camera's up, the 25 fps grid, the canonical frame."""
