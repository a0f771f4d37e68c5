"""What a depsgraph update asks of the rendered viewport.

Blender calls the engine's view_update after every change to the scene, with
`depsgraph.updates` naming the data-blocks that changed. The viewport keeps the geometry
it read (export.meshes.MeshStore) and Embree's scenes (core.prepared.PreparedScene with
`reuse`), so an update is sorted into what must be read again:

  * nothing: the camera object (the view's matrices carry it; view_draw follows them) and
    updates that change no data (a selection);
  * the render settings only (scene.duality; a scene update, which also comes with a
    selection): the render restarts when they changed, nothing is read (view_draw
    compares them too: a property set from a script tags no update); a scene update that
    changed what is exported (the visible objects, the world, Film > Transparent) exports;
  * the scene: a moved object, a material, light, world, image or node tree edit, an
    object added, removed or hidden; the scene is exported again from the kept geometry,
    and Embree is rebuilt only when the triangles changed (a moved mesh; not a material);
  * geometry: the objects whose mesh changed (an edit, a modifier); their geometry is read
    again, the rest is kept;
  * images: an image that changed (painted, reloaded) is read again; the others are kept
    (export.images.ImageStore).
"""
from __future__ import annotations

from dataclasses import dataclass, field

# data-blocks whose change needs the scene exported again (ID.id_type)
SCENE_DATA = {"OBJECT", "MATERIAL", "LIGHT", "WORLD", "IMAGE", "NODETREE", "COLLECTION", "TEXTURE"}
GEOMETRY_DATA = {"MESH", "CURVE", "CURVES", "METABALL", "FONT", "POINTCLOUD", "VOLUME", "LATTICE"}
# data-blocks the viewport never reads (the view's own matrices follow a camera)
IGNORED = {"CAMERA", "SCREEN", "WINDOWMANAGER", "WORKSPACE", "BRUSH", "PALETTE", "TEXT"}


@dataclass
class Changes:
    export: bool = False                           # export the scene again
    geometry: list = field(default_factory=list)   # objects (names) whose geometry to read again
    meshes: list = field(default_factory=list)     # geometry data-blocks (names) edited: their objects too
    images: list = field(default_factory=list)     # images (names) changed: read again
    settings: bool = False                         # the scene data-block: compare the render settings


# ID.id_type (Blender 4.x) from the RNA class of a data-block (3.4 has no id_type)
ID_TYPES = {"Object": "OBJECT", "Mesh": "MESH", "Material": "MATERIAL", "Light": "LIGHT", "World": "WORLD",
            "Scene": "SCENE", "Collection": "COLLECTION", "NodeTree": "NODETREE", "Image": "IMAGE",
            "Texture": "TEXTURE", "Camera": "CAMERA", "Curve": "CURVE", "Curves": "CURVES", "MetaBall": "METABALL",
            "PointCloud": "POINTCLOUD", "Volume": "VOLUME", "Lattice": "LATTICE", "Screen": "SCREEN",
            "WindowManager": "WINDOWMANAGER", "WorkSpace": "WORKSPACE", "Brush": "BRUSH", "Palette": "PALETTE",
            "Text": "TEXT"}


def id_type(data) -> str:
    """The ID type of a data-block ('OBJECT', 'MESH', ...; '' when unknown)."""
    kind = getattr(data, "id_type", None)
    if kind:
        return kind
    for cls in type(data).__mro__:         # e.g. AreaLight -> Light -> ID
        if cls.__name__ in ID_TYPES:
            return ID_TYPES[cls.__name__]
    return ""


def sort_updates(updates) -> Changes:
    """The Changes of depsgraph.updates (DepsgraphUpdate: id, is_updated_geometry,
    is_updated_transform, is_updated_shading)."""
    out = Changes()
    for u in updates:
        data = u.id
        kind = id_type(data)
        if kind in IGNORED:
            continue
        if kind == "SCENE":
            out.settings = True
            continue
        if kind == "OBJECT":
            if getattr(data, "type", "") == "CAMERA":
                continue
            if u.is_updated_geometry:
                out.geometry.append(data.name)
                out.export = True
            # no flag at all: its visibility (hide_viewport) changed; a selection tags the scene only
            out.export = True
            continue
        if kind in GEOMETRY_DATA:
            if u.is_updated_geometry:         # not a material of the mesh (is_updated_shading)
                out.meshes.append(data.name)
            out.export = True
            continue
        if kind == "IMAGE":
            out.images.append(data.name_full if hasattr(data, "name_full") else data.name)
        if kind in SCENE_DATA:
            out.export = True
    return out
