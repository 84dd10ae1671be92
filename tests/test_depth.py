import pytest
import torch

from srg.perception import DEPTH_PROVIDERS, build_depth
from srg.perception.depth import DepthStudentNet, depth_loss, depth_metrics, input_planes


def test_registry_lists_the_three_providers():
    assert {"oracle", "student", "depth_anything_v2"} <= set(DEPTH_PROVIDERS.names())


def test_oracle_returns_the_renderer_depth_and_needs_it():
    d = torch.rand(2, 1, 8, 8) + 0.5
    assert torch.equal(build_depth("oracle").estimate(torch.rand(2, 3, 8, 8), ["front"] * 2, oracle=d), d)
    with pytest.raises(ValueError, match="renderer"):
        build_depth("oracle").estimate(torch.rand(2, 3, 8, 8), ["front"] * 2)


def test_student_learns_and_missing_checkpoint_is_an_error(tmp_path):
    torch.manual_seed(0)
    net = DepthStudentNet(width=4)
    rgb = torch.rand(4, 3, 24, 32)
    rows = torch.linspace(0, 1, 24).view(1, 1, 24, 1).expand(4, 1, 24, 32)
    gt = 0.6 + 0.5 * rows + 0.3 * rgb.mean(dim=(1, 2, 3)).view(4, 1, 1, 1)  # as a fixed camera sees a floor
    planes = input_planes(rgb, ["front", "wrist", "front", "wrist"])
    opt = torch.optim.Adam(net.parameters(), 3e-3)
    first = None
    for _ in range(80):
        loss = depth_loss(net(planes), gt, gt > 0)
        first = first if first is not None else loss.item()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < 0.5 * first
    with pytest.raises(FileNotFoundError, match="train-depth"):
        build_depth("student", tmp_path)


def test_depth_metrics_by_hand():
    gt = torch.tensor([1.0, 2.0, 4.0, 20.0])
    pred = torch.tensor([1.1, 2.0, 2.0, 1.0])
    m = depth_metrics(pred, gt, max_depth=8.0)  # the 20 m pixel is invalid
    assert m["pixels"] == 3
    assert m["abs_rel"] == pytest.approx((0.1 + 0 + 0.5) / 3)
    assert m["delta1"] == pytest.approx(2 / 3)


def test_tiny_depth_anything_v2_runs_through_the_provider(tmp_path):
    transformers = pytest.importorskip("transformers")
    cfg = transformers.DepthAnythingConfig(
        backbone_config=transformers.Dinov2Config(
            hidden_size=32, num_hidden_layers=4, num_attention_heads=2, intermediate_size=64, image_size=56,
            patch_size=14, out_features=["stage1", "stage2", "stage3", "stage4"], reshape_hidden_states=False),
        reassemble_hidden_size=32, neck_hidden_sizes=[8, 16, 32, 32], fusion_hidden_size=16, head_hidden_size=8,
        depth_estimation_type="metric", max_depth=5)
    transformers.DepthAnythingForDepthEstimation(cfg).save_pretrained(tmp_path / "tiny_da")
    provider = build_depth("depth_anything_v2", model=tmp_path / "tiny_da", input_size=56)
    out = provider.estimate(torch.rand(2, 3, 30, 40), ["front", "wrist"])
    assert out.shape == (2, 1, 30, 40) and torch.all(out > 0) and torch.isfinite(out).all()
    with pytest.raises(FileNotFoundError, match="missing_weights"):
        build_depth("depth_anything_v2", model=tmp_path / "missing_weights")
    cfg.depth_estimation_type = "relative"
    transformers.DepthAnythingForDepthEstimation(cfg).save_pretrained(tmp_path / "relative")
    with pytest.raises(ValueError, match="metric"):
        build_depth("depth_anything_v2", model=tmp_path / "relative", input_size=56)
