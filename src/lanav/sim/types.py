"""Shared data types of the embedded OVON benchmark (the contract between world, data, render, env).

Coordinate frame (habitat's): x right, y up, z backward; the floor is the (x, z) plane at y = 0.
A heading (yaw) ``theta`` rotates about +y; at theta = 0 the agent looks along -z, so its forward unit
vector is ``(-sin theta, -cos theta)`` in (x, z); turn_left adds +30 degrees. Rotation quaternions
are [x, y, z, w] = [0, sin(theta/2), 0, cos(theta/2)], as in HM3D-OVON episode files.

Grid: a home is rasterised on cells of ``cell_size`` metres; cell (i, j) (row i along z, column j along
x) covers x in [j*c, (j+1)*c), z in [i*c, (i+1)*c); the home's origin is (0, 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# habitat's action order
ACTIONS: tuple[str, ...] = ("stop", "move_forward", "turn_left", "turn_right", "look_up", "look_down")
STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT, LOOK_UP, LOOK_DOWN = range(6)
NUM_ACTIONS = len(ACTIONS)

# cell kinds in Home.cells
FLOOR, WALL, FURNITURE, OBJECT, OUTSIDE = 0, 1, 2, 3, 4

SPLITS: tuple[str, ...] = ("train", "val_seen", "val_seen_synonyms", "val_unseen")
# HM3D-OVON's folder names on disk for the same splits
SPLIT_DIRS_ON_DISK: dict[str, str] = {"val_seen_synonyms": "val_unseen_easy", "val_unseen": "val_unseen_hard"}


@dataclass(frozen=True)
class SimConfig:
    """Task and sensor settings (defaults: HM3D-OVON's task, a small camera for CPU training)."""

    width: int = 64
    height: int = 64
    hfov: float = 79.0                 # degrees
    camera_height: float = 0.88        # metres above the floor
    agent_radius: float = 0.18
    forward_step: float = 0.25
    turn_angle: float = 30.0           # degrees
    tilt_angle: float = 30.0           # degrees per look_up / look_down
    max_tilt: float = 30.0             # |tilt| bound; OVON allows one step up or down
    max_steps: int = 500
    success_distance: float = 0.25
    allow_sliding: bool = False        # OVON eval: off; DAgger configs: on
    depth: bool = False                # also return a depth image (not a default policy input)


@dataclass(frozen=True)
class Appearance:
    """How every instance of a category looks, whatever name it is called by."""

    primary_rgb: tuple[float, float, float]     # in [0, 1]
    secondary_rgb: tuple[float, float, float]
    pattern: int                                # 0 solid, 1 horizontal stripes, 2 vertical stripes, 3 checker
    footprint: tuple[float, float]              # (sx, sz) metres
    height: float                               # metres
    elevation: float = 0.0                      # bottom above floor (0: stands on the floor)


@dataclass
class Room:
    kind: str                                   # "kitchen", "bedroom", "corridor", ...
    bbox: tuple[float, float, float, float]     # x0, z0, x1, z1 in metres (axis-aligned)


@dataclass
class ObjectInstance:
    object_id: str                              # "<home_id>_<index>", unique in the home
    category: str                               # canonical category name (lanav.sim.vocabulary)
    center: tuple[float, float]                 # (x, z) metres
    footprint: tuple[float, float]              # (sx, sz) metres, axis-aligned
    height: float
    elevation: float
    room: int                                   # index into Home.rooms


@dataclass
class Home:
    """A procedurally generated home, rasterised for collision, geodesics and rendering.

    Arrays are [nz, nx] (rows along z, columns along x).
        cells:     uint8 kind per cell (FLOOR, WALL, FURNITURE, OBJECT, OUTSIDE)
        heights:   float32 top height of the solid in the cell (0 for floor), metres
        bottoms:   float32 bottom height of the solid (0 except for raised objects, e.g. on a table)
        material:  int16 index into ``palette`` (colour of walls / furniture / objects; floors by room)
        object_index: int32 index into ``objects`` for OBJECT cells, -1 elsewhere
        navigable: bool, cells where the agent's centre may be (floor farther than the agent radius
                   from every solid cell); computed by the world module for ``agent_radius``
    """

    home_id: str
    style: str                                  # generator name: "default" or "hssd"
    seed: int
    cell_size: float
    cells: np.ndarray
    heights: np.ndarray
    bottoms: np.ndarray
    material: np.ndarray
    palette: np.ndarray                         # float32 [M, 3] RGB in [0, 1]
    pattern: np.ndarray                         # uint8 [M] pattern per material (see Appearance)
    object_index: np.ndarray
    navigable: np.ndarray
    agent_radius: float
    rooms: list[Room] = field(default_factory=list)
    objects: list[ObjectInstance] = field(default_factory=list)
    wall_height: float = 2.5
    # Added by the world module (lanav.sim.homes); optional so hand-built test homes stay valid.
    # palette_secondary: float32 [M, 3], the second colour of patterned materials (stripes, checker);
    #     equal to ``palette`` for solid materials. None: use ``palette`` for both.
    palette_secondary: np.ndarray | None = None
    # room_map: int16 [nz, nx], index into ``rooms`` for floor / furniture / object cells (door
    #     openings belong to one of their two rooms), -1 for walls and outside. None if unknown.
    room_map: np.ndarray | None = None
    # generation_info: how the home was built (style parameters, counts of placed and unplaced
    #     furniture / objects, wall thickness, corridor share); JSON-serialisable.
    generation_info: dict = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        return self.cells.shape  # type: ignore[return-value]

    @property
    def size_m(self) -> tuple[float, float]:
        """(x extent, z extent) in metres."""
        return self.cells.shape[1] * self.cell_size, self.cells.shape[0] * self.cell_size

    def to_cell(self, x: float, z: float) -> tuple[int, int]:
        return int(np.floor(z / self.cell_size)), int(np.floor(x / self.cell_size))

    def to_world(self, i: int, j: int) -> tuple[float, float]:
        return (j + 0.5) * self.cell_size, (i + 0.5) * self.cell_size


@dataclass
class ViewPoint:
    position: tuple[float, float, float]        # [x, y, z]
    rotation: tuple[float, float, float, float] # quaternion [x, y, z, w]
    iou: float = 0.0                            # fraction of the frame the object covers from here
    radius: float = 0.0


@dataclass
class Goal:
    object_category: str                        # canonical category
    object_id: str
    position: tuple[float, float, float]
    view_points: list[ViewPoint]


@dataclass
class Episode:
    """One OVON episode (field names as in HM3D-OVON's OVON-v1 files)."""

    episode_id: str
    scene_id: str                               # path of the home file relative to the scenes root
    start_position: tuple[float, float, float]
    start_rotation: tuple[float, float, float, float]
    object_category: str                        # the goal text the agent is given (may be a synonym)
    goals: list[Goal]                           # every instance of the goal category (and children)
    geodesic_distance: float                    # info.geodesic_distance at generation
    euclidean_distance: float
    children_object_categories: list[str] = field(default_factory=list)
    scene_dataset_config: str = ""
    split: str = ""
