"""flush_denormals reaches every torch thread: denormal inputs count as zero in a multi-threaded matmul; bf16;
float32 matmuls on oneDNN; the benchmarks' count of a round's FLOPs."""

import torch as th

from maac_sb3.common.perf import flush_denormals


def test_maac_flush_denormals_in_every_thread():
    threads = th.get_num_threads()
    th.set_num_threads(2)  # a pool of several threads, also where the suite gives each xdist worker one
    try:
        assert flush_denormals()
        a = th.ones(4096, 256)
        w = th.full((256, 256), 1e-39)  # denormal: with DAZ in every thread the product is exactly 0
        assert th.count_nonzero(a @ w) == 0
    finally:
        th.set_num_threads(threads)


def test_maac_keep_freed_memory_stops_page_faults_on_reused_activations():
    import resource

    from maac_sb3.common.perf import keep_freed_memory

    assert keep_freed_memory()
    for _ in range(3):  # warm up: the heap grows once to hold the blocks
        th.empty(6 * 1024 * 128).fill_(1.0)
    trials = []
    for _ in range(3):  # the best of three: another thread's allocations can fault a block in now and then
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        for _ in range(50):  # 3 MB activations allocated, touched and freed, as an update round does
            th.empty(6 * 1024 * 128).fill_(1.0)
        trials.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
    assert min(trials) < 50 * 768 / 10, trials  # without it every block is fresh memory: 768 faults (4 KB pages) each


def test_maac_bf16_auto_follows_the_cpus_bf16_matrix_instructions(monkeypatch):
    """bf16="auto" autocasts where the CPU has amx_bf16 or avx512_bf16 (faster than float32 there), not where torch
    would emulate bf16; True and False are what they say, and anything else is refused."""
    import pytest

    from maac_sb3.maac import maac as maac_module
    from tests.maac.helpers import small_model

    model = small_model(bf16="auto")
    for native in (True, False):
        monkeypatch.setattr(maac_module, "has_bf16_matmul", lambda: native)
        assert model.bf16_active is native
        assert isinstance(model._autocast(), th.autocast) is native
    assert small_model(bf16=True).bf16_active and not small_model().bf16_active
    with pytest.raises(ValueError, match=r"MAAC.bf16='yes' is not allowed: True, False or 'auto'"):
        small_model(bf16="yes")


def test_maac_bf16_update_round_runs_end_to_end():
    """A whole update round under bf16 autocast (the attention's kernels between bf16 products): finite
    losses and gradients, every critic and actor parameter moved, and the parameters stay float32."""
    from tests.maac.helpers import fill_buffer, small_model

    model = small_model(bf16=True, batch_size=32)
    fill_buffer(model)
    before = [p.detach().clone() for p in (*model.critic.parameters(), *model.actor.parameters())]
    stats = model.update_round(model.replay_buffer.sample(model.batch_size))
    assert all(th.isfinite(th.tensor(v)) for v in stats.values())
    after = [*model.critic.parameters(), *model.actor.parameters()]
    assert all(p.dtype == th.float32 and th.isfinite(p.grad).all() for p in after)
    assert all(not th.equal(b, p) for b, p in zip(before, after))


def test_maac_bf16_batch_casts_the_observations_once_with_the_bits_autocast_gives():
    """Under bf16 the update's batch carries its normalised observations in bf16, cast once (prepare_batch), and every
    network that reads them computes the bits it computes on the float32 ones that autocast casts itself: the
    actors, the critics (which concatenate them with the actions in bf16) and their targets; float32 batches stay
    float32."""
    from maac_sb3.maac.policies import batch_moments
    from tests.maac.helpers import fill_buffer, small_model

    model = small_model(bf16=True, batch_size=32)
    fill_buffer(model)
    batch = model.prepare_batch(model.replay_buffer.sample(model.batch_size))
    assert batch.moments.normalized.dtype == batch.next_moments.normalized.dtype == th.bfloat16
    float32 = batch._replace(moments=batch_moments(batch.obs), next_moments=batch_moments(batch.next_obs))
    assert th.equal(batch.moments.mean, float32.moments.mean) and th.equal(batch.moments.var, float32.moments.var)
    outs = []
    with th.no_grad(), model._autocast():
        for b in (batch, float32):
            outs.append([model.actor(b.obs, b.moments), model.actor_target(b.next_obs, b.next_moments),
                         *model.critic(b.obs, b.onehot, b.moments)[:2],
                         *model.critic_target(b.next_obs, b.onehot, b.next_moments)[:2]])
    for ours, autocasts in zip(*outs):
        assert th.equal(ours, autocasts)
    plain = small_model(batch_size=32)
    fill_buffer(plain)
    assert plain.prepare_batch(plain.replay_buffer.sample(32)).moments.normalized.dtype == th.float32


def test_maac_bf16_bias_add_stays_in_the_products_dtype():
    """Under bf16 autocast a per-agent layer adds its bias in bf16 (the float32 bias added in place into a bf16
    product made torch convert the whole product to float32 and back: two big copies per layer); in float32 the
    parameter itself is added, so float32 rounds are unchanged. The bias still gets its float32 gradient."""
    from torch.profiler import ProfilerActivity, profile

    from maac_sb3.maac.policies import AgentLinear

    th.manual_seed(0)
    layer = AgentLinear(3, 8, 16)
    x = th.randn(3, 64, 8)
    assert th.equal(layer(x), th.bmm(x, layer.weight) + layer.bias)
    with th.autocast("cpu", dtype=th.bfloat16):
        with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
            out = layer(x)
    assert out.dtype == th.bfloat16
    expected = th.bmm(x.bfloat16(), layer.weight.bfloat16()) + layer.bias.bfloat16()
    assert th.equal(out, expected)
    big_copies = [e for e in prof.events() if e.name == "aten::copy_" and e.input_shapes
                  and list(e.input_shapes[0]) == [3, 64, 16]]
    assert not big_copies  # only the (small) weight and bias are cast, never the product
    out.float().sum().backward()
    assert layer.bias.grad.dtype == th.float32 and th.isfinite(layer.bias.grad).all()


def test_maac_onednn_float32_matmuls_keep_float32_and_restore_torchs_setting(monkeypatch):
    """Inside the context float32 products go to oneDNN where it is available here (torch's fp32_precision
    allows it for the context only, restored also on an exception) and stay as close to float64 as float32 is;
    where MKL is on its fast path nothing changes."""
    import pytest

    from maac_sb3.common import perf

    matmul = th.backends.mkldnn.matmul
    before = matmul.fp32_precision
    a, b = th.randn(6, 256, 64), th.randn(6, 64, 32)
    with perf.onednn_float32_matmuls():
        assert (matmul.fp32_precision == "bf16") is perf.onednn_float32_available()
        product = th.bmm(a, b)
    assert matmul.fp32_precision == before
    exact = th.bmm(a.double(), b.double())
    assert (product.double() - exact).abs().max() < 1e-5 * exact.abs().max()
    with pytest.raises(ZeroDivisionError):
        with perf.onednn_float32_matmuls():
            1 / 0
    assert matmul.fp32_precision == before
    with perf.onednn_float32_matmuls(enabled=False):
        assert matmul.fp32_precision == before
    monkeypatch.setattr(perf, "mkl_off_its_fast_path", lambda: False)
    assert not perf.onednn_float32_available.__wrapped__()


def test_maac_onednn_float32_round_equals_torchs_default_to_float32_round_off():
    """One update round from one state and one sample with ``onednn_float32`` on and off: the same losses and
    parameters to float32 round-off; where oneDNN is used here, not bit for bit (the products did move), and
    bitwise the same where it is not. Anything but a bool is refused."""
    import copy

    import pytest

    from maac_sb3.common.perf import onednn_float32_available
    from tests.maac.helpers import fill_buffer, small_model

    model = small_model(batch_size=64)
    fill_buffer(model)
    data = model.replay_buffer.sample(model.batch_size)
    start = copy.deepcopy(model.policy.state_dict()), copy.deepcopy(model.critic.optimizer.state_dict()), \
        copy.deepcopy(model.actor.optimizer.state_dict())
    results = []
    for on in (True, False):
        model.policy.load_state_dict(start[0])
        model.critic.optimizer.load_state_dict(start[1])
        model.actor.optimizer.load_state_dict(start[2])
        model.onednn_float32 = on
        th.manual_seed(1)
        stats = model.update_round(data)
        results.append((stats, [p.detach().clone() for p in model.policy.parameters()]))
    (on_stats, on_params), (off_stats, off_params) = results
    for key in off_stats:
        assert abs(on_stats[key] - off_stats[key]) <= 1e-4 * max(1.0, abs(off_stats[key])), key
    for x, y in zip(on_params, off_params):
        th.testing.assert_close(x, y, rtol=1e-4, atol=1e-5)
    assert all(th.equal(x, y) for x, y in zip(on_params, off_params)) is not onednn_float32_available()
    with pytest.raises(ValueError, match=r"MAAC.onednn_float32='auto' is not allowed: True or False"):
        small_model(onednn_float32="auto")


def test_round_flop_count_includes_the_q_heads_in_place_products():
    """torch's flop counter has no formula for the in-place ``baddbmm_`` with which each critic pass's Q head adds its
    second product (x_i's half of the first layer): benchmarks/maac_update.py's count adds them, 2 N B H H FLOPs for
    each of the round's three critic passes."""
    from benchmarks.maac_update import count_flops, fill_buffer, make_model

    model = make_model(2_000)
    fill_buffer(model, 2_000)
    n, b, h = model.n_agents, model.batch_size, model.policy.critic_hidden_dim
    assert count_flops(model) - count_flops(model, formulas={}) == 3 * 2 * n * b * h * h
