#!/usr/bin/python3
"""Writes the hand-made seeds of fuzz/corpus/ (Python standard library only).

Called by fuzz/make_corpus.sh, which adds the seeds made by `treemorph synth`
and stock COLMAP. Every seed is small (at most a few KB). The layouts follow
the readers (colmap_ext/pcd_io.h, morphology/ply_io.h, ...) and the files the
toolkit writes.

  make_corpus.py CORPUS_DIR [SYNTH_ROW]

With SYNTH_ROW (a `treemorph synth --preset tiny` row), the PNG seeds are
crops of its first front colour and depth frames; without, gradients.
"""

import json
import os
import struct
import sys
import zlib


def write(corpus, reader, name, data):
    d = os.path.join(corpus, reader)
    os.makedirs(d, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


# --------------------------------------------------------------------- PNG

def png_chunk(kind, body):
    return (struct.pack(">I", len(body)) + kind + body +
            struct.pack(">I", zlib.crc32(kind + body) & 0xffffffff))


def png_encode(width, height, bit_depth, color_type, rows):
    """rows: list of raw scanline bytes (no filter byte)."""
    raw = b"".join(b"\x00" + r for r in rows)
    return (b"\x89PNG\r\n\x1a\n" +
            png_chunk(b"IHDR", struct.pack(">IIBBBBB", width, height,
                                           bit_depth, color_type, 0, 0, 0)) +
            png_chunk(b"IDAT", zlib.compress(raw, 9)) +
            png_chunk(b"IEND", b""))


def png_decode(path):
    """Non-interlaced PNG -> (width, height, bit_depth, color_type, rows)."""
    with open(path, "rb") as f:
        data = f.read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat = 8, b""
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, ctype, _, _, interlace = struct.unpack(">IIBBBBB", body)
            assert interlace == 0
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    channels = {0: 1, 2: 3, 4: 2, 6: 4}[ctype]
    bpp = max(1, channels * depth // 8)
    stride = w * channels * depth // 8
    raw = zlib.decompress(idat)
    rows, prev = [], bytearray(stride)
    for y in range(h):
        ft = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b = prev[i]
            c = prev[i - bpp] if i >= bpp else 0
            if ft == 1:
                line[i] = (line[i] + a) & 255
            elif ft == 2:
                line[i] = (line[i] + b) & 255
            elif ft == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif ft == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pr = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[i] = (line[i] + pr) & 255
        rows.append(bytes(line))
        prev = line
    return w, h, depth, ctype, channels, rows


def png_crop(path, x0, y0, w, h):
    _, _, depth, ctype, channels, rows = png_decode(path)
    px = channels * depth // 8
    return png_encode(w, h, depth, ctype,
                      [r[x0 * px:(x0 + w) * px] for r in rows[y0:y0 + h]])


def png_seeds(corpus, row):
    w, h = 64, 48
    color = os.path.join(row or "", "front/color/000000.png")
    depth = os.path.join(row or "", "front/depth/000000.png")
    if row and os.path.exists(color) and os.path.exists(depth):
        write(corpus, "color_png", "synth_front_000000_crop.png",
              png_crop(color, 128, 96, w, h))
        write(corpus, "depth_png", "synth_front_000000_crop.png",
              png_crop(depth, 128, 96, w, h))
    # Gradients: 8-bit RGB, RGBA, grey (colour); 16-bit grey (depth), and
    # the wrong kinds for each loader.
    rgb = [b"".join(bytes((x * 4 & 255, y * 5 & 255, 128)) for x in range(w))
           for y in range(h)]
    rgba = [b"".join(bytes((x * 4 & 255, y * 5 & 255, 128, 255))
                     for x in range(w)) for y in range(h)]
    grey8 = [bytes((x * 4 & 255) for x in range(w)) for y in range(h)]
    grey16 = [b"".join(struct.pack(">H", 1000 + 10 * x + y) for x in range(w))
              for y in range(h)]
    write(corpus, "color_png", "rgb8.png", png_encode(w, h, 8, 2, rgb))
    write(corpus, "color_png", "rgba8.png", png_encode(w, h, 8, 6, rgba))
    write(corpus, "color_png", "grey8.png", png_encode(w, h, 8, 0, grey8))
    write(corpus, "color_png", "grey16_wrong_depth.png",
          png_encode(w, h, 16, 0, grey16))
    write(corpus, "depth_png", "grey16.png", png_encode(w, h, 16, 0, grey16))
    write(corpus, "depth_png", "grey16_small.png",
          png_encode(8, 6, 16, 0, [r[:16] for r in grey16[:6]]))
    write(corpus, "depth_png", "rgb8_wrong_kind.png", png_encode(w, h, 8, 2, rgb))


# --------------------------------------------------------------------- PCD

def pcd_header(fields, sizes, types, counts, n, data):
    return ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
            "FIELDS %s\nSIZE %s\nTYPE %s\nCOUNT %s\nWIDTH %d\nHEIGHT 1\n"
            "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS %d\nDATA %s\n" %
            (fields, sizes, types, counts, n, n, data)).encode()


def pcd_seeds(corpus):
    pts = [(0.1 * i, 0.05 * i, 1.0 + 0.01 * i) for i in range(12)]
    ascii_body = "".join("%g %g %g\n" % p for p in pts).encode()
    write(corpus, "pcd", "ascii_xyz.pcd",
          pcd_header("x y z", "4 4 4", "F F F", "1 1 1", len(pts), "ascii") +
          ascii_body)
    write(corpus, "pcd", "ascii_xyz_intensity_nan.pcd",
          pcd_header("x y z intensity", "4 4 4 4", "F F F F", "1 1 1 1",
                     3, "ascii") + b"1 2 3 0.5\nnan nan nan 0\n4 5 6 1\n")
    binary = b"".join(struct.pack("<3f", *p) for p in pts)
    write(corpus, "pcd", "binary_xyz.pcd",
          pcd_header("x y z", "4 4 4", "F F F", "1 1 1", len(pts), "binary") +
          binary)
    binary_rgb = b"".join(struct.pack("<3dI", *p, 0xff8040) for p in pts[:6])
    write(corpus, "pcd", "binary_xyz64_rgb.pcd",
          pcd_header("x y z rgb", "8 8 8 4", "F F F U", "1 1 1 1", 6,
                     "binary") + binary_rgb)
    # binary_compressed: field-major data as one LZF literal run per <= 32
    # bytes (as colmap_ext/pcd_io's writer), after compressed/raw sizes.
    soa = b"".join(struct.pack("<f", p[k]) for k in range(3) for p in pts)
    lzf = b""
    for i in range(0, len(soa), 32):
        chunk = soa[i:i + 32]
        lzf += bytes((len(chunk) - 1,)) + chunk
    write(corpus, "pcd", "binary_compressed_xyz.pcd",
          pcd_header("x y z", "4 4 4", "F F F", "1 1 1", len(pts),
                     "binary_compressed") +
          struct.pack("<II", len(lzf), len(soa)) + lzf)
    # A back-reference run too: 12 zero floats for x compress to a literal
    # and a repeat.
    zeros = b"\x00" * 48 + b"".join(struct.pack("<f", 1.0) for _ in range(24))
    # literal 1 byte, then a back reference of length 7+38+2 = 47 at
    # distance 1, then literals.
    lzf2 = bytes((0,)) + b"\x00" + bytes((7 << 5, 38, 0))
    lzf2 += bytes((31,)) + zeros[48:80] + bytes((15,)) + zeros[80:96]
    write(corpus, "pcd", "binary_compressed_backref.pcd",
          pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 8,
                     "binary_compressed") +
          struct.pack("<II", len(lzf2), 96) + lzf2)


# --------------------------------------------------------------------- PLY

def ply_seeds(corpus):
    pts = [(0.1 * i, 0.2, 0.3 * i, 200, 100, 50, i % 2) for i in range(8)]
    head = ("ply\nformat %s 1.0\ncomment treemorph fuzz seed\n"
            "element vertex %d\nproperty float x\nproperty float y\n"
            "property float z\nproperty uchar red\nproperty uchar green\n"
            "property uchar blue\nproperty int side\n")
    write(corpus, "ply", "ascii_cloud.ply",
          (head % ("ascii", len(pts)) + "end_header\n" +
           "".join("%g %g %g %d %d %d %d\n" % p for p in pts)))
    write(corpus, "ply", "binary_cloud.ply",
          (head % ("binary_little_endian", len(pts)) + "end_header\n").encode()
          + b"".join(struct.pack("<3f3Bi", *p) for p in pts))
    # A mesh: 4 vertices (double), 4 triangles (uchar-counted int lists).
    verts = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    mesh_head = ("ply\nformat %s 1.0\nelement vertex 4\nproperty double x\n"
                 "property double y\nproperty double z\nelement face 4\n"
                 "property list uchar int vertex_indices\nend_header\n")
    write(corpus, "ply", "binary_mesh.ply",
          (mesh_head % "binary_little_endian").encode() +
          b"".join(struct.pack("<3d", *v) for v in verts) +
          b"".join(struct.pack("<B3i", 3, *f) for f in faces))
    write(corpus, "ply", "ascii_mesh.ply",
          mesh_head % "ascii" + "".join("%g %g %g\n" % v for v in verts) +
          "".join("3 %d %d %d\n" % f for f in faces))


# -------------------------------------------------------------- JSON files

def json_seeds(corpus):
    coco = {
        "images": [{"id": 1, "file_name": "000002.png", "width": 320,
                    "height": 240, "tree_id": "T-01"},
                   {"id": 2, "file_name": "000003__T-02.png", "width": 320,
                    "height": 240}],
        "annotations": [
            {"id": 1, "image_id": 1, "category_id": 1,
             "segmentation": [[100, 50, 120, 50, 121, 200, 99, 200]],
             "attributes": {"tree_id": "T-01"}},
            {"id": 2, "image_id": 1, "category_id": 2, "segmentation": [],
             "bbox": [60, 200, 120, 30]},
            {"id": 3, "image_id": 2, "category_id": 1,
             "segmentation": [[10, 10, 30, 10, 30, 100]], "tree_id": "T-02"},
            {"id": 4, "image_id": 2, "category_id": 3,
             "segmentation": [[1, 1, 2, 2, 3, 1]]}],
        "categories": [{"id": 1, "name": "trunk"}, {"id": 2, "name": "Ground"},
                       {"id": 3, "name": "leaf"}]}
    write(corpus, "coco", "coco_two_images.json", json.dumps(coco, indent=1))
    write(corpus, "coco", "coco_empty.json",
          '{"images": [], "annotations": [], "categories": []}')

    sem = {"side": "front",
           "trunks": [{"tree_id": "T-01",
                       "cylinder": {"point": [0.5, 1.2, 0.3],
                                    "axis": [0, 0, 1], "radius": 0.031},
                       "status": "ok", "measurement_height_m": 0.3,
                       "frame_fits": [{"image_name": "000002.png",
                                       "cylinder": {"point": [0.5, 1.2, 0.3],
                                                    "axis": [0.01, 0, 1],
                                                    "radius": 0.03},
                                       "height_min": 0.1, "height_max": 0.6,
                                       "num_inliers": 120,
                                       "rms_point_m": 0.002, "status": "ok"}],
                       "observations": [{"image_name": "000002.png",
                                         "num_points": 120}]}],
           "grounds": [{"tree_id": "T-01", "point": [0.5, 1.2, 0.0],
                        "normal": [0, 0, 1], "t_s": 0.02, "status": "ok",
                        "observations": []}],
           "poles": [{"id": "P-01",
                      "cylinder": {"point": [2, 1.2, 0.5], "axis": [0, 0, 1],
                                   "radius": 0.05},
                      "height_min": 0.0, "height_max": 1.5,
                      "num_inliers": 300, "rms_m": 0.004, "coverage": 0.8}],
           "trellis_plane": {"point": [0, 1.25, 1.0], "normal": [0, 1, 0],
                             "tilt_sigma_rad": 0.01, "yaw_sigma_rad": 0.001,
                             "num_wire_points": 50, "rms_m": 0.01,
                             "along_span_m": 5, "height_span_m": 1}}
    write(corpus, "semantics", "front_semantics.json", json.dumps(sem, indent=1))
    write(corpus, "semantics", "empty_back.json",
          '{"side":"back","trunks":[],"grounds":[]}')

    trees = {"trees": [
        {"id": "T-01", "trunk": {"point": [0, 0, 0.3], "axis": [0, 0, 1],
                                 "radius_m": 0.03, "diameter_m": 0.06,
                                 "diameter_front_m": 0.061,
                                 "diameter_back_m": 0.059},
         "ground": {"point": [0, 0, 0], "normal": [0, 0, 1]},
         "ground_front": {"point": [0, 0, 0], "normal": [0, 0.1, 1]},
         "ground_back": {"point": [0, 0, 0], "normal": [1, 0, 0]},
         "pole": {"point": [0.5, 0, 0.5], "radius_m": 0.04},
         "canopy_base_height_m": 0.6},
        {"id": "T-02", "trunk": {"point": [2, 0, 0.3]}, "ground": None}]}
    write(corpus, "trees", "two_trees.json", json.dumps(trees, indent=1))


def main():
    corpus = sys.argv[1]
    row = sys.argv[2] if len(sys.argv) > 2 else None
    png_seeds(corpus, row)
    pcd_seeds(corpus)
    ply_seeds(corpus)
    json_seeds(corpus)


if __name__ == "__main__":
    main()
