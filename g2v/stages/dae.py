"""dae: the frame-level denoising autoencoder (135 -> 40 -> 135), trained on the training split.

Reads:  preprocess (frames.parquet); params `dae`.
Writes: model.pt      {"config", "state_dict"} of g2v.models.dae.DAE
        curve.parquet epoch, train_loss, val_loss
        (with dae.enabled false, the paper's "without DAE" ablation, only disabled.json: later stages use the
        135-D features as they are)
"""
from __future__ import annotations

import json

from g2v.models.dae import DAEConfig
from g2v.tables import read_vectors
from g2v.train.dae import train_dae
from g2v.train.fit import save_trained


def run(ctx) -> dict:
    p = ctx.params["dae"]
    if not p["enabled"]:
        ctx.output("disabled").write_text(json.dumps({"enabled": False}))
        return {"enabled": False}
    meta, x = read_vectors(ctx.input("preprocess", "frames"), "centred")
    train, val = x[(meta["split"] == "train").to_numpy()], x[(meta["split"] == "val").to_numpy()]
    if len(val) == 0:
        raise ValueError("dae: the validation split is empty; set data.val to at least one clip")
    config = DAEConfig(input_dim=x.shape[1], latent_dim=p["latent_dim"], activation=p["activation"],
                       noise=p["noise"], noise_rho=p["noise_rho"], dropout=p["dropout"])
    model, curve, metrics = train_dae(train, val, config, epochs=p["epochs"], batch_size=p["batch_size"],
                                      lr=p["lr"], patience=p["patience"], seed=p["seed"], device=ctx.device,
                                      progress=ctx.show_progress)
    save_trained(ctx, model, config, curve)
    return {"enabled": True, **{k: float(v) for k, v in metrics.items()}}
