"""Named experiments: `g2v experiment table2` and `g2v experiment table3` reproduce the paper's Tables II and III.

A preset is either a product of grid axes (Table II) or a list of named points (Table III's ablations are not a
product: each changes one thing from the proposed system). Its base overrides apply to every point; the user's
`--set` values come after them, so they may change a base value but not a varied one.
"""
from __future__ import annotations

from dataclasses import dataclass

from g2v.experiments.grid import Axis, Point, product


@dataclass(frozen=True)
class Preset:
    name: str
    doc: str
    base: tuple[str, ...] = ()
    axes: tuple[Axis, ...] = ()
    named: tuple[Point, ...] = ()

    def points(self) -> list[Point]:
        return product(list(self.axes)) if self.axes else list(self.named)


PRESETS: dict[str, Preset] = {
    "table2": Preset(
        "table2",
        "Table II: gesture chunk size n (frames per token) in 1, 5, 10, 20, 30; the paper finds 20 best",
        # A translator window must hold whole chunks: 120 frames (6 s at 20 fps) is a multiple of every n.
        base=("chunk.window_frames=120",),
        # The seam blend must stay under half a chunk (g2v.motion.smooth.blend_boundaries): the default 4
        # frames fit n >= 10; a 5-frame chunk takes 2, and 1-frame chunks have no room for any.
        named=(
            Point("vqvae.chunk_len=1", ("vqvae.chunk_len=1", "generate.boundary_frames=0")),
            Point("vqvae.chunk_len=5", ("vqvae.chunk_len=5", "generate.boundary_frames=2")),
            Point("vqvae.chunk_len=10", ("vqvae.chunk_len=10",)),
            Point("vqvae.chunk_len=20", ("vqvae.chunk_len=20",)),
            Point("vqvae.chunk_len=30", ("vqvae.chunk_len=30",)),
        ),
    ),
    "table3": Preset(
        "table3",
        "Table III: the proposed system and its ablations (without the DAE, hard VQ, VAE + KMeans)",
        named=(
            Point("proposed", ()),
            Point("no_dae", ("dae.enabled=false",)),
            Point("hard_vq", ("vqvae.quantizer=hard",)),
            Point("no_vq", ("vqvae.quantizer=none",)),
        ),
    ),
}
