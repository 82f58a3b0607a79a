"""Labelled-cloud files: PLY and NPZ round trips, PCD reading (files written by the test's own PCD
writer and LZF compressor), Open3D reading our PLY, and every malformed input named in the error."""

from __future__ import annotations

import struct
import zipfile

import numpy as np
import pytest

from cobotsafe.human import LabelledCloud, read_cloud, read_npz, read_pcd, read_ply, write_cloud, write_npz, write_ply
from cobotsafe.human.cloud_io import lzf_decompress
from cobotsafe.regions import region_names

from human_reference import lzf_compress, write_pcd


def make_cloud(rng, n=500, velocities=True, index=False):
    pts = rng.normal(size=(n, 3)) * np.array([0.3, 0.2, 0.8]) + [1.0, 0.0, 0.9]
    pts[0] = [1e-300, -0.0, 123456.789012345678]          # awkward but finite values survive exactly
    labels = rng.integers(0, 12, n)
    vel = rng.normal(size=(n, 3)) if velocities else None
    return LabelledCloud(pts, labels, region_names(), vel, np.arange(n) * 3 if index else None)


def same(a: LabelledCloud, b: LabelledCloud, velocities=True):
    assert a.points.dtype == np.float64 and np.array_equal(a.points, b.points)
    assert np.array_equal(a.labels, b.labels) and a.regions == b.regions
    if velocities:
        assert (a.velocities is None) == (b.velocities is None)
        if a.velocities is not None:
            assert np.array_equal(a.velocities, b.velocities)


@pytest.mark.parametrize("binary", [True, False])
@pytest.mark.parametrize("velocities", [True, False])
def test_ply_round_trip(tmp_path, rng, binary, velocities):
    cloud = make_cloud(rng, velocities=velocities)
    path = tmp_path / "c.ply"
    write_ply(path, cloud, binary=binary)
    same(read_ply(path), cloud)
    same(read_cloud(path), cloud)


def test_ply_with_a_custom_region_list_and_empty(tmp_path, rng):
    regions = ("hand", "face", "lower_arm")
    cloud = LabelledCloud(rng.normal(size=(20, 3)), rng.integers(0, 3, 20), regions)
    write_ply(tmp_path / "r.ply", cloud)
    back = read_ply(tmp_path / "r.ply")
    assert back.regions == regions and np.array_equal(back.labels, cloud.labels)
    empty = LabelledCloud(np.zeros((0, 3)), np.zeros(0, dtype=int))
    for binary in (True, False):
        write_ply(tmp_path / "e.ply", empty, binary=binary)
        assert len(read_ply(tmp_path / "e.ply")) == 0


def test_open3d_reads_our_ply(tmp_path, rng):
    o3d = pytest.importorskip("open3d")
    cloud = make_cloud(rng, velocities=False)
    write_ply(tmp_path / "c.ply", cloud)
    pc = o3d.t.io.read_point_cloud(str(tmp_path / "c.ply"))
    assert np.array_equal(pc.point.positions.numpy().astype(np.float64), cloud.points)


def test_ply_from_another_writer(tmp_path):
    # a hand-written big-endian binary PLY with float coordinates, a uchar label, an extra property and
    # a face element with a list property after the vertices
    head = ("ply\nformat binary_big_endian 1.0\ncomment from elsewhere\nelement vertex 3\nproperty float x\n"
            "property float y\nproperty float z\nproperty uchar intensity\nproperty uchar label\nelement face 1\n"
            "property list uchar int vertex_indices\nend_header\n").encode()
    rows = b"".join(struct.pack(">fffBB", x, y, z, 7, lab) for x, y, z, lab in
                    [(0.5, 1.0, 1.5, 0), (1.0, 2.0, 3.0, 9), (-0.25, 0.0, 0.125, 11)])
    face = struct.pack(">Biii", 3, 0, 1, 2)
    (tmp_path / "o.ply").write_bytes(head + rows + face)
    c = read_ply(tmp_path / "o.ply")
    assert np.array_equal(c.points, [[0.5, 1.0, 1.5], [1.0, 2.0, 3.0], [-0.25, 0.0, 0.125]])
    assert c.names.tolist() == ["skull_forehead", "hand", "lower_leg"] and c.velocities is None


def _ascii_ply(rows, n=None, props="x y z label", extra_header=""):
    n = len(rows) if n is None else n
    head = ["ply", "format ascii 1.0", f"element vertex {n}"] + [f"property {'int' if p == 'label' else 'double'} {p}"
                                                                for p in props.split()]
    return "\n".join(head + ([extra_header] if extra_header else []) + ["end_header"] + rows) + "\n"


BAD_PLY_TEXT = [
    (_ascii_ply(["0 0 0 1", "0 0 1", "0 1 0 2"]), r"line 10: vertex 1 has 3 values: expected 4"),
    (_ascii_ply(["0 0 0 1", "0 0 nan 2"]), r"vertex 1 \(line 10\) has non-finite coordinates \[0.0, 0.0, nan\]"),
    (_ascii_ply(["0 0 0 1", "0 0 1 12"]), r"vertex 1 \(line 10\) has label 12, outside the region table \(0..11"),
    (_ascii_ply(["0 0 0 1", "0 0 1 -1"]), r"vertex 1 \(line 10\) has label -1"),
    (_ascii_ply(["0 0 0 1", "0 zero 1 2"]), r"line 10: vertex 1 property 'y' = 'zero': expected a number"),
    (_ascii_ply(["0 0 0 1", "0 0 1 2.5"]), r"line 10: vertex 1 property 'label' = '2.5': expected an integer"),
    (_ascii_ply(["0 0 0 1"], n=3), r"element 'vertex' declares 3 rows but the file ends after 1 \(truncated\)"),
    (_ascii_ply(["0 0 0 1", "0 0 0 2", "0 0 0 3"], n=2), r"line 11: data after the last declared element"),
    (_ascii_ply(["0 0 0"], props="x y z"), r"line 3: the vertex element has no property 'label'"),
    (_ascii_ply(["0 0 0 1"], extra_header="comment cobotsafe_regions hand elbow"),
     r"unknown region name 'elbow' \(region code 1\)"),
    (_ascii_ply(["0 0 0 1"]).replace("format ascii 1.0", "format ascii 2.0"), r"line 2: 'format ascii 2.0'"),
    (_ascii_ply(["0 0 0 1"]).replace("end_header\n", ""), r"no 'end_header' line"),
    (_ascii_ply(["0 0 0 1"]).replace("property int label", "property float label"),
     r"line 7: vertex property 'label' is a float type"),
    (_ascii_ply(["0 0 0 1"]).replace("property double z", "property quad z"), r"line 6: 'property quad z'"),
    ("plx\n", r"not a PLY file"),
]


@pytest.mark.parametrize("text, message", BAD_PLY_TEXT)
def test_malformed_ascii_ply(tmp_path, text, message):
    path = tmp_path / "bad.ply"
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as err:
        read_ply(path)
    assert str(path) in str(err.value)


def test_malformed_binary_ply(tmp_path, rng):
    cloud = make_cloud(rng, n=50)
    path = tmp_path / "c.ply"
    write_ply(path, cloud)
    data = path.read_bytes()
    (tmp_path / "t.ply").write_bytes(data[:-5])
    with pytest.raises(ValueError, match=r"t.ply: element 'vertex' needs 2600 bytes \(50 rows of 52\) .* has 2595 left \(truncated\)"):
        read_ply(tmp_path / "t.ply")
    (tmp_path / "x.ply").write_bytes(data + b"\0" * 52)
    with pytest.raises(ValueError, match=r"x.ply: 52 bytes after the last declared element"):
        read_ply(tmp_path / "x.ply")
    bad = cloud.points.copy()
    bad[17, 1] = np.inf
    raw = bytearray(data)
    start = len(data) - 50 * 52                          # records: x y z vx vy vz (double), label (int)
    raw[start + 17 * 52 + 8: start + 17 * 52 + 16] = struct.pack("<d", np.inf)
    (tmp_path / "n.ply").write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=r"n.ply: vertex 17 has non-finite coordinates"):
        read_ply(tmp_path / "n.ply")
    raw = bytearray(data)
    raw[start + 3 * 52 + 48: start + 3 * 52 + 52] = struct.pack("<i", 40)
    (tmp_path / "l.ply").write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=r"l.ply: vertex 3 has label 40, outside the region table"):
        read_ply(tmp_path / "l.ply")
    with pytest.raises(ValueError, match="does not exist"):
        read_ply(tmp_path / "missing.ply")


def test_npz_round_trip_and_errors(tmp_path, rng):
    cloud = make_cloud(rng, index=True)
    path = tmp_path / "c.npz"
    write_npz(path, cloud)
    back = read_npz(path)
    same(back, cloud)
    assert np.array_equal(back.index, cloud.index)
    write_cloud(tmp_path / "d.npz", cloud)
    same(read_cloud(tmp_path / "d.npz"), cloud)
    data = path.read_bytes()
    (tmp_path / "t.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"t.npz: not a readable NPZ archive"):
        read_npz(tmp_path / "t.npz")
    np.savez(tmp_path / "m.npz", points=cloud.points)
    with pytest.raises(ValueError, match=r"m.npz: the archive has no array 'labels'"):
        read_npz(tmp_path / "m.npz")
    np.savez(tmp_path / "e.npz", points=cloud.points, labels=cloud.labels, colours=cloud.points)
    with pytest.raises(ValueError, match=r"e.npz: unexpected array\(s\) colours"):
        read_npz(tmp_path / "e.npz")
    pts = cloud.points.copy()
    pts[42, 2] = np.nan
    np.savez(tmp_path / "n.npz", points=pts, labels=cloud.labels)
    with pytest.raises(ValueError, match=r"n.npz: point 42 has non-finite coordinates"):
        read_npz(tmp_path / "n.npz")
    np.savez(tmp_path / "s.npz", points=cloud.points[:, :2], labels=cloud.labels)
    with pytest.raises(ValueError, match=r"s.npz: points have shape \(500, 2\): expected \(N, 3\)"):
        read_npz(tmp_path / "s.npz")
    np.savez(tmp_path / "l.npz", points=cloud.points, labels=cloud.labels[:-1])
    with pytest.raises(ValueError, match=r"l.npz: labels have shape \(499,\): expected \(500,\)"):
        read_npz(tmp_path / "l.npz")
    np.savez(tmp_path / "r.npz", points=cloud.points, labels=cloud.labels, regions=np.array(["hand", "paw"]))
    with pytest.raises(ValueError, match=r"r.npz: unknown region name 'paw'"):
        read_npz(tmp_path / "r.npz")
    np.save(tmp_path / "a.npy", cloud.points)
    (tmp_path / "a.npz").write_bytes((tmp_path / "a.npy").read_bytes())
    with pytest.raises(ValueError, match=r"a.npz: a single .npy array"):
        read_npz(tmp_path / "a.npz")
    # a member whose compressed data is damaged (the zip directory intact)
    np.savez_compressed(tmp_path / "z.npz", points=cloud.points, labels=cloud.labels)
    raw = bytearray((tmp_path / "z.npz").read_bytes())
    with zipfile.ZipFile(tmp_path / "z.npz") as zf:
        info = zf.getinfo("points.npy")
    at = info.header_offset + 30 + len(info.filename) + len(info.extra) + 100
    raw[at:at + 64] = bytes(64)
    (tmp_path / "z.npz").write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=r"z.npz: array 'points' could not be read"):
        read_npz(tmp_path / "z.npz")


@pytest.mark.parametrize("mode", ["ascii", "binary", "binary_compressed"])
def test_pcd_reading(tmp_path, rng, mode):
    cloud = make_cloud(rng, n=300, velocities=False)
    path = tmp_path / "c.pcd"
    write_pcd(path, cloud.points, cloud.labels, mode, regions=cloud.regions)
    same(read_pcd(path), cloud, velocities=False)
    same(read_cloud(path), cloud, velocities=False)


def test_lzf_round_trip_with_back_references(rng):
    data = bytes(rng.integers(0, 4, 5000, dtype=np.uint8)) + b"abc" * 400 + bytes(300)
    comp = lzf_compress(data)
    assert len(comp) < len(data) // 2            # back references were used
    assert lzf_decompress(comp, len(data)) == data
    with pytest.raises(ValueError, match="corrupt LZF data|decompress to"):
        lzf_decompress(comp[:-3], len(data))
    with pytest.raises(ValueError, match="corrupt LZF data|decompress to"):
        lzf_decompress(b"\xe0\xff\x00", 10)


def test_pcd_nan_points(tmp_path, rng):
    cloud = make_cloud(rng, n=40, velocities=False)
    pts = cloud.points.copy()
    pts[[5, 17]] = np.nan                       # PCL's "no return" pixels of an organised cloud
    for mode in ("ascii", "binary"):
        path = tmp_path / f"n_{mode}.pcd"
        write_pcd(path, pts, cloud.labels, mode)
        line = r" \(line 17\)" if mode == "ascii" else ""
        with pytest.raises(ValueError, match=rf"n_{mode}.pcd: point 5{line} has non-finite coordinates"):
            read_pcd(path)
        kept = read_pcd(path, invalid="drop")
        assert len(kept) == 38 and 5 not in kept.index and 17 not in kept.index
        assert np.array_equal(kept.points, pts[kept.index]) and np.array_equal(kept.labels, cloud.labels[kept.index])


def test_malformed_pcd(tmp_path, rng):
    cloud = make_cloud(rng, n=30, velocities=False)
    good = tmp_path / "g.pcd"
    write_pcd(good, cloud.points, cloud.labels, "binary")
    data = good.read_bytes()
    (tmp_path / "t.pcd").write_bytes(data[:-10])
    with pytest.raises(ValueError, match=r"t.pcd: binary data of 30 points needs 960 bytes .* found 950 \(truncated\)"):
        read_pcd(tmp_path / "t.pcd")
    (tmp_path / "x.pcd").write_bytes(data + b"\0" * 36)    # 32-byte records: 36 bytes is more than one
    with pytest.raises(ValueError, match="36 bytes after the 30 declared points"):
        read_pcd(tmp_path / "x.pcd")
    text = data.split(b"DATA")[0].decode()
    (tmp_path / "h.pcd").write_text(text.replace("SIZE 8 8 8 4 4", "SIZE 8 8 8 4") + "DATA binary\n")
    with pytest.raises(ValueError, match=r"h.pcd line \d+: SIZE has 4 entries: expected 5"):
        read_pcd(tmp_path / "h.pcd")
    (tmp_path / "p.pcd").write_text(text.replace("POINTS 30", "POINTS 31") + "DATA binary\n")
    with pytest.raises(ValueError, match="POINTS = 31 but WIDTH x HEIGHT = 30 x 1"):
        read_pcd(tmp_path / "p.pcd")
    (tmp_path / "d.pcd").write_text(text)
    with pytest.raises(ValueError, match="ends without a DATA line"):
        read_pcd(tmp_path / "d.pcd")
    (tmp_path / "f.pcd").write_text(text.replace("label", "intensity") + "DATA ascii\n")
    with pytest.raises(ValueError, match=r"no field 'label'"):
        read_pcd(tmp_path / "f.pcd")
    write_pcd(tmp_path / "a.pcd", cloud.points, cloud.labels, "ascii")
    lines = (tmp_path / "a.pcd").read_text().splitlines()
    lines[14] = " ".join(lines[14].split()[:-1])
    (tmp_path / "b.pcd").write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=r"b.pcd line 15: point 3 has 4 values: expected 5"):
        read_pcd(tmp_path / "b.pcd")
    lab = cloud.labels.copy()
    lab[4] = 99
    write_pcd(tmp_path / "l.pcd", cloud.points, lab, "binary_compressed")
    with pytest.raises(ValueError, match=r"l.pcd: point 4 has label 99, outside the region table"):
        read_pcd(tmp_path / "l.pcd")
    comp = (tmp_path / "l.pcd").read_bytes()
    (tmp_path / "c.pcd").write_bytes(comp[:-4])
    with pytest.raises(ValueError, match=r"c.pcd: binary_compressed data holds \d+ bytes: the header says \d+ \(truncated\)"):
        read_pcd(tmp_path / "c.pcd")
    with pytest.raises(ValueError, match="invalid = 'skip'"):
        read_pcd(good, invalid="skip")


def test_cloud_checks():
    with pytest.raises(ValueError, match=r"cloud: point 1 has non-finite coordinates"):
        LabelledCloud(np.array([[0, 0, 0], [np.nan, 0, 0]]), [0, 1])
    with pytest.raises(ValueError, match=r"cloud: point 0 has label 12, outside the region table"):
        LabelledCloud(np.zeros((1, 3)), [12])
    with pytest.raises(ValueError, match=r"labels have dtype bool"):
        LabelledCloud(np.zeros((1, 3)), np.array([True]))
    with pytest.raises(ValueError, match=r"region name 'hand' appears twice"):
        LabelledCloud(np.zeros((1, 3)), [0], ("hand", "hand"))
    with pytest.raises(ValueError, match=r"velocities have shape \(2, 3\): expected \(1, 3\)"):
        LabelledCloud(np.zeros((1, 3)), [0], velocities=np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"unknown extension '.xyz'"):
        read_cloud("a.xyz")
