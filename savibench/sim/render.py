"""Egocentric RGB-D by ray casting a scene mesh (trimesh, with embree when embreex is installed).

The camera sits at :data:`~savibench.sim.types.EAR_HEIGHT` above a node, looks along the heading,
90 degree horizontal field of view, square pixels. Depth is the z-depth along the optical axis (as
habitat's depth sensor reports it), clipped to 0-10 m and normalised to [0, 1]. Colour is the face
colour under simple shading (a head light plus a sky term) so surfaces read as 3-D.
"""

from __future__ import annotations

import numpy as np
import trimesh

from savibench.sim.types import EAR_HEIGHT, HEADING_VECTORS

MAX_DEPTH = 10.0  # m
HFOV_DEGREES = 90.0
_RAY_CHUNK = 1 << 20


def ray_backend() -> str:
    """'embree' when trimesh can use embreex, else 'triangle' (pure numpy, much slower)."""
    return "embree" if trimesh.ray.has_embree else "triangle"


def make_intersector(mesh: trimesh.Trimesh):
    """The fastest ray intersector trimesh offers for ``mesh``."""
    if trimesh.ray.has_embree:
        from trimesh.ray.ray_pyembree import RayMeshIntersector
    else:
        from trimesh.ray.ray_triangle import RayMeshIntersector
    return RayMeshIntersector(mesh)


def camera_rays(heading: int, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit ray directions (size*size, 3), row-major from the top-left pixel, and the forward axis."""
    forward = HEADING_VECTORS[heading]
    right = np.array([forward[1], -forward[0], 0.0])
    up = np.array([0.0, 0.0, 1.0])
    half = np.tan(np.radians(HFOV_DEGREES) / 2)
    coords = (2 * (np.arange(size) + 0.5) / size - 1) * half
    u, v = np.meshgrid(coords, -coords)  # v: +half at the top row
    dirs = forward + u[..., None] * right + v[..., None] * up
    dirs = dirs.reshape(-1, 3)
    return dirs / np.linalg.norm(dirs, axis=1, keepdims=True), forward


def render_views(mesh: trimesh.Trimesh, positions: np.ndarray, size: int,
                 intersector=None) -> tuple[np.ndarray, np.ndarray]:
    """Render all four headings at each (N, 3) floor position.

    Returns rgb (N, 4, size, size, 3) uint8 and depth (N, 4, size, size) float32 in [0, 1].
    """
    intersector = intersector or make_intersector(mesh)
    n = len(positions)
    rgb = np.zeros((n, 4, size * size, 3), dtype=np.uint8)
    depth = np.ones((n, 4, size * size), dtype=np.float32)
    face_rgb = np.asarray(mesh.visual.face_colors)[:, :3].astype(np.float32)
    normals = np.asarray(mesh.face_normals)
    eyes = np.asarray(positions, float) + np.array([0.0, 0.0, EAR_HEIGHT])
    for heading in range(4):
        dirs, forward = camera_rays(heading, size)
        per_view = len(dirs)
        views_per_chunk = max(1, _RAY_CHUNK // per_view)
        for start in range(0, n, views_per_chunk):
            stop = min(n, start + views_per_chunk)
            origins = np.repeat(eyes[start:stop], per_view, axis=0)
            directions = np.tile(dirs, (stop - start, 1))
            faces = np.asarray(intersector.intersects_first(origins, directions))
            hit = faces >= 0
            locations, ray_ids, _ = _locations(intersector, origins, directions, faces)
            z = np.full(len(origins), MAX_DEPTH)
            z[ray_ids] = (locations - origins[ray_ids]) @ forward
            shade = np.zeros(len(origins))
            f = faces[hit]
            shade[hit] = 0.35 + 0.5 * np.abs(np.einsum("ij,ij->i", normals[f], directions[hit])) \
                + 0.15 * np.clip(normals[f][:, 2], 0, 1)
            colour = np.zeros((len(origins), 3), dtype=np.float32)
            colour[hit] = face_rgb[f] * shade[hit, None]
            fog = np.clip(1.0 - 0.04 * np.clip(z, 0, MAX_DEPTH), 0.6, 1.0)
            rgb[start:stop, heading] = np.clip(colour * fog[:, None], 0, 255).astype(np.uint8).reshape(
                stop - start, per_view, 3)
            depth[start:stop, heading] = (np.clip(z, 0, MAX_DEPTH) / MAX_DEPTH).reshape(stop - start, per_view)
    return rgb.reshape(n, 4, size, size, 3), depth.reshape(n, 4, size, size)


def _locations(intersector, origins: np.ndarray, directions: np.ndarray, faces: np.ndarray):
    """Hit points of the first-hit faces (ray-plane intersection with each ray's own face)."""
    mesh = intersector.mesh
    ray_ids = np.nonzero(faces >= 0)[0]
    f = faces[ray_ids]
    normal = mesh.face_normals[f]
    point = mesh.triangles[f][:, 0]
    o, d = origins[ray_ids], directions[ray_ids]
    t = np.einsum("ij,ij->i", point - o, normal) / np.einsum("ij,ij->i", d, normal)
    return o + d * t[:, None], ray_ids, f
