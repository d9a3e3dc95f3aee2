"""A scene's parts: what each keys, and the guarded view a pass that declared some of them gets.

The scene is one resource, but passes read different pieces of it: a shadow map reads the
geometry and one light's pose, never the camera; phong reads the lights and the camera, never
a mesh.  Each part has its own content key, and a pass declares the parts it reads
(``Input(SCENE, reads=("geometry", "light_poses"))``), so its cache key covers only those:
moving the camera leaves a scene-fitted shadow map cached, a light's colour leaves the
G-buffer cached.

=================  ==========================================================================
part               covers
=================  ==========================================================================
``geometry``       every object: name, object-space arrays, transform, material index --
                   :meth:`SceneGeometry.content_key() <rendergraph.scene.geometry.SceneGeometry.content_key>`,
                   which also keys the BVHs and line topology in the process memo
``materials``      every material (colours, shininess, texture files by content) and which
                   object uses which
``lights``         every field of every light, in order
``light_poses``    every light's name, kind, position, direction, cone and ``casts_shadows``
                   (not its colour, intensity or falloff), in order
``camera``         position, target, up, field of view, near, far and resolution (the scene
                   pass's supersampling and camera overrides are applied to it), not the
                   window: what is fitted to the view (a shadow map) is fitted to the whole
                   view, and is the same for every screen tile
``window``         the pixels of the camera's image rendered (``camera.frame``: a screen tile,
                   or the whole image).  A pass that renders or places pixels by their image
                   coordinates (the G-buffer, a noise tile, a dot screen) declares it with
                   ``camera``; a pass that does not sees the camera without its window
                   (``camera.window`` is ``None``), so it cannot depend on it unkeyed
``light:NAME``     every field of the light named NAME, and every light's name and
                   ``casts_shadows`` (which number the shadow channels)
``light_pose:NAME`` the pose of the light named NAME, and every light's name and ``casts_shadows``
=================  ==========================================================================

Keys are computed on first use and kept on the :class:`~rendergraph.scene.model.Scene`;
a scene derived with another camera (``with_camera``) keeps the others, so a turntable pays
for hashing its meshes once.  A part's key depends on what was parsed, not on the bytes of
the files: an edit that changes nothing a pass can read (a comment in a mesh file) changes
the scene node's key but no part's.

A pass that declared its parts receives a :class:`SceneView`: reading an attribute outside
them raises :class:`UndeclaredSceneRead`, naming the pass, the attribute and the declaration
that would allow it.  A read through the view costs 0.3-0.6 us and building one 2.5 us,
and a run of the default look is no slower with it (``benchmarks/scene_parts.py``), so it
is always on, not only in tests: a stale declaration fails loudly instead of serving a
stale image.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

from rendergraph.errors import SceneError

if TYPE_CHECKING:
    from rendergraph.scene.geometry import SceneGeometry
    from rendergraph.scene.model import Camera, Light, Scene
    from rendergraph.scene.textures import MaterialTextures

__all__ = ["PARTS", "POSE_FIELDS", "SceneView", "LightView", "UndeclaredSceneRead", "part_key", "light_pose",
           "find_light", "shadow_channel", "shadow_light_parts"]

#: The unqualified parts, as :data:`rendergraph.buffers.SCENE` declares them.
PARTS = ("geometry", "materials", "lights", "light_poses", "camera", "window")
#: A light's fields that place it (what a shadow map depends on); the rest is its emission.
POSE_FIELDS = ("kind", "position", "direction", "inner_angle", "outer_angle", "casts_shadows")
#: What every light-part view may read of any light: the shadow channels are numbered by it.
_ROSTER_FIELDS = ("name", "casts_shadows")


class UndeclaredSceneRead(SceneError):
    """A pass read a part of the scene its input did not declare."""


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def light_pose(light: Light) -> dict[str, Any]:
    """The JSON-able pose of a light (:data:`POSE_FIELDS`)."""
    out: dict[str, Any] = {}
    for f in POSE_FIELDS:
        v = getattr(light, f)
        out[f] = v.tolist() if hasattr(v, "tolist") else v
    return out


def _roster(scene: Scene) -> list[list[Any]]:
    return [[lt.name, lt.casts_shadows] for lt in scene.lights]


def part_key(scene: Scene, part: str) -> str:
    """The content key of one part of ``scene`` (uncached: use :meth:`Scene.part_key`).

    Raises:
        ValueError: ``part`` is not a scene part.
    """
    family, _, name = part.partition(":")
    if part == "geometry":
        return scene.geometry_key()
    if part == "materials":
        return _digest({"part": "materials/1", "materials": [m.describe() for m in scene.materials],
                        "assignment": [[o.name, o.material_index] for o in scene.objects]})
    if part == "lights":
        return _digest({"part": "lights/1", "lights": [lt.describe() for lt in scene.lights]})
    if part == "light_poses":
        return _digest({"part": "light_poses/1", "lights": [[lt.name, light_pose(lt)] for lt in scene.lights]})
    if part == "camera":
        return _digest({"part": "camera/2", "camera": scene.camera.with_window(None).describe()})
    if part == "window":
        return _digest({"part": "window/1", "frame": list(scene.camera.frame)})
    if family in ("light", "light_pose") and name:
        mine = [lt for lt in scene.lights if lt.name == name]
        what = [lt.describe() for lt in mine] if family == "light" else [light_pose(lt) for lt in mine]
        return _digest({"part": f"{family}/1", "name": name, "light": what, "roster": _roster(scene)})
    raise ValueError(f"{part!r} is not a scene part")


def find_light(lights: Iterable[Any], name: str) -> Any | None:
    """The light called ``name`` among ``lights`` (a scene's, or a view's), or ``None``.

    Raises:
        SceneError: two lights have that name.
    """
    found = [lt for lt in lights if lt.name == name]
    if len(found) > 1:
        raise SceneError(f"{len(found)} lights are named '{name}'", hint="give every light a unique name")
    return found[0] if found else None


class _Access:
    """What one view may read: which parts, and for each light what of it."""

    __slots__ = ("parts", "all_lights", "pose_all", "full", "pose")

    def __init__(self, parts: frozenset[str]) -> None:
        self.parts = parts
        self.all_lights = "lights" in parts
        self.pose_all = "light_poses" in parts
        self.full = {p.partition(":")[2] for p in parts if p.startswith("light:")}
        self.pose = {p.partition(":")[2] for p in parts if p.startswith("light_pose:")}

    @property
    def any_light(self) -> bool:
        return self.all_lights or self.pose_all or bool(self.full) or bool(self.pose)


def _suggest(parts: frozenset[str], add: str) -> str:
    names = ", ".join(repr(p) for p in sorted(parts | {add}))
    return f"declare reads=({names}) on the scene input (or return it from the pass's parts_read())"


class SceneView:
    """A :class:`~rendergraph.scene.model.Scene` as a pass that declared ``parts`` sees it.

    It answers what the scene answers -- ``camera``, ``lights``, ``objects``, ``materials``,
    ``geometry()``, ``bounds()``, ``material_textures()``, ``material_of()``, the ``with_*``
    derivations -- when the attribute belongs to a declared part, and raises
    :class:`UndeclaredSceneRead` otherwise.  With only light parts declared, ``lights`` is a
    tuple of :class:`LightView` s.  ``name``, ``source_files`` and ``content_key()`` belong to
    the whole scene: only a pass that declares nothing (reads everything) sees them.
    """

    __slots__ = ("_scene", "_access", "_reader")

    #: attribute -> the part it belongs to ("lights" is special-cased).
    _OWNER = {"camera": "camera", "objects": "geometry", "geometry": "geometry", "bounds": "geometry",
              "geometry_key": "geometry", "materials": "materials", "material_textures": "materials",
              "material_of": "materials"}

    def __init__(self, scene: Scene, parts: frozenset[str], reader: str) -> None:
        self._scene = scene
        self._access = _Access(frozenset(parts))
        self._reader = reader

    @property
    def parts(self) -> frozenset[str]:
        """The parts this view lets its pass read."""
        return self._access.parts

    def _deny(self, what: str, part: str) -> UndeclaredSceneRead:
        return UndeclaredSceneRead(
            f"{self._reader} read scene.{what}, which is part '{part}' of the scene, but its scene input "
            f"declares only {', '.join(sorted(self._access.parts)) or 'no parts'}",
            hint=_suggest(self._access.parts, part))

    def _need(self, part: str, what: str) -> None:
        if part not in self._access.parts:
            raise self._deny(what, part)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        scene = object.__getattribute__(self, "_scene")
        if name == "lights":
            return self._lights()
        owner = self._OWNER.get(name)
        if owner is not None:
            self._need(owner, name)
            return getattr(scene, name)
        if name in ("name", "source_files", "content_key", "part_key"):
            raise UndeclaredSceneRead(f"{self._reader} read scene.{name}, which belongs to the whole scene, but its "
                                      f"scene input declares only {', '.join(sorted(self._access.parts))}",
                                      hint="declare no reads= (the pass then reads, and is keyed on, all of it)")
        return getattr(scene, name)  # not a scene attribute: the scene's own AttributeError

    def _lights(self) -> tuple[Any, ...]:
        a = self._access
        if a.all_lights:
            return self._scene.lights
        if not a.any_light:
            raise self._deny("lights", "lights")
        return tuple(lt if lt.name in a.full else LightView(lt, self, pose=a.pose_all or lt.name in a.pose)
                     for lt in self._scene.lights)

    # -- derived scenes keep the view's restrictions ------------------------------------

    def with_camera(self, camera: Camera | None = None, /, **changes: Any) -> SceneView:
        if camera is None or changes:
            self._need("camera", "camera")
        return SceneView(self._scene.with_camera(camera, **changes), self._access.parts | {"camera"}, self._reader)

    def with_resolution(self, width: int, height: int) -> SceneView:
        self._need("camera", "camera")
        return SceneView(self._scene.with_resolution(width, height), self._access.parts, self._reader)

    def with_lights(self, lights: Iterable[Light]) -> SceneView:
        return SceneView(self._scene.with_lights(tuple(lights)), self._access.parts | {"lights"}, self._reader)

    # -- the common reads as properties (no failed look-up before __getattr__) ----------

    @property
    def camera(self) -> Camera:
        if "camera" not in self._access.parts:
            raise self._deny("camera", "camera")
        cam = self._scene.camera
        if cam.window is not None and "window" not in self._access.parts:
            return cam.with_window(None)  # the whole view: the part this pass is keyed on
        return cam

    @property
    def lights(self) -> tuple[Any, ...]:
        return self._lights()

    @property
    def objects(self) -> tuple[Any, ...]:
        self._need("geometry", "objects")
        return self._scene.objects

    @property
    def materials(self) -> tuple[Any, ...]:
        self._need("materials", "materials")
        return self._scene.materials

    def geometry(self) -> SceneGeometry:
        self._need("geometry", "geometry()")
        return self._scene.geometry()

    def material_textures(self) -> MaterialTextures | None:
        self._need("materials", "material_textures()")
        return self._scene.material_textures()

    def __repr__(self) -> str:
        return f"SceneView({self._scene!r}, parts={sorted(self._access.parts)})"


class LightView:
    """One light as a view with only light parts sees it: its name and ``casts_shadows``
    always, its pose (:data:`POSE_FIELDS`) when the view declared it, nothing of its emission."""

    __slots__ = ("_light", "_view", "_pose")

    def __init__(self, light: Light, view: SceneView, *, pose: bool) -> None:
        self._light = light
        self._view = view
        self._pose = pose

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        light = object.__getattribute__(self, "_light")
        if name in _ROSTER_FIELDS or (self._pose and name in POSE_FIELDS):
            return getattr(light, name)
        if not hasattr(light, name):
            return getattr(light, name)  # the light's own AttributeError
        part = f"light_pose:{light.name}" if name in POSE_FIELDS else f"light:{light.name}"
        v = self._view
        raise UndeclaredSceneRead(
            f"{v._reader} read {name} of light '{light.name}', which is part '{part}' of the scene (or "
            f"'{'light_poses' if name in POSE_FIELDS else 'lights'}'), but its scene input declares only "
            f"{', '.join(sorted(v._access.parts))}", hint=_suggest(v._access.parts, part))

    def __repr__(self) -> str:
        return f"LightView({self._light.name!r}, {'pose' if self._pose else 'name and casts_shadows'})"


# -- addressing a shadow-casting light ---------------------------------------------------------

def shadow_light_parts(light: int | str) -> frozenset[str]:
    """The light part a shadow pass addressing ``light`` reads: one light's pose by name
    (``"light_pose:NAME"``), every light's pose for an index (which light is the ``k``-th
    shadow caster depends on all of them)."""
    return frozenset({f"light_pose:{light}"} if isinstance(light, str) else {"light_poses"})


def shadow_channel(scene: Any, light: int | str) -> tuple[int | None, str]:
    """Which shadow-casting light of ``scene`` (a scene or a view) ``light`` addresses.

    Args:
        light: a light's name, or an index among the shadow-casting lights (the channel of
            phong's ``visibility``).

    Returns:
        ``(channel, name)`` of the light; or ``(None, why)`` when there is none to shadow --
        the named light casts no shadows, or the scene has fewer than ``index + 1`` shadow
        casters -- and the shadow pass should be pruned.

    Raises:
        SceneError: no light has that name, or two do.
    """
    lights = scene.lights
    casters = [lt.name for lt in lights if lt.casts_shadows]
    if isinstance(light, str):
        found = find_light(lights, light)
        if found is None:
            names = ", ".join(f"'{lt.name}'" for lt in lights) or "none"
            raise SceneError(f"the scene has no light named '{light}' (its lights: {names})", param="light",
                             hint="name one of its lights, or give an index among the shadow-casting lights (0 = "
                                  "the first)")
        if not found.casts_shadows:
            return None, f"light '{light}' casts no shadows"
        return casters.index(light), light
    if light < len(casters):
        return light, casters[light]
    if not casters:
        return None, "the scene has no shadow-casting light"
    return None, (f"the scene has {len(casters)} shadow-casting light(s) ({', '.join(casters)}), so there is no "
                  f"shadow-casting light {light}")
