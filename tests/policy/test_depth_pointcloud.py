"""Depth images -> observation.pointcloud, checked against gym_kadp's ray-cast clouds.

MuJoCo renders depth images of PickCube-v0's cameras; back-projected with the step, they
must give the points the simulator's ray caster finds through the same pixels.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo is imported, as gym_kadp does

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

import gym_kadp  # noqa: E402,F401  (registers the tasks)
from gym_kadp.pointcloud import RayCastPointCloud  # noqa: E402
from gym_kadp.scene import DEFAULT_CAMERAS, TASK_GROUP, CameraSpec  # noqa: E402
from lerobot.configs.types import FeatureType, PipelineFeatureType, PolicyFeature  # noqa: E402
from lerobot.processor import DataProcessorPipeline, ProcessorStepRegistry, TransitionKey  # noqa: E402

from lerobot_kadp.policy.configuration_kadp import POINTCLOUD_KEY  # noqa: E402
from lerobot_kadp.geometry.depth_camera import DepthCameraSpec, backproject_depth, depth_to_pointcloud  # noqa: E402
from lerobot_kadp.policy.depth_pointcloud import DepthToPointCloudProcessorStep  # noqa: E402

WIDTH, HEIGHT = 160, 120  # non-square, so a swapped width/height or cx/cy shows
CAMERAS = ("front", "top", "close")
CLOSE = CameraSpec("close", (0.85, 0.3, 0.4), (0.5, 0.0, 0.02), 45.0)  # sees the cube from 0.6 m
TOLERANCE = 0.003  # metres
MAX_DEPTH = 4.0


def key(name: str) -> str:
    return f"observation.images.{name}_depth"


def mujoco_camera(model: mujoco.MjModel, data: mujoco.MjData, name: str, frame: str = "opencv") -> DepthCameraSpec:
    """The spec of a MuJoCo camera: square pixels from fovy, centred principal point."""
    camera = model.camera(name).id
    focal = (HEIGHT / 2) / np.tan(np.deg2rad(model.cam_fovy[camera]) / 2)
    pose = np.eye(4)
    pose[:3, :3] = data.cam_xmat[camera].reshape(3, 3)  # MuJoCo: -z forward, +y up
    if frame == "opencv":
        pose[:3, :3] = pose[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # +z forward, +y down
    pose[:3, 3] = data.cam_xpos[camera]
    return DepthCameraSpec(
        key=key(name), width=WIDTH, height=HEIGHT, fx=focal, fy=focal,
        cx=(WIDTH - 1) / 2, cy=(HEIGHT - 1) / 2, base_from_camera=pose, frame=frame,
    )


@pytest.fixture(scope="module")
def scene():
    """PickCube-v0 after reset: depth images of three cameras, the cube's mask, ray hits."""
    env = gym.make(
        "gym_kadp/PickCube-v0", num_points=256, pointcloud_cameras=CAMERAS,
        pointcloud_resolution=(WIDTH, HEIGHT), cameras=(*DEFAULT_CAMERAS, CLOSE),
    )
    env.reset(seed=0)
    model, data = env.unwrapped.model, env.unwrapped.data
    renderer = mujoco.Renderer(model, HEIGHT, WIDTH)
    try:
        renderer.enable_depth_rendering()
        depth = {}
        for name in CAMERAS:
            renderer.update_scene(data, camera=name)
            depth[name] = renderer.render().copy()  # metres along the optical axis
        renderer.disable_depth_rendering()
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, camera="close")
        segmentation = renderer.render().copy()  # (H, W, 2): object id, object type
    finally:
        renderer.close()
    cube = model.geom("cube").id
    cube_mask = (segmentation[..., 0] == cube) & (segmentation[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM))
    hits, geoms = env.unwrapped.pointcloud_sensor.hits(data)  # task geoms only: the cube
    close_hits, close_geoms = RayCastPointCloud(model, ("close",), WIDTH, HEIGHT, 64, (TASK_GROUP,)).hits(data)
    centre = env.unwrapped.cube_position
    yield {
        "depth": depth, "cameras": [mujoco_camera(model, data, name) for name in CAMERAS],
        "model": model, "data": data, "cube_mask": cube_mask, "hits": hits, "hit_geoms": geoms,
        "close_cube_hits": close_hits[close_geoms == cube], "cube": cube,
        # Around the cube, above the table top (z = 0) and away from the arm at home.
        "crop_low": [centre[0] - 0.05, centre[1] - 0.05, 0.002], "crop_high": [centre[0] + 0.05, centre[1] + 0.05, 0.1],
    }
    env.close()


def observation(scene) -> dict[str, np.ndarray]:
    return {key(name): image for name, image in scene["depth"].items()}


def crop(points: np.ndarray, low, high) -> np.ndarray:
    return points[np.all((points >= low) & (points <= high), axis=1)]


def distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each point of ``a`` to its nearest point of ``b``."""
    return cKDTree(b).query(a)[0]


def make_step(scene, **overrides) -> DepthToPointCloudProcessorStep:
    settings = dict(cameras=scene["cameras"], num_points=128, crop_low=scene["crop_low"],
                    crop_high=scene["crop_high"], max_depth=MAX_DEPTH)
    return DepthToPointCloudProcessorStep(**{**settings, **overrides})


def test_backprojected_depth_lands_on_the_ray_cast_points(scene):
    """Same pixels, same surface: every point within 3 mm of a ray hit, and vice versa."""
    low, high = scene["crop_low"], scene["crop_high"]
    points = np.concatenate([
        crop(backproject_depth(scene["depth"][name], camera, MAX_DEPTH), low, high)
        for name, camera in zip(CAMERAS, scene["cameras"])
    ])
    hits = crop(scene["hits"], low, high)
    assert len(hits) > 100 and abs(len(points) - len(hits)) <= 0.02 * len(hits)
    forward, backward = distances(points, hits), distances(hits, points)
    print(f"\ndepth vs ray cast, {len(points)} / {len(hits)} points: median {np.median(forward) * 1e3:.2e} mm, "
          f"max {forward.max() * 1e3:.2e} mm (back: median {np.median(backward) * 1e3:.2e}, max {backward.max() * 1e3:.2e} mm)")
    assert forward.max() < TOLERANCE and backward.max() < TOLERANCE
    assert np.median(forward) < 0.0005


def test_step_builds_a_cloud_of_num_points_on_the_ray_cast_surface(scene):
    step = make_step(scene)
    state = torch.zeros(8)
    transition = step({TransitionKey.OBSERVATION: {**observation(scene), "observation.state": state}})
    result = transition[TransitionKey.OBSERVATION]
    assert result["observation.state"] is state  # the rest of the observation passes
    cloud = result[POINTCLOUD_KEY]
    assert isinstance(cloud, torch.Tensor) and cloud.dtype == torch.float32 and cloud.shape == (128, 3)
    assert not any(key(name) in result for name in CAMERAS)  # the images it read are gone
    assert len(torch.unique(cloud, dim=0)) == 128  # more valid points than asked: no repeats
    assert distances(cloud.numpy().astype(np.float64), scene["hits"]).max() < TOLERANCE
    # Farthest point sampling spreads over the whole cube, not one face or one camera.
    extent = cloud.max(dim=0).values - cloud.min(dim=0).values
    assert torch.all(extent > 0.03)


def test_segmentation_mask_keeps_only_the_object(scene):
    camera = mujoco_camera(scene["model"], scene["data"], "close")
    camera.mask_key = "observation.images.close_mask"
    points = backproject_depth(scene["depth"]["close"], camera, MAX_DEPTH, scene["cube_mask"])
    hits = scene["close_cube_hits"]
    assert len(hits) > 50 and abs(len(points) - len(hits)) <= 2
    assert distances(points, hits).max() < TOLERANCE and distances(hits, points).max() < TOLERANCE
    # Through the step, without a crop box: the mask alone removes table, floor and robot.
    step = DepthToPointCloudProcessorStep(cameras=[camera], num_points=32, max_depth=MAX_DEPTH)
    cloud = step.observation({key("close"): scene["depth"]["close"], camera.mask_key: scene["cube_mask"]})
    assert camera.mask_key not in cloud
    assert distances(cloud[POINTCLOUD_KEY].numpy().astype(np.float64), hits).max() < TOLERANCE


def test_opengl_camera_frame_gives_the_same_points(scene):
    """MuJoCo's own camera pose, declared as "opengl", is converted like the test's OpenCV one."""
    opencv = mujoco_camera(scene["model"], scene["data"], "front")
    opengl = mujoco_camera(scene["model"], scene["data"], "front", frame="opengl")
    assert not np.allclose(opencv.base_from_camera, opengl.base_from_camera)
    depth = scene["depth"]["front"]
    np.testing.assert_allclose(backproject_depth(depth, opengl, MAX_DEPTH), backproject_depth(depth, opencv, MAX_DEPTH))


def test_pixels_map_by_the_pinhole_model_and_invalid_depth_is_dropped():
    """u is the column, v the row; fx scales x and fy scales y; 0, NaN, inf, far, negative go."""
    camera = DepthCameraSpec(key="d", width=5, height=4, fx=100.0, fy=200.0, cx=2.0, cy=1.5)
    depth = np.full((4, 5), 2.0)
    depth[0, 0], depth[0, 1], depth[0, 2], depth[0, 3], depth[0, 4] = 0.0, np.nan, np.inf, 9.0, -1.0
    points = backproject_depth(depth, camera, max_depth=4.0)
    assert points.shape == (15, 3)
    row, column = 3, 4  # the last pixel
    np.testing.assert_allclose(points[-1], [(column - 2.0) / 100 * 2, (row - 1.5) / 200 * 2, 2.0])
    # A pose moves the points rigidly into the base frame.
    pose = np.eye(4)
    pose[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]  # camera looking along base +x
    pose[:3, 3] = [0.1, 0.2, 0.3]
    moved = backproject_depth(depth, DepthCameraSpec(**{**camera.to_dict(), "base_from_camera": pose}), 4.0)
    np.testing.assert_allclose(moved, points @ pose[:3, :3].T + pose[:3, 3])


def test_fewer_valid_points_than_num_points_are_repeated():
    camera = DepthCameraSpec(key="d", width=3, height=2, fx=50.0, fy=50.0, cx=1.0, cy=0.5)
    depth = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    cloud = depth_to_pointcloud({"d": depth}, [camera], num_points=7, max_depth=2.0)
    valid = backproject_depth(depth, camera, 2.0).astype(np.float32)
    assert cloud.shape == (7, 3) and cloud.dtype == np.float32
    np.testing.assert_array_equal(cloud, valid[[0, 1, 2, 0, 1, 2, 0]])


def test_millimetre_uint16_depth_gives_the_same_cloud_as_metres(scene):
    metres = {}
    millimetres = {}
    for name, depth in scene["depth"].items():
        mm = np.where(depth < 10.0, np.round(depth * 1000.0), 0).astype(np.uint16)  # 0: no return
        millimetres[key(name)], metres[key(name)] = mm, mm.astype(np.float64) / 1000.0
    in_mm = [DepthCameraSpec(**{**c.to_dict(), "depth_scale": 0.001}) for c in scene["cameras"]]
    from_metres = make_step(scene).observation(metres)[POINTCLOUD_KEY]
    from_mm = make_step(scene, cameras=in_mm).observation(millimetres)[POINTCLOUD_KEY]
    torch.testing.assert_close(from_mm, from_metres, rtol=0, atol=1e-6)
    # Millimetre quantisation moves the surface by at most half a millimetre.
    assert distances(from_mm.numpy().astype(np.float64), scene["hits"]).max() < TOLERANCE + 0.0005


def test_batched_and_torch_inputs_give_the_per_sample_clouds(scene):
    step = make_step(scene)
    single = step.observation(observation(scene))[POINTCLOUD_KEY]
    second = observation(scene)  # a second sample: the close camera 1 cm farther from everything
    second[key("close")] = second[key("close")] + 0.01
    other = step.observation(dict(second))[POINTCLOUD_KEY]
    assert not torch.allclose(single, other)
    batch = {k: np.stack([observation(scene)[k], second[k]]) for k in second}
    torch.testing.assert_close(step.observation(dict(batch))[POINTCLOUD_KEY], torch.stack([single, other]))
    # LeRobot's inference preparation: torch, channels first, a batch axis: (1, 1, H, W).
    as_torch = {k: torch.from_numpy(v)[None, None] for k, v in observation(scene).items()}
    torch.testing.assert_close(step.observation(as_torch)[POINTCLOUD_KEY], single[None])
    # A robot's depth feature: (H, W, 1).
    channel_last = {k: v[..., None] for k, v in observation(scene).items()}
    torch.testing.assert_close(step.observation(channel_last)[POINTCLOUD_KEY], single)


def test_config_round_trips_through_json_and_a_saved_pipeline(scene, tmp_path):
    step = make_step(scene, fps_start_index=17)
    config = json.loads(json.dumps(step.get_config()))
    rebuilt = DepthToPointCloudProcessorStep(**config)
    assert rebuilt.get_config() == step.get_config()
    expected = step.observation(observation(scene))[POINTCLOUD_KEY]
    torch.testing.assert_close(rebuilt.observation(observation(scene))[POINTCLOUD_KEY], expected, rtol=0, atol=0)
    # The start point matters, so it must be saved: another start gives another sample.
    assert not torch.equal(make_step(scene).observation(observation(scene))[POINTCLOUD_KEY], expected)

    pipeline = DataProcessorPipeline(steps=[step], name="policy_preprocessor")
    pipeline.save_pretrained(tmp_path)
    saved = json.loads((tmp_path / "policy_preprocessor.json").read_text())
    assert saved["steps"][0]["registry_name"] == "kadp_depth_to_pointcloud"
    loaded = DataProcessorPipeline.from_pretrained(tmp_path, config_filename="policy_preprocessor.json")
    assert isinstance(loaded.steps[0], DepthToPointCloudProcessorStep)
    torch.testing.assert_close(loaded.steps[0].observation(observation(scene))[POINTCLOUD_KEY], expected, rtol=0, atol=0)


def test_transform_features_swaps_the_depth_images_for_the_cloud(scene):
    step = make_step(scene, num_points=64)
    image = PolicyFeature(type=FeatureType.VISUAL, shape=(1, HEIGHT, WIDTH))
    state = PolicyFeature(type=FeatureType.STATE, shape=(8,))
    features = {PipelineFeatureType.OBSERVATION: {**{key(n): image for n in CAMERAS}, "observation.state": state}}
    out = step.transform_features(features)[PipelineFeatureType.OBSERVATION]
    assert set(out) == {"observation.state", POINTCLOUD_KEY}
    assert out[POINTCLOUD_KEY].shape == (64, 3) and out[POINTCLOUD_KEY].type == FeatureType.ENV
    assert key("front") in features[PipelineFeatureType.OBSERVATION]  # the input is left alone


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"fx": 0.0}, "focal length fx must be a positive"),
        ({"fy": -5.0}, "focal length fy must be a positive"),
        ({"cx": 170.0}, r"principal point cx=170.0 lies outside the image \[0, 160\]"),
        ({"cy": -1.0}, r"principal point cy=-1.0 lies outside the image \[0, 120\]"),
        ({"frame": "ros"}, "frame must be one of"),
        ({"base_from_camera": np.diag([2.0, 1.0, 1.0, 1.0])}, "must be a rigid transform"),
    ],
)
def test_bad_camera_settings_are_refused(scene, change, message):
    with pytest.raises(ValueError, match=message):
        DepthCameraSpec(**{**scene["cameras"][0].to_dict(), **change})


def test_wrong_shape_and_missing_key_are_named(scene):
    step = make_step(scene)
    wrong = {**observation(scene), key("top"): scene["depth"]["top"].T}
    with pytest.raises(ValueError, match=r"'observation.images.top_depth'.*\(H, W\) = \(120, 160\).*got shape \(160, 120\)"):
        step.observation(wrong)
    missing = {k: v for k, v in observation(scene).items() if k != key("close")}
    with pytest.raises(ValueError, match=r"expects depth images / masks \['observation.images.close_depth'\]"):
        step.observation(missing)


def test_a_camera_with_no_point_is_named_with_the_reason(scene):
    step = make_step(scene)
    blind = {**observation(scene), key("front"): np.full((HEIGHT, WIDTH), np.nan, dtype=np.float32)}
    with pytest.raises(ValueError, match=r"'observation.images.front_depth': no valid depth") as error:
        step.observation(blind)
    assert "top_depth" not in str(error.value)
    far_box = make_step(scene, crop_low=[2.0, 2.0, 2.0], crop_high=[3.0, 3.0, 3.0])
    with pytest.raises(ValueError, match=r"top_depth': all \d+ valid points lie outside the crop box") as error:
        far_box.observation(observation(scene))
    assert all(key(name) in str(error.value) for name in CAMERAS)
    camera = DepthCameraSpec(**{**scene["cameras"][2].to_dict(), "mask_key": "observation.images.close_mask"})
    masked = DepthToPointCloudProcessorStep(cameras=[camera], num_points=16, max_depth=MAX_DEPTH)
    nothing = np.zeros((HEIGHT, WIDTH), dtype=bool)
    with pytest.raises(ValueError, match=r"its mask 'observation.images.close_mask' keeps none of its \d+ valid"):
        masked.observation({key("close"): scene["depth"]["close"], camera.mask_key: nothing})


def test_a_masked_view_that_keeps_nothing_is_an_occlusion_when_another_sees(scene):
    """An object hidden from one masked camera (behind the arm, a fixture) leaves the cloud to the others."""
    hidden = DepthCameraSpec(**{**scene["cameras"][2].to_dict(), "mask_key": "observation.images.close_mask"})
    both = make_step(scene, cameras=[scene["cameras"][0], hidden], num_points=32)
    alone = make_step(scene, cameras=[scene["cameras"][0]], num_points=32)
    frame = {key("front"): scene["depth"]["front"], key("close"): scene["depth"]["close"],
             hidden.mask_key: np.zeros((HEIGHT, WIDTH), dtype=bool)}
    np.testing.assert_array_equal(both.observation(frame)[POINTCLOUD_KEY], alone.observation(frame)[POINTCLOUD_KEY])


def test_importing_the_plugin_registers_the_step():
    """LeRobot's plugin discovery imports lerobot_policy_kadp (tests/cli/test_plugin.py runs it)."""
    import lerobot_policy_kadp  # noqa: F401

    assert ProcessorStepRegistry.get("kadp_depth_to_pointcloud") is DepthToPointCloudProcessorStep