#!/usr/bin/python3
"""The row report a horticulturist reads: one HTML page with figures.

    /usr/bin/python3 scripts/make_report.py --results RESULTS_DIR \
        [--workspace WS] [--ground_truth ROW/ground_truth.json] \
        [--output RESULTS_DIR/report.html] [--row_name NAME] \
        [--max_points 60000]

RESULTS_DIR is what `treemorph measure_trees --output_path` writes
(morphology/export.h; format: docs/results.md):
measurements.csv (required), measurements.json (per-tree details and the
volume-vs-alpha-radius curve), trees/<id>_hull.ply, merged_cloud.ply (with the
per-point "tree" label). WS/alignment.json is written by
`treemorph semantic_ba` (merge/semantic_ba.cc, AlignmentToJson).

Writes OUTPUT (report.html) and, beside it, OUTPUT-stem + "_files/" with the
PNG figures (report_files/*.png), linked relatively: the folder can be moved
or mailed as a whole. Both are written into a temporary folder first and then
renamed into place.

Inputs: measurements.csv must exist and be well formed. Optional inputs that
are absent (measurements.json, merged_cloud.ply, hull meshes, alignment.json)
make their section say "not available". A file that exists (or was named on
the command line) but is malformed is an error: one line
`error: <file>: <problem>` on stderr, exit status 1. Bad flags: exit 2.

Only the Python standard library, numpy and matplotlib (Debian packages).
"""

import argparse
import csv
import datetime
import html
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np

# The contract columns of measurements.csv, then the extra columns that
# morphology/export.cc writes (optional here: older files may lack them).
REQUIRED_COLUMNS = [
    "tree_id", "trunk_diameter_m", "tree_height_m", "canopy_volume_alpha_m3",
    "canopy_volume_convex_hull_m3", "canopy_volume_cylinder_m3", "alpha_m",
    "status"]
EXTRA_COLUMNS = [
    "canopy_width_along_m", "canopy_width_across_m", "canopy_base_height_m",
    "observed_canopy_share", "top_observed", "trunk_diameter_front_m",
    "trunk_diameter_back_m", "num_points", "num_canopy_points"]
NUMERIC_COLUMNS = [c for c in REQUIRED_COLUMNS + EXTRA_COLUMNS
                   if c not in ("tree_id", "status", "top_observed")]

# Segmentation labels of merged_cloud.ply (morphology/segmentation.h).
LABEL_UNASSIGNED, LABEL_GROUND, LABEL_POLE, LABEL_SMALL, LABEL_WIRE = (
    -1, -2, -3, -4, -5)

STATUS_TEXT = {
    "ok": "measured",
    "no_ground": "no local ground plane was found at this tree, so nothing "
                 "could be measured above it",
    "no_points": "no points of the merged cloud fall in this tree's region",
    "too_few_points": "too few points were reconstructed on this tree",
    "no_canopy": "no canopy base was found (the crown could not be "
                 "separated from the trunk)",
    "too_few_canopy_points": "too few points were reconstructed in the "
                             "crown",
    "flat_canopy": "the crown points are (nearly) flat, so no volume can be "
                   "enclosed",
    "no_hole_free_alpha": "no alpha radius in the searched range gives a "
                          "canopy shape without holes",
    "no_alpha_shape": "the alpha shape has no points to measure the height "
                      "from",
    "top_not_observed": "the top of the tree was outside every camera view, "
                        "so the height would be too low and is not given",
    "no_back_side": "the tree was not seen from the back side",
    "fit_failed": "the trunk fit failed",
}

DPI = 110
TREE_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
                "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#393b79"]


class InputError(Exception):
    def __init__(self, path, problem):
        super().__init__("%s: %s" % (path, problem))
        self.path = path
        self.problem = problem


# --------------------------------------------------------------------------
# Reading the inputs

def read_text(path):
    try:
        with open(path, "r", encoding="utf-8") as f:
            return f.read()
    except FileNotFoundError:
        raise InputError(path, "file not found")
    except UnicodeDecodeError as e:
        raise InputError(path, "not UTF-8 text (%s)" % e.reason)
    except OSError as e:
        raise InputError(path, "cannot read: %s" % e.strerror)


def read_json(path):
    text = read_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(path, "malformed JSON at line %d column %d: %s" %
                         (e.lineno, e.colno, e.msg))


def parse_number(text, path, line, column):
    """A CSV cell: '' -> None (not measured), else a float."""
    if text == "":
        return None
    try:
        return float(text)
    except ValueError:
        raise InputError(path, "line %d: column %s: '%s' is not a number" %
                         (line, column, text))


def read_measurements_csv(path):
    """Returns a list of dicts: raw strings under 'raw', values parsed."""
    text = read_text(path)
    rows = list(csv.reader(text.splitlines()))
    if not rows or not any(cell.strip() for cell in rows[0]):
        raise InputError(path, "empty file (no header line)")
    header = rows[0]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise InputError(path, "header lacks the column(s) %s" %
                         ", ".join(missing))
    if len(set(header)) != len(header):
        raise InputError(path, "header has a repeated column name")
    trees, seen = [], set()
    for i, row in enumerate(rows[1:], start=2):
        if not row or (len(row) == 1 and row[0] == ""):
            continue
        if len(row) != len(header):
            raise InputError(path, "line %d has %d fields, the header %d" %
                             (i, len(row), len(header)))
        raw = dict(zip(header, row))
        tid = raw["tree_id"]
        if not tid:
            raise InputError(path, "line %d: empty tree_id" % i)
        if tid in seen:
            raise InputError(path, "line %d: tree_id %s appears twice" %
                             (i, tid))
        seen.add(tid)
        if not raw["status"]:
            raise InputError(path, "line %d: empty status" % i)
        t = {"tree_id": tid, "status": raw["status"], "raw": raw,
             "line": i}
        for c in NUMERIC_COLUMNS:
            t[c] = parse_number(raw.get(c, ""), path, i, c)
        top = raw.get("top_observed", "")
        if top not in ("", "0", "1"):
            raise InputError(path, "line %d: top_observed is '%s' "
                             "(1, 0 or empty)" % (i, top))
        t["top_observed"] = None if top == "" else top == "1"
        trees.append(t)
    return header, trees


def read_measurements_json(path, csv_trees):
    j = read_json(path)
    if not isinstance(j, dict) or not isinstance(j.get("trees"), list):
        raise InputError(path, "has no \"trees\" array")
    by_id = {}
    for k, t in enumerate(j["trees"]):
        if not isinstance(t, dict) or not isinstance(t.get("tree_id"), str):
            raise InputError(path, "trees[%d] has no tree_id string" % k)
        by_id[t["tree_id"]] = t
    csv_ids = [t["tree_id"] for t in csv_trees]
    if sorted(by_id) != sorted(csv_ids):
        raise InputError(path, "its tree ids (%s) differ from those of "
                         "measurements.csv (%s)" %
                         (" ".join(sorted(by_id)), " ".join(csv_ids)))
    for tid, t in by_id.items():
        d = t.get("details", {})
        if not isinstance(d, dict):
            raise InputError(path, "tree %s: details is not an object" % tid)
        curve = d.get("volume_vs_alpha_radius", [])
        if not isinstance(curve, list) or not all(
                isinstance(c, dict) and is_number(c.get("radius_m")) and
                is_number(c.get("volume_m3")) for c in curve):
            raise InputError(path, "tree %s: volume_vs_alpha_radius is not a "
                             "list of {radius_m, volume_m3}" % tid)
        trunk = d.get("trunk")
        if trunk is not None and not is_vector3(trunk.get("point")):
            raise InputError(path, "tree %s: trunk.point is not [x, y, z]" %
                             tid)
    for key in ("row_up",):
        if key in j and not is_vector3(j[key]):
            raise InputError(path, "%s is not [x, y, z]" % key)
    return j, by_id


def is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and \
        math.isfinite(v)


def is_vector3(v):
    return isinstance(v, list) and len(v) == 3 and all(is_number(x)
                                                       for x in v)


def read_alignment(path):
    j = read_json(path)
    if not isinstance(j, dict) or not isinstance(j.get("trees"), list):
        raise InputError(path, "has no \"trees\" array")
    for k, t in enumerate(j["trees"]):
        if not isinstance(t, dict) or not isinstance(t.get("tree_id"), str):
            raise InputError(path, "trees[%d] has no tree_id string" % k)
        if not is_number(t.get("initial_distance_m")):
            raise InputError(path, "trees[%d] (%s) has no number "
                             "initial_distance_m" % (k, t["tree_id"]))
        if "semantic_ba_distance_m" in t and \
                not is_number(t["semantic_ba_distance_m"]):
            raise InputError(path, "trees[%d] (%s): semantic_ba_distance_m is "
                             "not a number" % (k, t["tree_id"]))
    costs = j.get("iteration_costs", [])
    if not isinstance(costs, list) or not all(is_number(c) for c in costs):
        raise InputError(path, "iteration_costs is not a list of numbers")
    return j


def read_ground_truth(path):
    """Returns {tree id: {diameter_m, height_m, volume_m3, hull_m3}} with the
    fields the dataset knows (others absent)."""
    j = read_json(path)
    if not isinstance(j, dict) or not isinstance(j.get("trees"), list):
        raise InputError(path, "has no \"trees\" array")
    gt = {}
    for k, t in enumerate(j["trees"]):
        if not isinstance(t, dict) or not isinstance(t.get("id"), str):
            raise InputError(path, "trees[%d] has no id string" % k)
        g = {}

        def take(name, value, where):
            if value is None:
                return
            if not is_number(value):
                raise InputError(path, "tree %s: %s is not a number" %
                                 (t["id"], where))
            g[name] = float(value)
        trunk = t.get("trunk") or {}
        canopy = t.get("canopy") or {}
        if not isinstance(trunk, dict) or not isinstance(canopy, dict):
            raise InputError(path, "tree %s: trunk/canopy is not an object" %
                             t["id"])
        take("diameter_m", trunk.get("diameter_m"), "trunk.diameter_m")
        take("height_m", t.get("height_m"), "height_m")
        take("volume_m3", canopy.get("volume_m3"), "canopy.volume_m3")
        take("hull_m3", canopy.get("convex_hull_volume_m3"),
             "canopy.convex_hull_volume_m3")
        gt[t["id"]] = g
    return gt


PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def read_ply_vertices(path):
    """The vertex element of a PLY file (ascii or binary_little_endian, as
    morphology/ply_io.cc writes) as a numpy structured array. The vertex
    element must come first and hold no list property; later elements
    (faces) are ignored."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except FileNotFoundError:
        raise InputError(path, "file not found")
    except OSError as e:
        raise InputError(path, "cannot read: %s" % e.strerror)
    pos, lines = 0, []
    while True:
        end = data.find(b"\n", pos)
        if end < 0:
            raise InputError(path, "PLY header has no end_header")
        line = data[pos:end].decode("ascii", "replace").rstrip("\r")
        pos = end + 1
        lines.append(line)
        if line.strip() == "end_header" or len(lines) > 1000:
            break
    if not lines or lines[0] != "ply":
        raise InputError(path, "not a PLY file (first line is not 'ply')")
    if lines[-1].strip() != "end_header":
        raise InputError(path, "PLY header has no end_header")
    fmt, elements = None, []
    for line in lines[1:-1]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            fmt = words[1] if len(words) > 1 else ""
            if fmt not in ("ascii", "binary_little_endian"):
                raise InputError(path, "unsupported PLY format '%s' (ascii or "
                                 "binary_little_endian)" % fmt)
        elif words[0] == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise InputError(path, "malformed PLY element line '%s'" %
                                 line)
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property":
            if not elements:
                raise InputError(path, "PLY property before any element")
            if len(words) == 5 and words[1] == "list":
                elements[-1][2].append((words[4], None))
            elif len(words) == 3 and words[1] in PLY_TYPES:
                elements[-1][2].append((words[2], PLY_TYPES[words[1]]))
            else:
                raise InputError(path, "malformed PLY property '%s'" % line)
        else:
            raise InputError(path, "unexpected PLY header line '%s'" % line)
    if fmt is None:
        raise InputError(path, "PLY header has no format line")
    if not elements or elements[0][0] != "vertex":
        raise InputError(path, "the first PLY element is not 'vertex'")
    _, count, props = elements[0]
    names = [n for n, _ in props]
    for n, t in props:
        if t is None:
            raise InputError(path, "list property '%s' in the vertex "
                             "element" % n)
    if not all(c in names for c in "xyz"):
        raise InputError(path, "PLY vertex element lacks x, y or z")
    dtype = np.dtype([(n, "<" + t) for n, t in props])
    if fmt == "binary_little_endian":
        need = count * dtype.itemsize
        if len(data) - pos < need:
            raise InputError(path, "PLY body truncated (%d vertices need %d "
                             "bytes, %d present)" %
                             (count, need, len(data) - pos))
        v = np.frombuffer(data, dtype=dtype, count=count, offset=pos)
    else:
        body = data[pos:].decode("ascii", "replace").split("\n")
        rows = [r for r in body if r.strip()][:count]
        if len(rows) < count:
            raise InputError(path, "PLY body truncated (%d of %d vertices)" %
                             (len(rows), count))
        v = np.zeros(count, dtype=dtype)
        try:
            table = np.array([r.split()[:len(props)] for r in rows],
                             dtype=np.float64)
        except ValueError:
            raise InputError(path, "malformed PLY vertex row")
        if table.ndim != 2 or table.shape[1] != len(props):
            raise InputError(path, "PLY vertex row with too few values")
        for k, n in enumerate(names):
            v[n] = table[:, k]
    xyz = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
    if not np.all(np.isfinite(xyz)):
        raise InputError(path, "a vertex is not finite")
    return v


# --------------------------------------------------------------------------
# Figures

def new_figure(w, h):
    import matplotlib.pyplot as plt
    return plt.figure(figsize=(w, h), dpi=DPI)


def save_figure(fig, path):
    import matplotlib.pyplot as plt
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def figure_alpha_curves(trees, details, gt, path):
    """Small multiples: canopy volume vs alpha radius, one panel per tree."""
    n = len(trees)
    ncols = min(4, n)
    nrows = int(math.ceil(n / ncols))
    ncols = max(ncols, 2)  # room for the legend below a single panel
    fig = new_figure(3.1 * ncols, 2.7 * nrows + 0.8)
    any_voids = False
    for k, t in enumerate(trees):
        ax = fig.add_subplot(nrows, ncols, k + 1)
        d = details.get(t["tree_id"], {}).get("details", {})
        curve = d.get("volume_vs_alpha_radius", [])
        ax.set_title(t["tree_id"] + ("" if t["status"] == "ok"
                                     else " (" + t["status"] + ")"),
                     fontsize=10)
        if not curve:
            ax.text(0.5, 0.5, "no curve", ha="center", va="center",
                    transform=ax.transAxes, color="#888")
            ax.set_xticks([])
            ax.set_yticks([])
            continue
        r = np.array([c["radius_m"] for c in curve])
        v = np.array([c["volume_m3"] for c in curve])
        voids = np.array([(c.get("num_voids") or 0) > 0 for c in curve])
        ax.plot(r, v, "-", color="#1f77b4", lw=1.5)
        ax.plot(r[~voids], v[~voids], "o", ms=3, color="#1f77b4")
        if voids.any():
            any_voids = True
            ax.plot(r[voids], v[voids], "x", ms=5, color="#d62728")
        if t["canopy_volume_convex_hull_m3"] is not None:
            ax.axhline(t["canopy_volume_convex_hull_m3"], color="#777",
                       ls=":", lw=1)
        g = gt.get(t["tree_id"], {}) if gt else {}
        if "volume_m3" in g:
            ax.axhline(g["volume_m3"], color="#2ca02c", ls="--", lw=1)
        if t["alpha_m"] is not None:
            ax.axvline(t["alpha_m"], color="#ff7f0e", lw=1.2)
            if t["canopy_volume_alpha_m3"] is not None:
                ax.plot([t["alpha_m"]], [t["canopy_volume_alpha_m3"]], "o",
                        ms=7, mfc="none", mec="#ff7f0e", mew=2)
        if r.min() > 0 and r.max() / r.min() > 4:
            ax.set_xscale("log")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=8)
        if k % ncols == 0:
            ax.set_ylabel("canopy volume (m³)", fontsize=9)
        if k >= n - ncols:
            ax.set_xlabel("alpha radius (m)", fontsize=9)
    from matplotlib.lines import Line2D
    handles = [
        Line2D([], [], color="#1f77b4", marker="o", ms=3,
               label="volume of the alpha shape"),
        Line2D([], [], color="#ff7f0e", marker="o", mfc="none", mew=2,
               label="chosen alpha radius"),
        Line2D([], [], color="#777", ls=":", label="convex hull volume")]
    if any_voids:
        handles.append(Line2D([], [], color="#d62728", marker="x", ls="",
                              label="shape has holes inside"))
    if gt:
        handles.append(Line2D([], [], color="#2ca02c", ls="--",
                              label="true canopy volume"))
    per_row = len(handles) if ncols >= 4 else 3
    legend_h = 0.25 + 0.22 * math.ceil(len(handles) / per_row)
    fig.set_size_inches(3.1 * ncols, 2.7 * nrows + legend_h)
    fig.legend(handles=handles, loc="lower center", ncol=per_row,
               fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, legend_h / (2.7 * nrows + legend_h), 1, 1))
    save_figure(fig, path)


def detected_trunk_thumbnails(workspace):
    """(tree id, side, image crop, polygon in crop pixels) of every tree of
    WORKSPACE/trunk_association.json (the automatic path), from the first
    trunk frame drawn for it on each side (WORKSPACE/SIDE/annotations_auto,
    its imagePath naming the colour frame)."""
    import matplotlib.pyplot as plt
    path = os.path.join(workspace, "trunk_association.json")
    assoc = read_json(path)
    out = []
    for t in assoc.get("trees", []):
        for side in ("front", "back"):
            frames = t.get(side, {}).get("trunk_frames", [])
            if not frames:
                out.append((t["id"], side, None, None))
                continue
            ann = os.path.join(workspace, side, "annotations_auto",
                               frames[0] + ".json")
            try:
                a = read_json(ann)
                shape = next(sh for sh in a["shapes"]
                             if sh["label"] == "trunk:" + t["id"])
                image = plt.imread(os.path.join(os.path.dirname(ann),
                                                a["imagePath"]))
            except (InputError, StopIteration, OSError, KeyError, ValueError):
                out.append((t["id"], side, None, None))
                continue
            poly = np.array(shape["points"], dtype=float)
            c = poly.mean(axis=0)
            half = max(40.0, 1.5 * (poly[:, 0].max() - poly[:, 0].min()))
            x0 = int(max(0, c[0] - half))
            x1 = int(min(image.shape[1], c[0] + half))
            y0 = int(max(0, c[1] - 2 * half))
            y1 = int(min(image.shape[0], c[1] + 2 * half))
            out.append((t["id"], side, image[y0:y1, x0:x1],
                        poly - np.array([x0, y0])))
    return out


def figure_detected_trunks(thumbs, path):
    ids = []
    for tid, _, _, _ in thumbs:
        if tid not in ids:
            ids.append(tid)
    per_row = min(10, len(ids))
    blocks = (len(ids) + per_row - 1) // per_row
    fig = new_figure(1.1 * per_row, 2.6 * blocks)
    for k, tid in enumerate(ids):
        for r, side in enumerate(("front", "back")):
            ax = fig.add_subplot(2 * blocks, per_row,
                                 (2 * (k // per_row) + r) * per_row +
                                 k % per_row + 1)
            ax.set_xticks([])
            ax.set_yticks([])
            hit = [x for x in thumbs if x[0] == tid and x[1] == side]
            if hit and hit[0][2] is not None:
                _, _, crop, poly = hit[0]
                ax.imshow(crop)
                ring = np.vstack([poly, poly[:1]])
                ax.plot(ring[:, 0], ring[:, 1], color="#ff3030", lw=1)
            else:
                ax.text(0.5, 0.5, "not seen", ha="center", va="center",
                        fontsize=7, transform=ax.transAxes)
            if r == 0:
                ax.set_title(tid, fontsize=8)
            if k % per_row == 0:
                ax.set_ylabel(side, fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def convex_hull_2d(p):
    """Andrew's monotone chain; p: (n, 2). Returns the hull, closed."""
    pts = sorted(set(map(tuple, np.round(p, 6))))
    if len(pts) < 3:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    lower, upper = [], []
    for q in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    for q in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    hull = lower[:-1] + upper[:-1]
    return np.array(hull + [hull[0]])


class RowFrame:
    """Top-view axes: 'along' the row, 'across' it, 'up' (from
    measurements.json: row_up and the trees' track directions; x, y, z when
    those are absent)."""

    def __init__(self, mjson, details):
        up = np.array(mjson.get("row_up", [0, 0, 1]) if mjson else [0, 0, 1],
                      dtype=float)
        if np.linalg.norm(up) < 1e-9:
            up = np.array([0.0, 0.0, 1.0])
        up /= np.linalg.norm(up)
        along = np.zeros(3)
        for t in details.values():
            a = t.get("details", {}).get("track_direction")
            if is_vector3(a):
                a = np.array(a, dtype=float)
                along += a if along.dot(a) >= 0 else -a
        if np.linalg.norm(along - along.dot(up) * up) < 1e-9:
            along = np.array([1.0, 0.0, 0.0])
            if abs(along.dot(up)) > 0.9:
                along = np.array([0.0, 1.0, 0.0])
        along = along - along.dot(up) * up
        along /= np.linalg.norm(along)
        self.up, self.along = up, along
        self.across = np.cross(up, along)
        self.identity = (np.allclose(up, [0, 0, 1], atol=1e-6) and
                         np.allclose(along, [1, 0, 0], atol=1e-6))

    def project(self, p):
        p = np.asarray(p, dtype=float)
        return np.stack([p @ self.along, p @ self.across, p @ self.up],
                        axis=-1)


def label_colours(labels):
    col = np.zeros((len(labels), 4))
    col[:] = (0.87, 0.87, 0.87, 1)                     # unassigned
    col[labels == LABEL_GROUND] = (0.80, 0.74, 0.62, 1)
    col[labels == LABEL_POLE] = (0, 0, 0, 1)
    col[labels == LABEL_SMALL] = (0.95, 0.3, 0.9, 1)
    col[labels == LABEL_WIRE] = (0.15, 0.35, 0.75, 1)
    from matplotlib.colors import to_rgba
    for k in np.unique(labels[labels >= 0]):
        col[labels == k] = to_rgba(TREE_COLOURS[k % len(TREE_COLOURS)])
    return col


def draw_order(labels):
    """Ground and unassigned first, then small/pole, trees on top."""
    rank = np.where(labels >= 0, 3, np.where(
        (labels == LABEL_POLE) | (labels == LABEL_WIRE), 2,
        np.where(labels == LABEL_SMALL, 1, 0)))
    return np.argsort(rank, kind="stable")


def figure_segmentation(cloud, labels, frame, trees, details, hulls,
                        top_path, side_path):
    """Top view (along/across) and side view (along/up) coloured by the tree
    label; trunk positions and ids annotated; hull outlines in the top
    view. Long rows are cut into up to 6 panels along the row (the same
    cuts in both figures); both use equal scales on their axes."""
    from matplotlib.lines import Line2D
    q = frame.project(cloud)
    order = draw_order(labels)
    q, lab = q[order], labels[order]
    col = label_colours(lab)
    trunks = {}
    for k, t in enumerate(trees):
        d = details.get(t["tree_id"], {}).get("details", {})
        p = (d.get("trunk") or {}).get("base") or \
            (d.get("trunk") or {}).get("point")
        if is_vector3(p):
            trunks[t["tree_id"]] = (k, frame.project(p))
        elif np.any(labels == k):
            c = cloud[labels == k]
            trunks[t["tree_id"]] = (k, frame.project(np.median(c, axis=0)))
    lo, hi = q.min(axis=0), q.max(axis=0)
    span = np.maximum(hi - lo, 1e-3)
    # Panels of at most ~7:1 (along : across) in the top view.
    npanel = int(min(6, max(1, math.ceil(span[0] / (7 * span[1])))))
    seg = span[0] / npanel
    pad = 0.02 * seg
    width_in = 12.0
    legend = [
        Line2D([], [], ls="", marker="s", color=TREE_COLOURS[0],
               label="tree points (one colour per tree)"),
        Line2D([], [], ls="", marker="s", color=(0.80, 0.74, 0.62),
               label="ground"),
        Line2D([], [], ls="", marker="s", color=(0.87, 0.87, 0.87),
               label="not assigned"),
        Line2D([], [], ls="", marker="s", color="k", label="trellis pole"),
        Line2D([], [], ls="", marker="s", color=(0.15, 0.35, 0.75),
               label="trellis wire"),
        Line2D([], [], ls="", marker="s", color=(0.95, 0.3, 0.9),
               label="small detached cluster"),
        Line2D([], [], ls="", marker="+", color="k", ms=10, mew=2,
               label="trunk"),
        Line2D([], [], color="#444", lw=0.8, label="canopy convex hull")]
    size = float(np.clip(8000.0 * npanel / max(len(q), 1), 1.2, 6.0))
    axes_names = ("x: along the row (m)", "y: across the row (m)",
                  "z: up (m)") if frame.identity else \
        ("along the row (m)", "across the row (m)", "up (m)")

    def draw(path, vertical, title):
        ylo = lo[vertical] - 0.05 * span[vertical]
        yhi = hi[vertical] + (0.05 if vertical == 1 else 0.2) * \
            span[vertical]
        # Panel height from the data's aspect (plot area ~ 90% of width).
        panel_h = float(np.clip(0.9 * width_in * (yhi - ylo) /
                                (seg + 2 * pad), 1.2, 5.0)) + 0.55
        legend_h = 0.6 if vertical == 1 else 0.0
        fig = new_figure(width_in, panel_h * npanel + 0.35 + legend_h)
        for i in range(npanel):
            ax = fig.add_subplot(npanel, 1, i + 1)
            x0, x1 = lo[0] + i * seg - pad, lo[0] + (i + 1) * seg + pad
            sel = (q[:, 0] >= x0) & (q[:, 0] <= x1)
            ax.scatter(q[sel, 0], q[sel, vertical], s=size, c=col[sel],
                       marker=".", linewidths=0, rasterized=True)
            for tid, (k, p) in trunks.items():
                if not (x0 <= p[0] <= x1):
                    continue
                if vertical == 1 and tid in hulls:
                    h = convex_hull_2d(frame.project(hulls[tid])[:, :2])
                    if len(h) >= 3:
                        ax.plot(h[:, 0], h[:, 1], color="#444", lw=0.8)
                ax.plot(p[0], p[vertical], "+", color="k", ms=10, mew=2)
                # Top view: beside the trunk; side view: at the top edge.
                where = dict(xy=(p[0], p[1]), xytext=(4, 6),
                             textcoords="offset points") if vertical == 1 \
                    else dict(xy=(p[0], 0.97), xycoords=("data",
                                                         "axes fraction"),
                              ha="center", va="top")
                ax.annotate(tid, fontsize=9, fontweight="bold",
                            bbox=dict(boxstyle="round,pad=0.15", fc="white",
                                      ec="none", alpha=0.8), **where)
            ax.set_xlim(x0, x1)
            ax.set_ylim(ylo, yhi)
            ax.set_aspect("equal", adjustable="box")
            ax.set_ylabel(axes_names[vertical], fontsize=9)
            ax.tick_params(labelsize=8)
            ax.grid(alpha=0.25)
            if i == npanel - 1:
                ax.set_xlabel(axes_names[0], fontsize=9)
            if i == 0:
                ax.set_title(title, fontsize=11)
        if legend_h:
            fig.legend(handles=legend, loc="lower center", ncol=4,
                       fontsize=8, frameon=False)
        fig.tight_layout(rect=(0, legend_h / (panel_h * npanel + 0.35 +
                                              legend_h), 1, 1))
        save_figure(fig, path)

    draw(top_path, 1, "Top view of the merged point cloud, coloured by tree")
    draw(side_path, 2, "Side view of the merged point cloud, coloured by tree")


def figure_alignment(alignment, path):
    trees = alignment["trees"]
    costs = alignment.get("iteration_costs", [])
    n = len(trees)
    fig = new_figure(max(7.0, min(12.0, 3.5 + 0.45 * n)) +
                     (3.2 if costs else 0), 3.8)
    grid = fig.add_gridspec(1, 4 if costs else 1)
    ax = fig.add_subplot(grid[0, :3] if costs else grid[0, 0])
    x = np.arange(n)
    before = [1000 * t["initial_distance_m"] for t in trees]
    after = [1000 * t["semantic_ba_distance_m"]
             if "semantic_ba_distance_m" in t else np.nan for t in trees]
    ax.bar(x - 0.2, before, 0.4, color="#bbbbbb",
           label="after the initial transformation")
    ax.bar(x + 0.2, after, 0.4, color="#1f77b4",
           label="after semantic bundle adjustment")
    ax.set_xticks(x)
    ax.set_xticklabels([t["tree_id"] + ("" if t.get("in_semantic_ba", True)
                                        else " *") for t in trees],
                       rotation=45 if n > 10 else 0, fontsize=8)
    if not all(t.get("in_semantic_ba", True) for t in trees):
        ax.text(1.0, -0.12 if n <= 10 else -0.2,
                "* not used in the semantic bundle adjustment",
                transform=ax.transAxes, ha="right", va="top", fontsize=8)
    ax.set_ylabel("front-back trunk axis distance (mm)", fontsize=9)
    ax.set_title("Trunk misalignment between the two sides, at the "
                 "measurement height", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    if costs:
        ax2 = fig.add_subplot(grid[0, 3])
        # Ceres' iteration summaries: entry 0 is the starting point.
        ax2.plot(np.arange(len(costs)), costs, "o-", ms=3)
        if min(costs) > 0 and max(costs) / min(costs) > 20:
            ax2.set_yscale("log")
        ax2.set_xlabel("iteration (0 = start)", fontsize=9)
        ax2.set_ylabel("cost (half the sum of squared residuals)", fontsize=9)
        ax2.set_title("Semantic BA cost", fontsize=10)
        ax2.tick_params(labelsize=8)
        ax2.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


def figure_ground_truth(pairs, path):
    """pairs: {quantity: [(tree_id, measured, true, series)]}."""
    panels = [("diameter", "trunk diameter (mm)", 1000.0),
              ("height", "tree height (m)", 1.0),
              ("volume", "canopy volume (m³)", 1.0)]
    panels = [p for p in panels if pairs.get(p[0])]
    fig = new_figure(4.0 * len(panels), 4.1)
    styles = {"alpha": ("o", "#ff7f0e", "alpha shape vs canopy solid"),
              "hull": ("s", "#777777", "convex hull vs foliage hull"),
              "cylinder": ("^", "#9467bd", "cylinder vs canopy solid"),
              "": ("o", "#1f77b4", None)}
    for i, (key, label, scale) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1)
        data = pairs[key]
        allv = [v * scale for _, m, g, _ in data for v in (m, g)]
        lo, hi = min(allv), max(allv)
        pad = 0.08 * (hi - lo) if hi > lo else 0.1 * abs(hi) + 1e-3
        ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "--",
                color="#999", lw=1, label="measured = true")
        for series in sorted(set(s for *_, s in data)):
            pts = [(tid, m * scale, g * scale) for tid, m, g, s in data
                   if s == series]
            mk, c, name = styles[series]
            ax.plot([p[2] for p in pts], [p[1] for p in pts], mk, color=c,
                    ms=6, ls="", label=name)
            for tid, m, g in pts:
                if series in ("", "alpha"):
                    ax.annotate(tid, (g, m), xytext=(3, 3),
                                textcoords="offset points", fontsize=7)
        ax.set_xlim(lo - pad, hi + pad)
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_aspect("equal")
        ax.set_xlabel("true " + label, fontsize=9)
        ax.set_ylabel("measured " + label, fontsize=9)
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    save_figure(fig, path)


# --------------------------------------------------------------------------
# HTML

def esc(s):
    return html.escape(str(s), quote=True)


def fmt(v, scale=1.0, digits=2, suffix=""):
    if v is None:
        return None
    x = v * scale
    if not math.isfinite(x):
        return str(x)
    return ("%." + str(digits) + "f") % x + suffix


def cell(tree, column, scale=1.0, digits=2, suffix="", cls="num"):
    """A table cell carrying the raw CSV text (data-value) for checks."""
    v = tree.get(column)
    raw = tree["raw"].get(column, "")
    text = fmt(v, scale, digits, suffix)
    if text is None:
        return ('<td class="%s na" data-col="%s" data-value="" '
                'title="not measured">—</td>' % (cls, esc(column)))
    return ('<td class="%s" data-col="%s" data-value="%s" data-scale="%g">'
            '%s</td>' % (cls, esc(column), esc(raw), scale, esc(text)))


def git_version():
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        out = subprocess.run(
            ["git", "-C", here, "describe", "--always", "--dirty", "--tags"],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    v = out.stdout.decode("utf-8", "replace").strip()
    return v if out.returncode == 0 and v else "unknown"


def status_cell(t):
    s = t["status"]
    if s == "ok":
        return ('<td class="status ok" data-col="status" data-value="ok">'
                'ok</td>')
    why = STATUS_TEXT.get(s, "")
    return ('<td class="status bad" data-col="status" data-value="%s">'
            '<b>%s</b>%s</td>' % (esc(s), esc(s),
                                  ("<br><span class=why>%s</span>" % esc(why))
                                  if why else ""))


def main_table(trees, has_extra):
    head = """<table class="trees" id="trees">
<thead>
<tr><th rowspan=2>Tree</th><th colspan=3>Trunk diameter (mm)</th>
<th rowspan=2>Height<br>(m)</th><th colspan=3>Canopy volume (m³)</th>
<th rowspan=2>Alpha<br>radius (m)</th><th colspan=2>Canopy width (m)</th>
<th rowspan=2>Canopy<br>base (m)</th>
<th rowspan=2>Observed<br>canopy share</th><th rowspan=2>Top<br>observed</th>
<th rowspan=2>Status</th></tr>
<tr><th>both sides</th><th>front only</th><th>back only</th>
<th>alpha shape</th><th>convex hull</th><th>cylinder</th>
<th>along row</th><th>across row</th></tr>
</thead><tbody>
"""
    rows = []
    for t in trees:
        top = t["top_observed"]
        top_raw = t["raw"].get("top_observed", "")
        top_td = ('<td class="na" data-col="top_observed" data-value="">'
                  '—</td>' if top is None else
                  '<td data-col="top_observed" data-value="%s">%s</td>' %
                  (top_raw, "yes" if top else "<b class=warn>no</b>"))
        rows.append(
            '<tr data-tree="%s" class="%s"><th class="id">%s</th>' %
            (esc(t["tree_id"]), "ok" if t["status"] == "ok" else "failed",
             esc(t["tree_id"])) +
            cell(t, "trunk_diameter_m", 1000, 1) +
            cell(t, "trunk_diameter_front_m", 1000, 1) +
            cell(t, "trunk_diameter_back_m", 1000, 1) +
            cell(t, "tree_height_m", 1, 2) +
            cell(t, "canopy_volume_alpha_m3", 1, 3) +
            cell(t, "canopy_volume_convex_hull_m3", 1, 3) +
            cell(t, "canopy_volume_cylinder_m3", 1, 3) +
            cell(t, "alpha_m", 1, 2) +
            cell(t, "canopy_width_along_m", 1, 2) +
            cell(t, "canopy_width_across_m", 1, 2) +
            cell(t, "canopy_base_height_m", 1, 2) +
            cell(t, "observed_canopy_share", 100, 0, " %") +
            top_td + status_cell(t) + "</tr>\n")
    note = "" if has_extra else (
        "<p class=note>measurements.csv has only the contract columns: "
        "front/back diameters, widths, canopy base, observed share and top "
        "are not available.</p>")
    return head + "".join(rows) + "</tbody></table>\n" + note


def gt_table(trees, gt):
    """Measured vs true, per tree, with errors; summary rows at the end."""
    quantities = [
        # key, label, measured column, gt field, scale, digits, unit
        ("diameter", "Trunk diameter", "trunk_diameter_m", "diameter_m",
         1000, 1, "mm"),
        ("height", "Height", "tree_height_m", "height_m", 1, 2, "m"),
        ("alpha", "Volume: alpha shape vs canopy solid",
         "canopy_volume_alpha_m3", "volume_m3", 1, 3, "m³"),
        ("hull", "Volume: convex hull vs foliage hull",
         "canopy_volume_convex_hull_m3", "hull_m3", 1, 3, "m³"),
        ("cylinder", "Volume: cylinder vs canopy solid",
         "canopy_volume_cylinder_m3", "volume_m3", 1, 3, "m³"),
    ]
    out = ['<table class="trees gt" id="gt"><thead><tr><th rowspan=2>Tree'
           '</th>']
    for _, label, _, _, _, _, unit in quantities:
        out.append("<th colspan=3>%s (%s)</th>" % (esc(label), unit))
    out.append("</tr><tr>")
    for q in quantities:
        err = {"diameter": "error (mm)", "height": "error (cm)"}.get(
            q[0], "error (%)")
        out.append("<th>measured</th><th>true</th><th>%s</th>" % err)
    out.append("</tr></thead><tbody>\n")
    errors = {q[0]: [] for q in quantities}
    for t in trees:
        g = gt.get(t["tree_id"])
        out.append('<tr data-tree="%s"><th class="id">%s</th>' %
                   (esc(t["tree_id"]), esc(t["tree_id"])))
        for key, _, col, field, scale, digits, _ in quantities:
            m = t.get(col)
            true = g.get(field) if g else None
            for v in (m, true):
                text = fmt(v, scale, digits)
                out.append('<td class="num na">—</td>' if text is None else
                           "<td class=num>%s</td>" % text)
            if m is None or true is None:
                out.append('<td class="num na">—</td>')
                continue
            if key in ("diameter", "height"):
                e = (m - true) * (1000.0 if key == "diameter" else 100.0)
                errors[key].append(e)
                out.append('<td class=num data-gt-error="%s">%+.1f</td>' %
                           (key, e))
            else:
                e = 100.0 * (m - true) / true if true != 0 else float("nan")
                errors[key].append(e)
                out.append('<td class=num data-gt-error="%s">%+.1f</td>' %
                           (key, e))
        out.append("</tr>\n")
    for name, f in (("bias (mean error)", lambda e: sum(e) / len(e)),
                    ("mean |error|", lambda e: sum(map(abs, e)) / len(e)),
                    ("RMS error",
                     lambda e: math.sqrt(sum(x * x for x in e) / len(e)))):
        out.append('<tr class=summary><th>%s</th>' % name)
        for key, _, _, _, _, digits, _ in quantities:
            e = errors[key]
            sign = "+" if name.startswith("bias") else ""
            out.append("<td></td><td></td><td class=num>%s</td>" %
                       (("%" + sign + ".1f") % f(e) if e else "—"))
        out.append("</tr>\n")
    out.append("</tbody></table>\n")
    missing = sorted(set(gt) - set(t["tree_id"] for t in trees))
    if missing:
        out.append("<p class=note>In the ground truth but not in the results: "
                   "%s.</p>\n" % esc(", ".join(missing)))
    return "".join(out)


def alignment_table(alignment):
    out = ['<table class="trees small" id="alignment"><thead><tr><th>Tree'
           '</th><th>after initial transformation (mm)</th><th>after semantic '
           'BA (mm)</th><th>used in semantic BA</th></tr></thead><tbody>']
    for t in alignment["trees"]:
        after = t.get("semantic_ba_distance_m")
        out.append('<tr><th class=id>%s</th><td class=num>%.1f</td>'
                   '<td class=num>%s</td><td>%s</td></tr>' %
                   (esc(t["tree_id"]), 1000 * t["initial_distance_m"],
                    "%.1f" % (1000 * after) if after is not None else "—",
                    "yes" if t.get("in_semantic_ba", True) else "no"))
    out.append("</tbody></table>")
    s = alignment.get("summary", {})
    a, b = s.get("initial", {}), s.get("semantic_ba", {})
    if all(is_number(x.get(k)) for x in (a, b) for k in ("mean_m", "max_m")):
        out.append("<p>Over %s trees: mean %.1f mm &rarr; %.1f mm, worst "
                   "%.1f mm &rarr; %.1f mm.</p>" %
                   (esc(b.get("num_trees", "?")), 1000 * a["mean_m"],
                    1000 * b["mean_m"], 1000 * a["max_m"], 1000 * b["max_m"]))
    return "".join(out)


CSS = """
body { font-family: "DejaVu Sans", Arial, sans-serif; margin: 24px;
       color: #222; max-width: 1400px; line-height: 1.4; }
h1 { margin-bottom: 4px; }
h2 { border-bottom: 2px solid #4a7c2f; padding-bottom: 2px; margin-top: 32px;
     color: #2f5419; }
.meta { color: #444; margin: 4px 0 16px 0; }
.meta td { padding: 1px 16px 1px 0; }
.counts { font-size: 1.15em; }
.counts .bad { color: #a00; font-weight: bold; }
table.trees { border-collapse: collapse; font-size: 13px; margin: 8px 0; }
table.trees th, table.trees td { border: 1px solid #ccc; padding: 3px 6px; }
table.trees thead th { background: #eef3ea; font-weight: 600;
                       text-align: center; }
table.trees td.num { text-align: right; font-variant-numeric: tabular-nums; }
table.trees td.na { color: #aaa; text-align: center; }
table.trees tr.failed { background: #fff3f0; }
table.trees tr.summary th { text-align: right; font-weight: normal;
                            white-space: nowrap;
                            font-style: italic; }
table.trees th.id { text-align: left; white-space: nowrap; }
td.status.ok { color: #2a7a2a; }
td.status.bad { color: #a00; max-width: 260px; }
td.status .why { color: #555; font-size: 12px; }
b.warn { color: #a00; }
img { max-width: 100%; height: auto; border: 1px solid #ddd; margin: 6px 0; }
.na-section { color: #777; font-style: italic; }
.note { color: #555; font-size: 13px; }
dl.defs dt { font-weight: bold; margin-top: 8px; }
dl.defs dd { margin-left: 20px; }
.howto { background: #f6f9f3; border-left: 4px solid #4a7c2f;
         padding: 8px 14px; }
footer { margin-top: 32px; color: #777; font-size: 12px; }
"""

# Marks every <img> with data-loaded="1"/"0" and the body with
# data-images-loaded="LOADED/TOTAL" once the page has loaded (checked by
# tests/report_itest.cc through chromium --dump-dom).
SCRIPT = """
window.addEventListener('load', function () {
  var imgs = document.images, ok = 0;
  for (var i = 0; i < imgs.length; ++i) {
    var good = imgs[i].complete && imgs[i].naturalWidth > 0;
    imgs[i].setAttribute('data-loaded', good ? '1' : '0');
    if (good) ++ok;
  }
  document.body.setAttribute('data-images-loaded', ok + '/' + imgs.length);
});
"""

HOWTO = """<div class="howto"><p><b>How to read this page.</b> Each tree of
the row was filmed from both sides; the two recordings were merged into one 3D
point cloud and every tree was measured in it. The table gives one line per
tree. A dash (—) means the number could not be measured; it is never replaced
by zero. Trees whose status is not <i>ok</i> are shaded and the reason is
given in plain words; their other numbers, where present, are less reliable.
The figures below the table show how the measurements were obtained: which
points were assigned to which tree (check that no tree has taken its
neighbour's branches), how the canopy volume depends on the alpha radius (a
flat curve around the chosen radius means the volume is robust), and how well
the front and back recordings line up (a few millimetres is good; it limits
how exactly the trunk diameter can be measured from both sides).</p></div>
"""

DEFINITIONS = """<dl class="defs">
<dt>Trunk diameter (mm)</dt><dd>Diameter of a circle fitted to the trunk
surface at the measurement height (normally 0.30 m above the local ground,
along the trunk axis). <i>Both sides</i> uses the points of the front and the
back recording together (Eq. (8) of the method); <i>front only</i> and
<i>back only</i> use one side each. A large difference between front and back
points to a misalignment of the two sides or to an irregular trunk.</dd>
<dt>Height (m)</dt><dd>Height of the highest point of the canopy shape above
the local ground plane at the trunk, measured perpendicular to the ground.
Not given when the top of the tree was not seen by any camera.</dd>
<dt>Canopy volume, alpha shape (m³)</dt><dd>Volume of the alpha shape of the
canopy points (the points above the canopy base). An alpha shape is what is
left of space after rolling a ball of radius <i>r</i> (the <i>alpha
radius</i>) everywhere it fits without touching a point: small radii follow
gaps between branches closely (smaller volume, possibly holes), large radii
approach the convex hull.</dd>
<dt>Alpha radius (m)</dt><dd>The ball radius <i>r</i> of the alpha shape, in
metres. CGAL and several papers state the parameter as <i>alpha = r²</i>
(in m²): the paper's alpha of 0.64 m² is a radius of 0.8 m. Either fixed by
the user or chosen automatically as the smallest radius whose shape has no
enclosed holes.</dd>
<dt>Canopy volume, convex hull (m³)</dt><dd>Volume of the smallest convex
body containing all canopy points (the shape of a tight gift wrap); an upper
bound of the alpha-shape volume.</dd>
<dt>Canopy volume, cylinder (m³)</dt><dd>The traditional orchard estimate:
an upright cylinder whose diameter is the mean of the two canopy widths and
whose height is the canopy depth (lowest to highest canopy point),
V = &pi;/4 &middot; D&sup2; &middot; H. It ignores the rounding of the crown
and so overestimates it (for a ball by 1.5&times;).</dd>
<dt>Canopy width (m)</dt><dd>Extent of the canopy points along the row and
across the row, horizontally (what a tape measure across the crown
gives).</dd>
<dt>Canopy base (m)</dt><dd>Height above the local ground where the crown
starts; points below it belong to the trunk and are not canopy.</dd>
<dt>Observed canopy share</dt><dd>Share of the canopy's convex-hull surface
that was inside the view of at least one camera. A low share means parts of
the crown were never filmed, so volumes and widths may be too small.</dd>
<dt>Top observed</dt><dd>Whether the highest point of the tree was inside a
camera view. If not, the height is not given (status
<i>top_not_observed</i>).</dd>
<dt>Status</dt><dd><i>ok</i>, or a short reason why the tree could not be
(fully) measured. One failing tree never stops the rest of the row.</dd>
<dt>Front-back misalignment (mm)</dt><dd>Distance between the trunk axis
fitted in the front recording and the one fitted in the back recording, at
the measurement height, once both are in one frame: after the initial
transformation (from the trunk and ground correspondences) and after the
semantic bundle adjustment that refines both recordings together.</dd>
</dl>
"""


def section(title, body, anchor):
    return '<h2 id="%s">%s</h2>\n%s\n' % (anchor, esc(title), body)


def tilt_source_note(workspace):
    """Where the two sides' relative tilt came from (WS/initial_transform.json
    of align_sides): trellis poles seen by both sides, or the trunks and
    grounds alone. Empty when the file is absent or has no report."""
    path = os.path.join(workspace, "initial_transform.json")
    if not os.path.exists(path):
        return ""
    try:
        rep = read_json(path).get("report", {})
    except InputError:
        return ""
    used = rep.get("num_pole_pairs_used") if isinstance(rep, dict) else None
    if not is_number(used):
        return ""
    if used > 0:
        return ("<p class=note>The two sides' relative tilt was set by %d "
                "trellis pole%s seen from both sides (<code>align_sides</code>)."
                "</p>" % (used, "" if used == 1 else "s"))
    return ("<p class=note>No trellis pole was found on both sides: the two "
            "sides' relative tilt comes from the trunk axes and local grounds "
            "alone (Eqs. (5)-(7)). On the short annotated trunk bands it can "
            "be off by about 10 mrad, which separates the two halves of a "
            "crown by 1-2 cm at crown height and makes hull volumes a few "
            "per cent too large.</p>")


def not_available(why):
    return '<p class="na-section">Not available: %s</p>' % esc(why)


def img(files_dir, name, alt):
    return '<img src="%s/%s" alt="%s">' % (esc(files_dir), esc(name),
                                           esc(alt))


# --------------------------------------------------------------------------

def build_report(args, tmp_dir, files_name):
    results = args.results
    csv_path = os.path.join(results, "measurements.csv")
    header, trees = read_measurements_csv(csv_path)
    if not trees:
        raise InputError(csv_path, "no tree rows")
    json_path = os.path.join(results, "measurements.json")
    mjson, details = None, {}
    if os.path.exists(json_path):
        mjson, details = read_measurements_json(json_path, trees)
    alignment = None
    align_path = os.path.join(args.workspace, "alignment.json") \
        if args.workspace else None
    if align_path and os.path.exists(align_path):
        alignment = read_alignment(align_path)
    gt = read_ground_truth(args.ground_truth) if args.ground_truth else None
    cloud_path = os.path.join(results, "merged_cloud.ply")
    cloud = labels = None
    cloud_total = 0
    if os.path.exists(cloud_path):
        v = read_ply_vertices(cloud_path)
        if "tree" not in v.dtype.names:
            raise InputError(cloud_path, "PLY vertex element has no 'tree' "
                             "label property")
        cloud_total = len(v)
        idx = np.arange(len(v))
        if len(v) > args.max_points:
            rng = np.random.default_rng(0)
            idx = np.sort(rng.choice(len(v), args.max_points, replace=False))
        cloud = np.stack([v["x"][idx], v["y"][idx], v["z"][idx]],
                         axis=1).astype(np.float64)
        labels = v["tree"][idx].astype(np.int64)
        if labels.size and labels.max() >= len(trees):
            raise InputError(cloud_path, "tree label %d but measurements.csv "
                             "has %d trees" % (labels.max(), len(trees)))
    hulls = {}
    for t in trees:
        p = os.path.join(results, "trees", t["tree_id"] + "_hull.ply")
        if os.path.exists(p):
            hv = read_ply_vertices(p)
            hulls[t["tree_id"]] = np.stack([hv["x"], hv["y"], hv["z"]],
                                           axis=1).astype(np.float64)

    try:
        import matplotlib
    except ImportError:
        raise InputError(sys.argv[0], "needs matplotlib "
                         "(apt-get install python3-matplotlib)")
    matplotlib.use("Agg")
    fig_dir = os.path.join(tmp_dir, files_name)
    os.makedirs(fig_dir)

    # A tree whose top no camera saw is measured (diameter, volumes) but has
    # no height: it counts as measured, and the header says how many.
    n_ok = sum(t["status"] in ("ok", "top_not_observed") for t in trees)
    n_no_top = sum(t["status"] == "top_not_observed" for t in trees)
    n_failed = len(trees) - n_ok
    row_name = args.row_name or default_row_name(args)
    measured_at = datetime.datetime.fromtimestamp(
        os.path.getmtime(csv_path)).strftime("%Y-%m-%d %H:%M")
    now = datetime.datetime.now().strftime("%Y-%m-%d %H:%M")
    version = git_version()
    parts = []
    parts.append("<h1>Tree measurements: %s</h1>\n" % esc(row_name))
    parts.append(
        '<table class="meta"><tr><td>Measured</td><td>%s</td></tr>'
        '<tr><td>Report made</td><td>%s</td></tr>'
        '<tr><td>Trees</td><td class="counts" id="counts" data-measured="%d" '
        'data-failed="%d"><b>%d measured</b>, %s</td></tr>'
        '<tr><td>Tool version</td><td id="version">treemorph %s</td></tr>'
        '<tr><td>Results folder</td><td><code>%s</code></td></tr></table>\n' %
        (measured_at, now, n_ok, n_failed,
         n_ok, (('<span class="bad">%d failed</span>' % n_failed) if n_failed
                else "0 failed") +
         ((", %d without a height (top never seen)" % n_no_top)
          if n_no_top else ""),
         esc(version), esc(os.path.abspath(results))))
    parts.append(HOWTO)

    body = main_table(trees, all(c in header for c in EXTRA_COLUMNS))
    parts.append(section("Per-tree measurements", body, "table"))

    if gt is not None:
        pairs = {"diameter": [], "height": [], "volume": []}
        for t in trees:
            g = gt.get(t["tree_id"], {})
            for key, col, field, series in (
                    ("diameter", "trunk_diameter_m", "diameter_m", ""),
                    ("height", "tree_height_m", "height_m", ""),
                    ("volume", "canopy_volume_alpha_m3", "volume_m3",
                     "alpha"),
                    ("volume", "canopy_volume_convex_hull_m3", "hull_m3",
                     "hull"),
                    ("volume", "canopy_volume_cylinder_m3", "volume_m3",
                     "cylinder")):
                if t.get(col) is not None and field in g:
                    pairs[key].append((t["tree_id"], t[col], g[field],
                                       series))
        body = ("<p>Ground truth: <code>%s</code>. Errors are measured minus "
                "true (positive = measured too large).</p>\n" %
                esc(os.path.abspath(args.ground_truth)) + gt_table(trees, gt))
        if any(pairs.values()):
            figure_ground_truth(pairs, os.path.join(fig_dir,
                                                    "ground_truth.png"))
            body += img(files_name, "ground_truth.png",
                        "measured vs true diameter, height and volume")
            body += ("<p class=note>Each point is a tree; points on the "
                     "dashed line are exact.</p>")
        else:
            body += not_available("no tree has both a measured and a true "
                                  "value")
        parts.append(section("Comparison with the ground truth", body, "gt"))
    else:
        parts.append(section("Comparison with the ground truth",
                             not_available("no ground truth given "
                                           "(--ground_truth)"), "gt"))

    if cloud is not None and len(cloud):
        frame = RowFrame(mjson, details)
        figure_segmentation(cloud, labels, frame, trees, details, hulls,
                            os.path.join(fig_dir, "segmentation_top.png"),
                            os.path.join(fig_dir, "segmentation_side.png"))
        body = (img(files_name, "segmentation_top.png",
                    "top view of the segmentation") +
                img(files_name, "segmentation_side.png",
                    "side view of the segmentation") +
                "<p class=note>%d of %d points of <code>merged_cloud.ply"
                "</code> drawn. Axes: %s.</p>" %
                (len(cloud), cloud_total,
                 "x along the row, y across, z up (metres, merged frame)"
                 if frame.identity else
                 "along the row / across / up, from the track direction and "
                 "the row's up direction (metres)"))
    else:
        body = not_available("merged_cloud.ply is missing or empty in the "
                             "results folder")
    parts.append(section("Which points belong to which tree", body,
                         "segmentation"))

    if details and any(d.get("details", {}).get("volume_vs_alpha_radius")
                       for d in details.values()):
        figure_alpha_curves(trees, details, gt,
                            os.path.join(fig_dir, "alpha_curves.png"))
        body = (img(files_name, "alpha_curves.png",
                    "canopy volume vs alpha radius per tree") +
                "<p class=note>The ring marks the radius used for the "
                "table. As the radius grows the volume rises towards the "
                "convex hull (dotted).</p>")
    else:
        body = not_available("measurements.json with the "
                             "volume_vs_alpha_radius curves is missing")
    parts.append(section("Canopy volume vs alpha radius", body, "alpha"))

    if args.workspace and os.path.exists(
            os.path.join(args.workspace, "trunk_association.json")):
        thumbs = detected_trunk_thumbnails(args.workspace)
        if thumbs:
            figure_detected_trunks(thumbs,
                                   os.path.join(fig_dir, "detected_trunks.png"))
            body = (img(files_name, "detected_trunks.png",
                        "each tree's detected trunk on a frame of each side") +
                    "<p class=note>No annotation files: the trunks were found "
                    "by treemorph detect_trunks and matched along the row by "
                    "associate_trunks (red: the drawn trunk band). Correct "
                    "them in LabelMe in WORKSPACE/SIDE/annotations_auto and "
                    "run again.</p>")
            parts.append(section("Detected trunks", body, "detected"))

    if alignment is not None and alignment["trees"]:
        figure_alignment(alignment, os.path.join(fig_dir, "alignment.png"))
        body = (img(files_name, "alignment.png",
                    "front-back trunk misalignment per tree") +
                alignment_table(alignment) +
                tilt_source_note(args.workspace))
    else:
        why = ("no workspace given (--workspace)" if not args.workspace else
               "%s is missing" % align_path if alignment is None else
               "alignment.json lists no trees")
        body = not_available(why)
    parts.append(section("Front-back alignment before and after merging",
                         body, "alignment"))

    parts.append(section("What each number means", DEFINITIONS,
                         "definitions"))
    parts.append("<footer>Made by scripts/make_report.py (treemorph %s) from "
                 "<code>%s</code>.</footer>" %
                 (esc(version), esc(os.path.abspath(csv_path))))
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<title>%s: tree measurements</title>\n<style>%s</style>\n"
            "<script>%s</script>\n</head><body>\n%s\n</body></html>\n" %
            (esc(row_name), CSS, SCRIPT, "".join(parts)))
    with open(os.path.join(tmp_dir, "report.html"), "w",
              encoding="utf-8") as f:
        f.write(page)
    return n_ok, n_failed


def default_row_name(args):
    if args.ground_truth:
        return os.path.basename(os.path.dirname(
            os.path.abspath(args.ground_truth))) or "row"
    if args.workspace:
        return os.path.basename(os.path.abspath(args.workspace)) or "row"
    return os.path.basename(os.path.abspath(args.results)) or "row"


def install(tmp_dir, files_name, output):
    """Moves the finished page and its figures into place: the figure folder
    is swapped by renames, then report.html replaced atomically."""
    out_dir = os.path.dirname(output)
    final_files = os.path.join(out_dir, files_name)
    old = os.path.join(tmp_dir, "old_files")
    if os.path.exists(final_files):
        os.rename(final_files, old)
    os.rename(os.path.join(tmp_dir, files_name), final_files)
    os.replace(os.path.join(tmp_dir, "report.html"), output)


def main(argv=None):
    p = argparse.ArgumentParser(
        description="Writes the HTML row report (table and figures) of a "
                    "treemorph measure_trees results folder.")
    p.add_argument("--results", required=True,
                   help="results folder of treemorph measure_trees "
                        "(measurements.csv, measurements.json, "
                        "merged_cloud.ply, trees/)")
    p.add_argument("--workspace",
                   help="workspace of the row (for alignment.json of "
                        "treemorph semantic_ba)")
    p.add_argument("--ground_truth",
                   help="ground_truth.json of the row (adds measured vs true)")
    p.add_argument("--output",
                   help="the page (default RESULTS/report.html); figures go "
                        "to <stem>_files/ beside it")
    p.add_argument("--row_name", help="title of the page (default: the "
                   "row/workspace/results folder name)")
    p.add_argument("--max_points", type=int, default=60000,
                   help="points of merged_cloud.ply drawn (random subsample)")
    args = p.parse_args(argv)
    if args.max_points < 1:
        p.error("--max_points must be >= 1")
    output = os.path.abspath(args.output or
                             os.path.join(args.results, "report.html"))
    stem = os.path.splitext(os.path.basename(output))[0]
    files_name = stem + "_files"
    tmp_dir = None
    try:
        if not os.path.isdir(args.results):
            raise InputError(args.results, "not a folder")
        out_dir = os.path.dirname(output)
        try:
            os.makedirs(out_dir, exist_ok=True)
            tmp_dir = tempfile.mkdtemp(prefix=".%s_tmp_" % stem, dir=out_dir)
        except OSError as e:
            raise InputError(out_dir, "cannot write: %s" % e.strerror)
        n_ok, n_failed = build_report(args, tmp_dir, files_name)
        install(tmp_dir, files_name, output)
    except InputError as e:
        print("error: %s: %s" % (e.path, e.problem), file=sys.stderr)
        return 1
    finally:
        if tmp_dir and os.path.isdir(tmp_dir):
            shutil.rmtree(tmp_dir, ignore_errors=True)
    print("make_report: %d trees measured, %d failed; wrote %s" %
          (n_ok, n_failed, output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
