"""Flow-matching policy network: shapes, the eq. 3 loss, the Euler sampler, checkpoints."""

import numpy as np
import pytest
import torch

from give_drake.policy.flow.checkpoint import (CheckpointError, load_policy, read_checkpoint,
                                               save_checkpoint)
from give_drake.policy.flow.configuration_flow import (VARIANTS, FlowPolicyConfig,
                                                       config_from_dict, config_to_dict)
from give_drake.policy.flow.modeling_flow import FlowMatchingHead, FlowPolicy, spatial_soft_argmax
from give_drake.policy.flow.processor_flow import PAD, UNKNOWN, WordVocabulary, resize_rgb

SMALL = dict(head_size=(24, 32), wrist_size=(16, 20), head_widths=(8, 8), wrist_widths=(8,),
             context_dim=32, head_hidden=32, head_blocks=1, time_dim=8, text_dim=8,
             max_words=6, horizon=4)


def _batch(config: FlowPolicyConfig, b: int = 3, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    return {"head": torch.randint(0, 256, (b, *config.head_size, 3), generator=g,
                                  dtype=torch.uint8),
            "wrist": torch.randint(0, 256, (b, *config.wrist_size, 3), generator=g,
                                   dtype=torch.uint8),
            "tokens": torch.randint(0, 7, (b, config.max_words), generator=g),
            "state": torch.randn(b, config.state_dim, generator=g),
            "actions": torch.randn(b, config.horizon, config.action_dim, generator=g)}


def test_shapes_of_context_loss_and_sample():
    config = FlowPolicyConfig(**SMALL)
    model = FlowPolicy(config, vocab_size=7)
    batch = _batch(config)
    z = model.encode(batch["head"], batch["wrist"], batch["tokens"], batch["state"])
    assert z.shape == (3, config.context_dim)
    loss = model.loss(batch)
    assert loss.shape == () and torch.isfinite(loss)
    loss.backward()
    assert all(p.grad is not None for p in model.parameters() if p.requires_grad)
    chunk = model.sample(batch, steps=3)
    assert chunk.shape == (3, config.horizon, config.action_dim)
    assert torch.isfinite(chunk).all()


def test_noise_scale_is_a_sampling_temperature():
    config = FlowPolicyConfig(**SMALL)
    torch.manual_seed(0)
    model = FlowPolicy(config, vocab_size=7)
    for p in model.flow.out.parameters():           # a non-zero velocity field
        torch.nn.init.normal_(p, std=0.3)
    batch = _batch(config)

    def draw(seed, scale):
        return model.sample(batch, 4, torch.Generator().manual_seed(seed), noise_scale=scale)

    assert torch.equal(draw(1, 0.0), draw(2, 0.0))  # no noise: one chunk per observation
    spread = {s: (draw(1, s) - draw(2, s)).abs().mean().item() for s in (0.5, 1.0)}
    assert 0.0 < spread[0.5] < spread[1.0]


def test_normalisation_stats_are_buffers_that_round_trip():
    config = FlowPolicyConfig(**SMALL)
    stats = {"state_mean": [0.5] * 14, "state_std": [2.0] * 14,
             "action_mean": list(range(10)), "action_std": [0.0] + [0.1] * 9}
    model = FlowPolicy(config, 7, stats)
    assert model.action_std[0] == pytest.approx(config.min_std)       # floored
    actions = torch.randn(2, config.horizon, config.action_dim)
    back = model.unnormalise_actions(model.normalise_actions(actions))
    torch.testing.assert_close(back, actions)
    assert {"state_mean", "action_std"} <= set(model.state_dict())
    with pytest.raises(ValueError, match="action_mean"):
        FlowPolicy(config, 7, {"action_mean": [0.0] * 3})


def test_soft_argmax_finds_the_hot_pixel():
    f = torch.full((1, 1, 5, 9), -50.0)
    f[0, 0, 4, 0] = 50.0                          # bottom-left corner
    np.testing.assert_allclose(spatial_soft_argmax(f).numpy(), [[-1.0, 1.0]], atol=1e-4)


def _toy_head(dim: int, schedule: str = "uniform") -> FlowMatchingHead:
    torch.manual_seed(0)
    return FlowMatchingHead(horizon=1, action_dim=dim, cond_dim=1, hidden=64, blocks=1,
                            time_dim=16, tau_schedule=schedule)


def _fit(head, sample_data, steps: int, batch: int = 256) -> list[float]:
    g = torch.Generator().manual_seed(1)
    opt = torch.optim.Adam(head.parameters(), lr=5e-3)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    losses = []
    for _ in range(steps):
        loss = head.loss(sample_data(batch, g), torch.zeros(batch, 1), g)
        opt.zero_grad()
        loss.backward()
        opt.step()
        schedule.step()
        losses.append(loss.item())
    return losses


def test_loss_falls_on_a_toy_1d_distribution():
    head = _toy_head(1)

    def two_points(b, g):                       # a = +-1.5 with equal odds
        return (torch.randint(0, 2, (b, 1, 1), generator=g).float() * 3.0 - 1.5)
    losses = _fit(head, two_points, 150, batch=128)
    assert np.mean(losses[-50:]) < 0.7 * np.mean(losses[:20])
    # E|a - eps|^2 = 1.5^2 + 1 = 3.25 is what a zero velocity scores.
    assert np.mean(losses[-50:]) < 2.5


def test_many_step_sampling_recovers_a_2d_gaussian():
    mean, std = torch.tensor([1.0, -0.5]), torch.tensor([0.3, 0.8])
    head = _toy_head(2)

    def gaussian(b, g):
        return (mean + std * torch.randn(b, 2, generator=g)).reshape(b, 1, 2)
    _fit(head, gaussian, 500)
    g = torch.Generator().manual_seed(2)
    samples = head.sample(torch.zeros(4000, 1), steps=50, generator=g).reshape(-1, 2)
    np.testing.assert_allclose(samples.mean(0).numpy(), mean.numpy(), atol=0.08)
    np.testing.assert_allclose(samples.std(0).numpy(), std.numpy(), rtol=0.15)


def test_tau_schedules():
    g = torch.Generator().manual_seed(3)
    uniform = _toy_head(1).sample_tau(20000, "cpu", g)
    assert 0.0 <= uniform.min() and uniform.max() <= 1.0
    assert uniform.mean().item() == pytest.approx(0.5, abs=0.01)
    beta = _toy_head(1, "beta").sample_tau(20000, "cpu", g)
    assert 0.0 <= beta.min() and beta.max() <= 0.999
    # u ~ Beta(1.5, 1): E u = 0.6, so E tau = 0.999 * 0.4; more mass near the noise end.
    assert beta.mean().item() == pytest.approx(0.999 * 0.4, abs=0.01)
    assert (beta < 0.5).float().mean() > 0.6


def test_config_checks_and_round_trips():
    config = FlowPolicyConfig(variant="give_adaptive", head_size=(48, 64))
    assert config_from_dict(config_to_dict(config)) == config
    assert VARIANTS["give"].overlay == "ray" and VARIANTS["give"].instruction == "sip"
    assert VARIANTS["baseline"].overlay == "none" and VARIANTS["vgp_ray"].instruction == "base"
    with pytest.raises(ValueError, match="variant"):
        FlowPolicyConfig(variant="magic")
    with pytest.raises(ValueError, match="tau_schedule"):
        FlowPolicyConfig(tau_schedule="cosine")
    with pytest.raises(ValueError, match="unknown field"):
        config_from_dict({"colour": 1})


def test_vocabulary_encodes_known_and_unknown_words():
    vocab = WordVocabulary.build(["Pick up the target object.", "Gesture: open palm."])
    ids = vocab.encode("pick the BANANA", 5)
    assert ids.dtype == np.int64 and ids.shape == (5,)
    assert ids[0] == vocab.words.index("pick") + 2 and ids[2] == UNKNOWN
    assert list(ids[3:]) == [PAD, PAD]
    assert vocab.size == len(vocab.words) + 2
    assert WordVocabulary.build(["b a", "a c"]).words == ["a", "b", "c"]


def test_resize_keeps_a_thin_line_visible():
    image = np.zeros((480, 640, 4), np.uint8)
    image[240:243, :, 0] = 255                   # 3 px red line (the ray's width)
    small = resize_rgb(image, (96, 128))
    assert small.shape == (96, 128, 3)
    assert small[:, :, 0].max() > 100
    with pytest.raises(ValueError, match="uint8"):
        resize_rgb(np.zeros((4, 4, 3)), (2, 2))


def test_checkpoint_round_trip_with_half_weights(tmp_path):
    config = FlowPolicyConfig(**SMALL)
    vocab = WordVocabulary.build(["pick up the target object"])
    model = FlowPolicy(config, vocab.size, {"action_mean": [0.3] * 10, "action_std": [0.2] * 10})
    path = tmp_path / "flow.pt"
    save_checkpoint(path, model, vocab, "Pick up the target object.", half=True)
    loaded, loaded_vocab, payload = load_policy(path)
    assert loaded_vocab.words == vocab.words and payload["base_instruction"].startswith("Pick")
    assert payload["model"]["action_mean"].dtype == torch.float16
    batch = _batch(config)
    noise_free = {k: v for k, v in batch.items()}
    z0 = model.encode(noise_free["head"], noise_free["wrist"], noise_free["tokens"] % vocab.size,
                      noise_free["state"])
    z1 = loaded.encode(noise_free["head"], noise_free["wrist"], noise_free["tokens"] % vocab.size,
                       noise_free["state"])
    torch.testing.assert_close(z0, z1, atol=2e-2, rtol=2e-2)     # fp16 weights
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="bad.pt"):
        read_checkpoint(tmp_path / "bad.pt")
    torch.save({"format": "other"}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a flow-policy checkpoint"):
        load_policy(tmp_path / "other.pt")
