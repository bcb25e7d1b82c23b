"""The skeleton mesh: spheres at joints and cylinders along bones, built and lit with numpy.

Why numpy and not one pyrender mesh per joint or bone: all skeletons of a frame become one
vertex/index array (a unit sphere and a unit cylinder, instanced by numpy transforms), lit per
vertex here (:func:`shade`), so the renderer makes one draw call per frame however many
skeletons it shows. Nothing here needs OpenGL.

Coordinates: the camera frame with OpenCV axes (x right, y down, z forward), metres.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

# vertex lighting (see shade()): a light above, left of and behind the camera, OpenCV axes
LIGHT_DIR_CV = np.array([-0.35, -0.6, -0.72]) / np.linalg.norm([-0.35, -0.6, -0.72])  # towards the light
AMBIENT, DIFFUSE, SPECULAR = 0.45, 0.7, 0.25


@dataclass
class SkeletonStyle:
    """Sizes and tessellation of a drawn skeleton (metres, vertex counts)."""

    joint_radius_m: float = 0.025
    bone_radius_m: float = 0.012
    # icosphere: 42 vertices per joint; at 720p a joint is ~15 px across, and 2 (162
    # vertices) looks the same while costing ~1.7x the frame time under software OpenGL
    sphere_subdivisions: int = 1
    cylinder_sections: int = 12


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


def _joint_spheres(
    joints: np.ndarray, n_joints: int, style: SkeletonStyle, scale: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Positions, normals, faces and owners of the spheres at the finite joints of (S, J, 3) skeletons,
    skeleton s's radius ``scale[s]`` times the style's."""
    sv, sf = _unit_sphere(style.sphere_subdivisions)
    centres = joints.reshape(-1, 3)
    ok = np.isfinite(centres).all(axis=1)
    centres = centres[ok]
    skel = np.repeat(np.arange(joints.shape[0]), n_joints)[ok]
    owner = np.repeat(skel, len(sv))
    radius = (style.joint_radius_m * scale[skel])[:, None, None]
    pos = (centres[:, None, :] + radius * sv[None]).reshape(-1, 3)
    nrm = np.broadcast_to(sv[None], (len(centres),) + sv.shape).reshape(-1, 3)
    faces = (sf[None] + (np.arange(len(centres)) * len(sv))[:, None, None]).reshape(-1, 3)
    return pos, nrm, faces, owner


def _bone_tubes(
    joints: np.ndarray, parents: np.ndarray, style: SkeletonStyle, first_vertex: int, scale: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Positions, normals, faces (numbered from ``first_vertex``) and owners of the cylinders along
    the bones of (S, J, 3) skeletons whose two ends are finite and apart, skeleton s's radius
    ``scale[s]`` times the style's."""
    cv, cn, cf = _unit_cylinder(style.cylinder_sections)
    child = np.flatnonzero(parents >= 0)
    a = joints[:, parents[child]].reshape(-1, 3)
    d = joints[:, child].reshape(-1, 3) - a
    length = np.linalg.norm(d, axis=1)
    keep = np.isfinite(d).all(axis=1) & (length > 1e-9)
    skel = np.repeat(np.arange(joints.shape[0]), len(child))[keep]
    owner = np.repeat(skel, len(cv))
    a, d, length = a[keep], d[keep], length[keep]
    u = d / length[:, None]
    # any vector not parallel to the bone, then an orthonormal frame (e1, e2, u)
    helper = np.where((np.abs(u[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(u, e1)
    rot = np.stack([e1, e2, u], axis=2)  # (B, 3, 3): columns are the tube's x, y, z axes
    r = style.bone_radius_m * scale[skel]
    size = np.stack([r, r, length], axis=1)
    rot_t = rot.transpose(0, 2, 1)  # row vectors: v @ R^T (matmul is ~5x faster than einsum here)
    pos = (a[:, None, :] + (cv[None] * size[:, None, :]) @ rot_t).reshape(-1, 3)
    nrm = (cn[None] @ rot_t).reshape(-1, 3)
    faces = (cf[None] + (first_vertex + np.arange(len(a)) * len(cv))[:, None, None]).reshape(-1, 3)
    return pos, nrm, faces, owner


def skeleton_geometry(
    joints: np.ndarray, parents: np.ndarray, style: SkeletonStyle, scale: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Spheres at joints and cylinders along bones for (S, J, 3) skeletons, as one mesh; ``scale``
    (S,): each skeleton's radii as a multiple of the style's (default 1).

    Returns positions (V, 3) and unit normals (V, 3) float32 in the input's frame, faces
    (F, 3) uint32, and owner (V,) int64: the skeleton each vertex belongs to. Joints that are
    not finite are left out, with the bones that touch them.
    """
    parents = np.asarray(parents)
    joints = np.asarray(joints, dtype=np.float64).reshape(-1, len(parents), 3)
    scale = np.ones(len(joints)) if scale is None else np.asarray(scale, dtype=np.float64).reshape(len(joints))
    sph_pos, sph_nrm, sph_faces, sph_owner = _joint_spheres(joints, len(parents), style, scale)
    cyl_pos, cyl_nrm, cyl_faces, bone_owner = _bone_tubes(joints, parents, style, len(sph_pos), scale)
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
