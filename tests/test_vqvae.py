"""Tests for the sequence-level VQ-VAE (g2v.models.vqvae) and its training loop (g2v.train.vqvae)."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch.nn import functional as F
from scipy.stats import multivariate_normal

from g2v.models.vqvae import VQVAE, VQVAEConfig, squared_distances
from g2v.models.checkpoint import load_model, save_model
from g2v.models.vqvae import tokenize
from g2v.train.vqvae import make_chunks, token_perplexity, train_vqvae

N_FRAMES, DIM, N_CLUSTERS = 8, 6, 4


def tiny_config(quantizer: str, **kw) -> VQVAEConfig:
    sizes = {"input_dim": DIM, "chunk_len": N_FRAMES, "hidden": 32, "latent_dim": 64,
             "codebook_size": 16}
    return VQVAEConfig(**{**sizes, **kw, "quantizer": quantizer})


def clustered_chunks(per_cluster: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Chunks = one of 4 fixed smooth prototypes (the same for every seed) + noise 0.1."""
    proto_rng = np.random.default_rng(99)
    t = np.linspace(0, 1, N_FRAMES)[:, None]
    freqs = proto_rng.uniform(0.5, 2.0, (N_CLUSTERS, 1, DIM))
    phases = proto_rng.uniform(0, 1, (N_CLUSTERS, 1, DIM))
    protos = np.sin(2 * np.pi * (freqs * t + phases))                  # (C, n, D)
    rng = np.random.default_rng(seed)
    labels = np.repeat(np.arange(N_CLUSTERS), per_cluster)
    chunks = protos[labels] + 0.1 * rng.standard_normal((len(labels), N_FRAMES, DIM))
    return chunks.astype(np.float32), labels


def purity(tokens: np.ndarray, labels: np.ndarray) -> float:
    """Fraction of chunks whose token's majority cluster is their own cluster."""
    return sum(np.bincount(labels[tokens == k]).max() for k in np.unique(tokens)) / len(labels)


@pytest.fixture(scope="module")
def data():
    train, _ = clustered_chunks(50, 0)
    val, val_labels = clustered_chunks(16, 1)
    return train, val, val_labels


@pytest.fixture(scope="module", params=["soft", "hard", "none"])
def trained(request, data):
    train, val, _ = data
    model, curve, metrics = train_vqvae(train, val, tiny_config(request.param), epochs=10,
                                        batch_size=32, lr=3e-3, patience=None, seed=0,
                                        kmeans_n_init=2)
    return request.param, model, curve, metrics


# --- chunking and perplexity ------------------------------------------------------------------

def test_make_chunks_known_answer():
    latents = np.arange(20, dtype=np.float32).reshape(10, 2)
    chunks = make_chunks(latents, 4, 3)
    assert chunks.shape == (3, 4, 2)  # starts 0, 3, 6; a chunk at 9 would run past the end
    assert np.array_equal(chunks[1], latents[3:7])
    assert np.array_equal(chunks[2], latents[6:10])
    assert make_chunks(latents, 10, 5).shape == (1, 10, 2)
    assert make_chunks(latents, 11, 1).shape == (0, 11, 2)
    with pytest.raises(ValueError):
        make_chunks(latents, 0, 1)
    with pytest.raises(ValueError):
        make_chunks(latents[0], 2, 1)


def test_token_perplexity_known_answers():
    assert token_perplexity(np.array([3, 3, 3]), 8) == pytest.approx(1.0)
    assert token_perplexity(np.array([0, 0, 1, 1]), 8) == pytest.approx(2.0)
    assert token_perplexity(np.arange(16), 16) == pytest.approx(16.0)
    p = np.array([0.5, 0.25, 0.25])
    assert token_perplexity(np.array([0, 0, 1, 2]), 4) == pytest.approx(math.exp(-(p * np.log(p)).sum()))
    assert math.isnan(token_perplexity(np.array([-1, -1]), 4))


# --- model pieces -----------------------------------------------------------------------------

@pytest.mark.parametrize("quantizer", ["soft", "hard", "none"])
def test_shapes(quantizer):
    model = VQVAE(tiny_config(quantizer)).eval()
    x = torch.randn(5, N_FRAMES, DIM)
    z_e = model.encode(x)
    assert z_e.shape == (5, 64)
    z_q, tokens, probs, vq_loss = model.quantize(z_e)
    assert z_q.shape == (5, 64) and tokens.shape == (5,) and tokens.dtype == torch.int64
    assert vq_loss.dim() == 0
    assert (probs is not None) == (quantizer == "soft")
    assert model.decode(z_q).shape == (5, N_FRAMES, DIM)
    recon, tokens, losses = model(x)
    assert recon.shape == x.shape and "total" in losses and losses["total"].dim() == 0


def test_latent_projection_and_paper_sizes():
    # latent 400 = 2 x 200 needs no projection; any other size gets a Linear
    assert isinstance(VQVAE(VQVAEConfig()).to_latent, torch.nn.Identity)
    model = VQVAE(tiny_config("hard", latent_dim=10, latent_layer=0, decoder_bidirectional=False))
    assert model.encode(torch.randn(2, N_FRAMES, DIM)).shape == (2, 10)
    assert model.decode(torch.randn(2, 10)).shape == (2, N_FRAMES, DIM)
    with pytest.raises(ValueError):
        tiny_config("gumbel")
    with pytest.raises(ValueError):
        tiny_config("soft", latent_layer=2)


def spread_soft_model(soft_scale: str = "per_dim") -> VQVAE:
    torch.manual_seed(0)
    model = VQVAE(tiny_config("soft", soft_scale=soft_scale)).eval()
    with torch.no_grad():
        model.quantizer.codebook.normal_(0, 0.3)
        model.quantizer.logvar.uniform_(-3.0, -1.0)
    return model


@pytest.mark.parametrize("soft_scale", ["per_dim", "full"])
def test_soft_probabilities_match_the_gaussian_density(soft_scale):
    model = spread_soft_model(soft_scale)
    q = model.quantizer
    z = torch.randn(3, 64) * 0.3
    probs = q.log_probs(z).exp().detach().numpy().astype(np.float64)
    codebook = q.codebook.detach().numpy().astype(np.float64)
    var = np.exp(q.logvar.detach().numpy().astype(np.float64))
    temperature = 64.0 if soft_scale == "per_dim" else 1.0
    for i in range(3):
        logpdf = np.array([multivariate_normal(codebook[k], var[k] * np.eye(64)).logpdf(z[i].numpy())
                           for k in range(16)]) / temperature
        expected = np.exp(logpdf - logpdf.max())
        expected /= expected.sum()
        assert np.allclose(probs[i], expected, rtol=1e-4, atol=1e-7)
    z_q, tokens, p = q(z)
    assert torch.allclose(z_q, p @ q.codebook)
    assert torch.equal(tokens, p.argmax(-1))


def test_soft_quantizer_treats_each_batch_item_on_its_own():
    model = spread_soft_model()
    x = torch.randn(6, N_FRAMES, DIM)
    with torch.no_grad():
        z_e = model.encode(x)
        z_q, tokens, probs, _ = model.quantize(z_e)
        for i in range(6):
            zi, ti, pi, _ = model.quantize(z_e[i:i + 1])
            assert torch.allclose(zi[0], z_q[i], atol=1e-6)
            assert torch.allclose(pi[0], probs[i], atol=1e-6)
            assert ti.item() == tokens[i].item()
    assert len(set(tokens.tolist())) > 1  # the probabilities really differ between items


def test_straight_through_gradient_reaches_the_encoder():
    model = spread_soft_model().train()
    z_e = torch.randn(4, 64, requires_grad=True)
    z_q, _, _, _ = model.quantize(z_e)
    weights = torch.randn(4, 64)
    (z_q * weights).sum().backward()
    assert torch.allclose(z_e.grad, weights)  # decoder input = z_e + sg[z_q - z_e]

    model.zero_grad()
    _, _, losses = model(torch.randn(4, N_FRAMES, DIM))
    losses["recon"].backward()
    grads = [p.grad for p in model.encoder.parameters()]
    assert all(g is not None and g.abs().sum() > 0 for g in grads)
    assert model.quantizer.codebook.grad is None  # reconstruction alone never moves the codes


def test_vq_loss_terms_follow_eq5():
    model = spread_soft_model()
    z_e = torch.randn(4, 64) * 0.3
    z_q_value, _, probs, vq_loss = model.quantize(z_e)
    mse = torch.mean((z_q_value - z_e) ** 2)
    assert vq_loss.item() == pytest.approx((1 + model.config.beta) * mse.item(), rel=1e-5)


def test_hard_quantizer_picks_the_nearest_code_and_decode_tokens_matches():
    torch.manual_seed(0)
    model = VQVAE(tiny_config("hard")).eval()
    with torch.no_grad():
        model.quantizer.codebook.normal_()
        z_e = torch.randn(10, 64)
        z_q, tokens, probs, _ = model.quantize(z_e)
        brute = torch.stack([((model.codebook - z) ** 2).sum(-1).argmin() for z in z_e])
        assert torch.equal(tokens, brute) and probs is None
        assert torch.allclose(z_q, model.codebook[tokens], atol=1e-6)  # z_e + (mu - z_e)
        assert torch.equal(model.decode_tokens(tokens), model.decode(model.codebook[tokens]))


def test_squared_distances_known_answer():
    z = torch.tensor([[0.0, 0.0], [1.0, 2.0]])
    codes = torch.tensor([[0.0, 0.0], [3.0, 4.0]])
    assert torch.allclose(squared_distances(z, codes), torch.tensor([[0.0, 25.0], [5.0, 8.0]]))


def test_vae_tokens_need_centroids():
    model = VQVAE(tiny_config("none")).eval()
    x = torch.randn(3, N_FRAMES, DIM)
    _, tokens, _, vq_loss = model.quantize(model.encode(x))
    assert torch.all(tokens == -1) and vq_loss.item() == 0.0
    with pytest.raises(RuntimeError):
        model.decode_tokens(torch.tensor([0]))
    with pytest.raises(RuntimeError):
        tokenize(model, x.numpy())
    centres = torch.randn(16, 64)
    model.set_centroids(centres)
    z_e = model.encode(x)
    _, tokens, _, _ = model.quantize(z_e)
    assert torch.equal(tokens, squared_distances(z_e, centres).argmin(-1))
    assert torch.equal(model.decode_tokens(tokens), model.decode(centres[tokens]))


def test_reseed_moves_only_dead_codes():
    model = spread_soft_model()
    before = model.quantizer.codebook.detach().clone()
    dead = torch.zeros(16, dtype=torch.bool)
    dead[[2, 5]] = True
    samples = torch.full((2, 64), 0.5)
    model.reseed_codes(dead, samples, generator=torch.Generator().manual_seed(0))
    after = model.quantizer.codebook.detach()
    assert torch.equal(after[~dead], before[~dead])
    assert torch.allclose(after[dead], samples, atol=0.05)
    live_mean = model.quantizer.logvar[~dead].mean()
    assert torch.allclose(model.quantizer.logvar[dead], live_mean.expand(2))


def test_init_codebook_puts_codes_on_samples_and_sets_the_spread():
    model = VQVAE(tiny_config("soft")).eval()
    samples = torch.randn(16, 64) * 0.2
    model.init_codebook(samples, generator=torch.Generator().manual_seed(0))
    codes = model.quantizer.codebook.detach()
    assert torch.allclose(codes, samples, atol=0.02)  # reseed noise is 1% of the sample std
    d2 = ((codes[:, None] - codes[None]) ** 2).mean(-1) + torch.diag(torch.full((16,), float("inf")))
    expected = d2.min(-1).values.median().log()
    assert torch.allclose(model.quantizer.logvar.detach(), expected.expand(16), atol=1e-5)
    with pytest.raises(ValueError):
        tiny_config("soft", codebook_init="kmeans")


# --- training ---------------------------------------------------------------------------------

def test_training_reconstructs_and_clusters(trained, data):
    quantizer, model, curve, metrics = trained
    _, val, val_labels = data
    assert metrics["ratio"] < 0.2, metrics
    assert metrics["token_ratio"] < 0.2, metrics  # decoding the token alone, as generation does
    assert metrics["codes_used"] > 1 and metrics["ppl_vq"] > 1.5
    tokens = tokenize(model, val)
    assert tokens.dtype == np.int64 and tokens.shape == (len(val),)
    assert purity(tokens, val_labels) > 0.95
    assert metrics["codebook_size"] == 16
    assert list(curve.columns[:6]) == ["epoch", "train_recon", "val_recon", "val_token_recon", "train_ppl",
                                       "val_ppl"]
    assert len(curve) == metrics["epochs_run"] == 10
    if quantizer == "none":
        assert bool(model.centroids_fitted) and curve["train_ppl"].isna().all()


def test_training_metrics_are_consistent(trained, data):
    _, model, curve, metrics = trained
    train, val, _ = data
    expected = float(((val - train.mean(0)) ** 2).mean())
    assert metrics["mean_chunk_val_mse"] == pytest.approx(expected, rel=1e-6)
    with torch.no_grad():
        x = torch.from_numpy(val)
        recon, tokens, _ = model(x)
        assert torch.mean((recon - x) ** 2).item() == pytest.approx(metrics["val_recon_mse"], rel=1e-4)
        # the token-only error is that of the tokens the later stages get (config.assign), at most the encoder's
        token_recon = model.decode_tokens(torch.from_numpy(tokenize(model, val)))
        assert torch.mean((token_recon - x) ** 2).item() == pytest.approx(
            metrics["val_token_recon_mse"], rel=1e-4)
        assert metrics["val_token_recon_mse"] <= torch.mean((model.decode_tokens(tokens) - x) ** 2).item() + 1e-7
    assert metrics["val_recon_mse"] == pytest.approx(curve["val_recon"].min(), rel=1e-4)  # best kept
    train_tokens = tokenize(model, train)
    assert metrics["ppl_vq"] == pytest.approx(token_perplexity(train_tokens, 16))
    assert metrics["codes_used"] == len(np.unique(train_tokens))


def test_save_load_round_trip(tmp_path, trained, data):
    quantizer, model, _, _ = trained
    _, val, _ = data
    save_model(tmp_path / f"{quantizer}.pt", model, model.config)
    loaded = load_model(tmp_path / f"{quantizer}.pt", VQVAE, VQVAEConfig).eval()
    assert loaded.config == model.config
    x = torch.from_numpy(val)
    with torch.no_grad():
        assert torch.equal(loaded(x)[0], model(x)[0])
        tokens = torch.from_numpy(tokenize(model, val))
        assert torch.equal(torch.from_numpy(tokenize(loaded, val)), tokens)
        assert torch.equal(loaded.decode_tokens(tokens), model.decode_tokens(tokens))


@pytest.mark.parametrize("quantizer", ["soft", "none"])
def test_training_is_deterministic_for_a_seed(quantizer, data):
    train, val, _ = data
    # two epochs, so that dead-code reseeding (after epoch 0) is part of what must repeat
    runs = [train_vqvae(train[::2], val, tiny_config(quantizer, codebook_size=8), epochs=2,
                        batch_size=50, patience=None, seed=s, kmeans_n_init=1) for s in (1, 1, 2)]
    (a, curve_a, _), (b, curve_b, _), (c, _, _) = runs
    sa, sb, sc = a.state_dict(), b.state_dict(), c.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert curve_a.equals(curve_b)
    assert any(not torch.equal(sa[k], sc[k]) for k in sa)


def test_early_stopping_ends_training(data):
    train, val, _ = data
    # a learning rate this large stops improving the validation loss within a few epochs
    _, curve, metrics = train_vqvae(train[::2], val, tiny_config("hard"), epochs=100,
                                    batch_size=50, lr=0.3, patience=2, seed=0)
    assert metrics["epochs_run"] < 100
    assert metrics["epochs_run"] - 1 - metrics["best_epoch"] == 2
    assert curve["reseeded"].iloc[-1] == 0  # no reseeding after the last epoch


def test_bad_inputs_are_rejected(data):
    train, val, _ = data
    with pytest.raises(ValueError, match="expected shape"):
        train_vqvae(train[:, :5], val, tiny_config("hard"), epochs=1, batch_size=8,
                    patience=None, seed=0)
    bad = val.copy()
    bad[3, 0, 0] = np.inf
    with pytest.raises(ValueError, match="chunk 3"):
        train_vqvae(train, bad, tiny_config("hard"), epochs=1, batch_size=8, patience=None, seed=0)
    with pytest.raises(ValueError, match="KMeans"):
        train_vqvae(train[:10], val, tiny_config("none"), epochs=1, batch_size=8,
                    patience=None, seed=0)
    assert tokenize(VQVAE(tiny_config("hard")), np.empty((0, N_FRAMES, DIM))).shape == (0,)


@pytest.mark.parametrize("quantizer", ["soft", "hard", "none"])
def test_tokenize_assigns_by_decoding_or_by_the_encoder(quantizer):
    """assign "decoded": each chunk's token is the code whose decoding is nearest the chunk (checked one code at
    a time), so its token-only error is never above the encoder rule's; "encoder": quantize's own tokens."""
    torch.manual_seed(0)
    chunks, _ = clustered_chunks(6, seed=1)
    by = {}
    for assign in ("decoded", "encoder"):
        torch.manual_seed(0)
        model = VQVAE(tiny_config(quantizer, assign=assign)).eval()
        with torch.no_grad():
            if quantizer == "none":
                model.set_centroids(torch.randn(16, 64))
            else:
                model.quantizer.codebook.normal_()
        by[assign] = tokens = tokenize(model, chunks, batch_size=5)
        x = torch.from_numpy(chunks)
        with torch.no_grad():
            decoded = model.decode_tokens(torch.arange(16))                        # (K, n, D)
            errors = ((x[:, None] - decoded[None]) ** 2).sum(dim=(2, 3))           # (N, K)
            if assign == "decoded":
                assert np.array_equal(tokens, errors.argmin(-1).numpy())
            else:
                assert np.array_equal(tokens, model.quantize(model.encode(x))[1].numpy())
        by[assign + "_error"] = errors.gather(1, torch.from_numpy(tokens)[:, None]).sum().item()
    assert by["decoded_error"] <= by["encoder_error"]
    assert not np.array_equal(by["decoded"], by["encoder"])  # the rules differ on these random codes


def test_assign_must_be_known():
    with pytest.raises(ValueError, match="assign"):
        tiny_config("soft", assign="nearest")


def test_velocity_term_of_the_loss_and_of_the_assignment():
    from g2v.models.vqvae import chunk_error
    from g2v.train.vqvae import velocity_scale

    chunks, _ = clustered_chunks(5, seed=2)
    x = torch.from_numpy(chunks)
    step = float((np.diff(chunks.astype(np.float64), axis=1) ** 2).mean())
    assert velocity_scale(chunks) == pytest.approx(chunks.reshape(-1, DIM).astype(np.float64).var(0).mean() / step)
    recon = x + 0.1 * torch.randn_like(x)
    plain = tiny_config("hard")
    assert chunk_error(recon, x, plain).item() == pytest.approx(F.mse_loss(recon, x).item())
    weighted = tiny_config("hard", velocity_weight=0.5, velocity_scale=3.0)
    expected = F.mse_loss(recon, x) + 1.5 * F.mse_loss(recon.diff(dim=1), x.diff(dim=1))
    assert chunk_error(recon, x, weighted).item() == pytest.approx(expected.item())
    # "decoded" assignment under a velocity weight: the code with the least chunk_error, one code at a time
    torch.manual_seed(0)
    model = VQVAE(tiny_config("hard", velocity_weight=4.0, velocity_scale=2.0)).eval()
    with torch.no_grad():
        model.quantizer.codebook.normal_()
        decoded = model.decode_tokens(torch.arange(16))
        brute = [int(np.argmin([chunk_error(decoded[k:k + 1], x[i:i + 1], model.config).item() for k in range(16)]))
                 for i in range(len(x))]
    assert tokenize(model, chunks).tolist() == brute
