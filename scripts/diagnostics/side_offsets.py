#!/usr/bin/python3
"""How far the two sides of a merged row are from each other, against the
ground truth of a synthetic row (the diagnostic behind the relative tilt and
roll figures of bench/RESULTS.md).

    /usr/bin/python3 scripts/diagnostics/side_offsets.py ROW WS [--model DIR]
        [--json OUT.json]

ROW is the row (its ground_truth.json has the true cameras), WS the
workspace; the model is WS/merged (or --model DIR, any COLMAP model whose
image names are "front/..." and "back/...", bin or txt), or with
--initial_transform the two sides' metric models (WS/front/metric,
WS/back/metric) joined by WS/initial_transform.json (align_sides, before the
semantic BA). Prints and writes:
- the merged cameras' ATE after one rigid (SE(3)) alignment of all cameras
  to the truth, per side and for both, and the two sides' mean residuals,
  whose difference is how far apart the sides are ("sides apart");
- the back side against the front: the front cameras alone aligned to
  their truth, the back cameras compared in that frame: their mean offset
  along the row, across it and up (mm), and the rotation that takes the
  back cameras to their truth, as a rotation vector about the row axis
  (roll), across the row (pitch) and up (yaw), in mrad. The truth's world
  frame has x along the row and z up (row dataset contract).
Needs the treemorph binary for bin models (TREEMORPH, default
build/treemorph: `model_convert` to TXT) and numpy.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))


def quat_to_rot(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def read_images_txt(path):
    """name -> (world_from_camera rotation, camera centre)."""
    out = {}
    with open(path) as f:
        lines = [l for l in f if not l.startswith("#")]
    # Two lines per image: the pose line, then the 2D points.
    for i in range(0, len(lines), 2):
        p = lines[i].split()
        if len(p) < 10:
            continue
        q = np.array([float(v) for v in p[1:5]])
        t = np.array([float(v) for v in p[5:8]])
        r_cw = quat_to_rot(q)
        out[p[9]] = (r_cw.T, -r_cw.T @ t)
    return out


def load_model(model):
    if os.path.exists(os.path.join(model, "images.txt")):
        return read_images_txt(os.path.join(model, "images.txt"))
    tm = os.environ.get("TREEMORPH", os.path.join(REPO, "build", "treemorph"))
    with tempfile.TemporaryDirectory() as tmp:
        r = subprocess.run([tm, "model_convert", "--input_path", model,
                            "--output_path", tmp, "--output_type", "TXT"],
                           capture_output=True, text=True)
        if r.returncode != 0:
            sys.exit("error: %s: cannot convert the model: %s" %
                     (model, (r.stderr or r.stdout).strip()))
        return read_images_txt(os.path.join(tmp, "images.txt"))


def load_truth(row):
    path = os.path.join(row, "ground_truth.json")
    try:
        with open(path) as f:
            gt = json.load(f)
    except (OSError, ValueError) as e:
        sys.exit("error: %s: %s" % (path, e))
    out = {}
    for side in ("front", "back"):
        for c in gt.get("cameras", {}).get(side, []):
            w = c["world_from_camera"]
            out[(side, c["frame"])] = (np.array(w["rotation"], float),
                                      np.array(w["translation"], float))
    if not out:
        sys.exit("error: %s: no true cameras" % path)
    return out


def rigid_fit(src, dst):
    """R, t minimising sum |R src + t - dst|^2 (Kabsch / Umeyama, no
    scale)."""
    ms, md = src.mean(0), dst.mean(0)
    h = (src - ms).T @ (dst - md)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, md - r @ ms


def rotation_vector(r):
    angle = np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))
    if angle < 1e-12:
        return np.zeros(3)
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return axis / (2 * np.sin(angle)) * angle


def mean_rotation(rs):
    """The rotation nearest (Frobenius) to the mean of rotations."""
    u, _, vt = np.linalg.svd(sum(rs))
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("row")
    ap.add_argument("workspace")
    ap.add_argument("--model", help="COLMAP model (default WS/merged)")
    ap.add_argument("--initial_transform", action="store_true",
                    help="the sides' metric models joined by "
                    "WS/initial_transform.json instead of a merged model")
    ap.add_argument("--json", help="also write the figures here")
    a = ap.parse_args()
    model = a.model or os.path.join(a.workspace, "merged")
    if a.initial_transform:
        model = os.path.join(a.workspace, "initial_transform.json")
        try:
            with open(model) as f:
                fb = json.load(f)["front_from_back"]
        except (OSError, ValueError, KeyError) as e:
            sys.exit("error: %s: %s" % (model, e))
        r_fb = np.array(fb["rotation"], float)
        t_fb = np.array(fb["translation"], float)
        est = {}
        for side in ("front", "back"):
            for name, (r_wc, c) in load_model(
                    os.path.join(a.workspace, side, "metric")).items():
                if side == "back":
                    r_wc, c = r_fb @ r_wc, r_fb @ c + t_fb
                est[side + "/" + name.split("/")[-1]] = (r_wc, c)
    else:
        est = load_model(model)
    truth = load_truth(a.row)
    pairs = {"front": [], "back": []}
    for name, (r_wc, c) in est.items():
        side, _, rest = name.partition("/")
        stem = os.path.splitext(rest)[0]
        if side in pairs and (side, stem) in truth:
            r_gt, c_gt = truth[(side, stem)]
            pairs[side].append((r_wc, c, r_gt, c_gt))
    for side in pairs:
        if len(pairs[side]) < 3:
            sys.exit("error: %s: fewer than 3 %s cameras matched to the truth"
                     % (model, side))

    def centres(side, which):
        return np.array([p[which] for p in pairs[side]])

    out = {"model": os.path.relpath(model, a.workspace)
           if model.startswith(a.workspace) else model,
           "num_cameras": {s: len(pairs[s]) for s in pairs}}
    # One rigid alignment of all cameras.
    src = np.vstack([centres("front", 1), centres("back", 1)])
    dst = np.vstack([centres("front", 3), centres("back", 3)])
    r, t = rigid_fit(src, dst)
    res = {}
    for side in pairs:
        e = (centres(side, 1) @ r.T + t) - centres(side, 3)
        res[side] = e
    both = np.vstack([res["front"], res["back"]])
    out["all_cameras_rigid"] = {
        "ate_rms_mm": 1000 * float(np.sqrt((both ** 2).sum(1).mean())),
        "ate_rms_front_mm": 1000 * float(np.sqrt((res["front"] ** 2).sum(1).mean())),
        "ate_rms_back_mm": 1000 * float(np.sqrt((res["back"] ** 2).sum(1).mean())),
        "mean_residual_front_mm": (1000 * res["front"].mean(0)).tolist(),
        "mean_residual_back_mm": (1000 * res["back"].mean(0)).tolist(),
        "sides_apart_mm": 1000 * float(np.linalg.norm(
            res["front"].mean(0) - res["back"].mean(0))),
    }
    # The back side seen from the front's alignment.
    rf, tf = rigid_fit(centres("front", 1), centres("front", 3))
    eb = (centres("back", 1) @ rf.T + tf) - centres("back", 3)
    rel = mean_rotation([p[2] @ (rf @ p[0]).T for p in pairs["back"]])
    rv = 1000 * rotation_vector(rel)
    ef = (centres("front", 1) @ rf.T + tf) - centres("front", 3)
    out["back_against_front"] = {
        "front_ate_rms_mm": 1000 * float(np.sqrt((ef ** 2).sum(1).mean())),
        "back_mean_offset_mm": {"along": 1000 * float(eb[:, 0].mean()),
                                "across": 1000 * float(eb[:, 1].mean()),
                                "up": 1000 * float(eb[:, 2].mean())},
        "back_rotation_mrad": {"roll_about_row": float(rv[0]),
                               "pitch_across": float(rv[1]),
                               "yaw_up": float(rv[2])},
    }
    ac = out["all_cameras_rigid"]
    ba = out["back_against_front"]
    print("side_offsets: %s, %d front + %d back cameras" %
          (model, len(pairs["front"]), len(pairs["back"])))
    print("  all cameras, one rigid alignment: ATE RMS %.2f mm (front %.2f, "
          "back %.2f); sides apart %.2f mm" % (
              ac["ate_rms_mm"], ac["ate_rms_front_mm"], ac["ate_rms_back_mm"],
              ac["sides_apart_mm"]))
    o, rr = ba["back_mean_offset_mm"], ba["back_rotation_mrad"]
    print("  back against the front's alignment: offset along %+.2f, across "
          "%+.2f, up %+.2f mm; rotation roll %+.2f, pitch %+.2f, yaw %+.2f "
          "mrad" % (o["along"], o["across"], o["up"], rr["roll_about_row"],
                    rr["pitch_across"], rr["yaw_up"]))
    if a.json:
        tmp = a.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump(out, f, indent=2)
            f.write("\n")
        os.replace(tmp, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
