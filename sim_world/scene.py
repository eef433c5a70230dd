"""Scene files: loading and validation.

A scene is YAML (see ``sim_world/scenes/``)::

    robot: panda                 # config/<name>.yaml, or a path to a robot file (relative to the scene)
    table: {center: [0.55, 0.0], size: [0.8, 1.2], top_z: 0.0}   # thickness: optional, default 0.05
    objects:                     # movable; each name becomes its collision name
      - {name: box1, shape: box, size: [0.05, 0.05, 0.10], xy: [0.5, 0.1], yaw: 0.3, mass: 0.1}
      - {name: can, shape: cylinder, radius: 0.03, height: 0.12, xy: [0.5, -0.1], known: true}
      - {name: ball, shape: sphere, radius: 0.03, position: [0.6, 0.0, 0.03]}
      - {name: duck, shape: urdf, urdf: duck_vhacd.urdf, scale: 0.7, roll: 1.5708, xy: [0.4, 0.2], yaw: 1.0}
    obstacles:                   # static; same shape keys; position required
      - {name: wall, shape: box, size: [0.02, 0.6, 0.3], position: [0.45, 0.3, 0.15]}
    camera: {width: 640, height: 480, fov: 50, eye: [1.0, 0, 1.2], target: [0.5, 0, 0]}  # optional

Frames and units: metres, radians, the world frame (z up; the robot base at ``base_pose`` of the
robot file, the origin for the shipped robots). ``xy`` places an object resting on the table
(its lowest point on the top); ``position`` gives its frame origin (a primitive's centre, a URDF's
base frame). Every problem in a file is reported at once as a :class:`~bt_manip.errors.SceneError`
with ``file:line:col: key: message``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bt_manip.errors import InputError, Problem, SceneError, choices_text, suggest
from bt_manip.geometry import Pose, quat_from_rpy
from bt_manip.robot import CONFIG_DIR, resolve_asset
from bt_manip.yamlio import Checker, YamlDoc, load_yaml

#: Directory of the shipped scenes.
SCENES_DIR = Path(__file__).resolve().parent / "scenes"

SHAPES = ("box", "cylinder", "sphere", "urdf")
#: Keys each shape needs (besides name and shape).
SHAPE_KEYS: dict[str, tuple[str, ...]] = {
    "box": ("size",), "cylinder": ("radius", "height"), "sphere": ("radius",), "urdf": ("urdf",)}
#: Keys each shape may have on top of the required ones.
SHAPE_OPTIONAL: dict[str, tuple[str, ...]] = {"box": (), "cylinder": (), "sphere": (),
                                               "urdf": ("scale", "roll", "pitch")}
GEOMETRY_KEYS = ("size", "radius", "height", "urdf", "scale", "roll", "pitch")
OBJECT_KEYS = ("name", "shape", *GEOMETRY_KEYS, "xy", "position", "yaw", "mass", "known", "color")
OBSTACLE_KEYS = ("name", "shape", *GEOMETRY_KEYS, "position", "yaw", "color")
TABLE_KEYS = ("center", "size", "top_z", "thickness", "color")
CAMERA_KEYS = ("width", "height", "fov", "eye", "target", "up", "near", "far", "depth_noise")
TOP_KEYS = ("robot", "description", "table", "objects", "obstacles", "camera")
#: Names an object may not take: the support surface and the "every object" wildcard.
RESERVED_NAMES = ("table", "all")

DEFAULT_MASS = 0.1  # kg
#: Overlaps shallower than this (m) count as touching, not overlapping.
OVERLAP_TOLERANCE = 1e-3

_PALETTE = ((0.85, 0.2, 0.2, 1.0), (0.2, 0.55, 0.85, 1.0), (0.25, 0.7, 0.3, 1.0), (0.9, 0.7, 0.15, 1.0),
            (0.6, 0.3, 0.75, 1.0), (0.95, 0.5, 0.2, 1.0), (0.3, 0.75, 0.75, 1.0), (0.8, 0.4, 0.6, 1.0))


@dataclass(frozen=True)
class TableSpec:
    """The support surface "table": a box whose top is at ``top_z``.

    Attributes:
        center: (x, y) of the top's centre, world frame (m).
        size: (x, y) extents of the top (m).
        top_z: Height of the top (m).
        thickness: The box's thickness below the top (m).
        color: RGBA in [0, 1].
    """

    center: tuple[float, float]
    size: tuple[float, float]
    top_z: float
    thickness: float = 0.05
    color: tuple[float, float, float, float] = (0.55, 0.42, 0.3, 1.0)

    @property
    def pose(self) -> Pose:
        """World pose of the table box's centre."""
        return Pose.of([self.center[0], self.center[1], self.top_z - self.thickness / 2])

    @property
    def dimensions(self) -> tuple[float, float, float]:
        """Full extents of the table box (m)."""
        return (self.size[0], self.size[1], self.thickness)


@dataclass(frozen=True)
class CameraSpec:
    """A pinhole depth camera (pybullet's renderer).

    Attributes:
        width, height: Image size (pixels).
        fov: Vertical field of view (degrees).
        eye, target, up: Camera position, the point it looks at, and its up vector (world frame, m).
        near, far: Clipping distances (m).
        depth_noise: Standard deviation of Gaussian noise on the depth (m), 0 for none.
    """

    width: int = 640
    height: int = 480
    fov: float = 50.0
    eye: tuple[float, float, float] = (0.75, 0.0, 1.3)
    target: tuple[float, float, float] = (0.5, 0.0, 0.0)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    near: float = 0.05
    far: float = 4.0
    depth_noise: float = 0.0


@dataclass(frozen=True)
class ObjectSpec:
    """One object (movable) or obstacle (static) of a scene.

    Attributes:
        name: Its collision name.
        shape: ``box``, ``cylinder``, ``sphere`` or ``urdf``.
        dimensions: box (x, y, z) full extents; cylinder (radius, height); sphere (radius,); urdf ().
        urdf: Absolute path of the URDF for ``urdf``.
        scale: URDF scale.
        position: World position of the frame origin (m): a primitive's centre, a URDF's base frame.
        yaw: Rotation about world z (rad).
        roll, pitch: A URDF's rotation about x, then y, before ``yaw`` (rad), e.g. to stand a mesh upright.
        mass: kg (0 for obstacles).
        known: Whether perception recognises it as a database model.
        static: An obstacle.
        color: RGBA in [0, 1].
        local_aabb: ((x, y, z) min, (x, y, z) max) of its collision geometry in its frame rotated by roll
            and pitch only (so that ``yaw`` and ``position`` place it), m.
        line: Line of its entry in the scene file.
    """

    name: str
    shape: str
    dimensions: tuple[float, ...]
    position: tuple[float, float, float]
    yaw: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    mass: float = DEFAULT_MASS
    known: bool = False
    static: bool = False
    urdf: Path | None = None
    scale: float = 1.0
    color: tuple[float, float, float, float] = (0.8, 0.2, 0.2, 1.0)
    local_aabb: tuple[tuple[float, float, float], tuple[float, float, float]] = ((0, 0, 0), (0, 0, 0))
    line: int = 0

    @property
    def pose(self) -> Pose:
        """World pose of its frame as written in the scene (before settling)."""
        return Pose.of(self.position, quat_from_rpy(self.roll, self.pitch, self.yaw))

    def footprint(self) -> np.ndarray:
        """Its horizontal outline as a convex polygon (K, 2) in the world frame (m)."""
        return _footprint(self.shape, self.local_aabb, self.position, self.yaw)

    def z_range(self) -> tuple[float, float]:
        """Lowest and highest z of its geometry in the world (m)."""
        return (self.position[2] + self.local_aabb[0][2], self.position[2] + self.local_aabb[1][2])


@dataclass(frozen=True)
class Scene:
    """A validated scene.

    Attributes:
        name: The file's stem.
        file: The file it came from.
        robot: The robot name or robot file path to pass to :func:`bt_manip.robot.load_robot`.
        table: The support surface.
        objects: Movable objects.
        obstacles: Static obstacles.
        camera: The scene camera.
        description: Free text.
    """

    name: str
    file: str
    robot: str
    table: TableSpec
    objects: tuple[ObjectSpec, ...]
    obstacles: tuple[ObjectSpec, ...] = ()
    camera: CameraSpec = field(default_factory=CameraSpec)
    description: str = ""

    def object(self, name: str) -> ObjectSpec:
        """The object or obstacle called ``name``."""
        for o in (*self.objects, *self.obstacles):
            if o.name == name:
                return o
        raise KeyError(name)


# --------------------------------------------------------------------------- geometry helpers
def _footprint(shape: str, aabb: tuple[tuple[float, ...], tuple[float, ...]], position: tuple[float, ...],
               yaw: float) -> np.ndarray:
    if shape in ("cylinder", "sphere"):
        r = aabb[1][0]
        a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        return np.stack([position[0] + r * np.cos(a), position[1] + r * np.sin(a)], -1)
    (x0, y0, _), (x1, y1, _) = aabb
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    return corners @ rot.T + np.asarray(position[:2])


def polygon_overlap(a: np.ndarray, b: np.ndarray) -> float:
    """Penetration depth (m) of two convex polygons (K, 2) by separating axes; <= 0 when apart."""
    depth = math.inf
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([-edges[:, 1], edges[:, 0]], -1)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        for n in normals:
            pa, pb = a @ n, b @ n
            depth = min(depth, min(pa.max(), pb.max()) - max(pa.min(), pb.min()))
            if depth <= 0:
                return depth
    return depth


def urdf_local_aabb(path: Path, scale: float, roll: float = 0.0, pitch: float = 0.0,
                    ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Axis-aligned bounds (m) of a URDF's collision geometry about its base origin, the base rotated by
    ``roll`` and ``pitch`` (rad), computed with a temporary pybullet client.

    Raises:
        ValueError: pybullet cannot load the file.
    """
    from sim_world._native import new_client, quiet

    client = new_client()
    try:
        with quiet():
            try:
                body = client.loadURDF(str(path), [0, 0, 0], list(quat_from_rpy(roll, pitch, 0.0)),
                                       globalScaling=scale)
            except Exception as exc:  # pybullet.error is a plain Exception subclass
                raise ValueError(f"pybullet cannot load it: {exc}") from None
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        for link in range(-1, client.getNumJoints(body)):
            a, b = client.getAABB(body, link)
            lo, hi = np.minimum(lo, a), np.maximum(hi, b)
        return (tuple(float(v) for v in lo), tuple(float(v) for v in hi))  # type: ignore[return-value]
    finally:
        client.disconnect()


# --------------------------------------------------------------------------- loading
def scene_names() -> list[str]:
    """Names of the shipped scenes."""
    return sorted(p.stem for p in SCENES_DIR.glob("*.yaml"))


def resolve_scene(name_or_path: str | Path) -> Path:
    """A scene file from a path or the name of a shipped scene.

    Raises:
        SceneError: neither a file nor a shipped scene; the message lists the shipped ones.
    """
    p = Path(name_or_path)
    if p.is_file():
        return p
    if p.suffix not in (".yaml", ".yml") and len(p.parts) == 1:
        cand = SCENES_DIR / f"{p.name}.yaml"
        if cand.is_file():
            return cand
        names = scene_names()
        raise SceneError([Problem(str(name_or_path), 0, 0, "",
                                  f"unknown scene '{name_or_path}'{suggest(str(name_or_path), names)}; "
                                  f"shipped scenes: {choices_text(names)}, or give a path to a .yaml file")])
    raise SceneError([Problem(str(name_or_path), 0, 0, "", "file not found")])


def load_scene(path: str | Path) -> Scene:
    """Load and validate a scene file (a path, or the name of a shipped scene).

    Raises:
        SceneError: every problem in the file, each with file, line, column and key.
    """
    file = resolve_scene(path)
    try:
        doc = load_yaml(file)
    except InputError as exc:
        raise SceneError(exc.problems) from None
    return scene_from_doc(doc, file.parent, file.stem)


def _robot_ref(c: Checker, value: Any, base_dir: Path) -> str:
    if value is None:
        return "panda"
    if c.string(value, ("robot",)) is None:
        return "panda"
    if value.endswith((".yaml", ".yml")):
        for cand in (Path(value), base_dir / value):
            if cand.is_file():
                return str(cand.resolve())
        c.error(("robot",), f"robot file '{value}' not found (relative to the scene file or the working directory)")
        return value
    known = sorted(f.stem for f in CONFIG_DIR.glob("*.yaml"))
    if value not in known:
        c.error(("robot",), f"unknown robot '{value}'{suggest(value, known)}; known robots: {choices_text(known)}, "
                            "or give a path to a .yaml file")
    return value


def _color(c: Checker, value: Any, path: tuple[Any, ...], default: tuple[float, ...]) -> tuple[float, ...]:
    if value is None:
        return default
    if isinstance(value, list) and len(value) == 3:
        value = [*value, 1.0]
    v = c.vector(value, path, 4)
    if v is None:
        return default
    if any(x < 0 or x > 1 for x in v):
        c.error(path, f"colour components must lie in [0, 1], got {value}")
        return default
    return tuple(v)


def _parse_item(c: Checker, item: Any, path: tuple[Any, ...], static: bool, index: int, table: TableSpec | None,
                base_dir: Path) -> ObjectSpec | None:
    allowed = OBSTACLE_KEYS if static else OBJECT_KEYS
    if not c.mapping(item, path, allowed, ("name", "shape")):
        return None
    n_before = len(c.problems)
    name = c.string(item.get("name"), path + ("name",)) if "name" in item else None
    if name is not None and name in RESERVED_NAMES:
        c.error(path + ("name",), f"'{name}' is reserved (reserved names: {choices_text(RESERVED_NAMES)})")
    shape = c.string(item.get("shape"), path + ("shape",), SHAPES) if "shape" in item else None
    dims: tuple[float, ...] = ()
    urdf: Path | None = None
    scale = 1.0
    angles = {"roll": 0.0, "pitch": 0.0}
    aabb: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    if shape is not None:
        need, opt = SHAPE_KEYS[shape], SHAPE_OPTIONAL[shape]
        for key in GEOMETRY_KEYS:
            if key in item and key not in need and key not in opt:
                c.error(path + (key,), f"key '{key}' does not apply to shape '{shape}'; "
                                       f"{shape} takes {choices_text(need + opt)}")
        for key in need:
            if key not in item:
                c.error(path, f"missing required key '{key}' for shape '{shape}'")
        if shape == "box" and "size" in item:
            size = c.vector(item["size"], path + ("size",), 3, positive=True)
            if size is not None:
                dims = tuple(size)
                h = [s / 2 for s in size]
                aabb = ((-h[0], -h[1], -h[2]), (h[0], h[1], h[2]))
        elif shape == "cylinder" and "radius" in item and "height" in item:
            r = c.number(item["radius"], path + ("radius",), positive=True)
            hh = c.number(item["height"], path + ("height",), positive=True)
            if r is not None and hh is not None:
                dims = (r, hh)
                aabb = ((-r, -r, -hh / 2), (r, r, hh / 2))
        elif shape == "sphere" and "radius" in item:
            r = c.number(item["radius"], path + ("radius",), positive=True)
            if r is not None:
                dims = (r,)
                aabb = ((-r, -r, -r), (r, r, r))
        elif shape == "urdf" and "urdf" in item:
            if "scale" in item:
                scale = c.number(item["scale"], path + ("scale",), positive=True) or 1.0
            for key in ("roll", "pitch"):
                if key in item:
                    angles[key] = c.number(item[key], path + (key,)) or 0.0
            ref = c.string(item["urdf"], path + ("urdf",))
            if ref is not None:
                urdf = resolve_asset(ref, base_dir)
                if urdf is None:
                    c.error(path + ("urdf",), f"URDF '{ref}' not found (relative to the scene file, the working "
                                              "directory, or pybullet_data)")
                else:
                    try:
                        aabb = urdf_local_aabb(urdf, scale, angles["roll"], angles["pitch"])
                    except ValueError as exc:
                        c.error(path + ("urdf",), f"URDF '{ref}': {exc}")
                        urdf = None
    yaw = 0.0
    if "yaw" in item:
        yaw = c.number(item["yaw"], path + ("yaw",)) or 0.0
    mass = 0.0 if static else DEFAULT_MASS
    if "mass" in item:
        mass = c.number(item["mass"], path + ("mass",), positive=True) or DEFAULT_MASS
    known = False
    if "known" in item:
        known = bool(c.boolean(item["known"], path + ("known",)))
    color = _color(c, item.get("color"), path + ("color",), _PALETTE[index % len(_PALETTE)])

    position: tuple[float, float, float] | None = None
    if static:
        if "position" not in item:
            c.error(path, "missing required key 'position' (obstacles are static and need one)")
        else:
            pos = c.vector(item["position"], path + ("position",), 3)
            position = None if pos is None else (pos[0], pos[1], pos[2])
    else:
        if "xy" in item and "position" in item:
            c.error(path + ("position",), "give either 'xy' (resting on the table) or 'position', not both")
        elif "xy" not in item and "position" not in item:
            c.error(path, "missing 'xy' (resting on the table) or 'position'")
        elif "position" in item:
            pos = c.vector(item["position"], path + ("position",), 3)
            position = None if pos is None else (pos[0], pos[1], pos[2])
        else:
            xy = c.vector(item["xy"], path + ("xy",), 2)
            if xy is not None and aabb is not None and table is not None:
                position = (xy[0], xy[1], table.top_z - aabb[0][2])
    if len(c.problems) > n_before or name is None or shape is None or aabb is None or position is None:
        return None
    return ObjectSpec(name=name, shape=shape, dimensions=dims, position=position, yaw=yaw, roll=angles["roll"], pitch=angles["pitch"], mass=mass, known=known,
                      static=static, urdf=urdf, scale=scale, color=color, local_aabb=aabb,  # type: ignore[arg-type]
                      line=c.doc.mark(path)[0])


def _parse_camera(c: Checker, value: Any) -> CameraSpec:
    if value is None:
        return CameraSpec()
    path: tuple[Any, ...] = ("camera",)
    if not c.mapping(value, path, CAMERA_KEYS):
        return CameraSpec()
    d = CameraSpec()
    kw: dict[str, Any] = {}
    for key in ("width", "height"):
        if key in value:
            v = value[key]
            if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
                c.error(path + (key,), f"expected a positive integer (pixels), got {v!r}")
            else:
                kw[key] = v
    if "fov" in value:
        fov = c.number(value["fov"], path + ("fov",), positive=True)
        if fov is not None and fov >= 180:
            c.error(path + ("fov",), f"field of view must be below 180 degrees, got {fov}")
        elif fov is not None:
            kw["fov"] = fov
    for key in ("eye", "target", "up"):
        if key in value:
            v = c.vector(value[key], path + (key,), 3)
            if v is not None:
                kw[key] = tuple(v)
    for key in ("near", "far"):
        if key in value:
            v = c.number(value[key], path + (key,), positive=True)
            if v is not None:
                kw[key] = v
    if "depth_noise" in value:
        v = c.number(value["depth_noise"], path + ("depth_noise",), nonneg=True)
        if v is not None:
            kw["depth_noise"] = v
    cam = CameraSpec(**{**d.__dict__, **kw})
    if cam.near >= cam.far:
        c.error(path, f"near ({cam.near}) must be less than far ({cam.far})")
    if np.linalg.norm(np.subtract(cam.target, cam.eye)) < 1e-6:
        c.error(path, "eye and target must differ")
    return cam


def scene_from_doc(doc: YamlDoc, base_dir: Path, name: str) -> Scene:
    """Validate a parsed scene document (see :func:`load_scene`)."""
    c = Checker(doc)
    d = doc.data
    if not c.mapping(d, (), TOP_KEYS, ("table", "objects")):
        c.raise_if_any(SceneError)
    robot = _robot_ref(c, d.get("robot"), base_dir)
    description = ""
    if "description" in d:
        description = c.string(d["description"], ("description",)) or ""

    table: TableSpec | None = None
    t = d.get("table")
    if "table" in d and c.mapping(t, ("table",), TABLE_KEYS, ("center", "size", "top_z")):
        center = c.vector(t.get("center"), ("table", "center"), 2) if "center" in t else None
        size = c.vector(t.get("size"), ("table", "size"), 2, positive=True) if "size" in t else None
        top = c.number(t.get("top_z"), ("table", "top_z")) if "top_z" in t else None
        thick = 0.05
        if "thickness" in t:
            thick = c.number(t["thickness"], ("table", "thickness"), positive=True) or 0.05
        color = _color(c, t.get("color"), ("table", "color"), TableSpec.color)
        if center is not None and size is not None and top is not None:
            table = TableSpec((center[0], center[1]), (size[0], size[1]), top, thick, color)  # type: ignore[arg-type]

    specs: list[tuple[ObjectSpec, tuple[Any, ...]]] = []
    seen: dict[str, tuple[Any, ...]] = {}
    for key, static in (("objects", False), ("obstacles", True)):
        items = d.get(key)
        if key not in d or (items is None and static):
            continue
        if not isinstance(items, list):
            c.error((key,), f"expected a list of {key}, got {type(items).__name__ if items is not None else 'null'}")
            continue
        for i, item in enumerate(items):
            path = (key, i)
            if isinstance(item, dict) and isinstance(item.get("name"), str):
                nm = item["name"]
                if nm in seen:
                    line = doc.mark(seen[nm])[0]
                    c.error(path + ("name",), f"duplicate name '{nm}' (first used at line {line})")
                    continue
                seen[nm] = path + ("name",)
            spec = _parse_item(c, item, path, static, len(specs), table, base_dir)
            if spec is not None:
                specs.append((spec, path))

    if table is not None:
        tx0, tx1 = table.center[0] - table.size[0] / 2, table.center[0] + table.size[0] / 2
        ty0, ty1 = table.center[1] - table.size[1] / 2, table.center[1] + table.size[1] / 2
        for spec, path in specs:
            if spec.static:
                continue
            fp = spec.footprint()
            tol = 1e-6
            if fp[:, 0].min() < tx0 - tol or fp[:, 0].max() > tx1 + tol or fp[:, 1].min() < ty0 - tol \
                    or fp[:, 1].max() > ty1 + tol:
                c.error(path, f"object '{spec.name}' is off the table: its footprint x [{fp[:, 0].min():.3f}, "
                              f"{fp[:, 0].max():.3f}], y [{fp[:, 1].min():.3f}, {fp[:, 1].max():.3f}] is not within "
                              f"the table's x [{tx0:.3f}, {tx1:.3f}], y [{ty0:.3f}, {ty1:.3f}]")
            elif spec.z_range()[0] < table.top_z - OVERLAP_TOLERANCE:
                c.error(path + ("position",), f"object '{spec.name}' reaches {spec.z_range()[0]:.3f} m, below the "
                                              f"table top at {table.top_z:.3f} m")
    for i, (a, pa) in enumerate(specs):
        for b, _ in specs[:i]:
            if a.static and b.static:
                continue
            za, zb = a.z_range(), b.z_range()
            if min(za[1], zb[1]) - max(za[0], zb[0]) <= OVERLAP_TOLERANCE:
                continue
            depth = polygon_overlap(a.footprint(), b.footprint())
            if depth > OVERLAP_TOLERANCE:
                c.error(pa, f"'{a.name}' overlaps '{b.name}' (footprints intersect by {depth * 1000:.1f} mm)")

    camera = _parse_camera(c, d.get("camera"))
    c.raise_if_any(SceneError)
    assert table is not None
    return Scene(name=name, file=doc.file, robot=robot, table=table,
                 objects=tuple(s for s, _ in specs if not s.static),
                 obstacles=tuple(s for s, _ in specs if s.static), camera=camera, description=description)
