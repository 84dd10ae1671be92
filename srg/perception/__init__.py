"""Perception registries: augmentations, depth providers and grasp detectors, by name.

Each entry is a factory; a variant names what it uses and the harness builds it with the
arguments that kind of entry takes (a checkpoint folder, a weights path, a device).
"""

from __future__ import annotations

from pathlib import Path

from srg.registry import Registry

AUGMENTATIONS: Registry = Registry("augmentation")
DEPTH_PROVIDERS: Registry = Registry("depth provider")
GRASP_DETECTORS: Registry = Registry("grasp detector")

# The trained file each provider reads from a task's perception folder. A sweep hashes these with
# the policy checkpoint (`srg.eval.model_hash`): a retrained depth student or detector makes
# different episodes, so its rows must not join the old ones silently.
DEPTH_WEIGHTS = {"student": "depth_student.pt"}
DETECTOR_WEIGHTS = {"learned": "grasp_detector.pt", "yolo_obb": "yolo_obb.pt"}


def _augmentations():
    from srg.perception import augfusion as A

    AUGMENTATIONS.register_lazy("none", lambda: A.NoAugmentation)
    AUGMENTATIONS.register_lazy("augmix", lambda: A.augmix)
    AUGMENTATIONS.register_lazy("augfusion", lambda: A.augfusion)


def _depth_oracle(perception_dir: Path | None = None, device: str = "cpu", **_):
    from srg.perception.depth import OracleDepth

    return OracleDepth()


def _depth_student(perception_dir: Path, device: str = "cpu", **_):
    from srg.perception.depth import StudentDepth

    return StudentDepth(Path(perception_dir) / DEPTH_WEIGHTS["student"], device=device)


def _depth_anything(perception_dir: Path | None = None, device: str = "cpu", model=None, input_size: int = 518, **_):
    from srg.perception.depth import DEFAULT_DEPTH_ANYTHING, DepthAnythingV2

    return DepthAnythingV2(model or DEFAULT_DEPTH_ANYTHING, input_size=input_size, device=device)


def _detector_learned(perception_dir: Path, device: str = "cpu", **_):
    from srg.perception.grasp import LearnedDetector

    return LearnedDetector(Path(perception_dir) / DETECTOR_WEIGHTS["learned"], device=device)


def _detector_oracle(perception_dir: Path | None = None, device: str = "cpu", noise_px: float = 0.0,
                     noise_deg: float = 0.0, dropout: float = 0.0, seed: int = 0, **_):
    from srg.perception.grasp import OracleDetector

    return OracleDetector(noise_px=noise_px, noise_deg=noise_deg, dropout=dropout, seed=seed)


def _detector_yolo(perception_dir: Path | None = None, device: str = "cpu", weights=None, **_):
    from srg.perception.grasp import YoloObbDetector

    if weights is None:
        name = DETECTOR_WEIGHTS["yolo_obb"]
        weights = Path(perception_dir) / name if perception_dir else Path(name)
    return YoloObbDetector(weights, device=device)


_augmentations()
DEPTH_PROVIDERS.register("oracle", _depth_oracle)
DEPTH_PROVIDERS.register("student", _depth_student)
DEPTH_PROVIDERS.register("depth_anything_v2", _depth_anything)
GRASP_DETECTORS.register("learned", _detector_learned)
GRASP_DETECTORS.register("oracle", _detector_oracle)
GRASP_DETECTORS.register("yolo_obb", _detector_yolo)


def build_augmentation(name: str):
    return AUGMENTATIONS.get(name)()


def build_depth(name: str, perception_dir: Path | None = None, **kwargs):
    return DEPTH_PROVIDERS.get(name)(perception_dir=perception_dir, **kwargs)


def build_detector(name: str, perception_dir: Path | None = None, **kwargs):
    return GRASP_DETECTORS.get(name)(perception_dir=perception_dir, **kwargs)


def weights_files(depth: str | None, detector: str | None, perception_dir: Path) -> list[Path]:
    """The files in `perception_dir` that this depth provider and grasp detector load (None: not
    built). Oracles read none; Depth Anything reads its pretrained weights, named in the variant."""
    names = [DEPTH_WEIGHTS.get(depth), DETECTOR_WEIGHTS.get(detector)]
    return [Path(perception_dir) / n for n in names if n]
