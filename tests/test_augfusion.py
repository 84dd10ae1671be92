import pytest
import torch

from srg.perception import AUGMENTATIONS, build_augmentation
from srg.perception.augfusion import OPERATIONS, AugFusion, AugFusionConfig


@pytest.fixture(scope="module")
def images():
    g = torch.Generator().manual_seed(0)
    base = torch.rand(6, 3, 1, 1, generator=g).expand(6, 3, 24, 32).clone()  # flat colours ...
    base[:, :, 8:16, 10:20] = torch.rand(6, 3, 8, 10, generator=g)  # ... with a textured patch
    return base


@pytest.mark.parametrize("name", AUGMENTATIONS.names())
def test_shape_dtype_range_and_seed(images, name):
    aug = build_augmentation(name)
    a = aug(images, torch.Generator().manual_seed(3))
    b = aug(images, torch.Generator().manual_seed(3))
    assert a.shape == images.shape and a.dtype == images.dtype
    assert float(a.min()) >= 0 and float(a.max()) <= 1
    assert torch.equal(a, b)
    if name != "none":
        assert not torch.equal(a, aug(images, torch.Generator().manual_seed(4)))


@pytest.mark.parametrize("name", list(OPERATIONS))
def test_every_operation_is_identity_at_severity_zero(images, name):
    out = OPERATIONS[name](images, torch.zeros(len(images)), torch.Generator().manual_seed(0))
    assert torch.equal(out, images)


@pytest.mark.parametrize("name", list(OPERATIONS))
def test_every_operation_changes_the_image_at_full_severity(images, name):
    out = OPERATIONS[name](images, torch.ones(len(images)), torch.Generator().manual_seed(0))
    assert out.shape == images.shape and not torch.equal(out, images)
    assert float(out.min()) >= 0 and float(out.max()) <= 1


def test_all_operations_at_severity_zero_give_the_input(images):
    aug = AugFusion(AugFusionConfig(max_severity=0.0))
    for beta in (0.0, 1.0):  # mixing and sequential branches
        aug = AugFusion(AugFusionConfig(max_severity=0.0, beta=beta))
        assert torch.allclose(aug(images, torch.Generator().manual_seed(1)), images, atol=1e-6)


def test_dirichlet_weights_sum_to_one_and_lambda_gate():
    aug = AugFusion(AugFusionConfig(beta=0.5, lam=0.3))
    p = aug.sample_parameters(1000, torch.Generator().manual_seed(0))
    assert torch.allclose(p["w"].sum(1), torch.ones(1000), atol=1e-6) and (p["w"] >= 0).all()
    sequential = p["xi"] < 0.5
    assert torch.all(p["lam"][sequential] == 1.0) and torch.all(p["lam"][~sequential] == 0.3)
    assert 0.4 < sequential.float().mean() < 0.6


def test_sequential_branch_applies_operations_in_sequence(images):
    """xi < beta: lam = 1 and the k operations are composed, with no blend back to the input."""
    cfg = AugFusionConfig(ops=("brightness",), k=2, beta=1.0, max_severity=1.0)
    aug = AugFusion(cfg)
    g = torch.Generator().manual_seed(5)
    params = aug.sample_parameters(len(images), g)
    assert torch.all(params["lam"] == 1)
    out = aug(images, torch.Generator().manual_seed(6), params)
    # replay the same draws: two brightness operations one after the other
    g2 = torch.Generator().manual_seed(6)
    x = images
    for _ in range(cfg.k):
        torch.randint(0, 1, (len(images),), generator=g2)
        sev = torch.rand(len(images), generator=g2)
        x = OPERATIONS["brightness"](x, sev, g2)
    assert torch.allclose(out, x.clamp(0, 1), atol=1e-6)


def test_mixing_starts_from_zero_as_augmix():
    """With lam = 1 and identity operations, the mix of chains is the image itself: the
    listing's x_t = x start would double it."""
    x = torch.full((2, 3, 8, 8), 0.4)
    aug = AugFusion(AugFusionConfig(beta=0.0, lam=1.0, max_severity=0.0))
    assert torch.allclose(aug(x, torch.Generator().manual_seed(0)), x, atol=1e-6)


def test_unknown_operation_is_an_error():
    with pytest.raises(ValueError, match="valid"):
        AugFusion(AugFusionConfig(ops=("brightness", "rotate")))


@pytest.mark.parametrize("ops", [(name,) for name in OPERATIONS] + [tuple(OPERATIONS)], ids=lambda o: "+".join(o)[:40])
def test_windows_of_frames_get_what_each_frame_gets_alone(ops):
    """(B, F, 3, H, W) in one call: frame f of every window is what a call on frame f alone
    from the same generator state returns (the training loop's one augmentation per window)."""
    g = torch.Generator().manual_seed(0)
    windows = torch.rand(7, 3, 3, 12, 16, generator=g)
    aug = AugFusion(AugFusionConfig(ops=ops))
    together = aug(windows, torch.Generator().manual_seed(5))
    assert together.shape == windows.shape
    for f in range(windows.shape[1]):
        assert torch.equal(together[:, f], aug(windows[:, f], torch.Generator().manual_seed(5)))
