"""A base for KADP's processor steps that change values but never the features a pipeline reports."""

from __future__ import annotations

from lerobot.configs.types import PipelineFeatureType, PolicyFeature


class FeaturePreservingStep:
    """Mixed in before a LeRobot processor step class: ``transform_features`` returns its input.

    For steps that convert units, threshold or clamp values in place: the keys, types and
    shapes that LeRobot's pipeline reports downstream stay those it was given.
    """

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features
