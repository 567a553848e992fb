"""Point clouds from fixed depth cameras by ray casting: no OpenGL needed.

Each camera casts one ray per pixel with ``mujoco.mj_multiRay`` against the geom groups
that are part of the task (see :mod:`gym_kadp.scene`), so the floor, the table and (by
default) the robot are segmented out for free. Hits from all cameras are merged and
downsampled to a fixed number of points by farthest point sampling (fpsample).

Farthest point sampling spreads points evenly over the surface the cameras see, so a
small object next to a large fixture gets few of them (a 4 cm cube beside the cabinet of
PutCubeInCabinet: about 8 of 256). A sensor can therefore reserve a share of its points
for the task's manipulated objects, as a segmentation mask of the object would on a real
robot; the rest still covers everything in view.
"""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import numpy as np

from lerobot_kadp.geometry.point_sampling import farthest_points


class RayCastPointCloud:
    """Fixed cameras of a compiled model, turned into a point-cloud sensor.

    Args:
        model: compiled model holding the named cameras.
        camera_names: which cameras to use.
        width, height: rays per camera (the depth image's resolution).
        num_points: points returned after farthest point sampling.
        geom_groups: the geom groups rays may hit.
        max_distance: hits farther than this from the camera are dropped (metres).
        object_geoms: ids of the geoms of the task's manipulated objects.
        object_point_share: share of ``num_points`` sampled from hits on ``object_geoms``
            (in [0, 1]); the others are sampled from all the other hits, at least one of
            them, so the rest of the scene never vanishes. 0 samples the whole view evenly.
        excluded_geoms: geoms whose hits are dropped (e.g. a floor in a hit group).

    A sensor whose cameras are not the model's (a model compiled by someone else)
    overrides :meth:`camera_rays`, and :meth:`to_output_frame` for another frame.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        camera_names: tuple[str, ...],
        width: int,
        height: int,
        num_points: int,
        geom_groups: tuple[int, ...],
        max_distance: float = 4.0,
        object_geoms: tuple[int, ...] = (),
        object_point_share: float = 0.0,
        excluded_geoms: tuple[int, ...] = (),
    ) -> None:
        self._init_rays(model, width, height, num_points, geom_groups, max_distance, object_geoms,
                        object_point_share, excluded_geoms)
        self._camera_ids = []
        for name in camera_names:
            camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
            if camera_id < 0:
                known = [model.camera(i).name for i in range(model.ncam)]
                raise ValueError(f"Unknown camera {name!r}; the scene has {known}")
            self._camera_ids.append(camera_id)
        self._local_directions = [self._pixel_directions(model.cam_fovy[i], width, height) for i in self._camera_ids]

    def _init_rays(
        self, model: mujoco.MjModel, width: int, height: int, num_points: int, geom_groups: tuple[int, ...],
        max_distance: float, object_geoms: tuple[int, ...], object_point_share: float,
        excluded_geoms: tuple[int, ...],
    ) -> None:
        """What every ray-cast sensor holds, whatever places its cameras."""
        if width < 1 or height < 1 or num_points < 1:
            raise ValueError(f"width, height and num_points must be positive, got {width}, {height}, {num_points}")
        if not 0.0 <= object_point_share <= 1.0:
            raise ValueError(f"object_point_share must be in [0, 1], got {object_point_share}")
        if object_point_share > 0 and not object_geoms:
            raise ValueError("object_point_share > 0 needs the geoms of the manipulated objects (object_geoms)")
        self._model = model
        self.num_points = num_points
        self._rays = width * height
        self._max_distance = max_distance
        self._mask = np.zeros(6, dtype=np.uint8)
        self._mask[list(geom_groups)] = 1
        self._object_geom = np.zeros(model.ngeom, dtype=bool)
        self._object_geom[list(object_geoms)] = True
        self._excluded = np.array(excluded_geoms, dtype=np.int32)
        self.object_points = int(round(object_point_share * num_points))
        self._geom_id = np.zeros(self._rays, dtype=np.int32)
        self._distance = np.zeros(self._rays, dtype=np.float64)

    @staticmethod
    def _pixel_directions(fovy_degrees: float, width: int, height: int) -> np.ndarray:
        """Unit ray directions through pixel centres, in the camera frame (looks along -z)."""
        focal = (height / 2) / np.tan(np.deg2rad(fovy_degrees) / 2)
        u = (np.arange(width) - width / 2 + 0.5) / focal
        v = (np.arange(height) - height / 2 + 0.5) / focal
        uu, vv = np.meshgrid(u, -v)
        directions = np.stack([uu.ravel(), vv.ravel(), -np.ones(uu.size)], axis=1)
        return directions / np.linalg.norm(directions, axis=1, keepdims=True)

    def camera_rays(self, data: mujoco.MjData) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """(origin (3,), unit directions (rays, 3)) of each camera, in the world frame."""
        for camera_id, local in zip(self._camera_ids, self._local_directions):
            yield data.cam_xpos[camera_id].copy(), local @ data.cam_xmat[camera_id].reshape(3, 3).T

    def hits(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """All kept ray hits ``(M, 3)`` in the world frame and the geom id each ray hit."""
        points, geoms = [], []
        for origin, directions in self.camera_rays(data):
            mujoco.mj_multiRay(
                self._model, data, origin, directions.ravel(), self._mask, 1, -1,
                self._geom_id, self._distance, None, self._rays, self._max_distance,
            )
            hit = self._distance >= 0
            if len(self._excluded):
                hit &= ~np.isin(self._geom_id, self._excluded)
            points.append(origin + directions[hit] * self._distance[hit, None])
            geoms.append(self._geom_id[hit].copy())
        return np.concatenate(points), np.concatenate(geoms)

    def to_output_frame(self, points: np.ndarray) -> np.ndarray:
        """World points ``(M, 3)`` in the frame the cloud is returned in (the world, here)."""
        return points

    def __call__(self, data: mujoco.MjData) -> np.ndarray:
        """``(num_points, 3)`` float32 point cloud; zeros if no camera sees anything."""
        points, geoms = self.hits(data)
        points = self.to_output_frame(points)
        if self.object_points == 0:
            return downsample(points, self.num_points)
        on_object = self._object_geom[geoms]
        objects, rest = points[on_object], points[~on_object]
        if len(objects) == 0 or len(rest) == 0:
            # Nothing to balance (the object is out of view or alone in it).
            return downsample(points, self.num_points)
        object_count = min(self.object_points, self.num_points - 1)
        return np.concatenate(
            [downsample(objects, object_count), downsample(rest, self.num_points - object_count)]
        )


def downsample(points: np.ndarray, count: int) -> np.ndarray:
    """Exactly ``count`` float32 points: farthest point sampling, or repeats when there are
    fewer; zeros when there are none (a camera that sees nothing of what it keeps)."""
    if len(points) == 0:
        return np.zeros((count, 3), dtype=np.float32)
    return farthest_points(points, count)
