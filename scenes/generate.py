"""Scene generation: sample objects, drop them into the red bin, settle with physics.

All randomness flows from one ``np.random.Generator`` seeded by the scene's ``seed``; the
same seed rebuilds the same scene. A drop whose objects do not come to rest, or leave the
bin, is retried with fresh draws up to ``max_attempts`` times, then
``SceneGenerationError`` says why.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scenes.catalog import ObjectModel, class_names, get_class
from scenes.errors import SceneGenerationError
from scenes.physics import BinPhysics, Contact, random_quaternion
from scenes.transforms import pose_to_matrix
from scenes.workcell import Workcell


@dataclass(frozen=True)
class ObjectSpec:
    """One instance: 1-based ``instance`` id, catalog class, colour name, longest extent [m]."""

    instance: int
    class_name: str
    colour: str
    size: float

    def model(self) -> ObjectModel:
        return get_class(self.class_name).build(self.size, self.colour)


@dataclass(frozen=True)
class Pose:
    """World pose of an object frame: position [m], quaternion (w, x, y, z)."""

    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]

    def matrix(self) -> np.ndarray:
        """T_world_obj (4, 4)."""
        return pose_to_matrix(np.asarray(self.position), np.asarray(self.quaternion))


@dataclass(frozen=True)
class GenerationConfig:
    """Knobs of scene generation.

    ``ambiguity_prob``: chance that a scene repeats some classes (2-3 instances each).
    ``settle_seconds``: simulated time allowed to come to rest [s], before and after the
    guard walls that keep bouncing objects in are removed.
    Objects fall in waves of ``wave_size`` with ``wave_seconds`` [s] between waves.
    ``substeps``: physics substeps per 1/240 s step (1 suffices to settle).
    ``rolling_friction`` and ``angular_damping`` are raised while settling so that lying
    cylinders and balls stop rocking; they do not change the final poses' stability.
    """

    min_objects: int = 4
    max_objects: int = 20
    ambiguity_prob: float = 0.6
    max_attempts: int = 5
    settle_seconds: float = 3.0
    drop_gap: float = 0.005
    wave_size: int = 4
    wave_seconds: float = 0.35
    guard_height: float = 0.5
    substeps: int = 1
    rolling_friction: float = 1e-3
    angular_damping: float = 0.3

    def __post_init__(self) -> None:
        if not 1 <= self.min_objects <= self.max_objects:
            raise SceneGenerationError(
                f"need 1 <= min_objects <= max_objects, got {self.min_objects}..{self.max_objects}")


@dataclass(frozen=True)
class Scene:
    """A settled bin scene: what to rebuild it (seed, objects, poses) and what physics said."""

    seed: int
    objects: tuple[ObjectSpec, ...]
    poses: dict[int, Pose]
    contacts: tuple[Contact, ...] = ()
    attempts: int = 1
    settle_time: float = 0.0
    workcell: Workcell = field(default_factory=Workcell.default)

    def spec(self, instance: int) -> ObjectSpec:
        for o in self.objects:
            if o.instance == instance:
                return o
        raise KeyError(f"scene {self.seed} has no object {instance}")

    @property
    def class_names(self) -> dict[int, str]:
        return {o.instance: o.class_name for o in self.objects}


def sample_objects(rng: np.random.Generator, n: int, ambiguity_prob: float) -> list[ObjectSpec]:
    """Draw ``n`` instances; with ``ambiguity_prob``, one or two classes appear 2-3 times
    (same or different colours), the rest are distinct classes."""
    names = sorted(class_names())  # independent of registration order
    classes: list[str] = []
    if n >= 2 and rng.random() < ambiguity_prob:
        n_dup = 1 if n < 8 or rng.random() < 0.5 else 2
        for name in rng.choice(names, size=min(n_dup, len(names)), replace=False):
            classes += [str(name)] * int(rng.integers(2, 4))
        classes = classes[:n]
    rest = [c for c in names if c not in classes] or names
    k = n - len(classes)
    classes += [str(c) for c in rng.choice(rest, size=k, replace=k > len(rest))]
    order = rng.permutation(len(classes))
    specs = []
    for i, k in enumerate(order):
        cls = get_class(classes[k])
        size, colour = cls.sample(rng)
        specs.append(ObjectSpec(i + 1, cls.name, colour.name, round(size, 4)))
    return specs


def generate_scene(seed: int, config: GenerationConfig | None = None, n_objects: int | None = None,
                   workcell: Workcell | None = None) -> Scene:
    """Generate and settle the scene of ``seed`` (rebuilds identically from it)."""
    config = config or GenerationConfig()
    workcell = workcell or Workcell.default()
    rng = np.random.default_rng(seed)
    n = int(n_objects if n_objects is not None else rng.integers(config.min_objects, config.max_objects + 1))
    sampled = sample_objects(rng, n, config.ambiguity_prob)
    reason = ""
    for attempt in range(1, config.max_attempts + 1):
        models = {s.instance: s.model() for s in sampled}
        with BinPhysics(workcell, substeps=config.substeps, rolling_friction=config.rolling_friction,
                        angular_damping=config.angular_damping) as sim:
            settled, reason = _drop_and_settle(sim, rng, models, workcell, config)
            if reason:
                continue
            # ids 1..N stay contiguous (as in MetaGraspNet) if objects fell out
            new_id = {old: k for k, old in enumerate(sorted(models), start=1)}
            poses = {new_id[i]: sim.object_pose(i) for i in models}
            contacts = tuple(Contact(new_id[c.upper] if c.upper else 0,
                                     new_id[c.lower] if c.lower else 0, c.normal_z, c.force)
                             for c in sim.contacts())
        specs = [ObjectSpec(new_id[s.instance], s.class_name, s.colour, s.size)
                 for s in sampled if s.instance in new_id]
        return Scene(
            seed=int(seed),
            objects=tuple(specs),
            poses={i: Pose(tuple(np.round(p, 6).tolist()), tuple(np.round(q, 6).tolist()))
                   for i, (p, q) in poses.items()},
            contacts=contacts,
            attempts=attempt,
            settle_time=float(settled),
            workcell=workcell,
        )
    raise SceneGenerationError(
        f"scene seed {seed}: could not settle {n} objects in the red bin after "
        f"{config.max_attempts} attempts ({reason}); try another seed or fewer objects")


def _drop_and_settle(sim: BinPhysics, rng: np.random.Generator, models: dict[int, ObjectModel],
                     workcell: Workcell, config: GenerationConfig) -> tuple[float, str]:
    """Drop the objects in waves just above the pile, inside guard walls that keep
    bouncing objects in; then remove the guards and settle again. Objects that then fall
    out of the bin are taken out of the world (``models`` loses them too). Returns the
    simulated time [s] and an empty reason, or a reason why the drop failed."""
    guards = sim.add_guard_walls(workcell.red_bin, height=config.guard_height)
    ids = list(models)
    t = 0.0
    for k in range(0, len(ids), config.wave_size):
        _place_wave(sim, rng, {i: models[i] for i in ids[k:k + config.wave_size]}, workcell,
                    config.drop_gap)
        sim.step(config.wave_seconds)
        t += config.wave_seconds
    t += sim.settle(max_seconds=config.settle_seconds)
    for g in guards:
        sim.client.removeBody(g)
    for _ in range(3):
        t += sim.settle(max_seconds=config.settle_seconds)
        escaped = [i for i in models if not _in_bin(workcell, sim.object_pose(i)[0])]
        if not escaped:
            break
        for i in escaped:
            sim.remove_object(i)
            del models[i]
    if len(models) < config.min_objects:
        return float("inf"), f"only {len(models)} objects stayed in the bin"
    if not np.isfinite(t):
        return t, f"objects still moving after {config.settle_seconds:.1f} s"
    return t, ""


def _place_wave(sim: BinPhysics, rng: np.random.Generator, models: dict[int, ObjectModel],
                workcell: Workcell, gap: float) -> None:
    """Place a wave of objects above the bin at random xy and orientation, each above the
    pile's top and the earlier objects of its wave (bounding spheres apart), so nothing
    starts interpenetrating and the fall is short."""
    b = workcell.red_bin
    top = max([b.floor_z] + [sim.client.getAABB(body, link)[1][2] for body in sim.bodies.values()
                             for link in range(-1, sim.client.getNumJoints(body))])
    placed: list[tuple[np.ndarray, float]] = []
    for inst, model in models.items():
        r = float(np.linalg.norm(model.extents)) / 2
        mx, my = max(b.inner_x / 2 - r * 0.6, 0.01), max(b.inner_y / 2 - r * 0.6, 0.01)
        xy = np.array(b.centre) + rng.uniform([-mx, -my], [mx, my])
        z = top + r + gap
        for p, rj in placed:
            if np.linalg.norm(p[:2] - xy) < r + rj:
                z = max(z, p[2] + rj + r + gap)
        pos = np.array([xy[0], xy[1], z])
        sim.add_object(inst, model, pos, random_quaternion(rng))
        placed.append((pos, r))


def _in_bin(workcell: Workcell, p: np.ndarray) -> bool:
    b = workcell.red_bin
    return b.contains_xy(p) and b.floor_z - 0.01 < p[2] < b.floor_z + b.wall_height + 0.05


def scene_render_items(scene: Scene):  # -> list[RenderItem]
    """Workcell and objects at their poses, ready for ``scenes.render.render``."""
    from scenes.render import RenderItem

    items = [RenderItem.from_mesh(0, m, rgb) for m, rgb in scene.workcell.static_meshes()]
    for o in scene.objects:
        model = o.model()
        items.append(RenderItem.from_mesh(o.instance, model.mesh, model.face_rgb,
                                          scene.poses[o.instance].matrix()))
    return items
