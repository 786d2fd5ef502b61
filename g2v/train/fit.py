"""The one training loop of the pipeline: DAE, VQ-VAE, translator, BT and FGD extractor all train through `fit`.

Read it top to bottom: seed, build the model, Adam, then per epoch a shuffled pass of
zero_grad / backward / clip / step over minibatches, an end-of-epoch check that returns the value early
stopping watches, and at the end the best epoch's weights restored, the model on the CPU in eval mode.
What differs between the models comes in as hooks: how a minibatch becomes a loss, what an epoch's check
measures, and the VQ-VAE's extras (codebook start, annealing, dead-code reseeding).

The order of everything that draws random numbers (global seeds, then the model's initial weights, then one
torch.Generator for shuffling and whatever the hooks draw from it) is the order the five copies of this loop
had, so a seed trains the same model bit for bit.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import pandas as pd
import torch
from torch import nn

from g2v.models.batches import iterate_minibatches
from g2v.models.checkpoint import save_model
from g2v.train.common import EarlyStopping, progress, seed_everything


@dataclass
class Fitted:
    model: nn.Module        # the best epoch's weights (the last epoch's without a monitor), on the CPU, eval mode
    rows: list[dict]        # one per epoch run: what `end_epoch` returned, with what `after_epoch` added
    best_epoch: int         # -1 when nothing was monitored
    best_loss: float


def fit(build: Callable[[], nn.Module],
        train_loss: Callable[[nn.Module, torch.Tensor, torch.Generator], torch.Tensor],
        end_epoch: Callable[[nn.Module, int, float], tuple[float | None, dict]], *,
        n_train: int, epochs: int, batch_size: int, seed: int, lr: float,
        betas: tuple[float, float] = (0.9, 0.999), grad_clip: float | None = None, patience: int | None = None,
        device: torch.device = torch.device("cpu"), desc: str = "training", show_progress: bool = False,
        min_batch: int = 1,
        on_start: Callable[[nn.Module, torch.Generator], None] | None = None,
        on_epoch: Callable[[nn.Module, int], None] | None = None,
        after_epoch: Callable[[nn.Module, int, bool, torch.Generator], dict] | None = None) -> Fitted:
    """Train build() on rows 0..n_train-1.

    train_loss(model, rows, generator): the minibatch's loss (rows: int64 indices; the generator is the one
        that shuffles, for anything else a step draws, such as word dropout or teacher forcing).
    end_epoch(model, epoch, mean train loss): (the value early stopping minimises, or None to not watch this
        epoch; the epoch's curve row).
    on_start(model, generator): once, after the optimiser exists and before the first epoch.
    on_epoch(model, epoch): at the start of every epoch, the model in train mode.
    after_epoch(model, epoch, stopping, generator): after the early-stopping decision; its dict joins the
        epoch's row.
    min_batch: smaller minibatches are skipped (batch norm cannot train on one row; the next epoch reshuffles).
    """
    seed_everything(seed)
    generator = torch.Generator().manual_seed(seed)
    model = build().to(device)
    optimizer = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=lr, betas=betas)
    stopper = EarlyStopping(patience)
    if on_start is not None:
        on_start(model, generator)

    rows = []
    for epoch in progress(range(epochs), desc, show_progress, total=epochs):
        model.train()
        if on_epoch is not None:
            on_epoch(model, epoch)
        total, seen = 0.0, 0
        for idx in iterate_minibatches(n_train, batch_size, shuffle=True, generator=generator):
            if len(idx) < min_batch:
                continue
            loss = train_loss(model, idx, generator)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if grad_clip is not None:
                torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
            optimizer.step()
            total += loss.item() * len(idx)
            seen += len(idx)
        watched, row = end_epoch(model, epoch, total / seen)
        stop = watched is not None and stopper.step(watched, model, epoch)
        if after_epoch is not None:
            row.update(after_epoch(model, epoch, stop, generator))
        rows.append(row)
        if stop:
            break

    stopper.restore(model)
    model.to("cpu").eval()
    return Fitted(model, rows, stopper.best_epoch, stopper.best_loss)


def save_trained(ctx, model: nn.Module, config, curve: pd.DataFrame) -> None:
    """What every training stage writes of its model: model.pt, curve.parquet, and the curve as a table for
    the Prefect UI (and the manifest)."""
    save_model(ctx.output("model"), model, config)
    curve.to_parquet(ctx.output("curve"), index=False)
    ctx.table("curve", curve.round(6).to_dict("records"))
