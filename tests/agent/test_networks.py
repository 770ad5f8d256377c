import torch

from agent.networks import Actor, Critic, Encoder, TruncatedNormal, init_weights


def test_repr_dim_is_computed():
    assert Encoder((9, 84, 84)).repr_dim == 32 * 35 * 35  # the paper's "Repr. dim."
    assert Encoder((9, 64, 64)).repr_dim == 32 * 25 * 25
    enc = Encoder((3, 84, 252))  # three camera views side by side
    assert enc(torch.zeros(2, 3, 84, 252)).shape == (2, enc.repr_dim)


def test_init_is_seeded():
    a, b = Encoder((9, 84, 84)), Encoder((9, 84, 84))
    init_weights(a, torch.Generator().manual_seed(1))
    init_weights(b, torch.Generator().manual_seed(1))
    assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters(), strict=True))


def test_truncated_normal_clips_and_stays_inside():
    dist = TruncatedNormal(torch.full((1000, 2), 0.99), 1.0)
    x = dist.sample(torch.Generator().manual_seed(0), clip=0.3)
    assert x.max() < 1.0 and x.min() >= 0.99 - 0.3 - 1e-6


def test_actor_and_critic_shapes():
    actor, critic = Actor(100, 3, 50, 64), Critic(100, 3, 50, 64)
    h = torch.randn(5, 100)
    dist = actor(h, 0.5)
    assert dist.mean.shape == (5, 3) and dist.mean.abs().max() <= 1
    q1, q2 = critic(h, dist.mean)
    assert q1.shape == q2.shape == (5, 1)


def test_channels_last_encoder_keeps_its_backward_channels_last():
    obs = torch.randint(0, 256, (4, 9, 84, 84), generator=torch.Generator().manual_seed(0), dtype=torch.uint8)
    weights = torch.randn(4, Encoder((9, 84, 84)).repr_dim, generator=torch.Generator().manual_seed(2))
    grads = {}
    for layout in (torch.contiguous_format, torch.channels_last):
        enc = Encoder((9, 84, 84))
        init_weights(enc, torch.Generator().manual_seed(1))
        enc.to(memory_format=layout)
        enc.memory_format = layout
        seen = []
        enc.convnet[-1].register_full_backward_hook(lambda m, gin, gout, seen=seen: seen.append(gout[0]))
        h = enc(obs)
        assert h.shape == (4, enc.repr_dim) and h.is_contiguous()
        (h * weights).sum().backward()
        assert seen[0].is_contiguous(memory_format=layout)
        grads[layout] = [p.grad for p in enc.parameters()]
    for a, b in zip(grads[torch.contiguous_format], grads[torch.channels_last], strict=True):
        torch.testing.assert_close(a, b, rtol=1e-3, atol=1e-4 * float(a.abs().max()))  # only sums reordered
