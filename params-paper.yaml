# The paper's exact formulation (Yazdian et al., IROS 2022), for reproducing its tables:
#   g2v run full-pipeline --params params-paper.yaml
# Merged over params.yaml; only what differs from the defaults is here. The defaults (params.yaml) choose sizes
# from the data and use the changes that make tokens carry their gestures on small corpora (see README,
# "What the defaults change from the paper"); this file turns each of those back.

preprocess:
  posture: none              # the models see each speaker's own posture, as in the paper

vqvae:
  codebook_size: 512         # the paper's codebook, whatever the corpus size
  stride: 5                  # the released code's training stride
  soft_decode: mixture       # eq. 4: the decoder sees the soft mixture of codes
  soft_codebook_loss: mixture  # eq. 5: the mixture pulled to the encoder output
  assign: encoder            # a chunk's token: the most probable code of its encoder output
  velocity_weight: 0.0       # reconstruction error on the frames only
  epochs: 10                 # the released code's VQ-VAE schedule
  batch_size: 128

chunk:
  window_stride: 20          # translator windows every chunk (the released code)

translator:
  timing: none               # the words of each window, no word times
  teacher_forcing: 1.0
  target_smoothing: 0.0
  epochs: 100
  batch_size: 32

generate:
  decoder: vqvae             # Algorithm 1: a token's code vector through the VQ-VAE and DAE decoders
