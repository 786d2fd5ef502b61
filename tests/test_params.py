"""Params are checked all at once, before anything runs: types, null, ranges, choices, keys that must agree."""
from __future__ import annotations

import pytest

from g2v import params as P
from g2v.errors import ParamError

from conftest import TINY, g2v


def test_every_key_of_params_yaml_has_a_rule_and_every_rule_a_key():
    from g2v.params_schema import RULES

    keys = set(P.flatten(P.load_defaults()))
    assert keys - set(RULES) == set(), "keys without a rule in g2v/params_schema.py"
    assert set(RULES) - keys == set(), "rules for keys params.yaml lacks"


def test_the_defaults_and_the_test_params_are_valid():
    defaults = P.load_defaults()
    assert P.validate(defaults) == []
    P.load_params(TINY)


@pytest.mark.parametrize("override, key, allowed, nearest", [
    ("generate.decoder=bogus", "generate.decoder", "one of vqvae, retrieval", "'vqvae'"),
    ("vqvae.quantizer=sofft", "vqvae.quantizer", "one of soft, hard, none", "'soft'"),
    ("dae.activation=Relu", "dae.activation", "one of tanh, relu", "'relu'"),
    ("translator.embedding=glove", "translator.embedding", "glove-50d, learned", "'glove-50d'"),
    ("vqvae.codebook_size=-5", "vqvae.codebook_size", "an integer >= 1", "1"),
    ("vqvae.codebook_size=0", "vqvae.codebook_size", "an integer >= 1", "1"),
    ("preprocess.fps=0", "preprocess.fps", "an integer >= 1", "1"),
    ("dae.batch_size=0", "dae.batch_size", "an integer >= 1", "1"),
    ("generate.savgol_window=8", "generate.savgol_window", "0 (off) or an odd integer", "7 or 9"),
    ("runtime.device=cdua", "runtime.device", "cpu, cuda, auto or cuda:N", "'cuda'"),
    ("dae.dropout=1.0", "dae.dropout", "a number >= 0 and < 1", None),
])
def test_a_bad_value_names_the_key_the_value_what_is_allowed_and_the_nearest(override, key, allowed, nearest):
    with pytest.raises(ParamError) as e:
        P.load_params(None, [override])
    message = str(e.value)
    value = override.split("=", 1)[1]
    assert message.startswith(f"{key}: "), message
    assert value in message and "(--set)" in message and allowed in message, message
    if nearest is not None:
        assert message.endswith(f"nearest valid: {nearest}"), message


def test_null_is_refused_except_where_a_key_allows_it():
    with pytest.raises(ParamError, match=r"dae.epochs: null \(--set\): null is not allowed here"):
        P.load_params(None, ["dae.epochs=null"])
    with pytest.raises(ParamError, match=r"vqvae.codebook_size: null"):
        P.load_params(None, ["vqvae.codebook_size=~"])
    # patience: null means "never stop early", which the training loops support.
    assert P.load_params(None, ["dae.patience=null"])["dae"]["patience"] is None


def test_every_problem_is_reported_in_one_error(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("dae:\n  lr: fast\nvqvae:\n  quantizer: bogus\n")
    with pytest.raises(ParamError) as e:
        P.load_params(f, ["generate.top_k=-1", "vqvae.codebok_size=3"])
    lines = str(e.value).splitlines()
    assert lines[0] == "4 params are not valid:"
    text = str(e.value)
    assert f"dae.lr: 'fast' ({f})" in text and f"vqvae.quantizer: 'bogus' ({f})" in text
    assert "generate.top_k: -1 (--set)" in text and "did you mean 'vqvae.codebook_size'" in text


def test_floats_written_with_an_exponent_are_floats_in_set_and_in_files(tmp_path):
    p = P.load_params(None, ["dae.lr=1e-3", "vqvae.lr=5E-4", "translator.lr=1.0e-5"])
    assert (p["dae"]["lr"], p["vqvae"]["lr"], p["translator"]["lr"]) == (0.001, 0.0005, 1e-05)
    f = tmp_path / "p.yaml"
    f.write_text("dae:\n  lr: 1e-3\n  noise_rho: 2e-1\nbaseline_bt:\n  lr: -.5e+1\n")
    with pytest.raises(ParamError, match=r"baseline_bt.lr: -5.0"):
        P.load_params(f)
    f.write_text("dae:\n  lr: 1e-3\n  noise_rho: 2e-1\n")
    p = P.load_params(f)
    assert p["dae"]["lr"] == 0.001 and p["dae"]["noise_rho"] == 0.2
    # Names that only look like numbers stay what YAML makes of them: a clip called 1e3 is quoted.
    assert P.yaml_value("'1e3'") == "1e3" and P.yaml_value("12") == 12


def test_harmless_coercions_keep_the_values_keys_were_made_of():
    p = P.load_params(None, ["dae.lr=1", "vqvae.codebook_size=256.0", "data.test=TestSeq*", "data.corpus=2023"])
    assert p["dae"]["lr"] == 1.0 and isinstance(p["dae"]["lr"], float)
    assert p["vqvae"]["codebook_size"] == 256 and isinstance(p["vqvae"]["codebook_size"], int)
    assert p["data"]["test"] == ["TestSeq*"] and p["data"]["corpus"] == "2023"
    with pytest.raises(ParamError, match=r"vqvae.codebook_size: 2.5"):
        P.load_params(None, ["vqvae.codebook_size=2.5"])


@pytest.mark.parametrize("overrides, message", [
    (["baseline_bt.stride=15"], "baseline_bt.stride: 15 (--set): must equal baseline_bt.window - "
                                "baseline_bt.seed_frames (30 - 10); nearest valid: 20"),
    (["baseline_bt.seed_frames=30"], "baseline_bt.seed_frames: 30 (--set): must be less than baseline_bt.window"),
    (["chunk.window_frames=110"], "chunk.window_frames: 110 (--set): must be a multiple of vqvae.chunk_len (20); "
                                  "nearest valid: 120"),
    (["generate.savgol_order=9"], "generate.savgol_order: 9 (--set): must be less than generate.savgol_window"),
    (["generate.boundary_frames=10"], "generate.boundary_frames: 10 (--set): must be less than half of "
                                      "vqvae.chunk_len (20); nearest valid: 9"),
    (["evaluate.hist_bin_width=0.7"], "evaluate.hist_bin_width: 0.7 (--set): must divide "
                                      "evaluate.hist_max_velocity (59.0) into whole bins"),
])
def test_keys_that_must_agree_are_checked_together(overrides, message):
    with pytest.raises(ParamError) as e:
        P.load_params(None, overrides)
    assert message in str(e.value)


def test_a_key_that_may_be_auto_is_one_rule_and_the_cross_checks_let_auto_through(monkeypatch):
    from g2v import params_schema
    from g2v.paramrules import AutoOr, Int

    for key in ("vqvae.chunk_len", "vqvae.codebook_size", "baseline_bt.stride"):
        monkeypatch.setitem(params_schema.RULES, key, AutoOr(Int(min=1)))
    p = P.load_params(None, ["vqvae.chunk_len=auto", "vqvae.codebook_size=auto", "baseline_bt.stride=auto"])
    assert p["vqvae"]["chunk_len"] == "auto" and p["baseline_bt"]["stride"] == "auto"
    assert P.load_params(None, ["vqvae.codebook_size=64"])["vqvae"]["codebook_size"] == 64
    with pytest.raises(ParamError, match=r"vqvae.codebook_size: 'atuo' \(--set\): .*expected auto or an integer "
                                         r">= 1; nearest valid: 'auto'"):
        P.load_params(None, ["vqvae.codebook_size=atuo"])
    with pytest.raises(ParamError, match=r"vqvae.codebook_size: 0 .*nearest valid: 1"):
        P.load_params(None, ["vqvae.codebook_size=0"])


def test_custom_joint_map_names_canonical_joints():
    P.load_params(None, ["preprocess.custom_joint_map.Head=head", "preprocess.custom_joint_map.Neck1=null"])
    with pytest.raises(ParamError, match=r"'Haed' is not a canonical joint.*nearest valid: 'Head'"):
        P.load_params(None, ["preprocess.custom_joint_map.Haed=head"])


def test_status_reports_the_same_errors_before_anything_is_computed(tmp_path):
    store = tmp_path / "store"
    r = g2v("status", "--params", str(TINY), "--store", str(store), "--set", "generate.decoder=bogus",
            "--set", "vqvae.codebook_size=0")
    assert r.returncode == 2
    assert "generate.decoder: 'bogus' (--set): not one of the choices" in r.stderr
    assert "vqvae.codebook_size: 0 (--set): below the minimum" in r.stderr
    r = g2v("run", "full-pipeline", "--params", str(TINY), "--store", str(store), "--set", "dae.epochs=null")
    assert r.returncode == 2 and "dae.epochs: null" in r.stderr
    assert not store.exists()
