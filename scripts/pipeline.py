#!/usr/bin/python3
"""treemorph row pipeline: every stage of the paper for one row, resumable.

    scripts/run_row.sh ROW WORKSPACE [--from STAGE] [--to STAGE] [--only STAGE]
                                     [--list] [--config FILE] [--force]

Stages (in order; `--list` prints them with their inputs and outputs):
  validate              treemorph validate_row
  reconstruct_front     scripts/reconstruct_side.sh (stock COLMAP SfM with
  reconstruct_back        vocabulary-tree loop closure, then depth-aware BA)
  refine_depth_front    treemorph refine_depth (TSDF + floating-pixel filter)
  refine_depth_back
  annotations_front     treemorph import_annotations into the side's COLMAP
  annotations_back        database (+ propagate_annotations proposals for
                          trees with too few annotated frames)
  semantics_front       treemorph extract_semantics (trunk cylinders, Eq. (4);
  semantics_back          local grounds, modified RANSAC)
  align_sides           treemorph align_sides (A x = b, Eqs. (5)-(7), LM)
  semantic_ba           treemorph semantic_ba (Eq. (9)) -> WORKSPACE/merged
  fuse_cloud            treemorph fuse_cloud -> WORKSPACE/fused_cloud.ply
  build_trees           treemorph build_trees (Eq. (8)) -> WORKSPACE/trees.json
  measure_trees         treemorph measure_trees -> WORKSPACE/measurements.csv,
                          measurements.json, trees/*.ply, merged_cloud.ply
                          (segmentation labels)
  report                scripts/make_report.py -> WORKSPACE/report.html
  evaluate              treemorph evaluate_measurements (only when the row has
                          ground_truth.json) -> WORKSPACE/evaluation.json

A finished stage is skipped when its inputs, its command and its part of the
configuration are unchanged (a signature of file sizes and modification
times, kept in WORKSPACE/.treemorph/stamps/). `--from STAGE` re-runs STAGE
and everything after it, and never runs a stage before it (their outputs
must exist: e.g. your own COLMAP models in WORKSPACE/SIDE/sparse/0 and
metric/; such a stage that no run_row ran is adopted, i.e. stamped as it
is, so that later runs without --from keep it too until its inputs
change); `--to STAGE` stops after STAGE; `--only STAGE`
runs one stage (its inputs must
exist). Each stage logs to WORKSPACE/logs/STAGE.log; WORKSPACE/timings.json
holds every stage's wall time and peak memory (resident set of its largest
process). The configuration is WORKSPACE/config.json,
written with the defaults on the first run (every key documented in it);
edit it and run again: the stages whose part changed re-run.

One run at a time per workspace: a run holds a lock on WORKSPACE/.lock
(see WorkspaceLock); a second run_row.sh on the same workspace stops at once,
naming the pid of the one that holds it, and changes nothing. `--only STAGE`
runs (scripts/Snakefile) may share a workspace as long as their stages
differ. `--list` takes no lock. The lock goes with the process, however it
ends, so it is never stale. A run killed in the middle of a stage (even
SIGKILL) leaves that stage without a stamp: started again, it skips the
finished stages and runs the killed one again.

Exit status: 0 on success, 1 when a stage fails (its name, the input it
complained about and its log are printed; what earlier stages wrote stays),
2 on a usage error, 3 when another run holds the workspace, 128 + N when
stopped by signal N (SIGINT, SIGTERM, SIGHUP; the stage command is stopped
too, finished stages are kept).
"""

import argparse
import copy
import fcntl
import glob
import hashlib
import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
SIDES = ("front", "back")

# The defaults of WORKSPACE/config.json. "_doc" keys explain the section;
# every "args" list is passed verbatim to the stage's command (see
# `treemorph COMMAND --help` for what each accepts).
DEFAULT_CONFIG = {
    "_doc": "treemorph run_row configuration. Edit and re-run run_row.sh: "
            "only the stages whose section (or inputs) changed run again. "
            "'args' lists are extra flags passed verbatim to the stage's "
            "command; `build/treemorph COMMAND --help` lists them.",
    "num_threads": 0,
    "_doc_num_threads": "threads for COLMAP and Ceres; 0 = all cores",
    "reconstruct": {
        "_doc": "SfM per side (scripts/reconstruct_side.sh), then treemorph "
                "depth_ba (Eq. (2)). sfm 'fast': stock SIFT, poses from the "
                "row's depth (treemorph rgbd_sfm), pairs and guided matches "
                "from those poses, stock point_triangulator; 'stock': "
                "sequential matching + vocabulary-tree loop detection + "
                "mapper (the reference; bench/RESULTS.md session 12 compares "
                "them; sequential_overlap and vocab_tree_* apply to stock "
                "only)",
        "sfm": "fast",
        "rgbd_sfm_args": [],
        "sift_max_features": 4096,
        "sequential_overlap": 10,
        "vocab_tree_words": 512,
        "vocab_tree_branching": 8,
        "vocab_tree_max_images": 100,
        "depth_ba_args": [],
    },
    "refine_depth": {
        "_doc": "TSDF fusion of the closest frames + floating-pixel filter; "
                "frames: 'annotated' refines the annotated frames and their "
                "neighbours (what trunk fitting uses; the other frames get "
                "the floating-pixel filter only), 'all' every frame; "
                "enabled=false uses the raw depth downstream",
        "enabled": True,
        "frames": "annotated",
        "args": [],
    },
    "annotations": {
        "_doc": "mode 'manual': import the LabelMe annotations of each side "
                "(ROW/SIDE/annotations) into its COLMAP database; trees with "
                "fewer than propagate_below annotated trunk frames on a side "
                "get proposals (WORKSPACE/SIDE/proposals, for review in "
                "LabelMe); 0 = never propagate. mode 'auto': no hand "
                "annotation: treemorph detect_trunks finds each side's "
                "trunks, associate_trunks numbers the trees along the row "
                "and draws them into WORKSPACE/SIDE/annotations_auto (open "
                "them in LabelMe, correct, run again from "
                "associate_trunks's successors). mode 'both': manual, and "
                "the detections cross-check the hand annotations "
                "(WORKSPACE/annotation_check.json: ids on different trunks, "
                "trees annotated on one side only, trunks nobody annotated). "
                "mode '' (default): manual when both sides have annotation "
                "files, else auto",
        "mode": "",
        "detect_args": [],
        "associate_args": [],
        "propagate_below": 2,
        "propagate_args": [],
    },
    "extract_semantics": {
        "_doc": "trunk cylinders per annotated frame (RANSAC + 2D edges + "
                "Ceres, Eq. (4)), local ground planes (modified RANSAC) and, "
                "beyond the paper, trellis poles along the trunk line "
                "(args [\"--detect_poles\", \"0\"] turns them off)",
        "measurement_height_m": 0.3,
        "args": [],
    },
    "align_sides": {"_doc": "initial transformation, Eqs. (5)-(7); poles "
                            "found on both sides set the relative tilt "
                            "(args [\"--use_poles\", \"0\"]: the paper's "
                            "equations alone)",
                    "args": []},
    "semantic_ba": {"_doc": "semantic bundle adjustment, Eq. (9)",
                    "args": []},
    "fuse_cloud": {
        "_doc": "merged dense cloud from the (refined) depth of every "
                "registered frame, voxel-averaged, without the points that "
                "the frames see through (args e.g. --free_space_filter 0, "
                "--free_space_stride 2; treemorph fuse_cloud --help)",
        "voxel_m": 0.02,
        "args": [],
    },
    "build_trees": {"_doc": "two-sided trunk diameter, Eq. (8)", "args": []},
    "measure_trees": {
        "_doc": "segmentation, canopy volume (alpha shape / convex hull / "
                "cylinder), height; alpha_radius_m: the paper's fixed 0.8 m "
                "(default), or 0 = automatic (smallest radius whose shape is "
                "one solid without interior voids; it fails on canopies seen "
                "as an open shell, where a thin shell already has no voids)",
        "alpha_radius_m": 0.8,
        "args": [],
    },
    "report": {"_doc": "report.html (matplotlib figures)", "enabled": True},
}


class StageError(Exception):
    pass


# Exit status when another run holds the workspace.
EXIT_BUSY = 3


class WorkspaceBusy(Exception):
    pass


class Terminated(BaseException):
    """SIGTERM or SIGHUP, raised like KeyboardInterrupt (see run_stage)."""

    def __init__(self, signum):
        BaseException.__init__(self, signum)
        self.signum = signum


def _on_signal(signum, frame):
    raise Terminated(signum)


def _pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's process
    except OSError:
        return False
    return True


def _read_holder(path):
    """The record ({"pid", "started", ["only"]}) a lock's holder wrote."""
    try:
        with open(path) as f:
            rec = json.loads(f.read())
    except (OSError, ValueError):
        return None
    if isinstance(rec, dict) and isinstance(rec.get("pid"), int):
        return rec
    return None


class WorkspaceLock:
    """One run at a time per workspace, with flock(2).

    Two runs on one workspace would write the same files at once (a side's
    COLMAP database, models, stamps, timings.json). A run takes a
    non-blocking flock on WORKSPACE/.lock before any stage and keeps the
    descriptor open until it ends; the kernel drops the lock when the process
    dies, however it dies, so there is never a stale lock to remove. The
    holder writes its pid and start time into the file (after it holds the
    lock: a run that does not get it changes nothing, not even the file) for
    the message of the run that is refused.

    Who may share a workspace: scripts/Snakefile runs one `run_row.sh --only
    STAGE` per rule, and Snakemake runs the rules of one row at the same
    time whenever neither needs the other's output: reconstruct_front beside
    reconstruct_back, refine_depth_front beside annotations_front or
    semantics_back, fuse_cloud beside build_trees (both need only merged/).
    Those stages write disjoint files (their own outputs, logs/STAGE.log,
    stamps/STAGE.json; timings.json is merged under its own short lock, see
    update_timings), and an exclusive workspace lock for --only would make
    such a Snakemake run fail. So:
      - a run of several stages (no --only: the default, --from, --to,
        --force) takes WORKSPACE/.lock exclusively: nothing else runs in
        the workspace while it does;
      - `--only STAGE` takes WORKSPACE/.lock shared (other --only runs may
        hold it too, a run of several stages may not) and
        WORKSPACE/.treemorph/locks/STAGE.lock exclusively (the same stage
        twice at once is refused);
      - --list takes nothing (it reads; at most it writes the default
        config.json of a new workspace, atomically).
    The stage commands inherit the lock descriptors (run_stage's pass_fds):
    when run_row itself is killed while its stage command runs on, orphaned,
    the workspace stays locked until that command exits too, so that a
    restart never runs the same stage twice at once.
    """

    def __init__(self, ws):
        self.ws = ws
        self.path = os.path.join(ws, ".lock")
        self.stage_dir = os.path.join(ws, ".treemorph", "locks")
        self.started = time.strftime("%Y-%m-%d %H:%M:%S %z")
        self.held = []  # (fd, whether this run wrote its record into it)

    @property
    def fds(self):
        return [fd for fd, _ in self.held]

    def _flock(self, path, how):
        """The descriptor of `path` locked with `how`, None when another
        process holds it; raises OSError when the file system cannot lock."""
        # O_CREAT without O_TRUNC: the holder's record stays until we hold it.
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, how | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return None
        except OSError:
            os.close(fd)
            raise
        return fd

    def _hold(self, path, how, record):
        try:
            fd = self._flock(path, how)
        except OSError as e:
            # ENOLCK and the like (a file system without locks): run as
            # before there was a lock rather than not at all.
            print("run_row: warning: %s: cannot lock (%s); running without "
                  "the workspace lock" % (path, e.strerror), file=sys.stderr)
            return True
        if fd is None:
            return False
        if record:
            data = (json.dumps(dict(record, pid=os.getpid(),
                                    started=self.started)) + "\n").encode()
            os.ftruncate(fd, 0)
            os.pwrite(fd, data, 0)
        self.held.append((fd, bool(record)))
        return True

    def acquire(self, only=None):
        """The workspace: exclusive, or shared for an --only run."""
        if only:
            ok = self._hold(self.path, fcntl.LOCK_SH, None)
        else:
            ok = self._hold(self.path, fcntl.LOCK_EX, {"mode": "run"})
        if not ok:
            raise WorkspaceBusy(self._busy_message(None))

    def acquire_stage(self, stage):
        """The stage of an --only run, after acquire(only=stage)."""
        os.makedirs(self.stage_dir, exist_ok=True)
        if not self._hold(os.path.join(self.stage_dir, stage + ".lock"),
                          fcntl.LOCK_EX, {"mode": "only", "only": stage}):
            raise WorkspaceBusy(self._busy_message(stage))

    def release(self):
        for fd, wrote in reversed(self.held):
            try:
                if wrote:
                    os.ftruncate(fd, 0)  # no record of a run that ended
                os.close(fd)
            except OSError:
                pass
        self.held = []

    def _busy_message(self, stage):
        if stage is not None:
            paths = [os.path.join(self.stage_dir, stage + ".lock")]
            what = "is running stage %s in this workspace" % stage
        else:
            # The holder is a run of several stages (its record is in
            # .lock) or one or more --only runs (theirs are in locks/).
            paths = [self.path] + sorted(
                glob.glob(os.path.join(glob.escape(self.stage_dir), "*.lock")))
            what = "is using this workspace"
        holders = []
        for _ in range(20):
            holders = [h for h in map(_read_holder, paths) if h]
            if holders:
                break
            time.sleep(0.02)  # the holder writes its record just after
        live = [h for h in holders if _pid_alive(h["pid"])]
        h = (live or holders or [None])[0]
        if h is None:
            who = "pid unknown"
        else:
            who = "pid %d" % h["pid"]
            if h.get("only") and stage is None:
                who += ", --only %s" % h["only"]
            who += ", started %s" % h.get("started", "?")
            if not live:
                who += "; it is gone but a stage command it started still runs"
        return ("error: %s: another run_row.sh (%s) %s; wait for it or use "
                "another workspace" % (self.ws, who, what))


def merge_defaults(user, defaults):
    """Fills missing keys of `user` from `defaults` (recursively)."""
    out = copy.deepcopy(user)
    for k, v in defaults.items():
        if k not in out:
            out[k] = copy.deepcopy(v)
        elif isinstance(v, dict) and isinstance(out[k], dict):
            out[k] = merge_defaults(out[k], v)
    return out


def check_config(cfg, path):
    def fail(msg):
        raise StageError("error: %s: %s" % (path, msg))

    for k in cfg:
        if k.startswith("_"):
            continue
        if k not in DEFAULT_CONFIG:
            fail("unknown key '%s' (known: %s)" % (
                k, ", ".join(x for x in DEFAULT_CONFIG if not x.startswith("_"))))
        d = DEFAULT_CONFIG[k]
        v = cfg[k]
        if isinstance(d, dict):
            if not isinstance(v, dict):
                fail("'%s' must be an object" % k)
            for kk, vv in v.items():
                if kk.startswith("_"):
                    continue
                if kk not in d:
                    fail("unknown key '%s.%s'" % (k, kk))
                dv = d[kk]
                if isinstance(dv, list):
                    if not isinstance(vv, list) or not all(
                            isinstance(a, str) for a in vv):
                        fail("'%s.%s' must be a list of strings" % (k, kk))
                elif isinstance(dv, str):
                    if not isinstance(vv, str):
                        fail("'%s.%s' must be a string" % (k, kk))
                elif isinstance(dv, bool):
                    if not isinstance(vv, bool):
                        fail("'%s.%s' must be true or false" % (k, kk))
                elif isinstance(dv, (int, float)):
                    if isinstance(vv, bool) or not isinstance(vv, (int, float)):
                        fail("'%s.%s' must be a number" % (k, kk))
                    if vv < 0:
                        fail("'%s.%s' must be >= 0" % (k, kk))
        elif isinstance(d, int):
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                fail("'%s' must be an integer >= 0" % k)


def load_config(ws, explicit):
    path = explicit or os.path.join(ws, "config.json")
    if os.path.exists(path):
        try:
            with open(path) as f:
                user = json.load(f)
        except (OSError, ValueError) as e:
            raise StageError("error: %s: %s" % (path, e))
        if not isinstance(user, dict):
            raise StageError("error: %s: must hold a JSON object" % path)
        check_config(user, path)
        cfg = merge_defaults(user, DEFAULT_CONFIG)
    else:
        cfg = copy.deepcopy(DEFAULT_CONFIG)
        write_json_atomically(path, cfg)
        print("run_row: wrote the default configuration to %s" % path)
    return cfg, path


def write_json_atomically(path, obj):
    tmp = "%s.tmp.%d" % (path, os.getpid())
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)


def read_timings(path):
    try:
        with open(path) as f:
            stages = json.load(f).get("stages", {})
    except (OSError, ValueError, AttributeError):
        return {}
    return stages if isinstance(stages, dict) else {}


def update_timings(ws, changes, row, t_start, final=False):
    """Writes WORKSPACE/timings.json with this run's entries (`changes`,
    stage -> entry) over what the file holds now. --only runs of one
    workspace may run at the same time (scripts/Snakefile): the read and the
    write hold WORKSPACE/.treemorph/timings.lock, so no run drops the
    entry another just wrote. Returns every stage's entry."""
    path = os.path.join(ws, "timings.json")
    fd = None
    try:
        fd = os.open(os.path.join(ws, ".treemorph", "timings.lock"),
                     os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        fcntl.flock(fd, fcntl.LOCK_EX)  # held for a read and a write
    except OSError:
        pass  # no locks on this file system: write as before
    try:
        stages = read_timings(path)
        stages.update(copy.deepcopy(changes))
        doc = {"stages": stages, "row": row,
               "total_seconds_this_run": round(time.time() - t_start, 3)}
        if final:
            doc["total_seconds_all_stages"] = round(sum(
                v["seconds"] for v in stages.values()
                if isinstance(v, dict) and
                isinstance(v.get("seconds"), (int, float))), 3)
        write_json_atomically(path, doc)
        return stages
    finally:
        if fd is not None:
            os.close(fd)


def tree_signature(h, path):
    """Feeds sizes and mtimes of `path` (file or folder, recursive)."""
    if not os.path.exists(path):
        h.update(("missing %s\n" % path).encode())
        return
    if os.path.isfile(path):
        st = os.stat(path)
        h.update(("f %s %d %d\n" % (path, st.st_size, st.st_mtime_ns)).encode())
        return
    for root, dirs, files in os.walk(path):
        dirs.sort()
        for name in sorted(files):
            p = os.path.join(root, name)
            st = os.stat(p)
            h.update(("f %s %d %d\n" % (os.path.relpath(p, path), st.st_size,
                                        st.st_mtime_ns)).encode())


class Stage:
    def __init__(self, name, argv, inputs, outputs, config_keys, env=None,
                 summary="", cwd=None):
        self.name = name
        self.argv = argv
        self.inputs = inputs
        self.outputs = outputs
        self.config_keys = config_keys
        self.env = env or {}
        self.summary = summary

    def signature(self, cfg):
        # The programs' paths are left out (a rebuilt or moved binary does not
        # invalidate finished work); their arguments, environment settings,
        # configuration section and input files are in.
        h = hashlib.sha256()
        h.update(json.dumps(self.argv[1:]).encode())
        h.update(json.dumps(sorted((k, v) for k, v in self.env.items()
                                   if k != "TREEMORPH")).encode())
        for k in self.config_keys:
            h.update(json.dumps(cfg.get(k), sort_keys=True).encode())
        for p in self.inputs:
            tree_signature(h, p)
        return h.hexdigest()


def treemorph_binary():
    b = os.environ.get("TREEMORPH", os.path.join(REPO, "build", "treemorph"))
    if not os.access(b, os.X_OK):
        raise StageError("error: %s: treemorph binary not found (build it with "
                         "scripts/test.sh, or set TREEMORPH)" % b)
    return b


def annotation_mode(row, an):
    """'manual' or 'auto' (annotations.mode; '' = manual when both sides of
    the row have annotation files)."""
    mode = an.get("mode", "")
    if mode not in ("", "auto", "manual", "both"):
        raise StageError("error: config.json: annotations.mode must be "
                         "'auto', 'manual', 'both' or '' (got %r)" % (mode,))
    if mode == "":
        mode = ("manual" if all(side_annotated(row, s) for s in SIDES)
                else "auto")
    return mode


def side_annotated(row, side):
    d = os.path.join(row, side, "annotations")
    return os.path.isdir(d) and any(n.endswith(".json") for n in os.listdir(d))


def trunk_frames_per_tree(row, side):
    """tree id -> number of annotated trunk frames of the side (LabelMe)."""
    counts = {}
    d = os.path.join(row, side, "annotations")
    if not os.path.isdir(d):
        return counts
    for n in sorted(os.listdir(d)):
        if not n.endswith(".json"):
            continue
        try:
            with open(os.path.join(d, n)) as f:
                shapes = json.load(f).get("shapes", [])
        except (OSError, ValueError):
            continue  # import_annotations names the broken file
        seen = set()
        for s in shapes:
            label = s.get("label", "") if isinstance(s, dict) else ""
            if label.startswith("trunk:"):
                seen.add(label[len("trunk:"):])
        for t in seen:
            counts[t] = counts.get(t, 0) + 1
    return counts


def build_stages(row, ws, cfg):
    tm = treemorph_binary()
    threads = cfg["num_threads"] or os.cpu_count() or 1
    py = "/usr/bin/python3"
    st = []
    st.append(Stage("validate", [tm, "validate_row", "--row_path", row],
                    [os.path.join(row, "rig.json")], [], [],
                    summary="checks the row against the dataset contract"))
    rc = cfg["reconstruct"]
    for side in SIDES:
        s = os.path.join(ws, side)
        env = {
            "TREEMORPH": tm,
            "NUM_THREADS": str(threads),
            "SIFT_MAX_FEATURES": str(rc["sift_max_features"]),
            "SEQ_OVERLAP": str(rc["sequential_overlap"]),
            "VOCAB_WORDS": str(rc["vocab_tree_words"]),
            "VOCAB_BRANCHING": str(rc["vocab_tree_branching"]),
            "VOCAB_MAX_IMAGES": str(rc["vocab_tree_max_images"]),
            "DEPTH_BA_ARGS": " ".join(shlex.quote(a)
                                      for a in rc["depth_ba_args"]),
            "SFM": str(rc.get("sfm", "fast")),
            "RGBD_SFM_ARGS": " ".join(shlex.quote(a)
                                      for a in rc.get("rgbd_sfm_args", [])),
            "TREEMORPH_PROGRESS": "1",
        }
        st.append(Stage(
            "reconstruct_" + side,
            [os.path.join(HERE, "reconstruct_side.sh"), row, side, ws],
            [os.path.join(row, "rig.json"), os.path.join(row, side, "color"),
             os.path.join(row, side, "depth")],
            [os.path.join(s, "sparse", "0"), os.path.join(s, "metric")],
            ["reconstruct", "num_threads"], env=env,
            summary="SfM (%s path) + depth-aware BA (Eq. (2))"
                    % rc.get("sfm", "fast")))
    an = cfg["annotations"]
    mode = annotation_mode(row, an)
    ann_dirs = {side: (os.path.join(ws, side, "annotations_auto")
                       if mode == "auto"
                       else os.path.join(row, side, "annotations"))
                for side in SIDES}
    if mode in ("auto", "both"):
        for side in SIDES:
            s = os.path.join(ws, side)
            st.append(Stage(
                "detect_trunks_" + side,
                [tm, "detect_trunks", "--row_path", row, "--workspace", ws,
                 "--side", side, "--input_path", os.path.join(s, "metric"),
                 "--depth_path", os.path.join(row, side, "depth"),
                 "--output", os.path.join(s, "trunk_detections.json")]
                + an["detect_args"],
                [os.path.join(s, "metric"), os.path.join(row, side, "depth")],
                [os.path.join(s, "trunk_detections.json")], ["annotations"],
                summary="trunks found without annotation"))
    if mode == "auto":
        st.append(Stage(
            "associate_trunks",
            [tm, "associate_trunks", "--row_path", row, "--workspace", ws,
             "--depth_subdir", "",
             "--measurement_height_m",
             repr(cfg["extract_semantics"]["measurement_height_m"])]
            + an["associate_args"],
            [os.path.join(ws, side, "trunk_detections.json") for side in SIDES]
            + [os.path.join(ws, side, "metric") for side in SIDES],
            [os.path.join(ws, "trunk_association.json")]
            + [ann_dirs[side] for side in SIDES],
            ["annotations", "extract_semantics"],
            summary="tree ids along the row, LabelMe files drawn"))
    depth_dirs = {}
    for side in SIDES:
        s = os.path.join(ws, side)
        if cfg["refine_depth"]["enabled"]:
            depth_dirs[side] = os.path.join(s, "depth_refined")
            st.append(Stage(
                "refine_depth_" + side,
                [tm, "refine_depth", "--row_path", row, "--side", side,
                 "--input_path", os.path.join(s, "metric"),
                 "--output_path", depth_dirs[side],
                 "--frames", cfg["refine_depth"]["frames"],
                 "--annotations_path", ann_dirs[side],
                 "--num_threads", str(threads)]
                + cfg["refine_depth"]["args"],
                [os.path.join(s, "metric"), os.path.join(row, side, "depth"),
                 ann_dirs[side]],
                [depth_dirs[side]], ["refine_depth"],
                summary="TSDF fusion + floating-pixel filter"))
        else:
            depth_dirs[side] = os.path.join(row, side, "depth")
    for side in SIDES:
        s = os.path.join(ws, side)
        ann = ann_dirs[side]
        argv = [tm, "import_annotations", "--database_path",
                os.path.join(s, "database.db"), "--annotations", ann]
        outputs = []
        below = an["propagate_below"] if mode == "manual" else 0
        counts = trunk_frames_per_tree(row, side)
        sparse_trees = sorted(t for t, n in counts.items() if n < below)
        if sparse_trees:
            prop = os.path.join(s, "proposals")
            outputs.append(prop)
            argv = ["/bin/sh", "-c",
                    " ".join(shlex.quote(a) for a in argv) + " && " +
                    " ".join(shlex.quote(a) for a in
                             [tm, "propagate_annotations", "--row_path", row,
                              "--side", side, "--input_path",
                              os.path.join(s, "metric"), "--output_path", prop]
                             + an["propagate_args"])]
        st.append(Stage(
            "annotations_" + side, argv,
            [ann, os.path.join(s, "sparse", "0")], outputs, ["annotations"],
            summary=("LabelMe annotations into the COLMAP database"
                     if mode == "manual" else
                     "the detected trunks' LabelMe files into the COLMAP "
                     "database")
                    + (" (+ proposals for %s)" % ", ".join(sparse_trees)
                       if sparse_trees else "")))
    es = cfg["extract_semantics"]
    for side in SIDES:
        s = os.path.join(ws, side)
        st.append(Stage(
            "semantics_" + side,
            [tm, "extract_semantics", "--row_path", row, "--side", side,
             "--input_path", os.path.join(s, "metric"),
             "--depth_path", depth_dirs[side],
             "--output", os.path.join(s, "semantics.json"),
             "--report_path", os.path.join(s, "semantics_report.json"),
             "--measurement_height_m", repr(es["measurement_height_m"]),
             "--annotations_path", ann_dirs[side],
             "--num_threads", str(threads)] + es["args"],
            [os.path.join(s, "metric"), depth_dirs[side], ann_dirs[side]],
            [os.path.join(s, "semantics.json")], ["extract_semantics"],
            summary="trunk cylinders (Eq. (4)) and local grounds"))
    if mode == "both":
        st.append(Stage(
            "check_annotations",
            [tm, "check_annotations", "--workspace", ws],
            [os.path.join(ws, side, n) for side in SIDES
             for n in ("semantics.json", "trunk_detections.json")],
            [os.path.join(ws, "annotation_check.json")], ["annotations"],
            summary="hand annotations cross-checked by the detections"))
    st.append(Stage(
        "align_sides",
        [tm, "align_sides",
         "--front_semantics", os.path.join(ws, "front", "semantics.json"),
         "--back_semantics", os.path.join(ws, "back", "semantics.json"),
         "--output", os.path.join(ws, "initial_transform.json")]
        + cfg["align_sides"]["args"],
        [os.path.join(ws, side, "semantics.json") for side in SIDES],
        [os.path.join(ws, "initial_transform.json")], ["align_sides"],
        summary="initial transformation, Eqs. (5)-(7)"))
    st.append(Stage(
        "semantic_ba",
        [tm, "semantic_ba", "--row_path", row, "--workspace", ws,
         "--num_threads", str(threads)] + cfg["semantic_ba"]["args"],
        [os.path.join(ws, "initial_transform.json")]
        + [os.path.join(ws, side, n) for side in SIDES
           for n in ("metric", "semantics.json")],
        [os.path.join(ws, "merged"), os.path.join(ws, "alignment.json")],
        ["semantic_ba"], summary="semantic bundle adjustment, Eq. (9)"))
    depth_subdir = "depth_refined" if cfg["refine_depth"]["enabled"] else ""
    fuse = [tm, "fuse_cloud", "--row_path", row, "--workspace", ws,
            "--output", os.path.join(ws, "fused_cloud.ply"),
            "--voxel_m", repr(cfg["fuse_cloud"]["voxel_m"])]
    build = [tm, "build_trees", "--row_path", row, "--workspace", ws,
             "--front_annotations_path", ann_dirs["front"],
             "--back_annotations_path", ann_dirs["back"],
             "--output", os.path.join(ws, "trees.json"),
             "--measurement_height_m", repr(es["measurement_height_m"])]
    if depth_subdir:
        fuse += ["--depth_subdir", depth_subdir]
        build += ["--depth_subdir", depth_subdir]
    st.append(Stage(
        "fuse_cloud", fuse + cfg["fuse_cloud"]["args"],
        [os.path.join(ws, "merged")] + [depth_dirs[s] for s in SIDES],
        [os.path.join(ws, "fused_cloud.ply")], ["fuse_cloud"],
        summary="merged dense cloud"))
    st.append(Stage(
        "build_trees", build + cfg["build_trees"]["args"],
        [os.path.join(ws, "merged")] + [depth_dirs[s] for s in SIDES],
        [os.path.join(ws, "trees.json")], ["build_trees", "extract_semantics"],
        summary="two-sided trunk diameter, Eq. (8)"))
    # The results go at the top of the workspace, beside alignment.json and
    # the models (docs/results.md).
    results = ws
    mt = cfg["measure_trees"]
    argv = [tm, "measure_trees", "--trees_path", os.path.join(ws, "trees.json"),
            "--points_path", os.path.join(ws, "fused_cloud.ply"),
            "--model_path", os.path.join(ws, "merged"),
            "--output_path", results]
    if mt["alpha_radius_m"] > 0:
        argv += ["--alpha_radius_m", repr(mt["alpha_radius_m"])]
    st.append(Stage(
        "measure_trees", argv + mt["args"],
        [os.path.join(ws, "trees.json"), os.path.join(ws, "fused_cloud.ply"),
         os.path.join(ws, "merged")],
        [os.path.join(results, "measurements.csv")], ["measure_trees"],
        summary="segmentation, volumes, height -> measurements.csv, ..."))
    gt = os.path.join(row, "ground_truth.json")
    if cfg["report"]["enabled"]:
        argv = [py, os.path.join(HERE, "make_report.py"), "--results", results,
                "--workspace", ws, "--output",
                os.path.join(results, "report.html")]
        if os.path.exists(gt):
            argv += ["--ground_truth", gt]
        st.append(Stage(
            "report", argv,
            [os.path.join(results, "measurements.csv"),
             os.path.join(results, "measurements.json"),
             os.path.join(ws, "alignment.json"), gt,
             os.path.join(ws, "trunk_association.json"),
             os.path.join(HERE, "make_report.py")],
            [os.path.join(results, "report.html")], ["report"],
            summary="report.html"))
    if os.path.exists(gt):
        st.append(Stage(
            "evaluate",
            [tm, "evaluate_measurements", "--measurements",
             os.path.join(results, "measurements.csv"), "--ground_truth", gt,
             "--output", os.path.join(results, "evaluation.json")],
            [os.path.join(results, "measurements.csv"), gt],
            [os.path.join(results, "evaluation.json")], [],
            summary="errors against ground_truth.json"))
    return st


PROGRESS_RE = re.compile(r"\[(\d+)\s*/\s*(\d+)\]")


def fmt_time(s):
    s = int(round(s))
    return "%d:%02d" % (s // 60, s % 60) if s >= 60 else "%d s" % s


def stop_stage_command(proc):
    """Ends the stage command when run_row is interrupted (Ctrl-C, SIGTERM,
    SIGHUP), so that nothing keeps writing into the workspace after the
    run's lock is gone; SIGKILL after 5 s."""
    if proc.poll() is not None:
        return
    try:
        proc.terminate()
        proc.wait(5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    except OSError:
        pass


def run_stage(stage, index, total, ws, tty, pass_fds=()):
    log_path = os.path.join(ws, "logs", stage.name + ".log")
    env = dict(os.environ)
    env.update(stage.env)
    env.setdefault("GLOG_logtostderr", "1")
    t0 = time.time()
    prefix = "[%d/%d] %s" % (index, total, stage.name)
    print("%s: %s" % (prefix, stage.summary), flush=True)
    last_step = -1
    last_error = None
    tmp_log = log_path + ".partial"
    with open(tmp_log, "w") as log:
        log.write("$ %s\n" % " ".join(shlex.quote(a) for a in stage.argv))
        for k, v in sorted(stage.env.items()):
            log.write("# env %s=%s\n" % (k, v))
        log.flush()
        try:
            # pass_fds: the workspace lock (WorkspaceLock) stays held while
            # the command runs, even when run_row itself is killed.
            proc = subprocess.Popen(stage.argv, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, env=env,
                                    text=True, errors="replace", bufsize=1,
                                    pass_fds=tuple(pass_fds))
        except OSError as e:
            raise StageError("error: stage %s could not start %s: %s" %
                             (stage.name, stage.argv[0], e))
        try:
            for line in proc.stdout:
                log.write(line)
                if line.startswith("error:"):
                    last_error = [line.strip()]
                elif last_error is not None and len(last_error) < 6 and \
                        not line.startswith("["):
                    last_error.append(line.rstrip())
                m = PROGRESS_RE.search(line)
                if m and int(m.group(2)) > 0:
                    k, n = int(m.group(1)), int(m.group(2))
                    frac = min(1.0, k / n)
                    label = line.strip()[:48]
                    if tty:
                        bar = "#" * int(30 * frac)
                        sys.stdout.write("\r  [%-30s] %3d%% %s %s\x1b[K" % (
                            bar, 100 * frac, fmt_time(time.time() - t0),
                            label))
                        sys.stdout.flush()
                    else:
                        step = int(10 * frac)
                        if step > last_step:
                            last_step = step
                            print("  %3d%% (%s) %s" % (
                                100 * frac, fmt_time(time.time() - t0),
                                label), flush=True)
            # wait4: the exit status and the resources of this stage's
            # process tree (ru_maxrss: peak resident memory of its largest
            # process, KiB).
            _, status, usage = os.wait4(proc.pid, 0)
        except BaseException:
            # Ctrl-C, SIGTERM, SIGHUP: the command goes too, and no stamp
            # is written, so the next run does this stage again.
            stop_stage_command(proc)
            raise
        proc.returncode = rc = os.waitstatus_to_exitcode(status)
    if tty:
        sys.stdout.write("\r\x1b[K")
    os.replace(tmp_log, log_path)
    dt = time.time() - t0
    if rc != 0:
        msg = ["error: stage %s failed (exit %d) after %s" %
               (stage.name, rc, fmt_time(dt))]
        if last_error:
            msg.append("  the stage said: " + last_error[0])
            msg += ["    " + l for l in last_error[1:]]
        else:
            with open(log_path, errors="replace") as f:
                tail = [l.rstrip() for l in f.readlines()[-5:]]
            msg += ["  " + l for l in tail]
        msg.append("  log: " + log_path)
        raise StageError("\n".join(msg))
    return dt, usage.ru_maxrss / 1024.0


def main():
    ap = argparse.ArgumentParser(
        prog="run_row.sh",
        description="Runs every treemorph stage on one row (resumable).")
    ap.add_argument("row")
    ap.add_argument("workspace")
    ap.add_argument("--from", dest="from_stage", help="re-run from STAGE on")
    ap.add_argument("--to", dest="to_stage", help="stop after STAGE")
    ap.add_argument("--only", help="run only STAGE")
    ap.add_argument("--config", help="configuration file (default "
                    "WORKSPACE/config.json, written with the defaults)")
    ap.add_argument("--force", action="store_true", help="re-run every stage")
    ap.add_argument("--list", action="store_true", help="list the stages")
    a = ap.parse_args()
    lock = None
    try:
        # SIGTERM (kill, a batch system's cancel) and SIGHUP (a closed
        # terminal) end the run like Ctrl-C: the stage command is stopped,
        # finished stages are kept. An ignored signal stays ignored (nohup).
        for sig in (signal.SIGTERM, signal.SIGHUP):
            if signal.getsignal(sig) is not signal.SIG_IGN:
                signal.signal(sig, _on_signal)
        row = os.path.abspath(a.row)
        ws = os.path.abspath(a.workspace)
        if not os.path.isdir(row):
            raise StageError("error: %s: no such row folder" % a.row)
        if not os.path.isfile(os.path.join(row, "rig.json")):
            raise StageError("error: %s: not a row (no rig.json)" % a.row)
        os.makedirs(ws, exist_ok=True)
        if not a.list:
            # Before anything in the workspace is written (WorkspaceLock).
            lock = WorkspaceLock(ws)
            lock.acquire(only=a.only)
        os.makedirs(os.path.join(ws, "logs"), exist_ok=True)
        os.makedirs(os.path.join(ws, ".treemorph", "stamps"), exist_ok=True)
        cfg, cfg_path = load_config(ws, a.config)
        stages = build_stages(row, ws, cfg)
        names = [s.name for s in stages]
        if a.list:
            for s in stages:
                print("%-18s %s\n  in:  %s\n  out: %s" % (
                    s.name, s.summary, " ".join(s.inputs),
                    " ".join(s.outputs) or "-"))
            return 0
        for opt in (a.from_stage, a.to_stage, a.only):
            if opt and opt not in names:
                print("error: unknown stage '%s' (stages: %s)" %
                      (opt, ", ".join(names)), file=sys.stderr)
                return 2
        if a.only:
            lock.acquire_stage(a.only)
        first = names.index(a.from_stage) if a.from_stage else 0
        last = names.index(a.to_stage) if a.to_stage else len(names) - 1
        timings_path = os.path.join(ws, "timings.json")
        timings = read_timings(timings_path)
        # The entries this run changed: timings.json gets them merged over
        # what it holds when written (update_timings).
        changed = {}
        tty = sys.stdout.isatty()
        t_start = time.time()
        print("run_row: row %s -> workspace %s (config %s)" %
              (row, ws, cfg_path))
        for i, stage in enumerate(stages):
            if a.only and stage.name != a.only:
                continue
            if i > last:
                break
            if a.from_stage and i < first:
                # Before --from: never run (its outputs may come from an
                # earlier run, or from the user's own COLMAP models), but
                # they must exist.
                missing = [o for o in stage.outputs if not os.path.exists(o)]
                if missing:
                    print("error: --from %s: the earlier stage %s has not "
                          "produced %s; run without --from, or --from %s" %
                          (a.from_stage, stage.name, missing[0], stage.name),
                          file=sys.stderr)
                    return 1
                # Outputs that no run_row made (no stamp: the user's own
                # COLMAP models, say) are adopted as they are: stamped, so
                # that a later run without --from keeps them too, until
                # their inputs change. A stamped stage keeps its stamp; a
                # stage without outputs (validate) is not adopted.
                stamp = os.path.join(ws, ".treemorph", "stamps",
                                     stage.name + ".json")
                adopted = bool(stage.outputs) and not os.path.exists(stamp)
                if adopted:
                    write_json_atomically(stamp, {
                        "signature": stage.signature(cfg), "seconds": None,
                        "adopted": time.time()})
                print("[%d/%d] %s: before --from, kept%s" %
                      (i + 1, len(stages), stage.name,
                       " (adopted: later runs keep it)" if adopted else ""))
                continue
            stamp = os.path.join(ws, ".treemorph", "stamps",
                                 stage.name + ".json")
            sig = stage.signature(cfg)
            forced = a.force or a.only or i >= first and a.from_stage
            if not forced and os.path.exists(stamp) and all(
                    os.path.exists(o) for o in stage.outputs):
                try:
                    with open(stamp) as f:
                        old = json.load(f)
                except (OSError, ValueError):
                    old = {}
                if old.get("signature") == sig:
                    print("[%d/%d] %s: up to date, skipped" %
                          (i + 1, len(stages), stage.name))
                    if isinstance(timings.get(stage.name), dict):
                        changed[stage.name] = dict(timings[stage.name],
                                                   status="skipped")
                    continue
            # The stamp goes before the stage starts and comes back only
            # when it has finished: a run killed in the middle of the stage
            # (even SIGKILL, which nothing can catch) leaves it without a
            # stamp, so the next run does it again; the finished stages
            # keep theirs and are skipped.
            if os.path.exists(stamp):
                os.remove(stamp)
            try:
                dt, peak_mb = run_stage(stage, i + 1, len(stages), ws, tty,
                                        pass_fds=lock.fds)
            except StageError:
                changed[stage.name] = {"seconds": None, "status": "failed"}
                update_timings(ws, changed, row, t_start)
                raise
            # The signature of the inputs as they were when the stage ran.
            write_json_atomically(stamp, {"signature": sig, "seconds": dt,
                                          "finished": time.time()})
            changed[stage.name] = {"seconds": round(dt, 3), "status": "ran",
                                   "peak_rss_mb": round(peak_mb, 1)}
            update_timings(ws, changed, row, t_start)
            print("[%d/%d] %s: done in %s (elapsed %s)" % (
                i + 1, len(stages), stage.name, fmt_time(dt),
                fmt_time(time.time() - t_start)), flush=True)
        update_timings(ws, changed, row, t_start, final=True)
        res = ws
        if os.path.exists(os.path.join(res, "measurements.csv")):
            print("run_row: results in %s (measurements.csv%s)" % (
                res, ", report.html" if os.path.exists(
                    os.path.join(res, "report.html")) else ""))
        print("run_row: finished in %s" % fmt_time(time.time() - t_start))
        return 0
    except WorkspaceBusy as e:
        print(str(e), file=sys.stderr)
        return EXIT_BUSY
    except StageError as e:
        print(str(e), file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("run_row: interrupted; finished stages are kept, the "
              "interrupted stage runs again next time", file=sys.stderr)
        return 130
    except Terminated as e:
        print("run_row: stopped by signal %d; finished stages are kept, the "
              "interrupted stage runs again next time" % e.signum,
              file=sys.stderr)
        return 128 + e.signum
    finally:
        if lock is not None:
            lock.release()


if __name__ == "__main__":
    sys.exit(main())
