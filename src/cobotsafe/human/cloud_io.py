"""Labelled clouds in files: PLY (read/write, with a `label` field), NPZ (read/write), PCD (read).

    write_ply("person.ply", cloud); cloud = read_ply("person.ply")
    write_npz("person.npz", cloud); cloud = read_npz("person.npz")
    cloud = read_pcd("scan.pcd")                     # PCL's PointXYZL layout (fields x y z label)
    cloud = read_cloud(path); write_cloud(path, cloud)   # by extension

Units: positions [m], velocities [m/s]. Labels are integer region codes; the region list they index
is stored in the file (PLY: a `comment cobotsafe_regions ...` header line; NPZ: the `regions`
array; PCD: a `# cobotsafe_regions ...` header comment) and defaults to the 12 standard regions.
Every problem raises ValueError naming the file and the line, vertex or byte offset: a file is read
whole or not at all (nothing is dropped silently; see docs/human.md §6 for the formats and checks).
"""

from __future__ import annotations

import math
import os
import re
import struct
import tokenize
import zipfile
import zlib
from pathlib import Path
from typing import List, Optional, Sequence, Tuple, Union

import numpy as np

from ..regions import region_names
from .cloud import LabelledCloud, checked_cloud

PathLike = Union[str, os.PathLike]
REGIONS_TAG = "cobotsafe_regions"
_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
_PLY_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
_NPZ_KEYS = ("points", "labels", "regions", "velocities", "index")


def _read_bytes(path: PathLike, what: str) -> bytes:
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} file {path} does not exist")
    try:
        return path.read_bytes()
    except OSError as exc:
        raise ValueError(f"{path}: could not be read: {exc}") from None


def _regions_from_comment(text: str, source: str, line: int) -> Tuple[str, ...]:
    names = tuple(text.split())
    if not names:
        raise ValueError(f"{source} line {line}: '{REGIONS_TAG}' lists no region names")
    return names


# ---------------------------------------------------------------------------------------------
# PLY
# ---------------------------------------------------------------------------------------------
def write_ply(path: PathLike, cloud: LabelledCloud, *, binary: bool = True) -> None:
    """Write `cloud` as PLY: vertex properties x y z [m] (double), vx vy vz [m/s] when the cloud has
    velocities, and label (int, the region code); the region list as a header comment."""
    if not isinstance(cloud, LabelledCloud):
        raise ValueError(f"cloud is a {type(cloud).__name__}: expected a LabelledCloud")
    cols = [("x", "f8"), ("y", "f8"), ("z", "f8")]
    if cloud.velocities is not None:
        cols += [("vx", "f8"), ("vy", "f8"), ("vz", "f8")]
    cols.append(("label", "i4"))
    names = {"f8": "double", "i4": "int"}
    head = ["ply", f"format {'binary_little_endian' if binary else 'ascii'} 1.0",
            "comment cobotsafe labelled human cloud: x y z [m], vx vy vz [m/s], label = region code",
            f"comment {REGIONS_TAG} {' '.join(cloud.regions)}",
            f"element vertex {len(cloud)}"]
    head += [f"property {names[t]} {n}" for n, t in cols]
    head.append("end_header")
    header = ("\n".join(head) + "\n").encode("ascii")
    if binary:
        rec = np.empty(len(cloud), dtype=np.dtype([(n, "<" + t) for n, t in cols]))
        rec["x"], rec["y"], rec["z"] = cloud.points.T
        if cloud.velocities is not None:
            rec["vx"], rec["vy"], rec["vz"] = cloud.velocities.T
        rec["label"] = cloud.labels
        body = rec.tobytes()
    else:
        # repr of a float64 round-trips exactly
        rows = []
        vel = cloud.velocities
        for i in range(len(cloud)):
            vals = [repr(float(x)) for x in cloud.points[i]]
            if vel is not None:
                vals += [repr(float(x)) for x in vel[i]]
            vals.append(str(int(cloud.labels[i])))
            rows.append(" ".join(vals))
        body = ("\n".join(rows) + ("\n" if rows else "")).encode("ascii")
    Path(path).write_bytes(header + body)


def _ply_header(data: bytes, source: str):
    """(format, elements [(name, count, props, line)], regions or None, body offset, header line count)."""
    if not data.startswith(b"ply"):
        raise ValueError(f"{source}: not a PLY file (it does not start with 'ply')")
    m = re.search(rb"(^|\n)end_header[ \t]*(\r?\n|$)", data)
    if m is None:
        raise ValueError(f"{source}: the PLY header has no 'end_header' line (truncated or not a PLY file)")
    try:
        text = data[:m.start()].decode("ascii")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{source}: the PLY header is not ASCII text (byte {exc.start})") from None
    lines = text.replace("\r\n", "\n").split("\n")
    fmt, elements, regions = None, [], None
    for number, line in enumerate(lines, start=1):
        words = line.split()
        if number == 1:
            if words != ["ply"]:
                raise ValueError(f"{source} line 1: {line!r}: expected 'ply'")
            continue
        if not words:
            continue
        key = words[0]
        if key == "format":
            if len(words) != 3 or words[1] not in _PLY_FORMATS or words[2] != "1.0":
                raise ValueError(f"{source} line {number}: {line!r}: expected 'format ascii|binary_little_endian|"
                                 f"binary_big_endian 1.0'")
            fmt = words[1]
        elif key in ("comment", "obj_info"):
            if key == "comment" and len(words) > 1 and words[1] == REGIONS_TAG:
                regions = _regions_from_comment(line.split(REGIONS_TAG, 1)[1], source, number)
        elif key == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise ValueError(f"{source} line {number}: {line!r}: expected 'element <name> <count>'")
            elements.append((words[1], int(words[2]), [], number))
        elif key == "property":
            if not elements:
                raise ValueError(f"{source} line {number}: a property before any element")
            props = elements[-1][2]
            if len(words) == 3 and words[1] in _PLY_TYPES:
                props.append((words[2], _PLY_TYPES[words[1]], None, number))
            elif len(words) == 5 and words[1] == "list" and words[2] in _PLY_TYPES and words[3] in _PLY_TYPES:
                if _PLY_TYPES[words[2]][0] == "f":
                    raise ValueError(f"{source} line {number}: list count type {words[2]!r}: expected an integer type")
                props.append((words[4], _PLY_TYPES[words[3]], _PLY_TYPES[words[2]], number))
            else:
                raise ValueError(f"{source} line {number}: {line!r}: expected 'property <type> <name>' or 'property "
                                 f"list <count type> <type> <name>' with types among {', '.join(sorted(_PLY_TYPES))}")
            if [p[0] for p in props].count(props[-1][0]) > 1:
                raise ValueError(f"{source} line {number}: property {props[-1][0]!r} appears twice in element "
                                 f"{elements[-1][0]!r}")
        else:
            raise ValueError(f"{source} line {number}: {line!r}: unknown PLY header keyword {key!r}")
    if fmt is None:
        raise ValueError(f"{source}: the PLY header has no 'format' line")
    return fmt, elements, regions, m.end(), data[:m.end()].count(b"\n")


def read_ply(path: PathLike, *, known: Optional[Sequence[str]] = None) -> LabelledCloud:
    """A labelled cloud from a PLY file (ascii or binary) whose vertex element has x y z and label
    (vx vy vz optional; other properties and elements are read and not used)."""
    source = str(path)
    data = _read_bytes(path, "PLY")
    fmt, elements, regions, offset, header_lines = _ply_header(data, source)
    vertex = [e for e in elements if e[0] == "vertex"]
    if len(vertex) != 1:
        raise ValueError(f"{source}: {len(vertex)} 'vertex' elements in the header: expected one")
    _, n, props, vline = vertex[0]
    names = [p[0] for p in props]
    for req in ("x", "y", "z", "label"):
        if req not in names:
            raise ValueError(f"{source} line {vline}: the vertex element has no property {req!r} (properties: "
                             f"{', '.join(names) or 'none'}): expected x y z label")
    for p in props:
        if p[2] is not None and p[0] in ("x", "y", "z", "label", "vx", "vy", "vz"):
            raise ValueError(f"{source} line {p[3]}: vertex property {p[0]!r} is a list: expected a scalar")
        if p[0] == "label" and p[1][0] == "f":
            raise ValueError(f"{source} line {p[3]}: vertex property 'label' is a float type: expected an integer type")
    has_vel = [v in names for v in ("vx", "vy", "vz")]
    if any(has_vel) and not all(has_vel):
        raise ValueError(f"{source} line {vline}: the vertex element has only some of vx vy vz: expected all or none")
    columns, first_line = (_ply_ascii if fmt == "ascii" else _ply_binary)(
        data, offset, elements, _PLY_FORMATS[fmt], source, header_lines)
    col = columns["vertex"]
    pts = np.stack([col["x"], col["y"], col["z"]], axis=1)
    vel = np.stack([col["vx"], col["vy"], col["vz"]], axis=1) if all(has_vel) else None
    line0 = first_line.get("vertex")
    row = (lambda i: f"vertex {i} (line {line0 + i})") if line0 is not None else (lambda i: f"vertex {i}")
    return checked_cloud(pts, col["label"], regions or region_names(), vel, source=source, known=known, row=row)


def _ply_ascii(data: bytes, offset: int, elements, _endian, source: str, header_lines: int):
    try:
        text = data[offset:].decode("ascii")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{source}: byte {offset + exc.start} after the header is not ASCII in an ascii PLY") from None
    lines = text.replace("\r\n", "\n").split("\n")
    while lines and not lines[-1].strip():
        lines.pop()
    base = header_lines + 1   # line number of the first data line
    at = 0                    # index into lines
    columns, first_line = {}, {}
    for name, count, props, _ in elements:
        first_line[name] = base + at
        rows = lines[at:at + count]
        if len(rows) < count:
            raise ValueError(f"{source}: element {name!r} declares {count} rows but the file ends after {len(rows)} "
                             f"(truncated)")
        tokens = [r.split() for r in rows]
        if all(p[2] is None for p in props):
            width = len(props)
            for i, tok in enumerate(tokens):
                if len(tok) != width:
                    raise ValueError(f"{source} line {base + at + i}: {name} {i} has {len(tok)} values: expected "
                                     f"{width} ({' '.join(p[0] for p in props)})")
            columns[name] = {pname: _parse_tokens([t[j] for t in tokens], ptype, source, base + at, name, pname)
                             for j, (pname, ptype, _, _) in enumerate(props)}
        else:
            for i, tok in enumerate(tokens):
                k = 0
                for pname, _ptype, ctype, _ in props:
                    if ctype is None:
                        k += 1
                        continue
                    if k >= len(tok) or not tok[k].isdigit():
                        raise ValueError(f"{source} line {base + at + i}: {name} {i}: list {pname!r} has no valid count")
                    k += 1 + int(tok[k])
                if k != len(tok):
                    raise ValueError(f"{source} line {base + at + i}: {name} {i} has {len(tok)} values: expected {k} "
                                     f"from its properties")
        at += count
    if at < len(lines):
        raise ValueError(f"{source} line {base + at}: data after the last declared element (the header declares "
                         f"fewer rows than the file holds)")
    return columns, first_line


def _parse_tokens(raw: List[str], ptype: str, source: str, line0: int, element: str, prop: str) -> np.ndarray:
    # "1_0" is a Python literal (10), not a number of the file formats: refused, not read as 10
    if not any("_" in t for t in raw):
        if ptype[0] == "f":
            try:
                return np.array(raw, dtype=np.float64)
            except ValueError:
                pass
        else:
            try:
                return np.array([int(t) for t in raw], dtype=np.int64)
            except (ValueError, OverflowError):   # OverflowError: an integer beyond int64
                pass
    for i, t in enumerate(raw):  # name the first bad token
        kind = "a number" if ptype[0] == "f" else "an integer"
        try:
            if "_" in t:
                raise ValueError(t)
            value = float(t) if ptype[0] == "f" else int(t)
        except ValueError:
            raise ValueError(f"{source} line {line0 + i}: {element} {i} property {prop!r} = {t!r}: expected {kind}") \
                from None
        if ptype[0] != "f" and not -2**63 <= value < 2**63:
            raise ValueError(f"{source} line {line0 + i}: {element} {i} property {prop!r} = {t}: expected {kind} "
                             f"within 64 bits")
    raise AssertionError("unreachable")  # pragma: no cover


def _ply_binary(data: bytes, offset: int, elements, endian: str, source: str, _header_lines: int):
    columns = {}
    for name, count, props, _ in elements:
        if all(p[2] is None for p in props):
            dtype = np.dtype([(p[0], endian + p[1]) for p in props])
            need = count * dtype.itemsize
            if offset + need > len(data):
                raise ValueError(f"{source}: element {name!r} needs {need} bytes ({count} rows of {dtype.itemsize}) "
                                 f"at byte {offset}, but the file has {len(data) - offset} left (truncated)")
            rec = np.frombuffer(data, dtype=dtype, count=count, offset=offset)
            columns[name] = {p[0]: rec[p[0]].astype(np.float64 if p[1][0] == "f" else np.int64) for p in props}
            offset += need
        else:
            for i in range(count):
                for pname, ptype, ctype, _ in props:
                    if ctype is None:
                        size = np.dtype(ptype).itemsize
                    else:
                        csize = np.dtype(ctype).itemsize
                        if offset + csize > len(data):
                            raise ValueError(f"{source}: element {name!r} row {i}: the file ends at byte {len(data)} "
                                             f"inside list {pname!r} (truncated)")
                        cnt = int(np.frombuffer(data, dtype=endian + ctype, count=1, offset=offset)[0])
                        offset += csize
                        size = cnt * np.dtype(ptype).itemsize
                    if offset + size > len(data):
                        raise ValueError(f"{source}: element {name!r} row {i}: the file ends at byte {len(data)} "
                                         f"inside property {pname!r} (truncated)")
                    offset += size
    if offset != len(data):
        raise ValueError(f"{source}: {len(data) - offset} bytes after the last declared element at byte {offset} "
                         f"(the header declares fewer rows than the file holds)")
    return columns, {}


# ---------------------------------------------------------------------------------------------
# NPZ
# ---------------------------------------------------------------------------------------------
def write_npz(path: PathLike, cloud: LabelledCloud) -> None:
    """Write `cloud` as NPZ: points (N, 3) [m] float64, labels (N,) int32, regions (R,) str, and
    velocities (N, 3) [m/s] / index (N,) int64 when the cloud has them."""
    if not isinstance(cloud, LabelledCloud):
        raise ValueError(f"cloud is a {type(cloud).__name__}: expected a LabelledCloud")
    arrays = dict(points=cloud.points, labels=cloud.labels, regions=np.array(cloud.regions, dtype=np.str_))
    if cloud.velocities is not None:
        arrays["velocities"] = cloud.velocities
    if cloud.index is not None:
        arrays["index"] = cloud.index
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


# what NumPy raises for a damaged archive member; its header is a Python literal parsed by ast.literal_eval,
# hence SyntaxError and TokenError for a garbled one
_NPY_ERRORS = (zipfile.BadZipFile, EOFError, OSError, ValueError, zlib.error, SyntaxError, tokenize.TokenError,
               RecursionError)


def _npy_fits(zf: zipfile.ZipFile, key: str, source: str) -> None:
    """Refuse an array whose header declares more bytes than its archive member holds, before NumPy allocates
    them (a (10**12, 3) header: 22 TiB, MemoryError)."""
    name = key + ".npy" if key + ".npy" in zf.namelist() else key
    readers = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}
    try:
        with zf.open(name) as fp:
            reader = readers.get(np.lib.format.read_magic(fp))
            if reader is None:
                return                      # another version: NumPy's own checks
            shape, _, dtype = reader(fp)
            header = fp.tell()
    except _NPY_ERRORS as exc:
        raise ValueError(f"{source}: array {key!r} could not be read (truncated or corrupt: "
                         f"{type(exc).__name__}: {exc})") from None
    need = math.prod(shape) * dtype.itemsize
    have = zf.getinfo(name).file_size - header
    if need > have:
        raise ValueError(f"{source}: array {key!r} declares shape {shape} of {dtype} ({need} bytes) but holds "
                         f"{have} bytes (truncated or corrupt)")


def read_npz(path: PathLike, *, known: Optional[Sequence[str]] = None) -> LabelledCloud:
    """A labelled cloud from an NPZ archive written by write_npz (no pickled objects are loaded)."""
    source = str(path)
    _read_bytes(path, "NPZ")
    try:
        archive = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
        raise ValueError(f"{source}: not a readable NPZ archive ({type(exc).__name__}: {exc})") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise ValueError(f"{source}: a single .npy array, not an NPZ archive of points, labels and regions")
    with archive:
        keys = set(archive.files)
        missing = [k for k in ("points", "labels") if k not in keys]
        if missing:
            raise ValueError(f"{source}: the archive has no array {missing[0]!r} (arrays: {', '.join(sorted(keys)) or 'none'})")
        extra = sorted(keys - set(_NPZ_KEYS))
        if extra:
            raise ValueError(f"{source}: unexpected array(s) {', '.join(extra)}: expected only {', '.join(_NPZ_KEYS)}")
        arrays = {}
        for key in sorted(keys):
            _npy_fits(archive.zip, key, source)
            try:
                arrays[key] = archive[key]
            except _NPY_ERRORS as exc:
                raise ValueError(f"{source}: array {key!r} could not be read (truncated or corrupt: "
                                 f"{type(exc).__name__}: {exc})") from None
    regions = region_names()
    if "regions" in arrays:
        r = arrays["regions"]
        if r.ndim != 1 or r.dtype.kind not in "U":
            raise ValueError(f"{source}: array 'regions' has shape {r.shape} and dtype {r.dtype}: expected (R,) strings")
        regions = tuple(str(x) for x in r)
    pts = arrays["points"]
    if pts.dtype.kind not in "fiu":
        raise ValueError(f"{source}: array 'points' has dtype {pts.dtype}: expected floats [m]")
    return checked_cloud(pts, arrays["labels"], regions, arrays.get("velocities"), arrays.get("index"),
                         source=source, known=known)


# ---------------------------------------------------------------------------------------------
# PCD
# ---------------------------------------------------------------------------------------------
_PCD_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")


_LZF_MAX_RATIO = 88   # the longest back reference: 3 bytes -> 264 bytes


def lzf_decompress(src: bytes, size: int, source: str = "LZF data") -> bytes:
    """Decompress LZF (liblzf's format, used by PCD's binary_compressed) to exactly `size` bytes."""
    if size > _LZF_MAX_RATIO * len(src):     # checked before `size` bytes are allocated
        raise ValueError(f"{source}: {len(src)} bytes of LZF data cannot decompress to {size} bytes (LZF expands "
                         f"at most {_LZF_MAX_RATIO}-fold): the header declares more data than the file holds")
    out = bytearray(size)
    i = o = 0
    n = len(src)
    while i < n:
        ctrl = src[i]
        i += 1
        if ctrl < 32:                       # a literal run of ctrl + 1 bytes
            length = ctrl + 1
            if i + length > n or o + length > size:
                raise ValueError(f"{source}: corrupt LZF data (literal run past the end at input byte {i - 1})")
            out[o:o + length] = src[i:i + length]
            i += length
            o += length
        else:                               # a back reference
            length = ctrl >> 5
            if length == 7:
                if i >= n:
                    raise ValueError(f"{source}: corrupt LZF data (truncated back reference at input byte {i - 1})")
                length += src[i]
                i += 1
            if i >= n:
                raise ValueError(f"{source}: corrupt LZF data (truncated back reference at input byte {i - 1})")
            ref = o - ((ctrl & 0x1F) << 8) - src[i] - 1
            i += 1
            length += 2
            if ref < 0 or o + length > size:
                raise ValueError(f"{source}: corrupt LZF data (back reference outside the output at input byte {i - 2})")
            if ref + length <= o:
                out[o:o + length] = out[ref:ref + length]
            else:                           # overlapping: byte by byte as the format defines it, i.e. the
                period = out[ref:o]         # o - ref bytes before o repeated (not a Python loop per byte)
                out[o:o + length] = (period * (length // len(period) + 1))[:length]
            o += length
    if o != size:
        raise ValueError(f"{source}: the LZF data decompress to {o} bytes: expected {size}")
    return bytes(out)


def _pcd_header(data: bytes, source: str):
    fields, at, number, regions = {}, 0, 0, None
    while True:
        end = data.find(b"\n", at)
        if end < 0:
            raise ValueError(f"{source}: the PCD header ends without a DATA line (truncated or not a PCD file)")
        number += 1
        try:
            line = data[at:end].decode("ascii").strip()
        except UnicodeDecodeError:
            raise ValueError(f"{source} line {number}: the PCD header is not ASCII text") from None
        at = end + 1
        if not line:
            continue
        if line.startswith("#"):
            words = line[1:].split()
            if words and words[0] == REGIONS_TAG:
                regions = _regions_from_comment(line[1:].split(REGIONS_TAG, 1)[1], source, number)
            continue
        key, *values = line.split()
        if key not in _PCD_KEYS:
            raise ValueError(f"{source} line {number}: unknown PCD header key {key!r}: expected one of "
                             f"{', '.join(_PCD_KEYS)}")
        if key in fields:
            raise ValueError(f"{source} line {number}: {key} appears twice")
        fields[key] = (values, number)
        if key == "DATA":
            return fields, at, number, regions


def read_pcd(path: PathLike, *, regions: Optional[Sequence[str]] = None, invalid: str = "error",
             known: Optional[Sequence[str]] = None) -> LabelledCloud:
    """A labelled cloud from a PCD file (DATA ascii, binary or binary_compressed) with fields x y z label.

    regions: the names the label codes index (default: the file's '# cobotsafe_regions' comment, else
    the 12 standard ones). invalid="error" (default) rejects points with NaN/inf coordinates (PCL marks
    missing pixels of organised clouds so); invalid="drop" leaves them out and keeps each remaining
    point's row in the file in `cloud.index`, so the caller can see what was left out.
    """
    if invalid not in ("error", "drop"):
        raise ValueError(f"invalid = {invalid!r}: expected 'error' or 'drop'")
    source = str(path)
    data = _read_bytes(path, "PCD")
    head, offset, data_line, file_regions = _pcd_header(data, source)

    def get(key, default=None):
        if key not in head:
            if default is None:
                raise ValueError(f"{source}: the PCD header has no {key} line")
            return default, None
        return head[key]

    names, fline = get("FIELDS")
    sizes, sline = get("SIZE")
    types, tline = get("TYPE")
    counts, cline = get("COUNT", ["1"] * len(names))
    if not names:
        raise ValueError(f"{source} line {fline}: FIELDS lists no fields")
    for key, vals, line in (("SIZE", sizes, sline), ("TYPE", types, tline), ("COUNT", counts, cline)):
        if len(vals) != len(names):
            raise ValueError(f"{source} line {line}: {key} has {len(vals)} entries: expected {len(names)}, one per field "
                             f"({' '.join(names)})")
    try:
        sizes_i = [int(s) for s in sizes]
        counts_i = [int(c) for c in counts]
    except ValueError:
        raise ValueError(f"{source} line {sline}: SIZE and COUNT must be integers") from None
    dtypes = []
    for name, s, t, c in zip(names, sizes_i, types, counts_i):
        ok = (t == "F" and s in (4, 8)) or (t in ("I", "U") and s in (1, 2, 4, 8))
        if not ok or c < 1:
            raise ValueError(f"{source} line {tline}: field {name!r} has TYPE {t} SIZE {s} COUNT {c}: expected F 4|8, "
                             f"I or U 1|2|4|8, COUNT >= 1")
        dtypes.append("<" + {"F": "f", "I": "i", "U": "u"}[t] + str(s))
    for req in ("x", "y", "z", "label"):
        if req not in names:
            raise ValueError(f"{source} line {fline}: no field {req!r} (fields: {' '.join(names)}): expected x y z label")
        j = names.index(req)
        if counts_i[j] != 1:
            raise ValueError(f"{source} line {cline}: field {req!r} has COUNT {counts_i[j]}: expected 1")
    if types[names.index("label")] == "F":
        raise ValueError(f"{source} line {tline}: field 'label' has TYPE F: expected an integer type (I or U)")
    try:
        width = int(get("WIDTH")[0][0])
        height = int(get("HEIGHT", ["1"])[0][0])
        n_points = int(get("POINTS", [str(width * height)])[0][0])
    except (ValueError, IndexError):
        raise ValueError(f"{source}: WIDTH, HEIGHT and POINTS must be integers") from None
    if width < 0 or height < 0 or n_points != width * height:
        raise ValueError(f"{source}: POINTS = {n_points} but WIDTH x HEIGHT = {width} x {height}: expected equal")
    mode = head["DATA"][0]
    if len(mode) != 1 or mode[0] not in ("ascii", "binary", "binary_compressed"):
        raise ValueError(f"{source} line {data_line}: DATA {' '.join(mode)}: expected ascii, binary or binary_compressed")
    mode = mode[0]
    try:
        row_dtype = np.dtype([(n, d, (c,)) if c > 1 else (n, d) for n, d, c in zip(names, dtypes, counts_i)])
    except ValueError:   # a COUNT of 2**31 or more: NumPy cannot describe the field
        raise ValueError(f"{source} line {cline}: COUNT {' '.join(counts)}: expected counts below 2**31") from None
    line0 = None
    if mode == "ascii":
        cols, line0 = _pcd_ascii(data, offset, names, dtypes, counts_i, n_points, source, data_line)
    elif mode == "binary":
        need = n_points * row_dtype.itemsize
        have = len(data) - offset
        if have < need:
            raise ValueError(f"{source}: binary data of {n_points} points needs {need} bytes after the header, found "
                             f"{have} (truncated)")
        if have > need:
            raise ValueError(f"{source}: {have - need} bytes after the {n_points} declared points (the header declares "
                             f"fewer points than the file holds)")
        rec = np.frombuffer(data, dtype=row_dtype, count=n_points, offset=offset)
        cols = {n: rec[n] for n in ("x", "y", "z", "label")}
    else:
        if len(data) - offset < 8:
            raise ValueError(f"{source}: binary_compressed data ends inside its 8-byte size header (truncated)")
        csize, usize = struct.unpack_from("<II", data, offset)
        body = data[offset + 8:]
        if len(body) < csize:
            raise ValueError(f"{source}: binary_compressed data holds {len(body)} bytes: the header says {csize} "
                             f"(truncated)")
        if len(body) > csize:
            raise ValueError(f"{source}: {len(body) - csize} bytes after the compressed data")
        need = n_points * row_dtype.itemsize
        if usize != need:
            raise ValueError(f"{source}: binary_compressed data decompress to {usize} bytes: {n_points} points need {need}")
        raw = lzf_decompress(body, usize, source)
        cols, at = {}, 0
        for n, d, c in zip(names, dtypes, counts_i):   # column-major: each field's values in a block
            size = n_points * c * np.dtype(d).itemsize
            block = np.frombuffer(raw, dtype=d, count=n_points * c, offset=at)
            cols[n] = block if c == 1 else block.reshape(n_points, c)
            at += size
    pts = np.stack([np.asarray(cols[k], dtype=np.float64) for k in ("x", "y", "z")], axis=1)
    labels = np.asarray(cols["label"]).astype(np.int64)
    index = None
    if invalid == "drop":
        good = np.isfinite(pts).all(axis=1)
        index = np.flatnonzero(good)
        pts, labels = pts[good], labels[good]
    row = (lambda i: f"point {i} (line {line0 + i})") if line0 is not None else (lambda i: f"point {i}")
    if index is not None:
        row = (lambda i: f"point {int(index[i])}" + (f" (line {line0 + int(index[i])})" if line0 is not None else ""))
    names_ = tuple(regions) if regions is not None else (file_regions or region_names())
    return checked_cloud(pts, labels, names_, index=index, source=source, known=known, row=row)


def _pcd_ascii(data, offset, names, dtypes, counts, n_points, source, data_line):
    try:
        text = data[offset:].decode("ascii")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{source}: byte {offset + exc.start} of the ascii data is not ASCII") from None
    lines = [ln for ln in text.replace("\r\n", "\n").split("\n")]
    while lines and not lines[-1].strip():
        lines.pop()
    width = sum(counts)
    if len(lines) < n_points:
        raise ValueError(f"{source}: {len(lines)} data lines after line {data_line}: the header declares {n_points} "
                         f"points (truncated)")
    if len(lines) > n_points:
        raise ValueError(f"{source} line {data_line + n_points + 1}: data after the {n_points} declared points")
    starts = np.cumsum([0] + counts[:-1])
    want = {k: int(starts[names.index(k)]) for k in ("x", "y", "z", "label")}
    cols = {k: [] for k in want}
    for i, ln in enumerate(lines):
        tok = ln.split()
        if len(tok) != width:
            raise ValueError(f"{source} line {data_line + 1 + i}: point {i} has {len(tok)} values: expected {width}")
        for k, j in want.items():
            cols[k].append(tok[j])
    out = {}
    for k in want:
        kind = dtypes[names.index(k)][1]
        out[k] = _parse_tokens(cols[k], "f8" if kind == "f" else "i8", source, data_line + 1, "point", k)
    return out, data_line + 1


# ---------------------------------------------------------------------------------------------
# By extension
# ---------------------------------------------------------------------------------------------
def read_cloud(path: PathLike, **kwargs) -> LabelledCloud:
    """read_ply, read_npz or read_pcd by the file's extension (.ply, .npz, .pcd)."""
    ext = Path(path).suffix.lower()
    readers = {".ply": read_ply, ".npz": read_npz, ".pcd": read_pcd}
    if ext not in readers:
        raise ValueError(f"{path}: unknown extension {ext!r}: expected .ply, .npz or .pcd")
    return readers[ext](path, **kwargs)


def write_cloud(path: PathLike, cloud: LabelledCloud, **kwargs) -> None:
    """write_ply or write_npz by the file's extension (.ply, .npz)."""
    ext = Path(path).suffix.lower()
    writers = {".ply": write_ply, ".npz": write_npz}
    if ext not in writers:
        raise ValueError(f"{path}: unknown extension {ext!r}: expected .ply or .npz (PCD is read only)")
    writers[ext](path, cloud, **kwargs)
