# Small settings for tests: the real code paths on a tiny demo corpus, in seconds.
data:
  demo: {n_clips: 4, clip_seconds: 12.0}
dae: {epochs: 3, batch_size: 256, patience: 2}
vqvae: {hidden: 24, latent_dim: 48, codebook_size: 16, epochs: 3, batch_size: 64, patience: 2}
chunk: {min_words: 2}
translator: {embedding: learned, hidden: 24, token_embed: 16, epochs: 3, batch_size: 16, patience: 2}
baseline_bt: {embedding: "learned:16", hidden: 24, lr: 0.002, epochs: 3, batch_size: 64, patience: 2}
fgd_extractor: {epochs: 2}
evaluate: {video: false}
runtime: {progress: false, threads: 1}
