"""KADP conditioned on RGB cameras: the image encoder, the observation choice, every action space with
cameras, checkpoints, the video decoder choice, and (e2e) the real recorder, lerobot-train and lerobot-eval."""

from __future__ import annotations

import logging

import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from torch import nn

from lerobot_kadp.errors import SettingError
from lerobot_kadp.feature_keys import POINTCLOUD_KEY
from lerobot_kadp.policy.configuration_kadp import KADPConfig
from lerobot_kadp.policy.feature_conversion import ARM_FEATURES_KEY, CLOUD_FEATURES_KEY
from lerobot_kadp.policy.modeling_kadp import KADPPolicy
from lerobot_kadp.policy.networks.image_encoder import CameraEncoders, ImageEncoder, ImageEncoderSettings
from lerobot_kadp.policy.processor_kadp import make_kadp_pre_post_processors
from helpers.policy_batches import BATCH, features, observation, training_batch

FRONT, WRIST = "observation.images.front", "observation.images.wrist"
SIZE = 40
"""Frame side of the unit tests: small enough for milliseconds per ResNet-18 pass, large enough that
the cropped frame (36 pixels) leaves a 2 x 2 feature map."""
TINY = dict(encoder_dims=(16, 32), encoder_out_dim=32, down_dims=(16, 32), n_groups=4, traced_inference=False)


def camera_features(with_cloud: bool = False, camera_keys: tuple[str, ...] = (FRONT, WRIST), size: int = SIZE) -> dict:
    spec = features(with_cloud=with_cloud)
    for key in camera_keys:
        spec["input_features"][key] = PolicyFeature(FeatureType.VISUAL, (3, size, size))
    return spec


def camera_config(with_cloud: bool = False, camera_keys: tuple[str, ...] = (FRONT, WRIST), **overrides) -> KADPConfig:
    config = KADPConfig(device="cpu", **camera_features(with_cloud, camera_keys), **{**TINY, **overrides})
    config.validate_features()
    return config


def camera_policy(with_cloud: bool = False, **overrides) -> KADPPolicy:
    torch.manual_seed(0)
    config = KADPConfig(device="cpu", **camera_features(with_cloud), **{**TINY, **overrides})
    return KADPPolicy(config)


def with_frames(batch: dict[str, torch.Tensor], keep_cloud: bool = False, seed: int = 0) -> dict[str, torch.Tensor]:
    """The batch with (B, T_o, 3, H, W) frames in [0, 1] for both cameras (and without its cloud)."""
    batch = dict(batch)
    if not keep_cloud:
        del batch[POINTCLOUD_KEY]
    generator = torch.Generator().manual_seed(seed)
    for key in (FRONT, WRIST):
        batch[key] = torch.rand(BATCH, 2, 3, SIZE, SIZE, generator=generator)
    return batch


def observation_only(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {key: value for key, value in batch.items() if key.startswith("observation.")}


# ---------------------------------------------------------------------------------------------- encoder
def test_image_encoder_gives_one_keypoint_token_per_frame_with_group_norm_and_crops():
    settings = ImageEncoderSettings(image_shape=(3, 40, 48), resize_shape=(44, 44), crop_shape=(40, 36), keypoints=8)
    torch.manual_seed(0)
    encoder = ImageEncoder(settings, out_dim=24)
    assert not any(isinstance(m, nn.BatchNorm2d) for m in encoder.modules())
    assert any(isinstance(m, nn.GroupNorm) for m in encoder.modules())
    frames = torch.rand(2, 3, 3, 40, 48)
    assert encoder(frames).shape == (2, 3, 1, 24)
    assert encoder(frames[0]).shape == (3, 1, 24)
    assert encoder.prepare(frames[0]).shape == (3, 3, 40, 36)
    with torch.no_grad():  # the feature map the keypoints were sized for is the trunk's
        assert encoder.trunk(encoder.prepare(frames[0])).shape[1:] == settings.feature_shape == (512, 2, 2)
    encoder.eval()  # a centre crop: the same frames give the same tokens
    torch.testing.assert_close(encoder(frames), encoder(frames), rtol=0, atol=0)
    centre = encoder.prepare(frames[0])
    encoder.train()  # a random crop per frame
    torch.manual_seed(1)
    assert not torch.equal(encoder.prepare(frames[0]), centre)
    with_batch_norm = ImageEncoder(ImageEncoderSettings(image_shape=(3, SIZE, SIZE), group_norm=False), out_dim=8)
    assert any(isinstance(m, nn.BatchNorm2d) for m in with_batch_norm.modules())


def test_image_encoder_refuses_frames_of_another_shape_or_integer_frames():
    encoder = ImageEncoder(ImageEncoderSettings(image_shape=(3, SIZE, SIZE)), out_dim=8)
    with pytest.raises(ValueError, match=r"\(\.\.\., 3, 40, 40\), got \(2, 3, 16, 16\)"):
        encoder(torch.rand(2, 3, 16, 16))
    with pytest.raises(ValueError, match="floating point.*uint8"):
        encoder(torch.zeros(2, 3, SIZE, SIZE, dtype=torch.uint8))
    with pytest.raises(ValueError, match="crop_shape"):
        ImageEncoderSettings(image_shape=(3, SIZE, SIZE), crop_shape=(48, 48))
    with pytest.raises(ValueError, match=r"\(32, 32\).*>= 33 pixels.*single cell"):
        ImageEncoderSettings(image_shape=(3, SIZE, SIZE), crop_shape=(32, 32))


def test_three_stage_trunk_keeps_a_finer_feature_map_with_fewer_weights():
    full = ImageEncoderSettings(image_shape=(3, SIZE, SIZE), crop_shape=(36, 36))
    three = ImageEncoderSettings(image_shape=(3, SIZE, SIZE), crop_shape=(36, 36), trunk_stages=3)
    assert three.feature_shape == (256, 3, 3) and full.feature_shape == (512, 2, 2)
    torch.manual_seed(0)
    encoder = ImageEncoder(three, out_dim=8)
    frames = torch.rand(2, 3, SIZE, SIZE)
    with torch.no_grad():
        assert encoder.trunk(encoder.prepare(frames)).shape[1:] == three.feature_shape
    assert encoder(frames).shape == (2, 1, 8)
    count = lambda module: sum(p.numel() for p in module.parameters())  # noqa: E731
    assert count(encoder) < count(ImageEncoder(full, out_dim=8)) / 3
    # three stages halve the downsampling: frames down to 17 pixels still give a 2 x 2 map
    assert ImageEncoderSettings(image_shape=(3, 17, 17), trunk_stages=3).feature_shape[1:] == (2, 2)
    with pytest.raises(ValueError, match=r">= 17 pixels"):
        ImageEncoderSettings(image_shape=(3, 16, 16), trunk_stages=3)
    with pytest.raises(ValueError, match=r"trunk_stages must be one of \(3, 4\), got 5"):
        ImageEncoderSettings(image_shape=(3, SIZE, SIZE), trunk_stages=5)
    with pytest.raises(SettingError, match=r"image_trunk_stages must be one of \[3, 4\], got 2"):
        camera_config(image_trunk_stages=2)
    config = camera_config(image_trunk_stages=3)
    assert {s.trunk_stages for s in config.camera_encoder_settings()} == {3}


def test_feature_map_tokens_give_one_token_per_cell_that_reads_what_is_there(panda):
    settings = ImageEncoderSettings(image_shape=(3, SIZE, SIZE), crop_shape=(36, 36), trunk_stages=3,
                                    tokens="feature_map")
    assert settings.feature_shape == (256, 3, 3) and settings.tokens_per_frame == 9
    torch.manual_seed(0)
    encoders = CameraEncoders((FRONT, WRIST), (settings, settings), out_dim=16, shared=True).eval()
    frames = {FRONT: torch.rand(BATCH, 2, 3, SIZE, SIZE), WRIST: torch.rand(BATCH, 2, 3, SIZE, SIZE)}
    tokens = encoders(frames)
    assert tokens.shape == (BATCH, 2 * 2 * 9, 16) and encoders.token_count(2) == 36
    # camera-major, then step: changing the wrist's second frame changes its 9 tokens only
    changed = encoders({**frames, WRIST: torch.cat([frames[WRIST][:, :1], torch.rand(BATCH, 1, 3, SIZE, SIZE)], 1)})
    assert torch.equal(changed[:, :27], tokens[:, :27]) and not torch.allclose(changed[:, 27:], tokens[:, 27:])
    with pytest.raises(ValueError, match="tokens must be one of"):
        ImageEncoderSettings(image_shape=(3, SIZE, SIZE), tokens="patches")
    with pytest.raises(SettingError, match=r"image_tokens must be one of \['keypoints', 'feature_map'\]"):
        camera_config(image_tokens="patches")
    # the policy: one slot embedding per token, and it trains and acts
    policy = camera_policy(image_tokens="feature_map", image_trunk_stages=3)
    crop = policy.config.camera_encoder_settings()[0]
    cells = crop.tokens_per_frame
    assert cells > 1 and policy.model.observation_encoder.slot_embedding.shape[0] == (1 + 2 * cells) * 2
    batch = with_frames(training_batch(panda))
    loss, _ = policy.forward(batch)
    loss.backward()
    assert torch.isfinite(loss) and policy.model.observation_encoder.camera_encoders.encoders[0].trunk[0].weight.grad.abs().sum() > 0
    chunk = policy.eval().predict_action_chunk(observation_only(batch), generator=torch.Generator().manual_seed(1))
    assert chunk.shape == (BATCH, policy.config.n_action_steps, 8) and torch.isfinite(chunk).all()


@pytest.mark.parametrize("shared", [True, False])
def test_camera_encoders_give_one_token_per_camera_and_step(shared):
    settings = ImageEncoderSettings(image_shape=(3, SIZE, SIZE), crop_shape=(36, 36))
    encoders = CameraEncoders((FRONT, WRIST), (settings, settings), out_dim=16, shared=shared)
    assert len(encoders.encoders) == (1 if shared else 2)
    frames = {FRONT: torch.rand(BATCH, 2, 3, SIZE, SIZE), WRIST: torch.rand(BATCH, 2, 3, SIZE, SIZE)}
    encoders.eval()
    tokens = encoders(frames)
    assert tokens.shape == (BATCH, 2 * 2, 16)
    # camera-major: the first camera's two steps come first
    alone = CameraEncoders((FRONT,), (settings,), out_dim=16, shared=shared)
    alone.load_state_dict({k: v for k, v in encoders.state_dict().items() if not k.startswith("encoders.1.")})
    torch.testing.assert_close(alone.eval()({FRONT: frames[FRONT]}), tokens[:, :2])
    with pytest.raises(ValueError, match="missing camera frames"):
        encoders({FRONT: frames[FRONT]})


# ---------------------------------------------------------------------------------------------- config
def test_observation_follows_the_dataset_features():
    cameras_only = camera_config()
    assert not cameras_only.uses_pointcloud and cameras_only.camera_keys == (FRONT, WRIST)
    cloud_only = KADPConfig(device="cpu", **features())
    cloud_only.validate_features()
    assert cloud_only.uses_pointcloud and cloud_only.camera_keys == ()
    both = camera_config(with_cloud=True)
    assert both.uses_pointcloud and both.camera_keys == (FRONT, WRIST)


@pytest.mark.parametrize(
    ("overrides", "uses_cloud", "cameras"),
    [
        ({"observation": "pointcloud"}, True, ()),
        ({"observation": "cameras"}, False, (FRONT, WRIST)),
        ({"observation": "both", "cameras": ["wrist"]}, True, (WRIST,)),
        ({"cameras": ["wrist", "front"]}, True, (WRIST, FRONT)),
    ],
)
def test_a_flag_overrides_the_observation_choice(overrides, uses_cloud, cameras):
    config = camera_config(with_cloud=True, **overrides)
    assert config.uses_pointcloud is uses_cloud and config.camera_keys == cameras


@pytest.mark.parametrize(
    ("with_cloud", "cameras", "overrides", "message"),
    [
        (False, (FRONT,), {"cameras": ["side"]}, r"cameras \['side'\].*observation\.images\.side.*RGB cameras are \['front'\]"),
        (True, (), {"observation": "cameras"}, r"observation='cameras' needs at least one RGB camera.*observation\.pointcloud"),
        (False, (FRONT,), {"observation": "pointcloud"}, r"observation='pointcloud' needs 'observation\.pointcloud'.*observation\.images\.front"),
        (False, (FRONT,), {"observation": "both"}, r"observation='both' needs 'observation\.pointcloud'"),
        (False, (), {}, r"needs 'observation\.pointcloud'.*or at least one RGB camera"),
        (False, (FRONT,), {"image_crop_shape": [48, 48]}, r"image_crop_shape \(48, 48\) must fit.*\(40, 40\)"),
        (False, (FRONT,), {"image_resize_shape": [24, 24]}, r"\(21, 21\).*>= 33 pixels"),
        (True, (), {"optimizer_lr_backbone": 1e-4}, r"optimizer_lr_backbone=0\.0001 sets the camera trunks'.*reads no camera"),
        (True, (FRONT,), {"observation": "pointcloud", "optimizer_lr_backbone": 1e-4}, "reads no camera"),
    ],
)
def test_the_dataset_cannot_give_what_is_asked_for(with_cloud, cameras, overrides, message):
    config = KADPConfig(device="cpu", **camera_features(with_cloud, cameras), **overrides)
    with pytest.raises(ValueError, match=message):
        config.validate_features()


def test_a_shared_encoder_needs_one_frame_shape():
    spec = camera_features(camera_keys=(FRONT,))
    spec["input_features"][WRIST] = PolicyFeature(FeatureType.VISUAL, (3, 48, 48))
    with pytest.raises(ValueError, match="one shape.*image_shared_encoder=false"):
        KADPConfig(device="cpu", **spec).validate_features()
    config = KADPConfig(device="cpu", image_shared_encoder=False, **spec)
    config.validate_features()
    assert [s.crop_shape for s in config.camera_encoder_settings()] == [(36, 36), (43, 43)]


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"observation": "rgb"}, r"observation must be one of \('auto', 'pointcloud', 'cameras', 'both'\)"),
        ({"observation": "pointcloud", "cameras": ["front"]}, "reads no camera"),
        ({"cameras": ["observation.images.front"]}, r"observation\.images\.<name>"),
        ({"image_crop_ratio": 0.0}, r"image_crop_ratio must be in \(0, 1\]"),
        ({"image_resize_shape": [0, 64]}, "image_resize_shape must be"),
        ({"optimizer_lr_backbone": 0.0}, "optimizer_lr_backbone must be a learning rate > 0"),
        ({"image_camera_dropout": 1.0}, r"image_camera_dropout must be a probability in \[0, 1\)"),
        ({"state_dropout": -0.1}, r"state_dropout must be a probability in \[0, 1\)"),
    ],
)
def test_bad_image_settings_are_refused_when_the_config_is_made(overrides, message):
    with pytest.raises(SettingError, match=message):
        KADPConfig(device="cpu", **overrides)


def test_crop_follows_the_ratio_unless_given():
    assert camera_config().camera_encoder_settings()[0].crop_shape == (36, 36)  # 0.9 of 40
    assert camera_config(image_crop_ratio=1.0).camera_encoder_settings()[0].crop_shape is None
    resized = camera_config(image_resize_shape=[48, 56]).camera_encoder_settings()[0]
    assert resized.resize_shape == (48, 56) and resized.crop_shape == (43, 50)
    assert camera_config(image_crop_shape=[38, 34]).camera_encoder_settings()[0].crop_shape == (38, 34)


# ---------------------------------------------------------------------------------------------- policy
ACTION_SPACES = {
    "node": {},
    "node_without_constraints": {"kinematic_constraints": False},
    "node5": {"nodes": "node5"},
    "node3": {"nodes": "node3"},
    "node_ik_mlp": {"forward_map": "mlp", "ik_mlp_steps": 5, "ik_mlp_batch_size": 32, "ik_mlp_hidden_dim": 16},
    "joint": {"action_space": "joint"},
    "ee": {"action_space": "ee"},
    "erj": {"action_space": "erj"},
}
"""Every action space and the paper's ablations."""


@pytest.mark.parametrize("name", sorted(ACTION_SPACES))
def test_every_action_space_trains_and_acts_on_cameras(panda, name):
    policy = camera_policy(image_camera_dropout=0.0, **ACTION_SPACES[name])  # every frame read: the trunk gets a gradient
    assert "model.observation_encoder.point_encoder" not in {k.rsplit(".", 2)[0] for k in policy.state_dict()}
    batch = with_frames(training_batch(panda))
    loss, report = policy.forward(batch)
    assert torch.isfinite(loss) and report["loss"] >= 0
    loss.backward()
    trunk = policy.model.observation_encoder.camera_encoders.encoders[0].trunk
    first_conv = trunk[0].weight.grad
    assert first_conv is not None and torch.isfinite(first_conv).all() and first_conv.abs().sum() > 0
    policy.eval()
    chunk = policy.predict_action_chunk(observation_only(batch), generator=torch.Generator().manual_seed(1))
    assert chunk.shape == (BATCH, policy.config.n_action_steps, 8) and torch.isfinite(chunk).all()
    lower, upper = torch.as_tensor(panda.lower, dtype=torch.float32), torch.as_tensor(panda.upper, dtype=torch.float32)
    assert ((chunk[..., :7] >= lower - 1e-6) & (chunk[..., :7] <= upper + 1e-6)).all()


def test_the_tokens_depend_on_the_frames(panda):
    policy = camera_policy().eval()
    batch = with_frames(observation(panda))
    clouds, states, _ = policy._observation_inputs(batch)
    assert clouds is None
    encoder = policy.model.observation_encoder
    tokens = encoder(clouds, states, policy._image_inputs(batch))
    assert tokens.shape == (BATCH, 3 * 2, 32)  # state + two cameras, two steps each
    other = encoder(clouds, states, policy._image_inputs(with_frames(observation(panda), seed=1)))
    assert not torch.allclose(tokens[:, 2:], other[:, 2:]) and torch.equal(tokens[:, :2], other[:, :2])


def _tokens_at_inference_and_in_training(policy: KADPPolicy, panda) -> tuple[torch.Tensor, ...]:
    """The observation encoder's tokens less the slot embedding on one batch with frames: at
    inference, in training (after ``manual_seed(0)``) and at inference again."""
    batch = with_frames(observation(panda))
    clouds, states, _ = policy._observation_inputs(batch)
    images = policy._image_inputs(batch)
    encoder = policy.model.observation_encoder
    slots = encoder.slot_embedding.detach()
    with torch.no_grad():
        inference = encoder.eval()(clouds, states, images) - slots
        torch.manual_seed(0)
        training = encoder.train()(clouds, states, images) - slots
        again = encoder.eval()(clouds, states, images) - slots
    return inference, training, again


def test_camera_dropout_zeroes_whole_cameras_of_some_training_samples_and_none_at_inference(panda):
    policy = camera_policy(image_camera_dropout=0.5, image_crop_ratio=1.0)  # no crop: train and eval frames alike
    inference, training, again = _tokens_at_inference_and_in_training(policy, panda)
    full, dropped = inference[:, 2:], training[:, 2:]  # the camera tokens: front's two steps, wrist's
    per_camera = dropped.reshape(BATCH, 2, 2, -1)
    zeroed = per_camera.abs().amax(dim=(2, 3)) == 0
    kept = torch.isclose(per_camera, full.reshape(BATCH, 2, 2, -1), atol=1e-6).all(dim=3).all(dim=2)
    assert bool((zeroed ^ kept).all()), "each sample's camera is either read whole or dropped whole"
    assert zeroed.any() and kept.any()
    torch.testing.assert_close(again[:, 2:], full)


def test_state_dropout_zeroes_the_state_tokens_of_some_training_samples_and_none_at_inference(panda):
    policy = camera_policy(state_dropout=0.5, image_camera_dropout=0.0, image_crop_ratio=1.0)
    full, dropped, again = _tokens_at_inference_and_in_training(policy, panda)
    state_tokens = dropped[:, :2]  # the arm state's two steps come first in a camera-only policy
    zeroed = state_tokens.abs().amax(dim=(1, 2)) == 0
    kept = torch.isclose(state_tokens, full[:, :2], atol=1e-6).all(dim=2).all(dim=1)
    assert bool((zeroed ^ kept).all()), "each sample's arm state is either read whole or dropped whole"
    assert zeroed.any() and kept.any()
    torch.testing.assert_close(dropped[:, 2:], full[:, 2:])  # the cameras are untouched
    torch.testing.assert_close(again, full)
    assert camera_policy().model.observation_encoder.state_dropout == 0.0


def test_camera_dropout_defaults_to_half_for_two_cameras_and_to_none_for_one():
    assert camera_config().camera_dropout == 0.5
    assert camera_config(camera_keys=(FRONT,)).camera_dropout == 0.0
    assert camera_config(image_camera_dropout=0.0).camera_dropout == 0.0
    assert camera_config(camera_keys=(FRONT,), image_camera_dropout=0.2).camera_dropout == 0.2
    cloud_only = KADPConfig(device="cpu", **features(with_cloud=True))
    cloud_only.validate_features()  # an unset dropout is no error on a policy without cameras
    assert cloud_only.camera_dropout == 0.0
    assert camera_policy().model.observation_encoder.camera_dropout == 0.5


def _kept_draw(seed: int) -> torch.Tensor:
    """The (BATCH, 2) cameras a dropout of 0.5 keeps when it is the first draw after ``manual_seed(seed)``."""
    torch.manual_seed(seed)
    return torch.rand(BATCH, 2) >= 0.5


@pytest.mark.parametrize("shared", [True, False])
def test_camera_dropout_sends_only_the_kept_cameras_frames_through_the_trunk(panda, shared):
    policy = camera_policy(image_camera_dropout=0.5, image_crop_ratio=1.0, image_shared_encoder=shared)
    batch = with_frames(observation(panda))
    clouds, states, _ = policy._observation_inputs(batch)
    images = policy._image_inputs(batch)
    encoder = policy.model.observation_encoder.train()
    trunk_frames = []
    hooks = [camera.trunk.register_forward_hook(lambda module, args, out: trunk_frames.append(args[0].shape[0]))
             for camera in encoder.camera_encoders.encoders]
    seed = next(seed for seed in range(100) if 0 < int(_kept_draw(seed).sum()) < 2 * BATCH)  # some kept, not all
    kept = _kept_draw(seed)
    torch.manual_seed(seed)
    tokens = encoder(clouds, states, images) - encoder.slot_embedding.detach()
    for hook in hooks:
        hook.remove()
    # Two observation steps per kept camera, none of a dropped one; an encoder none of whose
    # frames is kept reads one sample's, zeroed, so that its weights stay in the backward pass.
    kept_per_encoder = [int(kept.sum())] if shared else [int(column.sum()) for column in kept.T]
    assert sum(trunk_frames) == sum(2 * max(count, 1) for count in kept_per_encoder)
    per_camera = tokens[:, 2:].reshape(BATCH, 2, 2, -1)
    assert torch.equal(per_camera.abs().amax(dim=(2, 3)) > 0, kept)
    tokens.sum().backward()  # the kept frames' tokens train the trunk
    assert all(camera.trunk[0].weight.grad is not None for camera in encoder.camera_encoders.encoders)


def test_camera_dropout_of_every_camera_still_reaches_every_weight():
    settings = ImageEncoderSettings(image_shape=(3, SIZE, SIZE), resize_shape=None, crop_shape=(36, 36), keypoints=4)
    encoders = CameraEncoders((FRONT, WRIST), (settings, settings), out_dim=8, shared=False)
    frames = {key: torch.rand(2, 2, 3, SIZE, SIZE) for key in (FRONT, WRIST)}
    tokens = encoders(frames, kept=torch.zeros(2, 2, dtype=torch.bool))
    assert tokens.shape == (2, 4, 8) and not tokens.any()
    encoders.eval()  # centre crops: the same frames give the same tokens
    partly = encoders(frames, kept=torch.tensor([[True, False], [False, False]]))
    torch.testing.assert_close(partly[:1, :2], encoders(frames)[:1, :2])  # the kept camera as if all were read
    assert not partly[:, 2:].any() and not partly[1].any()
    tokens.sum().backward()
    assert all(parameter.grad is not None for parameter in encoders.parameters())
    with pytest.raises(ValueError, match=r"kept must be \(batch, cameras\) = \(2, 2\), got \(2, 3\)"):
        encoders(frames, kept=torch.ones(2, 3, dtype=torch.bool))


def test_camera_dropout_needs_a_camera():
    config = KADPConfig(device="cpu", image_camera_dropout=0.3, **features(with_cloud=True))
    with pytest.raises(ValueError, match="image_camera_dropout=0.3 drops camera tokens in training, but this policy reads no camera"):
        config.validate_features()


def test_cloud_and_cameras_together(panda):
    policy = camera_policy(with_cloud=True)
    assert policy.config.uses_pointcloud and policy.model.observation_encoder.point_encoder is not None
    batch = with_frames(training_batch(panda), keep_cloud=True)
    loss, _ = policy.forward(batch)
    loss.backward()
    policy.eval()
    clouds, states, _ = policy._observation_inputs(batch)
    tokens = policy.model.observation_encoder(clouds, states, policy._image_inputs(batch))
    assert tokens.shape == (BATCH, 4 * 2, 32)  # cloud + state + two cameras
    assert policy.predict_action_chunk(observation_only(batch)).shape == (BATCH, 4, 8)


def test_missing_or_malformed_frames_are_refused_naming_the_key(panda):
    policy = camera_policy().eval()
    batch = observation_only(with_frames(observation(panda)))
    with pytest.raises(ValueError, match=f"needs '{WRIST}'"):
        policy.predict_action_chunk({k: v for k, v in batch.items() if k != WRIST})
    batch[FRONT] = batch[FRONT][..., :16]
    with pytest.raises(ValueError, match=rf"'{FRONT}' must be \(B, 2, \*\(3, 40, 40\)\)"):
        policy.predict_action_chunk(batch)


def test_select_action_queues_single_frames(panda):
    """As lerobot-eval calls it: one step at a time, (B, 3, H, W) frames."""
    policy = camera_policy().eval()
    frames = with_frames(observation(panda))
    actions = []
    for step in range(policy.config.n_action_steps + 1):
        single = {key: value[:, 0] for key, value in observation_only(frames).items()}
        actions.append(policy.select_action(single))
    assert all(action.shape == (BATCH, 8) for action in actions)
    assert len(policy._queues[FRONT]) == policy.config.n_obs_steps


def test_the_camera_trunks_train_at_their_own_rate_when_it_is_set(panda):
    policy = camera_policy(optimizer_lr=1e-3, image_camera_dropout=0.0)  # every frame read: the trunk gets a gradient
    trunk_names = {name for name, _ in policy.model.named_parameters() if ".trunk." in name and not name.startswith("ema_")}
    assert trunk_names, "the camera encoders have a trunk"
    assert all(isinstance(p, nn.Parameter) for p in policy.get_optim_params()), "unset: one list, as before"

    policy.config.optimizer_lr_backbone = 1e-5
    rest, trunks = policy.get_optim_params()
    by_id = {id(p): name for name, p in policy.model.named_parameters()}
    assert {by_id[id(p)] for p in trunks["params"]} == trunk_names
    assert not trunk_names & {by_id[id(p)] for p in rest["params"]}
    optimizer = policy.config.get_optimizer_preset().build([rest, trunks])
    assert [group["lr"] for group in optimizer.param_groups] == [1e-3, 1e-5]

    before = {name: p.detach().clone() for name, p in policy.model.named_parameters()}
    loss, _ = policy.forward(with_frames(training_batch(panda)))
    loss.backward()
    optimizer.step()
    # Adam's first step moves each weight by about its rate, whatever the gradient's size.
    moved = {name: (p.detach() - before[name]).abs().max().item() for name, p in policy.model.named_parameters()}
    first_conv = next(name for name in sorted(trunk_names) if name.endswith("trunk.0.weight"))
    assert 0 < moved[first_conv] <= 1.01e-5
    assert max(moved[name] for name in by_id.values() if name.startswith("unet.")) > 1e-4


def test_saved_and_loaded_camera_policy_gives_identical_actions(tmp_path, panda):
    policy = camera_policy(image_shared_encoder=False, ema_update_every=1)
    batch = with_frames(training_batch(panda))
    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=1e-3)
    for _ in range(2):  # trained a little and averaged, so that the EMA networks act
        loss, _ = policy.forward(batch)
        loss.backward()
        optimizer.step()
        optimizer.zero_grad()
        policy.update()
    policy.save_pretrained(tmp_path)
    loaded = KADPPolicy.from_pretrained(tmp_path, strict=True)
    assert loaded.config.camera_keys == (FRONT, WRIST) and not loaded.config.uses_pointcloud
    assert len(loaded.model.observation_encoder.camera_encoders.encoders) == 2
    policy.eval()
    loaded.eval()
    obs = observation_only(batch)
    first = policy.predict_action_chunk(dict(obs), generator=torch.Generator().manual_seed(3))
    second = loaded.predict_action_chunk(dict(obs), generator=torch.Generator().manual_seed(3))
    torch.testing.assert_close(first, second, rtol=0, atol=0)


def test_preprocessor_normalises_frames_by_the_dataset_statistics_and_adds_no_cloud(panda):
    config = camera_config()
    mean, std = torch.tensor([0.4, 0.3, 0.2]).reshape(3, 1, 1), torch.tensor([0.25, 0.2, 0.1]).reshape(3, 1, 1)
    stats = {key: {"mean": mean, "std": std} for key in (FRONT, WRIST)}
    preprocessor, _ = make_kadp_pre_post_processors(config, dataset_stats=stats)
    batch = with_frames(training_batch(panda))
    processed = preprocessor(dict(batch))
    assert ARM_FEATURES_KEY in processed and CLOUD_FEATURES_KEY not in processed
    torch.testing.assert_close(processed[FRONT], (batch[FRONT] - mean) / (std + 1e-8))
    torch.testing.assert_close(processed["observation.state"], batch["observation.state"])  # joints unchanged


def test_a_camera_policy_ignores_a_cloud_it_does_not_read(panda):
    policy = camera_policy(with_cloud=True, observation="cameras")
    preprocessor, _ = make_kadp_pre_post_processors(policy.config)
    processed = preprocessor(with_frames(training_batch(panda), keep_cloud=True))
    assert CLOUD_FEATURES_KEY not in processed  # no farthest point sampling for a cloud nobody reads
    clouds, _, _ = policy._observation_inputs(processed)
    assert clouds is None and policy.model.observation_encoder.point_encoder is None
    assert torch.isfinite(policy.forward(processed)[0])


# ---------------------------------------------------------------------------------------------- video decoder
def test_the_video_decoder_choice_is_said_once_without_tracebacks(caplog):
    from lerobot.utils.import_utils import get_safe_default_video_backend

    from lerobot_kadp.data.video_decoder_choice import install

    assert install() is install()  # one filter per process
    with caplog.at_level(logging.INFO, logger="lerobot.utils.import_utils"):
        chosen = {get_safe_default_video_backend() for _ in range(3)}
    assert len(chosen) == 1  # LeRobot's own choice: PyAV here (no FFmpeg libraries), torchcodec where it loads
    assert "Traceback" not in caplog.text and "libtorchcodec loading traceback" not in caplog.text
    assert len([r for r in caplog.records if "pyav" in r.getMessage().lower()]) <= 1


def test_the_notice_rewords_the_first_fallback_warning_and_drops_the_repeats():
    from lerobot_kadp.data.video_decoder_choice import OneDecoderNotice

    def record(text: str) -> logging.LogRecord:
        return logging.LogRecord("lerobot.utils.import_utils", logging.WARNING, __file__, 0, text, None, None)

    notice = OneDecoderNotice()
    unloadable = record("Could not load libtorchcodec. Likely causes:\n[start of traceback] ...\n'torchcodec' is installed "
                        "but cannot be loaded (see the error above). Falling back to 'pyav' as a default decoder.")
    assert notice.filter(unloadable)
    assert unloadable.getMessage().startswith("Video frames are decoded with PyAV: torchcodec is installed but cannot "
                                              "load here (Could not load libtorchcodec;")
    assert "traceback" not in unloadable.getMessage()
    repeat = record("'torchcodec' is not available in your platform, falling back to 'pyav' as a default decoder")
    assert not notice.filter(repeat) and notice.filter(record("something else"))


# ---------------------------------------------------------------------------------------------- end to end
@pytest.mark.e2e
def test_recorded_camera_episodes_train_with_no_flag_and_evaluate_on_pixels(tmp_path):
    """kadp-collect (2 camera episodes, video) -> lerobot-train (no observation flag) -> lerobot-eval (pixels)."""
    from helpers.cli import run, script

    size = "64"
    root = tmp_path / "data"
    done = run(
        script("kadp-collect"), "--task", "PushButtonElbow-v0", "--episodes", "2", "--num-points", "0",
        "--cameras", "front,wrist", "--image-size", size, "--root", str(root), "--repo-id", "local/cams",
        "--no-progress",
    )
    assert done.returncode == 0, done.stderr
    # Quiet: no video encoder banner or warnings per video, no datasets progress bars
    assert "Svt[" not in done.stderr and "examples/s" not in done.stderr, done.stderr[-2000:]
    out = tmp_path / "train"
    trained = run(
        script("lerobot-train"), "--policy.type=kadp", "--dataset.repo_id=local/cams", f"--dataset.root={root}",
        "--policy.device=cpu", "--policy.push_to_hub=false", "--steps=3", "--batch_size=4", "--num_workers=0",
        "--log_freq=1", f"--output_dir={out}", timeout=900,
    )
    log = trained.stdout + trained.stderr
    assert trained.returncode == 0, log[-4000:]
    assert "libtorchcodec loading traceback" not in log and log.count("decoded with PyAV") <= 1
    assert "data_s:" in log  # lerobot-train's data-loading time, logged every step
    assert "2 videos decoded once) from memory" in log  # the frames too are served from memory
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
    saved = KADPConfig.from_pretrained(checkpoint)
    assert saved.camera_keys == (FRONT, WRIST) and not saved.uses_pointcloud
    evaluated = run(
        script("lerobot-eval"), f"--policy.path={checkpoint}", "--env.type=kadp", "--env.task=PushButtonElbow-v0",
        "--env.obs_type=pixels", "--env.pixel_cameras=[front,wrist]", f"--env.image_width={size}",
        f"--env.image_height={size}", "--eval.n_episodes=1", "--eval.batch_size=1", f"--output_dir={tmp_path / 'eval'}",
        timeout=900,
    )
    assert evaluated.returncode == 0, (evaluated.stdout + evaluated.stderr)[-4000:]
    assert "pc_success" in evaluated.stdout + evaluated.stderr


@pytest.mark.e2e
def test_image_file_recordings_train_too(tmp_path):
    """Frames stored as image files (not video) reach the policy in the same layout."""
    from helpers.cli import run, script

    root = tmp_path / "data"
    done = run(
        script("kadp-collect"), "--task", "PushButtonElbow-v0", "--episodes", "2", "--num-points", "0",
        "--cameras", "front", "--image-size", "48", "--image-format", "image", "--root", str(root),
        "--repo-id", "local/cams_png", "--no-progress",
    )
    assert done.returncode == 0, done.stderr
    trained = run(
        script("lerobot-train"), "--policy.type=kadp", "--dataset.repo_id=local/cams_png", f"--dataset.root={root}",
        "--policy.device=cpu", "--policy.push_to_hub=false", "--steps=2", "--batch_size=4", "--num_workers=0",
        "--log_freq=1", f"--output_dir={tmp_path / 'train'}", timeout=900,
    )
    assert trained.returncode == 0, (trained.stdout + trained.stderr)[-4000:]
    saved = KADPConfig.from_pretrained(tmp_path / "train" / "checkpoints" / "last" / "pretrained_model")
    assert saved.camera_keys == (FRONT,)
