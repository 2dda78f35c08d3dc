"""A Gazebo SDF world as one textured triangle mesh, in world metres (z up, Gazebo ENU-style axes).

Loading follows what Gazebo does:

- ``<include><uri>model://NAME</uri></include>`` (or a ``<model>`` with its own links) is resolved from a
  ``models/`` folder beside the world's ``worlds/`` folder, then from every folder in ``GAZEBO_MODEL_PATH``.
- A model's ``model.sdf`` names its ``<visual>`` meshes (COLLADA ``.DAE``, a ``<scale>``, a link/visual pose).
- COLLADA is read with pycollada (open3d cannot): the node matrices are applied first (``ClutteringA_01`` has
  a 79x scale in its node), then the file's ``<unit meter=...>`` (0.01 here: the meshes are in centimetres).
- The instance pose is SDF ``x y z roll pitch yaw``: fixed-axis roll-pitch-yaw, ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

UV and colour convention (fixed here, used by :mod:`edge.sim.camera`): a corner's texture coordinate
``(s, t)`` is COLLADA's, wrapped to ``[0, 1)``; the texel is column ``s * W``, row ``(1 - t) * H`` (COLLADA's
t axis points up the image). Textures are float32 RGB in [0, 1]. A material with no texture, or whose texture
file is missing (a warning is printed), is drawn in its flat diffuse colour.
"""

from __future__ import annotations

import math
import os
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from shared.errors import InputError

PACKAGE_DATA = Path(__file__).resolve().parents[1] / "data" / "warehouse"
FALLBACK_RGB = (0.6, 0.6, 0.6)


def default_world_path() -> Path:
    """The vendored AWS small warehouse (with its roof: the camera flies inside)."""
    return PACKAGE_DATA / "worlds" / "small_warehouse.world"


@dataclass
class Material:
    """A texture (HxWx3 float32) or a flat colour."""

    name: str
    texture: np.ndarray | None = None
    color: tuple[float, float, float] = FALLBACK_RGB


@dataclass
class Mesh:
    """Triangles in world metres with per-corner UVs and a material index per triangle."""

    vertices: np.ndarray  # (V, 3) float64
    triangles: np.ndarray  # (T, 3) int64
    uvs: np.ndarray  # (T, 3, 2) float32, COLLADA (s, t)
    material_ids: np.ndarray  # (T,) int32 into World.materials

    @property
    def n_triangles(self) -> int:
        return len(self.triangles)


@dataclass
class ModelInstance:
    name: str
    uri: str
    pose: np.ndarray  # 4x4 world-from-model


@dataclass
class World:
    """The whole scene: one mesh (all instances), its materials, the instances it came from."""

    mesh: Mesh
    materials: list[Material]
    instances: list[ModelInstance] = field(default_factory=list)
    path: Path | None = None

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        v = self.mesh.vertices
        return v.min(axis=0), v.max(axis=0)

    def instance_names(self) -> list[str]:
        return [i.name for i in self.instances]


# ------------------------------------------------------------------------------------------ poses


def pose_matrix(x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> np.ndarray:
    """SDF pose ``x y z roll pitch yaw`` to a 4x4 matrix (fixed-axis RPY: ``Rz(yaw) Ry(pitch) Rx(roll)``)."""
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(
        yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    m = np.eye(4)
    m[:3, :3] = rz @ ry @ rx
    m[:3, 3] = (x, y, z)
    return m


def _parse_pose(el: ET.Element | None, where: str) -> np.ndarray:
    if el is None or not (el.text or "").strip():
        return np.eye(4)
    try:
        vals = [float(v) for v in el.text.split()]
    except ValueError as e:
        raise InputError(f"{where}: bad <pose> {el.text!r}") from e
    if len(vals) != 6 or not np.all(np.isfinite(vals)):
        raise InputError(f"{where}: <pose> needs 6 finite numbers, got {el.text!r}")
    return pose_matrix(*vals)


# ------------------------------------------------------------------------------------- model:// URIs


def model_search_path(world_path: Path) -> list[Path]:
    """Folders searched for ``model://NAME``: ``models/`` beside ``worlds/``, the world's folder, GAZEBO_MODEL_PATH."""
    world_path = Path(world_path).resolve()
    dirs = [world_path.parent.parent / "models", world_path.parent / "models", world_path.parent]
    for d in os.environ.get("GAZEBO_MODEL_PATH", "").split(os.pathsep):
        if d:
            dirs.append(Path(d))
    return [d for d in dirs if d.is_dir()]


def resolve_uri(uri: str, search: list[Path], base: Path | None = None) -> Path:
    """``model://NAME/sub/path`` (or a plain/relative path) to a file or folder on disk."""
    if uri.startswith("model://"):
        rest = uri[len("model://"):]
        for d in search:
            p = d / rest
            if p.exists():
                return p
        raise InputError(f"cannot resolve {uri}: not under any of {[str(d) for d in search]} "
                         "(add its folder to GAZEBO_MODEL_PATH)")
    if uri.startswith("file://"):
        uri = uri[len("file://"):]
    p = Path(uri)
    if not p.is_absolute() and base is not None:
        p = base / p
    if not p.exists():
        raise InputError(f"cannot resolve {uri}: {p} does not exist")
    return p


# ------------------------------------------------------------------------------------------ COLLADA


@lru_cache(maxsize=16)
def _load_texture(path: str) -> np.ndarray | None:
    import cv2

    if not Path(path).is_file():  # the caller warns (cv2 would print its own warning too)
        return None
    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        return None
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0


def _material_of(prim, dae_dir: Path, where: str) -> Material:
    import collada

    mat = getattr(prim, "material", None)
    if mat is None:
        return Material(f"{where}:none")
    eff = mat.effect
    diffuse = getattr(eff, "diffuse", None)
    name = f"{where}:{mat.id if hasattr(mat, 'id') else mat.name}"
    if isinstance(diffuse, collada.material.Map):
        img = diffuse.sampler.surface.image
        rel = (img.path or "").replace("\\", "/")
        p = (dae_dir / rel) if not Path(rel).is_absolute() else Path(rel)
        tex = _load_texture(str(p)) if rel else None
        if tex is None:
            print(f"warning: {where}: texture {rel!r} not found; using a flat colour", file=sys.stderr)
            return Material(name)
        return Material(name, texture=tex)
    if isinstance(diffuse, tuple | list) and len(diffuse) >= 3:
        return Material(name, color=tuple(float(c) for c in diffuse[:3]))
    return Material(name)


@lru_cache(maxsize=64)
def _load_dae_cached(path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[Material, ...]]:
    import collada

    p = Path(path)
    try:
        dae = collada.Collada(str(p), ignore=[collada.common.DaeUnsupportedError, collada.common.DaeBrokenRefError])
    except Exception as e:  # noqa: BLE001 - pycollada raises many kinds
        raise InputError(f"cannot read COLLADA mesh {p}: {e}") from e
    unit = float(getattr(dae.assetInfo, "unitmeter", None) or 1.0)
    up = getattr(dae.assetInfo, "upaxis", "Z_UP") or "Z_UP"
    up_fix = np.eye(3)
    if up == "Y_UP":  # COLLADA Y-up to Z-up (Gazebo does the same)
        up_fix = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    verts, tris, uvs, mats = [], [], [], []
    materials: list[Material] = []
    mat_index: dict[str, int] = {}
    nv = 0
    if dae.scene is None:
        raise InputError(f"COLLADA mesh {p} has no scene")
    for geom in dae.scene.objects("geometry"):
        for prim in geom.primitives():
            if type(prim).__name__ not in ("BoundTriangleSet", "BoundPolylist", "BoundPolygons"):
                continue
            if type(prim).__name__ != "BoundTriangleSet":
                prim = prim.triangleset()
            if prim.vertex is None or prim.vertex_index is None or len(prim.vertex_index) == 0:
                continue
            v = np.asarray(prim.vertex, dtype=np.float64) @ up_fix.T * unit
            vi = np.asarray(prim.vertex_index, dtype=np.int64).reshape(-1, 3)
            if prim.texcoordset is not None and len(prim.texcoordset) > 0:
                tc = np.asarray(prim.texcoordset[0], dtype=np.float32)
                ti = np.asarray(prim.texcoord_indexset[0], dtype=np.int64).reshape(-1, 3)
                uv = tc[ti]
            else:
                uv = np.zeros((len(vi), 3, 2), np.float32)
            m = _material_of(prim, p.parent, p.name)
            if m.name not in mat_index:
                mat_index[m.name] = len(materials)
                materials.append(m)
            verts.append(v)
            tris.append(vi + nv)
            uvs.append(uv)
            mats.append(np.full(len(vi), mat_index[m.name], np.int32))
            nv += len(v)
    if not tris:
        raise InputError(f"COLLADA mesh {p} has no triangles")
    return (np.concatenate(verts), np.concatenate(tris), np.concatenate(uvs), np.concatenate(mats),
            tuple(materials))


def load_dae(path: str | Path) -> tuple[Mesh, list[Material]]:
    """One COLLADA file as a :class:`Mesh` in metres (node matrices, then the file's unit)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"COLLADA mesh not found: {p}")
    v, t, uv, m, mats = _load_dae_cached(str(p.resolve()))
    return Mesh(v.copy(), t.copy(), uv.copy(), m.copy()), list(mats)


def _concat(parts: list[tuple[Mesh, list[Material]]]) -> tuple[Mesh, list[Material]]:
    verts, tris, uvs, mids, materials = [], [], [], [], []
    index: dict[int, int] = {}
    nv = 0
    for mesh, mats in parts:
        local = []
        for m in mats:
            if id(m) not in index:
                index[id(m)] = len(materials)
                materials.append(m)
            local.append(index[id(m)])
        verts.append(mesh.vertices)
        tris.append(mesh.triangles + nv)
        uvs.append(mesh.uvs)
        mids.append(np.asarray(local, np.int32)[mesh.material_ids])
        nv += len(mesh.vertices)
    if not verts:
        raise InputError("world has no meshes")
    return Mesh(np.concatenate(verts), np.concatenate(tris), np.concatenate(uvs), np.concatenate(mids)), materials


def _transform(mesh: Mesh, m: np.ndarray) -> Mesh:
    v = mesh.vertices @ m[:3, :3].T + m[:3, 3]
    tris = mesh.triangles
    if np.linalg.det(m[:3, :3]) < 0:  # mirrored: keep the winding outward
        tris = tris[:, ::-1]
    return Mesh(v, tris, mesh.uvs if np.linalg.det(m[:3, :3]) >= 0 else mesh.uvs[:, ::-1], mesh.material_ids)


# --------------------------------------------------------------------------------------------- SDF


def _link_visual_meshes(model_el: ET.Element, search: list[Path], base: Path, where: str
                        ) -> list[tuple[Mesh, list[Material]]]:
    out = []
    for link in model_el.findall("link"):
        link_pose = _parse_pose(link.find("pose"), where)
        for vis in link.findall("visual"):
            mesh_el = vis.find("geometry/mesh")
            if mesh_el is None or mesh_el.find("uri") is None:
                continue
            vis_pose = _parse_pose(vis.find("pose"), where)
            uri = mesh_el.find("uri").text.strip()
            scale = np.ones(3)
            if mesh_el.find("scale") is not None and (mesh_el.find("scale").text or "").strip():
                scale = np.array([float(s) for s in mesh_el.find("scale").text.split()])
            mesh, mats = load_dae(resolve_uri(uri, search, base))
            s = np.eye(4)
            s[:3, :3] = np.diag(scale)
            out.append((_transform(mesh, link_pose @ vis_pose @ s), mats))
    return out


def _read_xml(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as e:
        raise InputError(f"{path}: not valid SDF/XML ({e})") from e
    except OSError as e:
        raise InputError(f"cannot read {path}: {e}") from e


def _model_meshes(model_dir: Path, search: list[Path]) -> list[tuple[Mesh, list[Material]]]:
    sdf = model_dir / "model.sdf"
    if not sdf.is_file():
        cands = sorted(model_dir.glob("*.sdf"))
        if not cands:
            raise InputError(f"model folder {model_dir} has no model.sdf")
        sdf = cands[0]
    root = _read_xml(sdf)
    model = root.find("model")
    if model is None:
        raise InputError(f"{sdf}: no <model>")
    return _link_visual_meshes(model, search, sdf.parent, str(sdf))


def load_world(path: str | Path | None = None, skip: tuple[str, ...] = ()) -> World:
    """Load a Gazebo ``.world`` (SDF); ``None`` or ``"warehouse"`` is the vendored small warehouse.

    ``skip`` drops model instances whose URI or name contains one of the strings.
    """
    if path is None or str(path) == "warehouse":
        path = default_world_path()
    p = Path(path)
    if not p.is_file():
        raise InputError(f"world file not found: {p}")
    root = _read_xml(p)
    world_el = root.find("world")
    if world_el is None:
        raise InputError(f"{p}: no <world> element")
    search = model_search_path(p)
    parts: list[tuple[Mesh, list[Material]]] = []
    instances = []
    for k, model in enumerate(world_el.findall("model")):
        name = model.get("name", f"model_{k}")
        pose = _parse_pose(model.find("pose"), f"{p} model {name}")
        inc = model.find("include")
        if inc is not None and inc.find("uri") is not None:
            uri = inc.find("uri").text.strip()
            pose = pose @ _parse_pose(inc.find("pose"), f"{p} model {name}")
            meshes = _model_meshes(resolve_uri(uri, search, p.parent), search)
        else:
            uri = ""
            meshes = _link_visual_meshes(model, search, p.parent, f"{p} model {name}")
        if any(s in uri or s in name for s in skip) or not meshes:
            continue
        instances.append(ModelInstance(name, uri, pose))
        parts.extend((_transform(m, pose), mats) for m, mats in meshes)
    for k, inc in enumerate(world_el.findall("include")):
        uri_el = inc.find("uri")
        if uri_el is None or "sun" in uri_el.text or "ground_plane" in uri_el.text:
            continue  # Gazebo's lights and default ground carry no mesh here
        uri = uri_el.text.strip()
        name = inc.findtext("name") or f"include_{k}"
        if any(s in uri or s in name for s in skip):
            continue
        pose = _parse_pose(inc.find("pose"), f"{p} include {uri}")
        meshes = _model_meshes(resolve_uri(uri, search, p.parent), search)
        instances.append(ModelInstance(name, uri, pose))
        parts.extend((_transform(m, pose), mats) for m, mats in meshes)
    mesh, materials = _concat(parts)
    return World(mesh, materials, instances, p)


def sample_surface(world: World, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` points uniform over the mesh area: points (n, 3), unit normals (n, 3), triangle ids (n,)."""
    rng = np.random.default_rng(seed)
    v, t = world.mesh.vertices, world.mesh.triangles
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    cr = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cr, axis=1)
    ids = rng.choice(len(t), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    pts = (1 - s)[:, None] * a[ids] + (s * (1 - r2))[:, None] * b[ids] + (s * r2)[:, None] * c[ids]
    nrm = cr[ids] / np.maximum(np.linalg.norm(cr[ids], axis=1, keepdims=True), 1e-12)
    return pts, nrm, ids
