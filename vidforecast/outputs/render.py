"""The offscreen OpenGL renderer: skeletons drawn into an RGBA overlay with pyrender on OSMesa.

Rendering uses pyrender on OSMesa (software OpenGL, no display or GPU needed). The skeletons of
a frame arrive as one mesh with per-vertex colours (:mod:`vidforecast.outputs.mesh` builds and
lights it in numpy) and are drawn unlit: one draw call per frame, however many skeletons. The
overlay is composited onto the frame by :mod:`vidforecast.outputs.composite`.

Coordinates: joints are given in the camera frame with OpenCV axes (x right, y down, z
forward), metres; :class:`Camera` is the matching pinhole. pyrender uses OpenGL axes (y up, z
backward), so points and normals are mapped with diag(1, -1, -1) before drawing.

pyrender is an optional dependency (``pip install "vidforecast[render]"``, plus the system
libraries libgl1 and libosmesa6): this module imports without it, and
:func:`renderer_available` says whether rendering works here.
"""

from __future__ import annotations

import ctypes
import functools
import os
import re
from collections.abc import Hashable
from types import ModuleType
from typing import Any

import numpy as np

from vidforecast.geometry.camera import Intrinsics
from vidforecast.outputs.composite import OverlayCrop
from vidforecast.outputs.mesh import SkeletonStyle, shade, skeleton_geometry

# pyrender picks its OpenGL platform from this variable, and PyOpenGL reads it once, on its
# first import: it must be set before anything imports OpenGL. A user's own choice (e.g. "egl"
# on a machine with a GPU) is kept.
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

RGBA = tuple[float, float, float, float]
# a skeleton to draw: (J, 3) joints and its colour, optionally its radii as a multiple of the style's
Skeleton = tuple[np.ndarray, RGBA] | tuple[np.ndarray, RGBA, float]
MAX_RADIUS_SCALE = 10.0

# OpenCV camera axes -> OpenGL camera axes (a rotation: triangle winding is kept)
CV_TO_GL = np.array([1.0, -1.0, -1.0])
Z_NEAR_M, Z_FAR_M = 0.05, 200.0
Camera = Intrinsics  # the renderer draws with the same pinhole the translation stage uses


def _import_pyrender() -> ModuleType:
    import numpy

    # pyrender 0.1.45 (its last release) still uses np.infty, which numpy 2 removed
    # (pyrender/mesh.py, Mesh.bounds).
    if not hasattr(numpy, "infty"):
        numpy.infty = numpy.inf  # type: ignore[attr-defined]  # restored for pyrender, which numpy 2 dropped
    import pyrender

    return pyrender


def _context_key() -> Hashable:
    """A hashable, comparable id of the current OpenGL context."""
    import OpenGL.contextdata

    ctx = OpenGL.contextdata.getContext()
    try:
        return ctypes.cast(ctx, ctypes.c_void_p).value
    except (TypeError, ctypes.ArgumentError):
        return ctx  # already a plain value (an int on some platforms)


def _make_program_cache(pyrender: ModuleType) -> Any:
    """pyrender's ShaderProgramCache, keyed on the context's address instead of its handle object.

    Why: ``ShaderProgramCache.get_program`` keys programs on ``OpenGL.contextdata.getContext()``.
    Under OSMesa that is a *new* ctypes ``OSMesaContext_pointer`` object on every call; ctypes
    pointers hash by address but compare by identity, so the key never matches and every draw
    call compiles and links a fresh GLSL program (leaking the old ones until the renderer is
    deleted). Measured at 1280x720 with 12 skeletons drawn as 12 lit meshes and Mesa's own
    shader disk cache off (a fresh machine, CI): 4200 ms/frame, against 176 ms with this fix
    (with Mesa's disk cache warm: 391 vs 207 ms). Keying on the integer address fixes it.
    """
    from pyrender.shader_program import ShaderProgram, ShaderProgramCache

    class ContextAddressProgramCache(ShaderProgramCache):
        def get_program(self, vertex_shader, fragment_shader, geometry_shader=None, defines=None):
            defines = dict(defines or {})
            names = sorted(os.path.basename(f) for f in (vertex_shader, fragment_shader, geometry_shader) if f)
            key = (_context_key(), tuple(names), tuple(sorted(defines.items())))
            program = self._program_cache.get(key)
            if program is None:

                def full(fn):
                    return None if fn is None else os.path.join(self.shader_dir, fn)

                program = ShaderProgram(
                    vertex_shader=full(vertex_shader),
                    fragment_shader=full(fragment_shader),
                    geometry_shader=full(geometry_shader),
                    defines=defines,
                )
                self._program_cache[key] = program
            return program

    return ContextAddressProgramCache()


class SkeletonRenderer:
    """Draw many skeletons per frame into an RGBA overlay, reusing one offscreen OpenGL context.

    ``parents``: (J,) parent index of each joint, -1 for the root (e.g. ``skeleton.PARENTS``).
    All skeletons of a frame become one mesh with per-vertex colours: one draw call per frame.

    With ``PYOPENGL_PLATFORM=egl`` (not the default) keep one renderer alive at a time:
    pyrender's EGL ``delete_context`` calls eglTerminate on the process's shared display, which
    breaks every other live renderer.
    """

    def __init__(
        self,
        camera: Intrinsics,
        parents: np.ndarray,
        style: SkeletonStyle | None = None,
        *,
        fix_shader_cache: bool = True,
    ) -> None:
        pyrender = _import_pyrender()
        self._pyrender = pyrender
        self.camera = camera
        self.parents = np.asarray(parents, dtype=np.int64)
        self.style = style or SkeletonStyle()
        self._r = pyrender.OffscreenRenderer(int(camera.width), int(camera.height))
        if fix_shader_cache:  # False only to measure the difference
            self._r._renderer._program_cache = _make_program_cache(pyrender)
        self._scene = pyrender.Scene(bg_color=(0.0, 0.0, 0.0, 0.0), ambient_light=(0.0, 0.0, 0.0))
        # +0.5: OpenCV puts pixel centres at integer coordinates, OpenGL at half-integers
        cam = pyrender.IntrinsicsCamera(
            fx=camera.fx, fy=camera.fy, cx=camera.cx + 0.5, cy=camera.cy + 0.5, znear=Z_NEAR_M, zfar=Z_FAR_M
        )
        self._scene.add(cam, pose=np.eye(4))
        # OPAQUE: pyrender draws without blending, so the overlay's alpha is exactly the vertex
        # colour's alpha where a skeleton is in front, and 0 elsewhere. White: the vertex colours
        # carry everything.
        self._material = pyrender.MetallicRoughnessMaterial(baseColorFactor=(1.0, 1.0, 1.0, 1.0), alphaMode="OPAQUE")
        self._mesh_node = None

    def render(self, skeletons: list[Skeleton]) -> np.ndarray:
        """Draw skeletons, each ``(joints (J, 3) camera frame OpenCV axes metres, RGBA in 0..1)``, or
        with a third item: the skeleton's joint and bone radii as a multiple of the style's.

        Returns RGBA uint8 (H, W, 4), alpha 0 where nothing was drawn. Nearer skeletons hide
        farther ones (a colour's alpha is its opacity in the overlay, not blending between skeletons).
        """
        return self.render_crop(skeletons).full(int(self.camera.width), int(self.camera.height))

    def render_crop(self, skeletons: list[Skeleton]) -> OverlayCrop:
        """As :meth:`render`, but only the rectangle the skeletons can cover is cleared, drawn
        and read back (a scissor box from their projected joints): at 720p two people fill a
        fraction of the frame, and clearing and reading back the rest cost as much as drawing."""
        if self._r is None:
            raise RuntimeError("SkeletonRenderer.render() after close()")
        empty = OverlayCrop(0, 0, np.zeros((0, 0, 4), np.uint8))
        if self._mesh_node is not None:
            self._scene.remove_node(self._mesh_node)
            self._mesh_node = None
        if len(skeletons) == 0:
            return empty
        joints = np.empty((len(skeletons), len(self.parents), 3))
        colours = np.empty((len(skeletons), 4))
        scale = np.ones(len(skeletons))
        for i, (j, rgba, *size) in enumerate(skeletons):
            j = np.asarray(j, dtype=np.float64)
            if size:
                scale[i] = float(size[0])
                if not 0.0 < scale[i] <= MAX_RADIUS_SCALE:
                    raise ValueError(f"a radius scale must be above 0 and at most {MAX_RADIUS_SCALE}, got {size[0]}")
            if j.shape != (len(self.parents), 3):
                raise ValueError(f"joints must be ({len(self.parents)}, 3), got {j.shape}")
            c = np.asarray(rgba, dtype=np.float64)
            if c.shape != (4,) or not np.all((c >= 0.0) & (c <= 1.0)):
                raise ValueError(f"colour must be 4 numbers in 0..1 (RGBA), got {rgba}")
            joints[i], colours[i] = j, c
        # nothing behind or too close to the camera: it would be clipped or blow up
        joints[joints[..., 2] < Z_NEAR_M] = np.nan
        pos, nrm, faces, owner = skeleton_geometry(joints, self.parents, self.style, scale)
        box = self._pixel_box(joints, float(scale.max()))
        if len(faces) == 0 or box is None:
            return empty
        vcol = np.empty((len(pos), 4), np.float32)
        vcol[:, :3] = shade(nrm, pos, colours[owner, :3])
        vcol[:, 3] = colours[owner, 3]
        prim = self._pyrender.Primitive(
            positions=pos * CV_TO_GL.astype(np.float32), color_0=vcol, indices=faces, material=self._material
        )
        self._mesh_node = self._scene.add(self._pyrender.Mesh([prim]))
        return self._draw(*box)

    def _pixel_box(self, joints: np.ndarray, scale: float = 1.0) -> tuple[int, int, int, int] | None:
        """(x0, y0, x1, y1), exclusive ends, of the pixels that (S, J, 3) camera-frame joints'
        spheres (radii at most ``scale`` times the style's) can touch, clipped to the image; None if
        none is in view. Bones lie between joints, so the joints' spheres bound them too."""
        c = self.camera
        p = joints.reshape(-1, 3)
        p = p[np.isfinite(p).all(axis=1)]
        if not len(p):
            return None
        z = p[:, 2]
        u, v = c.fx * p[:, 0] / z + c.cx, c.fy * p[:, 1] / z + c.cy
        margin = max(c.fx, c.fy) * scale * max(self.style.joint_radius_m, self.style.bone_radius_m) / z + 2.0
        x0, x1 = int(np.floor(max(0.0, (u - margin).min()))), int(np.ceil(min(c.width, (u + margin).max())))
        y0, y1 = int(np.floor(max(0.0, (v - margin).min()))), int(np.ceil(min(c.height, (v + margin).max())))
        return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None

    def _draw(self, x0: int, y0: int, x1: int, y1: int) -> OverlayCrop:
        flags = self._pyrender.RenderFlags.RGBA | self._pyrender.RenderFlags.FLAT
        r = self._r
        h = int(self.camera.height)
        if r._platform.supports_framebuffers():  # EGL / pyglet: pyrender reads RGBA itself
            color, _ = r.render(self._scene, flags=flags)
            return OverlayCrop(x0, y0, np.ascontiguousarray(color[y0:y1, x0:x1]))
        # OSMesa has no framebuffer objects, and OffscreenRenderer.render then reads back RGB
        # only (plus a depth buffer we do not need): draw through its Renderer and read RGBA.
        from OpenGL import GL

        r._platform.make_current()
        GL.glEnable(GL.GL_SCISSOR_TEST)  # clears and draws only inside the box (OpenGL rows: bottom-up)
        GL.glScissor(x0, h - y1, x1 - x0, y1 - y0)
        try:
            r._renderer.render(self._scene, flags)
        finally:
            GL.glDisable(GL.GL_SCISSOR_TEST)
        GL.glReadBuffer(GL.GL_FRONT)
        buf = GL.glReadPixels(x0, h - y1, x1 - x0, y1 - y0, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE)
        return OverlayCrop(x0, y0, np.frombuffer(buf, dtype=np.uint8).reshape(y1 - y0, x1 - x0, 4)[::-1].copy())

    def close(self) -> None:
        if self._r is not None:
            self._r.delete()
            self._r = None

    def __enter__(self) -> SkeletonRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@functools.lru_cache(maxsize=1)
def renderer_available() -> tuple[bool, str]:
    """(True, "OSMesa <Mesa version> ...") if offscreen rendering works here, else (False, reason)."""
    platform = os.environ.get("PYOPENGL_PLATFORM", "osmesa")
    try:
        pyrender = _import_pyrender()
    except ImportError as err:
        return False, f"pyrender is not installed ({err}); pip install 'pyrender>=0.1.45' 'PyOpenGL>=3.1.5'"
    except Exception as err:  # PyOpenGL raises various errors when libOSMesa/libGL is missing
        return False, f"OpenGL ({platform}) cannot load: {err}; on Debian/Ubuntu: apt-get install libgl1 libosmesa6"
    try:
        from OpenGL import GL

        r = pyrender.OffscreenRenderer(8, 8)
        try:
            version = GL.glGetString(GL.GL_VERSION).decode()
            device = GL.glGetString(GL.GL_RENDERER).decode()
        finally:
            r.delete()
    except AttributeError as err:  # PyOpenGL 3.1.0 (what pyrender pins) lacks OSMesaCreateContextAttribs
        return False, f"{platform} offscreen context failed ({err}); pip install 'PyOpenGL>=3.1.5'"
    except Exception as err:
        return False, f"{platform} offscreen context failed: {err}"
    if platform == "osmesa":
        m = re.search(r"Mesa ([\w.\-]+)", version)
        return True, f"OSMesa {m.group(1) if m else version} (OpenGL {version.split(' Mesa')[0]}, {device})"
    return True, f"{platform.upper()} (OpenGL {version}, {device})"
