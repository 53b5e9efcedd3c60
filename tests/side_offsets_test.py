#!/usr/bin/python3
"""scripts/diagnostics/side_offsets.py on known answers: a row's true
cameras (two passes along x, z up) written as a COLMAP TXT model with the
back side turned by a known roll about the row axis and shifted up; the
script must read back that roll and offset, and zero for the exact model.
No build needed (TXT model)."""

import json
import os
import subprocess
import sys
import tempfile

import numpy as np

SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..",
                      "scripts", "diagnostics", "side_offsets.py")


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def quat(r):
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd: the
    largest of the four diagonal combinations, so half-turns work)."""
    t = np.trace(r)
    k = int(np.argmax([t, r[0, 0], r[1, 1], r[2, 2]]))
    if k == 0:
        w = np.sqrt(1 + t) / 2
        q = [w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w),
             (r[1, 0] - r[0, 1]) / (4 * w)]
    else:
        i = k - 1
        j, l = (i + 1) % 3, (i + 2) % 3
        v = np.sqrt(1 + r[i, i] - r[j, j] - r[l, l]) / 2
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (r[l, j] - r[j, l]) / (4 * v)
        q[1 + i] = v
        q[1 + j] = (r[j, i] + r[i, j]) / (4 * v)
        q[1 + l] = (r[l, i] + r[i, l]) / (4 * v)
    return q


def write_case(d, roll, up):
    cams = {"front": [], "back": []}
    # Camera looking along +y (front) or -y (back): x right = +x / -x.
    look = {"front": np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float),
            "back": np.array([[-1, 0, 0], [0, 0, -1], [0, -1, 0]], float)}
    for side, y in (("front", -1.3), ("back", 1.3)):
        for i in range(20):
            c = np.array([0.2 * i, y, 0.9 + 0.1 * (i % 3)])
            cams[side].append({"frame": "%06d" % i, "world_from_camera": {
                "rotation": look[side].tolist(), "translation": c.tolist()}})
    row = os.path.join(d, "row")
    os.makedirs(row)
    with open(os.path.join(row, "ground_truth.json"), "w") as f:
        json.dump({"trees": [], "cameras": cams}, f)
    model = os.path.join(d, "model")
    os.makedirs(model)
    # Estimated back = truth turned by roll^-1 and moved down by `up`, so
    # that the rotation taking it to the truth is +roll.
    r_err = rot_x(roll).T
    with open(os.path.join(model, "images.txt"), "w") as f:
        k = 1
        for side in ("front", "back"):
            for c in cams[side]:
                r = np.array(c["world_from_camera"]["rotation"])
                t = np.array(c["world_from_camera"]["translation"])
                if side == "back":
                    r, t = r_err @ r, r_err @ t - np.array([0, 0, up])
                rcw = r.T
                f.write("%d %s %s 1 %s/%s.png\n\n" % (
                    k, " ".join("%.12f" % v for v in quat(rcw)),
                    " ".join("%.12f" % v for v in -rcw @ t), side, c["frame"]))
                k += 1
    return row, model


def run(row, model, d):
    out = os.path.join(d, "out.json")
    r = subprocess.run(["/usr/bin/python3", SCRIPT, row, d, "--model", model,
                        "--json", out], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    with open(out) as f:
        return json.load(f)


def main():
    with tempfile.TemporaryDirectory() as d:
        row, model = write_case(os.path.join(d, "exact"), 0.0, 0.0)
        res = run(row, model, os.path.join(d, "exact"))
        assert res["all_cameras_rigid"]["ate_rms_mm"] < 1e-6, res
        assert abs(res["back_against_front"]["back_rotation_mrad"]
                   ["roll_about_row"]) < 1e-6, res
        row, model = write_case(os.path.join(d, "rolled"), 0.004, 0.01)
        res = run(row, model, os.path.join(d, "rolled"))
        rot = res["back_against_front"]["back_rotation_mrad"]
        assert abs(rot["roll_about_row"] - 4.0) < 1e-6, rot
        assert abs(rot["pitch_across"]) < 1e-6 and abs(rot["yaw_up"]) < 1e-6
        assert res["all_cameras_rigid"]["sides_apart_mm"] > 1.0, res
        # A model without back cameras is an error, not a number.
        with open(os.path.join(model, "images.txt")) as f:
            front_only = [l for l in f if "back/" not in l]
        with open(os.path.join(model, "images.txt"), "w") as f:
            f.writelines(front_only)
        r = subprocess.run(["/usr/bin/python3", SCRIPT, row, d, "--model",
                            model], capture_output=True, text=True)
        assert r.returncode != 0 and "back cameras" in r.stdout + r.stderr, r
    print("side_offsets_test: ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
