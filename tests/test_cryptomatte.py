"""Cryptomatte: ids against the specification's published examples, the ranking filter on
hand-built buffers, and mattes read back by name from dumps of the default scene."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rendergraph import Executor, Graph
from rendergraph import cryptomatte as cm
from rendergraph.dump import read_dump
from rendergraph.exr import read_exr, read_exr_parts
from rendergraph.render.cryptomatte import Cryptomatte, cryptomatte_from_ids, rank_coverage
from rendergraph.resources import known_resources

# -- ids: the specification's examples (Cryptomatte Specification v1.2.0, "Example code and
# conversions" and "Manifest"), and manifests of the sample images Psyop ships with it
# (sample_images/debug_images/special_chars.exr and multichannel.exr, written by Arnold).


@pytest.mark.parametrize(("name", "utf8", "signed", "unsigned", "as_float"), [
    ("torus", "74 6f 72 75 73", -241404931, 4053562365, -1.54943624832e+30),
    ("равнина", "d1 80 d0 b0 d0 b2 d0 bd d0 b8 d0 bd d0 b0", -1776070370, 2518896926, -1.31926312124e-25),
])
def test_hash_and_float_of_the_specification_examples(name, utf8, signed, unsigned, as_float):
    assert name.encode("utf-8") == bytes.fromhex(utf8.replace(" ", ""))
    h = cm.mm3_hash32(name.encode("utf-8"))
    assert h == unsigned and h - (1 << 32) == signed
    assert math.isclose(float(cm.id_float(name)), as_float, rel_tol=1e-9)


@pytest.mark.parametrize(("name", "hex_id"), [
    ("bunny", "13851a76"), ("default", "42c9679f"), ("bunny_porcelain_mat", "b24b26d4"),  # the spec's text
    ('name containing a "quote"  ', "af8bfa09"), ("name_containing/slash", "b0a04231"),  # special_chars.exr
    ("равнина", "9623511e"), ("name, with, comma", "62fa4db8"),
    ("ball_asset", "79b62f5e"), ("toroidal_asset", "1539c043"),  # multichannel.exr
])
def test_manifest_entries_match_published_manifests(name, hex_id):
    assert cm.manifest([name]) == {name: hex_id}


@pytest.mark.parametrize(("typename", "key"), [
    ("crypto_asset", "28322e9"), ("crypto_material", "bda530a"), ("crypto_object", "f834d0a"),
    ("special_chars", "fbb35e3"),
])
def test_layer_key_is_the_hash_prefix_arnold_writes(typename, key):
    # The spec lets the key be any 7 characters and suggests the hash of the type name;
    # Arnold's sample files use exactly that.
    assert cm.layer_key(typename) == key


def test_hash_of_the_empty_name_and_tail_lengths():
    # MurmurHash3_x86_32 reference values (seed 0): "" -> 0, and 1..3-byte tails.
    assert cm.mm3_hash32(b"") == 0
    assert cm.mm3_hash32(b"a") == 0x3C2569B2
    assert cm.mm3_hash32(b"ab") == 0x9BBFD75F
    assert cm.mm3_hash32(b"abc") == 0xB3DD93FA
    assert cm.mm3_hash32(b"abcd") == 0x43ED676A


def test_exponent_fix_up_makes_every_id_a_normal_float():
    # Rule: a hash whose exponent is 0 or 255 has bit 23 flipped, and only then.
    fixed = 0
    for i in range(20000):
        name = f"n{i}"
        h = cm.mm3_hash32(name.encode())
        bits = cm.id_bits(name)
        f = float(cm.id_float(name))
        assert math.isfinite(f) and abs(f) >= np.finfo(np.float32).tiny  # finite, normal, never 0.0
        if (h >> 23) & 0xFF in (0, 0xFF):
            assert bits == h ^ (1 << 23)
            fixed += 1
        else:
            assert bits == h
    assert fixed > 0  # the loop met the case it tests


def test_channel_names_and_header_attributes():
    assert cm.channel_names("CryptoObject", 4) == [
        "CryptoObject00.R", "CryptoObject00.G", "CryptoObject00.B", "CryptoObject00.A",
        "CryptoObject01.R", "CryptoObject01.G", "CryptoObject01.B", "CryptoObject01.A"]
    attrs = cm.header_attributes("CryptoObject", ["teapot", "ground"])
    key = cm.layer_key("CryptoObject")
    assert attrs[f"cryptomatte/{key}/name"] == "CryptoObject"
    assert attrs[f"cryptomatte/{key}/hash"] == "MurmurHash3_32"
    assert attrs[f"cryptomatte/{key}/conversion"] == "uint32_to_float32"
    assert json.loads(attrs[f"cryptomatte/{key}/manifest"]) == cm.manifest(["teapot", "ground"])
    assert cm.find_layers(attrs) == {"CryptoObject": cm.manifest(["teapot", "ground"])}


# -- the ranking filter ---------------------------------------------------------------------------

NAMES = ("a", "b", "c", "d", "e")
VALUES = np.array([cm.id_bits(n) for n in NAMES], dtype=np.uint32).view(np.float32)


def test_one_pixel_ranks_by_coverage_and_skips_background():
    # 2x2 samples: a, a, b, background -> a 0.5, b 0.25; coverage sums to 3/4.
    ids = np.array([[0, 0], [1, -1]])
    r = rank_coverage(ids, 2, 4, VALUES)
    assert r.shape == (1, 1, 8)
    np.testing.assert_array_equal(r[0, 0], [VALUES[0], 0.5, VALUES[1], 0.25, 0, 0, 0, 0])


def test_ties_go_to_the_smaller_index_and_extra_ids_are_dropped():
    # Four ids, one sample each, two ranks: the two smallest indices are kept.
    ids = np.array([[3, 1], [2, 0]])
    r = rank_coverage(ids, 2, 2, VALUES)
    np.testing.assert_array_equal(r[0, 0], [VALUES[0], 0.25, VALUES[1], 0.25])


def test_factor_one_is_the_id_buffer_itself():
    ids = np.array([[0, -1, 4]])
    r = rank_coverage(ids, 1, 2, VALUES)
    np.testing.assert_array_equal(r[..., 0], [[VALUES[0], 0.0, VALUES[4]]])
    np.testing.assert_array_equal(r[..., 1], [[1.0, 0.0, 1.0]])
    assert not r[..., 2:].any()


def test_all_background_gives_zeros():
    assert not rank_coverage(np.full((4, 4), -1), 4, 6, VALUES).any()


def test_ranking_matches_a_per_pixel_reference():
    rng = np.random.default_rng(3)
    ids = rng.integers(-1, len(NAMES), size=(12, 8))
    f, ranks = 4, 4
    got = rank_coverage(ids, f, ranks, VALUES)
    for i in range(ids.shape[0] // f):
        for j in range(ids.shape[1] // f):
            block = ids[i * f:(i + 1) * f, j * f:(j + 1) * f].ravel()
            counts = sorted(((-int(np.sum(block == k)), k) for k in set(block.tolist()) if k >= 0))[:ranks]
            want = np.zeros(2 * ranks, np.float32)
            for r, (neg, k) in enumerate(counts):
                want[2 * r], want[2 * r + 1] = VALUES[k], -neg / (f * f)
            np.testing.assert_array_equal(got[i, j], want)


def test_ranking_is_chunk_independent(monkeypatch):
    from rendergraph.render import cryptomatte as rc

    rng = np.random.default_rng(5)
    ids = rng.integers(-1, len(NAMES), size=(32, 16))
    whole = rank_coverage(ids, 2, 6, VALUES)
    monkeypatch.setattr(rc, "_CHUNK_SAMPLES", 7)  # one row per chunk
    np.testing.assert_array_equal(rank_coverage(ids, 2, 6, VALUES), whole)


@pytest.mark.parametrize(("ids", "factor", "ranks", "fragment"), [
    (np.zeros((3, 4), int), 2, 6, "not a multiple"),
    (np.zeros((2, 2), int), 2, 3, "even number"),
    (np.full((2, 2), 9), 1, 2, "has no name"),
])
def test_bad_ranking_input(ids, factor, ranks, fragment):
    with pytest.raises(ValueError, match=fragment):
        rank_coverage(ids, factor, ranks, VALUES)


def test_resource_matte_and_exr_round_trip():
    c = cryptomatte_from_ids(np.array([[0, 1], [1, -1]]), ["a", "b"], "CryptoObject", factor=2, ranks=2)
    np.testing.assert_array_equal(c.matte("b"), [[0.5]])
    np.testing.assert_array_equal(c.matte("nobody"), [[0.0]])
    channels, attrs, meta = c.to_exr("cm.")
    assert list(channels) == ["cm.CryptoObject00.R", "cm.CryptoObject00.G", "cm.CryptoObject00.B",
                              "cm.CryptoObject00.A"]
    assert cm.find_layers(attrs) == {"cm.CryptoObject": cm.manifest(["a", "b"])}
    back = Cryptomatte.from_exr(channels, meta)
    np.testing.assert_array_equal(back.ranks.view(np.uint32), c.ranks.view(np.uint32))
    assert back.names == ("a", "b") and back.typename == "CryptoObject"


# -- the pass on the default scene ----------------------------------------------------------------

W, H, SS = 48, 40, 4


def crypto_graph() -> Graph:
    g = Graph("crypto", scene="builtin:teapot")
    g.add("scene", "scene", width=W, height=H, supersample=SS)
    g.add("gb", "gbuffer", {"scene": "scene.scene"})
    g.add("cm", "cryptomatte", {"scene": "scene.scene", "object_id": "gb.object_id",
                                "material_id": "gb.material_id"}, factor=SS)
    g.request("cm.object", "cm.material", "gb.object_id", "gb.mask")
    return g


@pytest.fixture(scope="module")
def crypto_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("crypto")
    r = Executor().run(crypto_graph(), dump_dir=d / "dir", dump_nodes=["cm"])
    Executor().run(crypto_graph(), dump_file=d / "run.exr")
    return r, d


def _fractions(ids: np.ndarray, k: int) -> np.ndarray:
    """Fraction of each display pixel's samples with id ``k`` (``k = None``: any surface)."""
    hit = (ids[..., 0] >= 0) if k is None else (ids[..., 0] == k)
    return hit.reshape(H, SS, W, SS).mean(axis=(1, 3))


def test_every_object_matte_comes_back_by_name_from_the_dump(crypto_run):
    r, d = crypto_run
    image = read_exr(d / "dir" / "cm.exr")
    layers = cm.find_layers(image.attributes)
    assert set(layers) == {"CryptoObject", "CryptoMaterial"}
    names = list(layers["CryptoObject"])
    assert names == ["teapot", "ground"]
    ids = r["gb.object_id"]
    total = np.zeros((H, W), np.float64)
    for k, name in enumerate(names):
        matte = cm.decode_matte(image.channels, "CryptoObject", name)
        # Each matte is the exact fraction of the pixel's 16 samples that object covers.
        np.testing.assert_array_equal(matte, _fractions(ids, k).astype(np.float32))
        assert matte.max() == 1.0
        total += matte
    covered = _fractions(ids, None)
    full = covered == 1.0
    assert full.sum() > 0.5 * full.size and ((covered > 0) & ~full).any()  # the teapot's edges are partial
    np.testing.assert_allclose(total[full], 1.0, rtol=0, atol=1e-6)  # coverage sums to 1 on covered pixels
    np.testing.assert_allclose(total, covered, rtol=0, atol=1e-6)


def test_material_mattes_come_back_by_name(crypto_run):
    r, d = crypto_run
    image = read_exr(d / "dir" / "cm.exr")
    names = list(cm.find_layers(image.attributes)["CryptoMaterial"])
    assert names == ["porcelain", "ground"]
    total = sum(cm.decode_matte(image.channels, "CryptoMaterial", n) for n in names)
    np.testing.assert_allclose(total, _fractions(r["gb.object_id"], None), atol=1e-6)


def test_multi_layer_file_prefixes_the_type_name_and_replays_exactly(crypto_run):
    r, d = crypto_run
    (part,) = [p for p in read_exr_parts(d / "run.exr") if "cm.CryptoObject00.R" in p.channels]
    layers = cm.find_layers(part.attributes)
    assert {"cm.CryptoObject", "cm.CryptoMaterial"} <= set(layers)
    teapot = cm.decode_matte(part.channels, "cm.CryptoObject", "teapot")
    np.testing.assert_array_equal(teapot, r["cm.object"].matte("teapot"))
    specs, values, _ = read_dump(d / "run.exr", known_resources(), node="cm")
    assert specs["object"].name == "cryptomatte"
    np.testing.assert_array_equal(values["object"].ranks.view(np.uint32), r["cm.object"].ranks.view(np.uint32))
    assert values["material"].names == ("porcelain", "ground")


def test_material_output_needs_its_input():
    g = Graph("crypto", scene="builtin:teapot")
    g.add("scene", "scene", width=8, height=8)
    g.add("gb", "gbuffer", {"scene": "scene.scene"})
    g.add("cm", "cryptomatte", {"scene": "scene.scene", "object_id": "gb.object_id"})
    g.request("cm.material")
    with pytest.raises(Exception, match="material_id"):
        Executor().run(g)


def test_factor_must_divide_the_ids():
    g = Graph("crypto", scene="builtin:teapot")
    g.add("scene", "scene", width=9, height=9)
    g.add("gb", "gbuffer", {"scene": "scene.scene"})
    g.add("cm", "cryptomatte", {"scene": "scene.scene", "object_id": "gb.object_id"}, factor=2)
    g.request("cm.object")
    with pytest.raises(Exception, match="not a multiple of factor 2"):
        Executor().run(g)
