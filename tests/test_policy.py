"""The policy's contract, over every variant in ablations/ (a new file is tested too)."""

import pytest
import torch

from srg.policy.normalizer import RangeNormalizer
from srg.policy.policy import DiffusionPolicy, config_for_variant
from srg.variants import VARIANTS

TINY_ENCODER = {"d_model": 32, "fpn_channels": 8, "n_heads": 2, "transformer_layers": 1}
TINY_HEAD = {"layers": 1, "n_heads": 2}
B, TO, H, W = 2, 2, 32, 32


def batch(generator=None, H=H, W=W):
    g = generator or torch.Generator().manual_seed(0)
    r = lambda *s: torch.rand(*s, generator=g)
    return {"front_rgb": r(B, TO, 3, H, W), "wrist_rgb": r(B, TO, 3, H, W),
            "front_depth": r(B, TO, 1, H, W) + 0.5, "wrist_depth": r(B, TO, 1, H, W) + 0.2,
            "grasp_prompt": r(B, TO, 8), "state": r(B, TO, 8), "prompt_id": torch.zeros(B, dtype=torch.long),
            "action": r(B, 16, 8)}


def tiny_policy(variant_name: str) -> DiffusionPolicy:
    torch.manual_seed(0)
    p = DiffusionPolicy(config_for_variant(VARIANTS.get(variant_name), TINY_ENCODER, TINY_HEAD))
    b = batch()
    p.action_norm.fit(b["action"])
    p.state_norm.fit(b["state"])
    return p


@pytest.mark.parametrize("name", VARIANTS.names())
def test_every_variant_builds_trains_a_step_and_returns_a_chunk(name):
    p = tiny_policy(name)
    v = VARIANTS.get(name)
    assert hasattr(p.encoder, "depth") == v.inputs.depth and hasattr(p.encoder, "grasp") == v.inputs.grasp_prompt
    if v.inputs.depth:  # the depth stream reads the cameras the variant names, and no other
        assert set(p.encoder.depth) == ({"front", "wrist"} if v.inputs.wrist_depth else {"front"})
    opt = torch.optim.AdamW(p.parameters(), 1e-3)
    loss, info = p(batch())
    opt.zero_grad()
    loss.backward()
    opt.step()
    assert torch.isfinite(loss) and info["loss"] > 0
    obs = {k: v for k, v in batch().items() if k != "action"}
    chunk = p.predict_action_chunk(obs, torch.Generator().manual_seed(0))
    assert chunk.shape == (B, 8, 8) and torch.isfinite(chunk).all()


def test_the_depth_stream_reads_only_its_cameras():
    import dataclasses

    v = VARIANTS.get("depth")
    front = DiffusionPolicy(config_for_variant(v, TINY_ENCODER, TINY_HEAD)).eval()
    both = DiffusionPolicy(config_for_variant(
        dataclasses.replace(v, inputs=dataclasses.replace(v.inputs, wrist_depth=True)), TINY_ENCODER, TINY_HEAD)).eval()
    b = batch()
    changed = dict(b, wrist_depth=b["wrist_depth"] + 1.0)
    assert torch.equal(front._encode(b), front._encode(changed))
    assert not torch.equal(both._encode(b), both._encode(changed))


def test_loss_falls_when_overfitting_one_batch():
    p = tiny_policy("full")
    b = batch(H=16, W=16)
    opt = torch.optim.AdamW(p.parameters(), 2e-3)
    fixed = lambda: p(b, torch.Generator().manual_seed(1))[0].item()  # the same noise and timesteps
    before = fixed()
    for _ in range(25):
        loss, _ = p(b, torch.Generator().manual_seed(1))
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert fixed() < 0.6 * before


def test_select_action_queues_a_chunk_and_resets():
    p = tiny_policy("dp").eval()
    one = {k: v[:1, 0] for k, v in batch().items() if k not in ("action", "prompt_id")}
    one["prompt_id"] = torch.zeros(1, dtype=torch.long)
    g = torch.Generator().manual_seed(0)
    actions = [p.select_action(one, g) for _ in range(9)]
    assert all(a.shape == (8,) for a in actions)
    assert len(p._actions) == 7  # a second chunk was drawn at step 9
    p.reset()
    assert not p._actions and not p._obs


def test_the_frozen_graphs_sample_what_the_eager_model_does_and_follow_new_weights():
    p = tiny_policy("full").eval()
    obs = {k: v for k, v in batch().items() if k != "action"}
    sample = lambda: p.predict_action_chunk(obs, torch.Generator().manual_seed(0))
    eager = sample()
    p.freeze_for_inference()
    assert torch.allclose(sample(), eager, atol=1e-5)
    frozen = sorted(key[0] for key in p._frozen)  # the denoiser and every convolutional stream
    assert frozen == sorted(["denoiser", "rgb.front", "rgb.wrist"] + [f"depth.{c}" for c in p.cfg.encoder.depth_cameras])
    one = {k: v[:1] for k, v in obs.items()}  # another batch size is traced on its own
    assert torch.allclose(p.predict_action_chunk(one, torch.Generator().manual_seed(0)),
                          p.predict_action_chunk(one, torch.Generator().manual_seed(0)))
    assert len(p._frozen) == 2 * len(frozen)
    other = tiny_policy("full").state_dict()
    with torch.no_grad():
        other["denoiser.out.bias"] += 0.5  # new weights must not sample through the old graph
    p.load_state_dict(other)
    unfrozen = sample()
    assert not torch.allclose(unfrozen, eager, atol=1e-3)
    p.freeze_for_inference()
    assert torch.allclose(sample(), unfrozen, atol=1e-5)
    p.train()
    assert p._frozen is None


def test_bfloat16_inference_runs_the_streams_convolutions_in_bf16_and_samples_near_float32():
    p = tiny_policy("full").eval()
    obs = {k: v for k, v in batch().items() if k != "action"}
    sample = lambda: p.predict_action_chunk(obs, torch.Generator().manual_seed(0))
    fp32 = p.freeze_for_inference("fp32") and sample()
    bf16 = p.freeze_for_inference("bf16") and sample()
    assert bf16.dtype == torch.float32 and not torch.equal(bf16, fp32)
    scale = fp32.abs().max()
    assert (bf16 - fp32).abs().max() < 0.05 * scale  # bfloat16's rounding of the features, not another policy
    for key, graph in p._frozen.items():  # the weights frozen into each graph; the denoiser's stay float32
        assert ("BFloat16(" in str(graph.graph)) == (key[0] != "denoiser"), key[0]
    assert all(p.encoder.rgb[c].conv_dtype == torch.float32 for c in p.encoder.rgb)  # copies were cast, not the model
    with pytest.raises(ValueError, match="precision"):
        p.freeze_for_inference("fp16")


def test_normalizer_round_trips_and_fits_to_unit_range():
    g = torch.Generator().manual_seed(0)
    data = torch.randn(100, 8, generator=g) * torch.arange(1, 9) + 3
    data[:, 5] = 0.7  # a constant dimension
    n = RangeNormalizer(8).fit(data)
    y = n.normalize(data)
    assert torch.allclose(y[:, [0, 1, 2, 3, 4, 6, 7]].min(0).values, -torch.ones(7), atol=1e-5)
    assert torch.allclose(y[:, [0, 1, 2, 3, 4, 6, 7]].max(0).values, torch.ones(7), atol=1e-5)
    assert torch.allclose(n.unnormalize(y), data, atol=1e-4)
    m = RangeNormalizer(8)
    m.load_state_dict(n.state_dict())
    assert torch.allclose(m.normalize(data), y) and bool(m.fitted)


def test_every_backbone_builds_a_trunk_with_resnet_stage_widths_and_a_bad_name_is_an_error():
    from srg.policy.encoder import BACKBONES, resnet_backbone

    x = torch.rand(1, 3, 32, 32)
    for name in BACKBONES:
        net = resnet_backbone(name)
        trunk = torch.nn.Sequential(net.conv1, net.bn1, net.relu, net.maxpool, net.layer1, net.layer2, net.layer3,
                                    net.layer4)
        assert trunk(x).shape[1] == 512, name
        assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in net.modules()), name  # GroupNorm throughout
    small, usual = (sum(p.numel() for p in resnet_backbone(n).parameters()) for n in ("resnet10", "resnet18"))
    assert small < usual / 2
    with pytest.raises(ValueError, match="resnet18"):
        resnet_backbone("vgg16")
    with pytest.raises(ValueError, match="no pretrained weights"):
        resnet_backbone("resnet10", weights="IMAGENET1K_V1")


def test_a_narrower_backbone_has_its_channels_scaled_and_a_bad_width_is_refused():
    import pytest
    import torch

    from srg.policy.encoder import BACKBONES, BACKBONE_WIDTHS, CameraEncoder, EncoderConfig, resnet_backbone

    x = torch.rand(2, 3, 48, 64)
    for backbone in BACKBONES:
        params = {}
        for width in BACKBONE_WIDTHS:
            net = resnet_backbone(backbone, width=width)
            stages = [net.conv1, net.layer1, net.layer2, net.layer3, net.layer4]
            y = net.maxpool(net.relu(net.bn1(net.conv1(x))))
            for i, stage in enumerate(stages[1:]):
                y = stage(y)
                assert y.shape[1] == int([64, 128, 256, 512][i] * width)
            enc = CameraEncoder(EncoderConfig(backbone=backbone, backbone_width=width, fpn_channels=8,
                                              image_size=(48, 64)))
            assert enc(x).shape == (2, 12 * 8)
            params[width] = sum(p.numel() for p in enc.stages.parameters())
        assert params[0.25] < params[0.5] < params[1.0]  # convolutions' weights scale about as width²
        assert params[1.0] / params[0.25] > 10
    with pytest.raises(ValueError, match="backbone_width must be one of"):
        resnet_backbone("resnet18", width=0.3)
    with pytest.raises(ValueError, match="no pretrained weights"):
        resnet_backbone("resnet18", weights="IMAGENET1K_V1", width=0.5)
