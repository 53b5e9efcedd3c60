#!/usr/bin/python3
"""The automatic annotation path of a synthetic row against its ground truth.

  trunk_detection_eval.py ROW WS [--json OUT]

Reads WS/SIDE/trunk_detections.json (treemorph detect_trunks) and
WS/trunk_association.json (treemorph associate_trunks), aligns each side's
metric model (WS/SIDE/metric, converted with `colmap model_converter`) to the
side's true cameras (SE(3), Umeyama) and puts every detection in the truth's
frame. A detection is a true trunk, post or stake when it stands within
--match_m of one (horizontal distance of the bases); a tree counts as
visible on a side when ground_truth.json says the side captured it
(synth.captured_SIDE, else synth.captured). Prints, per side, trees found /
visible, posts found as posts / posts detected, stakes and other objects
reported as trees by the side's detector; and the association: trees whose
front and back stems are the same true tree, against those paired, and the
trees of the final list that stand where no true trunk does.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np


def quat_to_r(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def model_centres(model):
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(["colmap", "model_converter", "--input_path", model,
                        "--output_path", tmp, "--output_type", "TXT"],
                       check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        lines = [l for l in open(os.path.join(tmp, "images.txt"))
                 if not l.startswith("#")]
    out = {}
    for l in lines[::2]:
        p = l.split()
        if len(p) < 10:
            continue
        r = quat_to_r(list(map(float, p[1:5])))
        t = np.array(list(map(float, p[5:8])))
        out[os.path.splitext(os.path.basename(p[9]))[0]] = -r.T @ t
    return out


def align(a, b):
    ma, mb = a.mean(0), b.mean(0)
    u, _, vt = np.linalg.svd((a - ma).T @ (b - mb))
    d = np.eye(3)
    d[2, 2] = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ d @ u.T
    return r, mb - r @ ma


def nearest(x, objs, match_m):
    best, key = match_m, None
    for k, p in objs:
        dd = np.linalg.norm((p - x)[:2])
        if dd < best:
            best, key = dd, k
    return key, best


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("row")
    ap.add_argument("ws")
    ap.add_argument("--match_m", type=float, default=0.15)
    ap.add_argument("--json")
    a = ap.parse_args()
    gt = json.load(open(os.path.join(a.row, "ground_truth.json")))
    synth = gt.get("synth", {})
    trees = [(t["id"], np.array(t["trunk"]["base"])) for t in gt["trees"]]
    poles = [("pole%d" % i, np.array(p["bottom"]))
             for i, p in enumerate(synth.get("poles", []))]
    stakes = [("stake%d" % i, np.array(s["base"]))
              for i, s in enumerate(synth.get("stakes", []))]
    result = {"row": os.path.basename(os.path.normpath(a.row)), "sides": {}}
    stem_truth = {}
    for side in ("front", "back"):
        det = json.load(open(os.path.join(a.ws, side,
                                          "trunk_detections.json")))
        cams = model_centres(os.path.join(a.ws, side, "metric"))
        truth = {c["frame"]: np.array(c["world_from_camera"]["translation"])
                 for c in gt["cameras"][side]}
        keys = [k for k in cams if k in truth]
        r, t = align(np.array([cams[k] for k in keys]),
                     np.array([truth[k] for k in keys]))
        visible = set()
        for tr in gt["trees"]:
            s = tr.get("synth", {})
            if s.get("captured_" + side, s.get("captured", True)):
                visible.add(tr["id"])
        found, posts_ok, false_trees, posts_det = set(), 0, [], 0
        stem_truth[side] = []
        for i, s in enumerate(det["stems"]):
            x = r @ np.array(s["base"]) + t
            tid, _ = nearest(x, trees, a.match_m)
            pid, _ = nearest(x, poles, a.match_m)
            sid, _ = nearest(x, stakes, a.match_m)
            stem_truth[side].append(tid)
            if s["kind"] == "post":
                posts_det += 1
                posts_ok += pid is not None
            elif tid is not None:
                found.add(tid)
            else:
                false_trees.append(pid or sid or "x=%.2f" % x[0])
        result["sides"][side] = {
            "trees_visible": len(visible), "trees_found": len(found & visible),
            "missed": sorted(visible - found),
            "posts_true": len(poles), "posts_detected": posts_det,
            "posts_detected_correct": posts_ok,
            "false_trees": false_trees,
        }
    assoc = json.load(open(os.path.join(a.ws, "trunk_association.json")))
    paired = correct = 0
    wrong, final_false, one_side = [], [], 0
    for t in assoc["trees"]:
        if t["status"] != "both":
            one_side += 1
            side = "front" if "front_stem" in t else "back"
            if stem_truth[side][t[side + "_stem"]] is None:
                final_false.append(t["id"])
            continue
        paired += 1
        f = stem_truth["front"][t["front_stem"]]
        b = stem_truth["back"][t["back_stem"]]
        if f is not None and f == b:
            correct += 1
        else:
            wrong.append("%s: front %s, back %s" % (t["id"], f, b))
    both_visible = sum(
        1 for tr in gt["trees"]
        if all(tr.get("synth", {}).get("captured_" + s,
                                        tr.get("synth", {}).get("captured",
                                                                True))
               for s in ("front", "back")))
    result["association"] = {"paired": paired, "correct": correct,
                             "one_side": one_side,
                             "false_trees": final_false,
                             "both_visible": both_visible, "wrong": wrong,
                             "ambiguous": assoc["ambiguous"],
                             "confidence": assoc["confidence"]}
    for side, s in result["sides"].items():
        print("%s %s: trees %d/%d found (missed %s), posts %d/%d correct of "
              "%d true, false trees %s" % (
                  result["row"], side, s["trees_found"], s["trees_visible"],
                  s["missed"] or "none", s["posts_detected_correct"],
                  s["posts_detected"], s["posts_true"],
                  s["false_trees"] or "none"))
    r = result["association"]
    print("%s association: %d/%d paired correctly (%d trees seen by both "
          "sides), %d on one side only, ambiguous %s, wrong %s, trees that "
          "are no true trunk %s" % (
              result["row"], r["correct"], r["paired"], r["both_visible"],
              r["one_side"], r["ambiguous"], r["wrong"] or "none",
              r["false_trees"] or "none"))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
