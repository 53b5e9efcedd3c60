#!/usr/bin/python3
"""A user's COLMAP database survives SIGKILL during `treemorph import_annotations`.

Python standard library only (run it with Debian's /usr/bin/python3).

1. A COLMAP 3.8 database is made by stock `colmap database_creator`, with one
   PINHOLE camera and IMAGES image rows added (as feature_extractor would add
   them; no features are needed by import_annotations).
2. Two COCO annotation sets, A and B, each with SHAPES trunk polygons of
   POLY points per image (a big write, so that kills land inside it).
3. Reference states, each made by an uninterrupted run on a copy:
   "empty" (the database as created), "A" (A imported), "A+B" (A then B
   imported: B replaces every image's annotations).
4. KILLS times: copy the "empty" or the "A" database (alternately), start
   `import_annotations` of B on it, SIGKILL it, then check
     * PRAGMA integrity_check is "ok";
     * the treemorph tables (schema, rows, AUTOINCREMENT counter) and the
       stock tables equal exactly the state before (empty / A) or exactly
       the state after (B / A+B), never anything else;
     * stock `colmap database_cleaner` opens the database and exits 0
       (--type matches: there are no matches, so nothing is removed).
   KILLS counts the SIGKILLs delivered (a run that ends before its kill
   moment is checked as well, but not counted). When the kill comes
   (seeded), in turn: a uniform delay over the measured
   duration of an uninterrupted run; a uniform delay between the moment the
   run opened the database (its -wal file appears) and its end, i.e. during
   the validation against the database and the write; and the moment the
   -wal file has grown past a uniform fraction of the largest size it
   reached in the uninterrupted run, i.e. inside the transaction's write.

Exit status 0 when every kill left a before or an after state.

  kill_import_test.py --treemorph BUILD/treemorph --colmap colmap \\
      [--kills 30] [--seed 1] [--images 300] [--shapes 4] [--poly 40] \\
      [--work DIR] [--keep]
"""

import argparse
import json
import os
import random
import shutil
import signal
import sqlite3
import struct
import subprocess
import sys
import tempfile
import time

WIDTH, HEIGHT = 640, 480
WAL_TRACE = []  # (largest -wal size, s to the -wal's creation, s to largest)


def make_database(colmap, path, num_images):
    subprocess.run([colmap, "database_creator", "--database_path", path],
                   check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    con = sqlite3.connect(path)
    params = struct.pack("<4d", 500.0, 500.0, 319.5, 239.5)
    con.execute("INSERT INTO cameras(camera_id, model, width, height, params, "
                "prior_focal_length) VALUES(1, 1, ?, ?, ?, 0)",
                (WIDTH, HEIGHT, params))
    con.executemany(
        "INSERT INTO images(image_id, name, camera_id) VALUES(?, ?, 1)",
        [(i + 1, "frame_%05d.png" % (i + 1)) for i in range(num_images)])
    con.commit()
    con.close()


def make_coco(path, num_images, shapes, poly, variant):
    """COCO instance JSON: `shapes` trunk polygons and one ground per image."""
    rnd = random.Random(variant)
    images, annotations = [], []
    aid = 1
    for i in range(num_images):
        images.append({"id": i + 1, "file_name": "frame_%05d.png" % (i + 1),
                       "width": WIDTH, "height": HEIGHT})
        for s in range(shapes):
            cx = 40 + (s * 97 + variant * 13) % (WIDTH - 80)
            cy = 60 + rnd.random() * (HEIGHT - 120)
            seg = []
            for k in range(poly):
                # A thin vertical band around cx (a trunk), points inside.
                t = k / poly
                x = cx + (10 if k % 2 else -10) + rnd.random()
                y = cy - 40 + 80 * t
                seg += [round(x, 3), round(y, 3)]
            annotations.append({"id": aid, "image_id": i + 1, "category_id": 1,
                                "segmentation": [seg],
                                "attributes": {"tree_id": "T-%02d" % (s + 1)}})
            aid += 1
        annotations.append({"id": aid, "image_id": i + 1, "category_id": 2,
                            "segmentation": [], "bbox": [0, 400, 639, 79],
                            "attributes": {"tree_id": "T-01"}})
        aid += 1
    with open(path, "w") as f:
        json.dump({"images": images, "annotations": annotations,
                   "categories": [{"id": 1, "name": "trunk"},
                                  {"id": 2, "name": "ground"}]}, f)


def state(path):
    """(integrity, content) of the database; content: every table's rows."""
    con = sqlite3.connect(path)
    try:
        integrity = con.execute("PRAGMA integrity_check").fetchall()
        tables = [r[0] for r in con.execute(
            "SELECT name FROM sqlite_master WHERE type='table' ORDER BY name")]
        content = {}
        for t in tables:
            schema = con.execute(
                "SELECT sql FROM sqlite_master WHERE name=?", (t,)).fetchone()
            rows = con.execute('SELECT * FROM "%s"' % t).fetchall()
            content[t] = (schema, sorted(rows, key=repr))
        return integrity, content
    finally:
        con.close()


def copy_db(src, dst):
    for suffix in ("", "-wal", "-shm"):
        if os.path.exists(dst + suffix):
            os.remove(dst + suffix)
    shutil.copyfile(src, dst)


def run_import(treemorph, db, coco, kill=None):
    """Runs import_annotations; kill: None, ("delay", s) or ("wal", bytes).
    Returns (killed, return code, seconds)."""
    cmd = [treemorph, "import_annotations", "--database_path", db,
           "--annotations", coco]
    start = time.monotonic()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE)
    killed = False
    wal = db + "-wal"
    if kill is None:  # watch the -wal file: its largest size, and when
        max_wal, t_open, t_max = 0, None, None
        while p.poll() is None:
            try:
                size = os.path.getsize(wal)
                now = time.monotonic() - start
                if t_open is None:
                    t_open = now
                if size > max_wal:
                    max_wal, t_max = size, now
            except OSError:
                pass
            time.sleep(0.0005)
        WAL_TRACE.append((max_wal, t_open, t_max))
    if kill is not None:
        kind, value = kill
        while p.poll() is None:
            now = time.monotonic() - start
            if kind == "delay" and now >= value:
                break
            if kind == "wal":
                try:
                    if os.path.getsize(wal) >= value:
                        break
                except OSError:
                    pass
            time.sleep(0.0005)
        if p.poll() is None:
            p.send_signal(signal.SIGKILL)
            killed = True
    _, err = p.communicate()
    seconds = time.monotonic() - start
    if not killed and p.returncode != 0:
        sys.exit("kill_import_test: import_annotations failed (%d): %s" %
                 (p.returncode, err.decode(errors="replace")))
    return killed, p.returncode, seconds


def fmt(t):
    return "-" if t is None else "%.3f" % t


def cleaner_opens(colmap, db):
    r = subprocess.run([colmap, "database_cleaner", "--database_path", db,
                        "--type", "matches"], stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE)
    return r.returncode == 0, r.stderr.decode(errors="replace")[-400:]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--treemorph", required=True)
    ap.add_argument("--colmap", default="colmap")
    ap.add_argument("--kills", type=int, default=30)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--images", type=int, default=300)
    ap.add_argument("--shapes", type=int, default=4)
    ap.add_argument("--poly", type=int, default=40)
    ap.add_argument("--work")
    ap.add_argument("--keep", action="store_true")
    args = ap.parse_args()

    work = args.work or tempfile.mkdtemp(prefix="treemorph_kill_")
    os.makedirs(work, exist_ok=True)
    t0 = time.monotonic()
    try:
        empty = os.path.join(work, "empty.db")
        if os.path.exists(empty):
            os.remove(empty)
        make_database(args.colmap, empty, args.images)
        coco_a = os.path.join(work, "a.json")
        coco_b = os.path.join(work, "b.json")
        make_coco(coco_a, args.images, args.shapes, args.poly, 1)
        make_coco(coco_b, args.images, args.shapes, args.poly, 2)

        # Reference states from uninterrupted runs.
        db_a = os.path.join(work, "a.db")
        copy_db(empty, db_a)
        run_import(args.treemorph, db_a, coco_a)
        db_b = os.path.join(work, "b.db")
        copy_db(empty, db_b)
        _, _, dur_b = run_import(args.treemorph, db_b, coco_b)
        wal_size_b, open_b, full_b = WAL_TRACE[-1]
        db_ab = os.path.join(work, "ab.db")
        copy_db(db_a, db_ab)
        _, _, dur_ab = run_import(args.treemorph, db_ab, coco_b)
        wal_size_ab, open_ab, full_ab = WAL_TRACE[-1]
        refs = {}
        for name, path in (("empty", empty), ("A", db_a), ("B", db_b),
                           ("A+B", db_ab)):
            integrity, content = state(path)
            assert integrity == [("ok",)], (name, integrity)
            refs[name] = content
        assert refs["empty"] != refs["B"] and refs["A"] != refs["A+B"]
        n_rows = len(refs["A+B"]["treemorph_annotations"][1])
        print("kill_import_test: %d images, %d annotation rows per import; "
              "uninterrupted import %.2f s (on empty), %.2f s (replacing A); "
              "largest WAL %d / %d bytes, database opened at %s / %s s, WAL "
              "largest at %s / %s s" % (
                  args.images, n_rows, dur_b, dur_ab, wal_size_b, wal_size_ab,
                  fmt(open_b), fmt(open_ab), fmt(full_b), fmt(full_ab)),
              flush=True)

        rnd = random.Random(args.seed)
        victim = os.path.join(work, "victim.db")
        outcome = {"before": 0, "after": 0, "finished": 0}
        bad = []
        kills, k = 0, 0
        # --kills counts SIGKILLs delivered; a run that ends before its kill
        # moment is checked too but not counted (at most 3 x --kills runs).
        while kills < args.kills and k < 3 * args.kills:
            before_name, after_name, src, dur, wal_size, t_open = (
                ("empty", "B", empty, dur_b, wal_size_b, open_b)
                if k % 2 == 0 else
                ("A", "A+B", db_a, dur_ab, wal_size_ab, open_ab))
            mode = (k // 2) % 3
            if mode == 0:  # anywhere in the run
                kill = ("delay", rnd.uniform(0.0, dur * 1.05))
            elif mode == 1:  # after the database is opened: the write
                kill = ("delay", rnd.uniform(t_open or 0.0, dur))
            else:  # once the transaction has written part of its pages
                # (below 95 %: the last frames may come and go between polls)
                kill = ("wal", max(1, int(rnd.uniform(0.0, 0.95) * wal_size)))
            copy_db(src, victim)
            killed, rc, _ = run_import(args.treemorph, victim, coco_b, kill)
            integrity, content = state(victim)
            if content == refs[before_name]:
                which = "before"
            elif content == refs[after_name]:
                which = "after"
            else:
                which = None
            ok_cleaner, cleaner_err = cleaner_opens(args.colmap, victim)
            k += 1
            if killed:
                kills += 1
            else:
                outcome["finished"] += 1
            if integrity != [("ok",)] or which is None or not ok_cleaner:
                bad.append((k, kill, killed, integrity[:3], which, cleaner_err))
                print("kill %d (%s %.4g): BAD integrity=%s state=%s cleaner=%s"
                      % (k, kill[0], kill[1], integrity[:3], which,
                         ok_cleaner), flush=True)
            elif killed:
                outcome[which] += 1
        print("kill_import_test: %d runs, %d killed with SIGKILL (seed %d): "
              "%d left the before state, %d the after state; %d more runs "
              "finished before their kill moment (after state); %d bad; "
              "integrity_check ok and database_cleaner opened every good "
              "one; %.1f s" %
              (k, kills, args.seed, outcome["before"],
               outcome["after"], outcome["finished"],
               len(bad), time.monotonic() - t0))
        if kills < args.kills:
            print("kill_import_test: only %d of %d kills landed" %
                  (kills, args.kills))
            return 1
        return 1 if bad else 0
    finally:
        if not args.keep and not args.work:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
