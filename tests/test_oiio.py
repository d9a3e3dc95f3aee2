"""Dumps read by OpenImageIO give what rendergraph reads: channel names, types, statistics,
pixels, camera attributes and Cryptomatte mattes.  Skipped without the ``openimageio``
package (a test extra)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rendergraph import Executor, Graph
from rendergraph import cryptomatte as cm
from rendergraph.cli.inspect import channel_stats
from rendergraph.cli.main import main
from rendergraph.exr import read_exr, read_exr_parts

oiio = pytest.importorskip("OpenImageIO")

GRAPHS = Path(__file__).parent.parent / "graphs"
SETS = ["scene.width=32", "scene.height=24", "sun_map.resolution=64"]


def crypto_nodes(g: Graph) -> Graph:
    g.add("cm", "cryptomatte", {"scene": "scene.scene", "object_id": "gb.object_id",
                                "material_id": "gb.material_id"}, factor=2)
    g.nodes["scene"].params["supersample"] = 2
    g.request("cm.object", "cm.material", "gb.object_id", "gb.material_id")
    return g


@pytest.fixture(scope="module")
def dumps(tmp_path_factory):
    d = tmp_path_factory.mktemp("oiio")
    g = Graph.load(GRAPHS / "deferred.json")
    Executor().run(g, overrides=SETS, dump_dir=d / "dir",
                   outputs=["tm.image", "gb.object_id", "gb.material_id", "gb.uv"])
    Executor().run(crypto_nodes(Graph.load(GRAPHS / "phong.json")), overrides=SETS[:2], dump_dir=d / "crypto",
                   dump_nodes=["cm"])
    Executor().run(g, overrides=SETS, dump_file=d / "run.exr", outputs=["tm.image", "gb.object_id"])
    assert main(["run", str(GRAPHS / "phong.json"), "-q", "-o", str(d / "teapot.exr"), "--set", SETS[0],
                 "--set", SETS[1]]) == 0
    return d


def _subimages(path: Path) -> list:
    """Every subimage (EXR part) of ``path`` as a read ImageBuf."""
    count = oiio.ImageBuf(str(path)).nsubimages
    out = []
    for i in range(count):
        buf = oiio.ImageBuf(str(path), i, 0)
        assert buf.read(subimage=i, miplevel=0, force=True), buf.geterror()
        out.append(buf)
    return out


def _files(d: Path) -> list[Path]:
    return sorted([*(d / "dir").glob("*.exr"), *(d / "crypto").glob("*.exr"), d / "run.exr", d / "teapot.exr"])


def test_every_dump_has_our_channel_names_and_types(dumps):
    for path in _files(dumps):
        parts = read_exr_parts(path)
        bufs = _subimages(path)
        assert len(bufs) == len(parts), path
        for part, buf in zip(parts, bufs):
            spec = buf.spec()
            formats = spec.channelformats or [spec.format] * spec.nchannels
            got = {n: str(f) for n, f in zip(spec.channelnames, formats)}
            want = {n: {"float16": "half", "float32": "float"}[str(d)] for n, d in part.dtypes.items()}
            assert got == want, path
            assert (spec.height, spec.width) == part.shape


def test_every_channel_has_the_statistics_inspect_prints(dumps):
    # inspect's min/max/mean over finite values and NaN/inf counts == OIIO's computePixelStats.
    for path in _files(dumps):
        for part, buf in zip(read_exr_parts(path), _subimages(path)):
            stats = oiio.ImageBufAlgo.computePixelStats(buf)
            names = list(buf.spec().channelnames)
            for s in channel_stats(part):
                i = names.index(s.name)
                assert (stats.nancount[i], stats.infcount[i], stats.finitecount[i]) == (
                    s.nan, s.posinf + s.neginf, s.finite), (path, s.name)
                if s.finite:
                    assert (stats.min[i], stats.max[i]) == (s.min, s.max), (path, s.name)
                    assert stats.avg[i] == pytest.approx(s.mean, rel=1e-6, abs=1e-9), (path, s.name)


def test_ids_read_the_same_through_oiio(dumps):
    # The old UINT dumps read in OIIO as 0..1 with the background wrapped; float ids do not.
    ours = read_exr(dumps / "dir" / "gb.exr").channels["object_id.Y"]
    buf = oiio.ImageBuf(str(dumps / "dir" / "gb.exr"))
    px = buf.get_pixels(oiio.FLOAT)
    theirs = px[..., list(buf.spec().channelnames).index("object_id.Y")]
    np.testing.assert_array_equal(theirs, ours)
    assert theirs.min() == -1.0 and theirs.max() == 1.0 and set(np.unique(theirs)) == {-1.0, 0.0, 1.0}


def test_pixels_agree_bit_for_bit(dumps):
    for path in _files(dumps):
        for part, buf in zip(read_exr_parts(path), _subimages(path)):
            px = buf.get_pixels(oiio.FLOAT)
            names = list(buf.spec().channelnames)
            for name, a in part.channels.items():
                theirs = px[..., names.index(name)]
                np.testing.assert_array_equal(theirs.view(np.uint32), a.astype(np.float32).view(np.uint32),
                                              err_msg=f"{path} {name}")


def test_single_image_exr_is_plain_rgb_for_a_viewer(dumps):
    buf = oiio.ImageBuf(str(dumps / "teapot.exr"))
    spec = buf.spec()
    assert spec.channelnames == ("R", "G", "B") and str(spec.format) == "float"
    assert buf.get_pixels(oiio.FLOAT).max() > 0.5  # the lit teapot, not the 8-bit codes read as black


def test_camera_and_header_attributes_read_through_oiio(dumps):
    path = dumps / "dir" / "gb.exr"
    ours = read_exr(path)
    spec = oiio.ImageBuf(str(path)).spec()
    for name in ("worldToCamera", "worldToNDC"):
        np.testing.assert_array_equal(np.array(spec.getattribute(name), np.float32).reshape(4, 4),
                                      ours.attributes[name])
    assert spec.getattribute("screenWindowWidth") == pytest.approx(ours.attributes["screenWindowWidth"])
    assert spec.getattribute("rendergraph/node") == "gb"
    assert spec.getattribute("rendergraph/near") == pytest.approx(ours.header["near"])
    assert json.loads(spec.getattribute("rendergraph/ports")) == json.loads(ours.header["ports"])


def test_multi_layer_file_parts_through_oiio(dumps):
    bufs = _subimages(dumps / "run.exr")
    assert [b.spec().getattribute("oiio:subimagename") for b in bufs] == ["main", "sun_map.map"]
    assert "gb.normal.X" in bufs[0].spec().channelnames and bufs[1].spec().channelnames == ("sun_map.map.depth.Z",)


def test_cryptomatte_mattes_through_oiio(dumps):
    path = dumps / "crypto" / "cm.exr"
    buf = oiio.ImageBuf(str(path))
    spec = buf.spec()
    attrs = {a.name: a.value for a in spec.extra_attribs if a.name.startswith("cryptomatte/")}
    layers = cm.find_layers(attrs)
    assert set(layers) == {"CryptoObject", "CryptoMaterial"}
    px = buf.get_pixels(oiio.FLOAT)
    channels = {n: px[..., i] for i, n in enumerate(spec.channelnames)}
    ours = read_exr(path).channels
    for typename, names in layers.items():
        assert names == cm.manifest(names)
        for name in names:
            np.testing.assert_array_equal(cm.decode_matte(channels, typename, name),
                                          cm.decode_matte(ours, typename, name))
        total = sum(cm.decode_matte(channels, typename, n) for n in names)
        assert total.max() == pytest.approx(1.0) and total.min() >= 0.0
