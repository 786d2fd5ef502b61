"""`g2v generate` from the command line: the duration bound, and BVH files made like any other output file."""
from __future__ import annotations

import os
import stat
import time

import numpy as np
import pytest

from g2v.motion.bvh.types import Joint, Skeleton
from g2v.motion.bvh.write import write_bvh

from conftest import TINY, g2v


@pytest.fixture
def umask_027():
    old = os.umask(0o027)
    yield 0o027
    os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_a_transcript_past_the_bound_is_refused_before_any_model_is_loaded(store_copy, tmp_path):
    transcript = tmp_path / "long.tsv"
    transcript.write_text("0.5\t1.0\thello\n9999999.5\t10000000\tthere\n")
    out = tmp_path / "out.bvh"
    t0 = time.perf_counter()
    r = g2v("generate", "--transcript", str(transcript), "--out", str(out), "--params", str(TINY),
            "--store", str(store_copy), timeout=60)
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith(f"g2v: error: {transcript}: the words run to 1e+07 s (the last to end is "
                               f"'there'); g2v generate accepts at most 600 s (runtime.max_generate_seconds")
    assert not out.exists() and time.perf_counter() - t0 < 30


def test_text_past_the_bound_is_refused_and_the_bound_is_a_param(store_copy, tmp_path):
    out = tmp_path / "out.bvh"
    text = " ".join(["word"] * 30)
    r = g2v("generate", "--text", text, "--out", str(out), "--params", str(TINY), "--store", str(store_copy),
            "--set", "runtime.max_generate_seconds=5")
    assert r.returncode == 2 and "--text: 30 words at generate.speaking_rate 2.5 words/s last 12.5 s" in r.stderr
    assert not out.exists()


def test_generated_bvh_follows_the_umask(store_copy, tmp_path, umask_027):
    out = tmp_path / "out.bvh"
    r = g2v("generate", "--text", "show me the way over there", "--out", str(out), "--params", str(TINY),
            "--store", str(store_copy))
    assert r.returncode == 0, r.stderr
    assert _mode(out) == 0o640


def test_write_bvh_and_the_demo_corpus_follow_the_umask(tmp_path, umask_027):
    from g2v.demo.corpus import generate_demo_corpus

    sk = Skeleton([Joint("Hips", -1, np.zeros(3), ["Xposition", "Yposition", "Zposition", "Zrotation",
                                                   "Xrotation", "Yrotation"])])
    write_bvh(tmp_path / "a.bvh", sk, 1 / 30, np.zeros((3, 6)))
    assert _mode(tmp_path / "a.bvh") == 0o640
    os.umask(0o002)
    write_bvh(tmp_path / "b.bvh", sk, 1 / 30, np.zeros((3, 6)))
    assert _mode(tmp_path / "b.bvh") == 0o664
    os.umask(0o027)
    corpus = tmp_path / "demo"
    corpus.mkdir()
    generate_demo_corpus(corpus, n_clips=2, clip_seconds=4.0)
    modes = {_mode(p) for p in corpus.rglob("*") if p.is_file()}
    assert modes == {0o640}
