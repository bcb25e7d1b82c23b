"""Offscreen 3D skeletons over video frames: joints as spheres, bones as cylinders.

Rendering uses pyrender on OSMesa (software OpenGL, no display or GPU needed). All skeletons
of a frame become one vertex/index array built with numpy (a unit sphere and a unit cylinder,
instanced by numpy transforms), lit per vertex in numpy (:func:`shade`) and drawn as one unlit
pyrender mesh with per-vertex colours: one draw call per frame, however many skeletons.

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
from dataclasses import dataclass

import cv2
import numpy as np

from vidforecast.camera import Intrinsics

# pyrender picks its OpenGL platform from this variable, and PyOpenGL reads it once, on its
# first import: it must be set before anything imports OpenGL. A user's own choice (e.g. "egl"
# on a machine with a GPU) is kept.
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

RGBA = tuple[float, float, float, float]

OBSERVED_RGBA: RGBA = (0.90, 0.08, 0.08, 1.0)
# forecast skeletons: light green at the first shown future step -> dark green at the last (1 s)
FORECAST_LIGHT_RGBA: RGBA = (0.55, 1.00, 0.45, 1.0)
FORECAST_DARK_RGBA: RGBA = (0.00, 0.42, 0.05, 1.0)

# vertex lighting (see shade()): a light above, left of and behind the camera, OpenCV axes
LIGHT_DIR_CV = np.array([-0.35, -0.6, -0.72]) / np.linalg.norm([-0.35, -0.6, -0.72])  # towards the light
AMBIENT, DIFFUSE, SPECULAR = 0.45, 0.7, 0.25
# OpenCV camera axes -> OpenGL camera axes (a rotation: triangle winding is kept)
CV_TO_GL = np.array([1.0, -1.0, -1.0])
Z_NEAR_M, Z_FAR_M = 0.05, 200.0
Camera = Intrinsics  # the renderer draws with the same pinhole the translation stage uses


@dataclass
class SkeletonStyle:
    joint_radius_m: float = 0.025
    bone_radius_m: float = 0.012
    # icosphere: 42 vertices per joint; at 720p a joint is ~15 px across, and 2 (162
    # vertices) looks the same while costing ~1.7x the frame time under software OpenGL
    sphere_subdivisions: int = 1
    cylinder_sections: int = 12


def forecast_colours(n_future_shown: int) -> list[RGBA]:
    """Colours for the forecast skeletons shown, nearest future first: light green -> dark green.

    The observed past is drawn in :data:`OBSERVED_RGBA` (red).
    """
    if n_future_shown <= 0:
        return []
    light, dark = np.array(FORECAST_LIGHT_RGBA), np.array(FORECAST_DARK_RGBA)
    if n_future_shown == 1:
        return [tuple(float(x) for x in dark)]
    t = np.linspace(0.0, 1.0, n_future_shown)[:, None]
    return [tuple(float(x) for x in row) for row in (1 - t) * light + t * dark]


@dataclass
class OverlayCrop:
    """The part of an RGBA overlay that can hold drawing: ``rgba`` (h, w, 4) uint8 whose top-left
    pixel is at column ``x0``, row ``y0`` of the frame. Everything outside it is transparent."""

    x0: int
    y0: int
    rgba: np.ndarray

    def full(self, width: int, height: int) -> np.ndarray:
        """The whole overlay, (height, width, 4) uint8."""
        out = np.zeros((height, width, 4), np.uint8)
        h, w = self.rgba.shape[:2]
        out[self.y0 : self.y0 + h, self.x0 : self.x0 + w] = self.rgba
        return out


def composite(frame_bgr: np.ndarray, overlay: np.ndarray | OverlayCrop) -> np.ndarray:
    """Alpha-composite an RGBA uint8 overlay (the frame's size, or an :class:`OverlayCrop` inside
    it) onto a BGR uint8 frame; returns a new BGR uint8 frame."""
    frame = np.asarray(frame_bgr)
    crop = overlay if isinstance(overlay, OverlayCrop) else OverlayCrop(0, 0, np.asarray(overlay))
    over = crop.rgba
    if frame.ndim != 3 or frame.shape[2] != 3 or over.ndim != 3 or over.shape[2] != 4:
        raise ValueError(f"frame must be (H, W, 3) and overlay (h, w, 4), got {frame.shape} and {over.shape}")
    if not isinstance(overlay, OverlayCrop) and over.shape[:2] != frame.shape[:2]:
        raise ValueError(f"a full overlay must have the frame's size, got {frame.shape} and {over.shape}")
    if (
        crop.x0 < 0
        or crop.y0 < 0
        or crop.y0 + over.shape[0] > frame.shape[0]
        or crop.x0 + over.shape[1] > frame.shape[1]
    ):
        raise ValueError(
            f"overlay crop {over.shape[1]}x{over.shape[0]} at ({crop.x0}, {crop.y0}) does not fit a frame of {frame.shape[1]}x{frame.shape[0]}"
        )
    if frame.dtype != np.uint8 or over.dtype != np.uint8:
        raise ValueError(f"frame and overlay must be uint8, got {frame.dtype} and {over.dtype}")
    out = frame.copy()
    alpha = np.ascontiguousarray(over[..., 3])
    bx, by, bw, bh = cv2.boundingRect(alpha)  # of the pixels drawn on
    if bw == 0 or bh == 0:
        return out
    a = alpha[by : by + bh, bx : bx + bw]
    fg = cv2.cvtColor(np.ascontiguousarray(over[by : by + bh, bx : bx + bw]), cv2.COLOR_RGBA2BGR)
    box = np.s_[crop.y0 + by : crop.y0 + by + bh, crop.x0 + bx : crop.x0 + bx + bw]
    if cv2.countNonZero(cv2.inRange(a, 1, 254)) == 0:  # opaque skeletons (the usual case): a masked copy
        out[box] = cv2.copyTo(fg, a, out[box])
        return out
    a16 = a[..., None].astype(np.uint16)
    out[box] = ((fg.astype(np.uint16) * a16 + frame[box].astype(np.uint16) * (255 - a16) + 127) // 255).astype(np.uint8)
    return out


def draw_label(frame_bgr: np.ndarray, text: str, centre_px: tuple[float, float]) -> None:
    """Write ``text`` in white with a dark outline, centred on a pixel, in place; kept inside the
    frame, skipped if the pixel is not finite."""
    if not np.all(np.isfinite(centre_px)):
        return
    h, w = frame_bgr.shape[:2]
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, max(0.45, h / 900)
    thick = max(1, int(round(scale * 2)))
    (tw, th), _ = cv2.getTextSize(text, font, scale, thick)
    x = int(np.clip(centre_px[0] - tw / 2, 2, max(2, w - tw - 2)))
    y = int(np.clip(centre_px[1] + th / 2, th + 2, h - 3))
    cv2.putText(frame_bgr, text, (x, y), font, scale, (20, 20, 20), thick + 2, cv2.LINE_AA)
    cv2.putText(frame_bgr, text, (x, y), font, scale, (255, 255, 255), thick, cv2.LINE_AA)


# ---------------------------------------------------------------------------------------------
# geometry: unit templates, instanced with numpy


@functools.lru_cache(maxsize=8)
def _unit_sphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) vertices on the unit sphere (also its normals) and (F, 3) outward-wound faces."""
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    v = np.asarray(s.vertices, dtype=np.float64)
    return v / np.linalg.norm(v, axis=1, keepdims=True), np.asarray(s.faces, dtype=np.int64)


@functools.lru_cache(maxsize=8)
def _unit_cylinder(sections: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Open tube of radius 1 from z=0 to z=1: vertices (2n, 3), radial normals (2n, 3), faces (2n, 3).

    No caps: the joint spheres cover the ends.
    """
    ang = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang), np.zeros(sections)], axis=1)
    verts = np.concatenate([ring, ring + [0.0, 0.0, 1.0]])
    normals = np.concatenate([ring, ring])
    i = np.arange(sections)
    j = (i + 1) % sections
    # counter-clockwise seen from outside
    faces = np.concatenate([np.stack([i, j, j + sections], 1), np.stack([i, j + sections, i + sections], 1)])
    return verts, normals, faces


def skeleton_geometry(
    joints: np.ndarray, parents: np.ndarray, style: SkeletonStyle
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Spheres at joints and cylinders along bones for (S, J, 3) skeletons, as one mesh.

    Returns positions (V, 3) and unit normals (V, 3) float32 in the input's frame, faces
    (F, 3) uint32, and owner (V,) int64: the skeleton each vertex belongs to. Joints that are
    not finite are left out, with the bones that touch them.
    """
    parents = np.asarray(parents)
    joints = np.asarray(joints, dtype=np.float64).reshape(-1, len(parents), 3)
    n_skel = joints.shape[0]
    sv, sf = _unit_sphere(style.sphere_subdivisions)
    cv, cn, cf = _unit_cylinder(style.cylinder_sections)

    centres = joints.reshape(-1, 3)
    ok = np.isfinite(centres).all(axis=1)
    centres = centres[ok]
    sph_owner = np.repeat(np.repeat(np.arange(n_skel), len(parents))[ok], len(sv))
    sph_pos = (centres[:, None, :] + style.joint_radius_m * sv[None]).reshape(-1, 3)
    sph_nrm = np.broadcast_to(sv[None], (len(centres),) + sv.shape).reshape(-1, 3)
    sph_faces = (sf[None] + (np.arange(len(centres)) * len(sv))[:, None, None]).reshape(-1, 3)

    child = np.flatnonzero(parents >= 0)
    a = joints[:, parents[child]].reshape(-1, 3)
    d = joints[:, child].reshape(-1, 3) - a
    length = np.linalg.norm(d, axis=1)
    keep = np.isfinite(d).all(axis=1) & (length > 1e-9)
    bone_owner = np.repeat(np.repeat(np.arange(n_skel), len(child))[keep], len(cv))
    a, d, length = a[keep], d[keep], length[keep]
    u = d / length[:, None]
    # any vector not parallel to the bone, then an orthonormal frame (e1, e2, u)
    helper = np.where((np.abs(u[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(u, e1)
    rot = np.stack([e1, e2, u], axis=2)  # (B, 3, 3): columns are the tube's x, y, z axes
    r = style.bone_radius_m
    scale = np.stack([np.full_like(length, r), np.full_like(length, r), length], axis=1)
    rot_t = rot.transpose(0, 2, 1)  # row vectors: v @ R^T (matmul is ~5x faster than einsum here)
    cyl_pos = (a[:, None, :] + (cv[None] * scale[:, None, :]) @ rot_t).reshape(-1, 3)
    cyl_nrm = (cn[None] @ rot_t).reshape(-1, 3)
    cyl_faces = (cf[None] + (len(sph_pos) + np.arange(len(a)) * len(cv))[:, None, None]).reshape(-1, 3)

    positions = np.concatenate([sph_pos, cyl_pos]).astype(np.float32)
    normals = np.concatenate([sph_nrm, cyl_nrm]).astype(np.float32)
    faces = np.concatenate([sph_faces, cyl_faces]).astype(np.uint32)
    return positions, normals, faces, np.concatenate([sph_owner, bone_owner])


def shade(normals: np.ndarray, positions: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """Per-vertex Lambert + a soft highlight, in display (sRGB) values; all in OpenCV camera axes.

    Lighting is computed here, per vertex, and the mesh is drawn unlit (pyrender's FLAT
    shader interpolates the vertex colours): under software OpenGL pyrender's per-pixel PBR
    shader costs ~3x more per frame, and skeletons need no more than this.
    """
    # float32 throughout, and squared norms by einsum: 3x faster than float64 with np.linalg.norm
    n = np.asarray(normals, np.float32)
    pos = np.asarray(positions, np.float32)
    light = LIGHT_DIR_CV.astype(np.float32)
    view = -pos / np.maximum(np.sqrt(np.einsum("vi,vi->v", pos, pos)), 1e-9)[:, None]  # towards the camera
    ndl = np.clip(n @ light, 0.0, 1.0)
    half = light[None] + view
    half /= np.maximum(np.sqrt(np.einsum("vi,vi->v", half, half)), 1e-9)[:, None]
    spec = np.clip(np.einsum("vi,vi->v", n, half), 0.0, 1.0) ** 24
    out = np.asarray(rgb, np.float32) * (AMBIENT + DIFFUSE * ndl)[:, None] + (SPECULAR * spec)[:, None]
    return np.clip(out, 0.0, 1.0)


# ---------------------------------------------------------------------------------------------
# pyrender


def _import_pyrender():
    import numpy

    # pyrender 0.1.45 (its last release) still uses np.infty, which numpy 2 removed
    # (pyrender/mesh.py, Mesh.bounds).
    if not hasattr(numpy, "infty"):
        numpy.infty = numpy.inf
    import pyrender

    return pyrender


def _context_key():
    """A hashable, comparable id of the current OpenGL context."""
    import OpenGL.contextdata

    ctx = OpenGL.contextdata.getContext()
    try:
        return ctypes.cast(ctx, ctypes.c_void_p).value
    except (TypeError, ctypes.ArgumentError):
        return ctx  # already a plain value (an int on some platforms)


def _make_program_cache(pyrender):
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
    ):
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

    def render(self, skeletons: list[tuple[np.ndarray, RGBA]]) -> np.ndarray:
        """Draw skeletons, each ``(joints (J, 3) camera frame OpenCV axes metres, RGBA in 0..1)``.

        Returns RGBA uint8 (H, W, 4), alpha 0 where nothing was drawn. Nearer skeletons hide
        farther ones (a colour's alpha is its opacity in the overlay, not blending between skeletons).
        """
        return self.render_crop(skeletons).full(int(self.camera.width), int(self.camera.height))

    def render_crop(self, skeletons: list[tuple[np.ndarray, RGBA]]) -> OverlayCrop:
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
        for i, (j, rgba) in enumerate(skeletons):
            j = np.asarray(j, dtype=np.float64)
            if j.shape != (len(self.parents), 3):
                raise ValueError(f"joints must be ({len(self.parents)}, 3), got {j.shape}")
            c = np.asarray(rgba, dtype=np.float64)
            if c.shape != (4,) or not np.all((c >= 0.0) & (c <= 1.0)):
                raise ValueError(f"colour must be 4 numbers in 0..1 (RGBA), got {rgba}")
            joints[i], colours[i] = j, c
        # nothing behind or too close to the camera: it would be clipped or blow up
        joints[joints[..., 2] < Z_NEAR_M] = np.nan
        pos, nrm, faces, owner = skeleton_geometry(joints, self.parents, self.style)
        box = self._pixel_box(joints)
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

    def _pixel_box(self, joints: np.ndarray) -> tuple[int, int, int, int] | None:
        """(x0, y0, x1, y1), exclusive ends, of the pixels that (S, J, 3) camera-frame joints'
        spheres can touch, clipped to the image; None if none is in view. Bones lie between
        joints, so the joints' spheres bound them too."""
        c = self.camera
        p = joints.reshape(-1, 3)
        p = p[np.isfinite(p).all(axis=1)]
        if not len(p):
            return None
        z = p[:, 2]
        u, v = c.fx * p[:, 0] / z + c.cx, c.fy * p[:, 1] / z + c.cy
        margin = max(c.fx, c.fy) * max(self.style.joint_radius_m, self.style.bone_radius_m) / z + 2.0
        x0, x1 = int(np.floor(max(0.0, (u - margin).min()))), int(np.ceil(min(c.width, (u + margin).max())))
        y0, y1 = int(np.floor(max(0.0, (v - margin).min()))), int(np.ceil(min(c.height, (v + margin).max())))
        return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None

    def _draw(self, x0: int, y0: int, x1: int, y1: int) -> OverlayCrop:
        flags = self._pyrender.RenderFlags.RGBA | self._pyrender.RenderFlags.FLAT
        r = self._r
        h, w = int(self.camera.height), int(self.camera.width)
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

    def __exit__(self, *exc) -> None:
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
