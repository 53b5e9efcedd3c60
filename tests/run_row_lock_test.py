#!/usr/bin/python3
"""scripts/run_row.sh: the workspace lock, and resuming a killed run.

Runs the real scripts/pipeline.py with a fake `treemorph` (TREEMORPH=...)
that writes each stage's outputs at once, so that no test waits for COLMAP;
the fake can be told to hold in a stage until the test releases it. The
reconstruct stages (scripts/reconstruct_side.sh, stock COLMAP) never run:
the workspace starts with stand-in models, adopted by `--from
refine_depth_front` as a user's own models are.

  - A second run_row.sh while a first one is in a stage stops at once with
    exit status 3 and one line naming the workspace and the first run's pid,
    changes nothing in the workspace, and the first one finishes; --list
    needs no lock.
  - `--only` runs of two stages of one workspace (scripts/Snakefile) run at
    the same time; the same stage twice, or a whole run beside them, is
    refused; timings.json keeps both stages.
  - A run killed with SIGKILL (with its stage command) in the middle of a
    stage leaves that stage without a stamp: started again, it runs that
    stage (and what follows it) and skips every stage before it.
  - run_row killed alone (SIGKILL) while its stage command runs on: the
    workspace stays locked until the command is gone, then the restart
    redoes the stage.

Run: /usr/bin/python3 tests/run_row_lock_test.py (ctest: run_row_lock_test).
TREEMORPH_KEEP_TEST_DIRS=1 keeps the temporary folders.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
RUN_ROW = os.path.join(os.path.dirname(HERE), "scripts", "run_row.sh")
EXIT_BUSY = 3

# The fake treemorph: logs each call, holds while FAKE_DIR/hold.KEY exists
# (KEY = command, or command:side), then writes the outputs the stage's
# command line names, each to a temporary name renamed into place.
FAKE = r'''#!/usr/bin/python3
import os, sys, time
cmd = sys.argv[1]
args = sys.argv[2:]
opt = {}
for i, a in enumerate(args):
    if a.startswith("--") and i + 1 < len(args):
        opt[a] = args[i + 1]
key = cmd + (":" + opt["--side"] if "--side" in opt else "")
d = os.environ["FAKE_DIR"]
with open(os.path.join(d, "calls.log"), "a") as f:
    f.write("%s %d\n" % (key, os.getpid()))
print("fake treemorph %s [1/2]" % key, flush=True)
if os.path.exists(os.path.join(d, "hold." + key)):
    with open(os.path.join(d, "started." + key + ".tmp"), "w") as f:
        f.write(str(os.getpid()))
    os.replace(os.path.join(d, "started." + key + ".tmp"),
               os.path.join(d, "started." + key))
    t0 = time.time()
    while os.path.exists(os.path.join(d, "hold." + key)):
        if time.time() - t0 > 30:
            sys.exit("error: fake %s held for 30 s" % key)
        time.sleep(0.02)

def write(path, text="fake\n"):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path + ".tmp", "w") as f:
        f.write(text)
    os.replace(path + ".tmp", path)

for o in ("--output", "--report_path"):
    if o in opt:
        write(opt[o])
if "--output_path" in opt:
    if cmd == "measure_trees":
        write(os.path.join(opt["--output_path"], "measurements.json"), "{}\n")
        write(os.path.join(opt["--output_path"], "measurements.csv"),
              "tree_id,trunk_diameter_m\nT-01,0.05\n")
    else:
        write(os.path.join(opt["--output_path"], "out.txt"))
if cmd == "semantic_ba":
    write(os.path.join(opt["--workspace"], "merged", "cameras.txt"))
    write(os.path.join(opt["--workspace"], "alignment.json"), "{}\n")
print("fake treemorph %s [2/2] done" % key, flush=True)
'''

EARLIER = ["validate", "reconstruct_front", "reconstruct_back",
           "refine_depth_front", "refine_depth_back", "annotations_front",
           "annotations_back", "semantics_front", "semantics_back"]
LATER = ["semantic_ba", "fuse_cloud", "build_trees", "measure_trees"]


def process_gone(pid):
    """True when `pid` has exited (a zombie counts as gone)."""
    try:
        with open("/proc/%d/stat" % pid) as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


def snapshot(ws):
    """Every file and folder of the workspace with its size and mtime."""
    out = {}
    for root, dirs, files in os.walk(ws):
        for n in dirs + files:
            p = os.path.join(root, n)
            st = os.lstat(p)
            out[os.path.relpath(p, ws)] = (st.st_size, st.st_mtime_ns)
    return out


class RunRowLockTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="treemorph_run_row_lock_")
        self.row = os.path.join(self.dir, "row")
        self.ws = os.path.join(self.dir, "ws")
        self.fake_dir = os.path.join(self.dir, "fake")
        os.makedirs(self.fake_dir)
        self.fake = os.path.join(self.dir, "treemorph")
        with open(self.fake, "w") as f:
            f.write(FAKE)
        os.chmod(self.fake, 0o755)
        os.makedirs(self.row)
        with open(os.path.join(self.row, "rig.json"), "w") as f:
            f.write("{}\n")
        for side in ("front", "back"):
            for sub in ("color", "depth"):
                os.makedirs(os.path.join(self.row, side, sub))
                with open(os.path.join(self.row, side, sub, "000000.png"),
                          "w") as f:
                    f.write("png\n")
            # An annotated row (the stages of the hand-annotation path).
            os.makedirs(os.path.join(self.row, side, "annotations"))
            with open(os.path.join(self.row, side, "annotations",
                                   "000000.json"), "w") as f:
                f.write("{}\n")
            # Stand-ins for the side's COLMAP models (adopted below).
            for sub in ("sparse/0", "metric"):
                os.makedirs(os.path.join(self.ws, side, sub))
                with open(os.path.join(self.ws, side, sub, "cameras.txt"),
                          "w") as f:
                    f.write("model\n")
        self.write_config({})
        self.procs = []
        # Every stage done and stamped: the models adopted, the rest run.
        r = self.run_row("--from", "refine_depth_front")
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        r = self.run_row()
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        self.assertIn("validate: done in", r.stdout)
        self.assertIn("semantic_ba: up to date, skipped", r.stdout)

    def tearDown(self):
        for name in os.listdir(self.fake_dir):
            if name.startswith("hold."):
                os.remove(os.path.join(self.fake_dir, name))
        for p in self.procs:
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except OSError:
                    pass
                p.wait()
            p.out.close()
            p.err.close()
        if os.environ.get("TREEMORPH_KEEP_TEST_DIRS"):
            print("kept %s" % self.dir, file=sys.stderr)
        else:
            shutil.rmtree(self.dir, ignore_errors=True)

    # --- helpers ---------------------------------------------------------

    def write_config(self, extra):
        cfg = {"report": {"enabled": False}}  # make_report.py needs results
        cfg.update(extra)
        with open(os.path.join(self.ws, "config.json"), "w") as f:
            json.dump(cfg, f)

    def env(self):
        env = dict(os.environ)
        env["TREEMORPH"] = self.fake
        env["FAKE_DIR"] = self.fake_dir
        return env

    def run_row(self, *args):
        return subprocess.run([RUN_ROW, self.row, self.ws] + list(args),
                              env=self.env(), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, timeout=20)

    def start_row(self, *args, hold=None):
        """run_row.sh in the background, in its own process group; with
        `hold`, its fake treemorph waits in that stage (see FAKE)."""
        if hold:
            open(os.path.join(self.fake_dir, "hold." + hold), "w").close()
        n = len(self.procs)
        out = open(os.path.join(self.dir, "bg%d.out" % n), "w+")
        err = open(os.path.join(self.dir, "bg%d.err" % n), "w+")
        p = subprocess.Popen([RUN_ROW, self.row, self.ws] + list(args),
                             env=self.env(), stdout=out, stderr=err,
                             text=True, start_new_session=True)
        p.out, p.err = out, err
        self.procs.append(p)
        return p

    def output(self, p):
        p.out.seek(0)
        p.err.seek(0)
        return p.out.read(), p.err.read()

    def wait_started(self, key, p):
        """The pid of the fake treemorph holding in stage `key`."""
        path = os.path.join(self.fake_dir, "started." + key)
        t0 = time.time()
        while not os.path.exists(path):
            if p.poll() is not None or time.time() - t0 > 30:
                self.fail("%s never started: %s" % (key, self.output(p)))
            time.sleep(0.02)
        with open(path) as f:
            return int(f.read())

    def release(self, key):
        os.remove(os.path.join(self.fake_dir, "hold." + key))

    def finish(self, p):
        p.wait(timeout=30)
        return self.output(p)

    def calls(self):
        path = os.path.join(self.fake_dir, "calls.log")
        if not os.path.exists(path):
            return []
        with open(path) as f:
            return [l.split()[0] for l in f if l.strip()]

    def clear_calls(self):
        path = os.path.join(self.fake_dir, "calls.log")
        if os.path.exists(path):
            os.remove(path)

    def stamp(self, stage):
        path = os.path.join(self.ws, ".treemorph", "stamps", stage + ".json")
        if not os.path.exists(path):
            return None
        with open(path) as f:
            return f.read()

    def timings(self):
        with open(os.path.join(self.ws, "timings.json")) as f:
            return json.load(f)["stages"]

    # --- the lock --------------------------------------------------------

    def test_second_run_stops_at_once_and_the_first_finishes(self):
        first = self.start_row("--from", "align_sides", hold="align_sides")
        self.wait_started("align_sides", first)
        before = snapshot(self.ws)
        for args in ([], ["--from", "semantic_ba"],
                     ["--only", "semantic_ba"]):
            t0 = time.time()
            r = self.run_row(*args)
            took = time.time() - t0
            self.assertEqual(r.returncode, EXIT_BUSY, (args, r.stdout,
                                                       r.stderr))
            self.assertLess(took, 10, args)
            lines = r.stderr.splitlines()
            self.assertEqual(len(lines), 1, r.stderr)
            self.assertTrue(lines[0].startswith(
                "error: %s: another run_row.sh (pid %d, started " %
                (self.ws, first.pid)), lines[0])
            self.assertTrue(lines[0].endswith(
                "is using this workspace; wait for it or use another "
                "workspace"), lines[0])
            self.assertEqual(r.stdout, "")
        # --list reads only: no lock needed.
        r = self.run_row("--list")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("align_sides", r.stdout)
        # Neither the refused runs nor --list changed anything.
        self.assertEqual(snapshot(self.ws), before)
        self.assertIsNone(first.poll())
        self.release("align_sides")
        out, err = self.finish(first)
        self.assertEqual(first.returncode, 0, out + err)
        self.assertIn("align_sides: done in", out)
        self.assertIn("measure_trees: done in", out)
        self.assertIn("run_row: finished", out)
        # Free again once the first is done.
        r = self.run_row()
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        self.assertNotIn("done in", r.stdout)

    def test_only_runs_of_two_stages_share_the_workspace(self):
        # scripts/Snakefile: semantics of both sides at the same time.
        os.remove(os.path.join(self.ws, "timings.json"))
        front = self.start_row("--only", "semantics_front",
                               hold="extract_semantics:front")
        self.wait_started("extract_semantics:front", front)
        back = self.start_row("--only", "semantics_back",
                              hold="extract_semantics:back")
        self.wait_started("extract_semantics:back", back)
        # The same stage twice: refused.
        r = self.run_row("--only", "semantics_front")
        self.assertEqual(r.returncode, EXIT_BUSY, r.stdout + r.stderr)
        self.assertTrue(r.stderr.startswith(
            "error: %s: another run_row.sh (pid %d, started " %
            (self.ws, front.pid)), r.stderr)
        self.assertIn("is running stage semantics_front in this workspace",
                      r.stderr)
        # A whole run beside them: refused, naming one of them.
        r = self.run_row()
        self.assertEqual(r.returncode, EXIT_BUSY, r.stdout + r.stderr)
        self.assertTrue(any(
            r.stderr.startswith("error: %s: another run_row.sh (pid %d, "
                                "--only %s, started " % (self.ws, p.pid, s))
            for p, s in ((front, "semantics_front"),
                         (back, "semantics_back"))), r.stderr)
        self.assertIn("is using this workspace", r.stderr)
        self.release("extract_semantics:back")
        out, err = self.finish(back)
        self.assertEqual(back.returncode, 0, out + err)
        self.release("extract_semantics:front")
        out, err = self.finish(front)
        self.assertEqual(front.returncode, 0, out + err)
        # Each wrote its stage into timings.json; neither lost the other's.
        t = self.timings()
        self.assertEqual(t.get("semantics_front", {}).get("status"), "ran", t)
        self.assertEqual(t.get("semantics_back", {}).get("status"), "ran", t)

    # --- resuming --------------------------------------------------------

    def test_run_killed_in_a_stage_redoes_only_that_stage(self):
        stamps = {s: self.stamp(s) for s in EARLIER}
        self.assertTrue(all(stamps.values()), stamps)
        # A change for align_sides and what depends on it.
        self.write_config({"align_sides": {"args": ["--fake_flag", "1"]}})
        run = self.start_row(hold="align_sides")
        stage_pid = self.wait_started("align_sides", run)
        out, _ = self.output(run)
        for s in EARLIER:
            self.assertIn("%s: up to date, skipped" % s, out)
        os.killpg(run.pid, signal.SIGKILL)  # run_row and its stage command
        run.wait()
        t0 = time.time()
        while not process_gone(stage_pid) and time.time() - t0 < 10:
            time.sleep(0.02)
        self.assertTrue(process_gone(stage_pid))
        # The killed stage has no stamp; the finished ones kept theirs.
        self.assertIsNone(self.stamp("align_sides"))
        for s in EARLIER:
            self.assertEqual(self.stamp(s), stamps[s], s)
        self.release("align_sides")
        self.clear_calls()
        r = self.run_row()
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        for s in EARLIER:
            self.assertIn("%s: up to date, skipped" % s, r.stdout)
            self.assertEqual(self.stamp(s), stamps[s], s)
        self.assertIn("align_sides: done in", r.stdout)
        # Only the killed stage and the ones after it (which the killed run
        # never reached) ran.
        self.assertEqual(self.calls(), ["align_sides", "semantic_ba",
                                        "fuse_cloud", "build_trees",
                                        "measure_trees"], r.stdout)
        t = self.timings()
        for s in EARLIER:
            if not s.startswith("reconstruct_"):  # adopted, never timed
                self.assertEqual(t[s]["status"], "skipped", s)
        for s in ["align_sides"] + LATER:
            self.assertEqual(t[s]["status"], "ran", s)
        self.assertIsNotNone(self.stamp("align_sides"))
        # And then nothing is left to do.
        self.clear_calls()
        r = self.run_row()
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        self.assertEqual(self.calls(), [], r.stdout)

    def test_run_killed_in_a_forced_stage_redoes_it(self):
        # --from re-runs a stage whose inputs did not change: its old stamp
        # would still match, so it must be gone while the stage runs.
        run = self.start_row("--from", "align_sides", hold="align_sides")
        self.wait_started("align_sides", run)
        os.killpg(run.pid, signal.SIGKILL)
        run.wait()
        self.assertIsNone(self.stamp("align_sides"))
        self.release("align_sides")
        self.clear_calls()
        r = self.run_row()
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        self.assertIn("semantics_back: up to date, skipped", r.stdout)
        self.assertIn("align_sides: done in", r.stdout)
        self.assertEqual(self.calls()[0], "align_sides", r.stdout)

    def test_stage_command_outliving_a_killed_run_keeps_the_lock(self):
        self.write_config({"align_sides": {"args": ["--fake_flag", "1"]}})
        run = self.start_row(hold="align_sides")
        stage_pid = self.wait_started("align_sides", run)
        os.kill(run.pid, signal.SIGKILL)  # run_row alone: its stage runs on
        run.wait()
        self.assertFalse(process_gone(stage_pid))
        r = self.run_row()
        self.assertEqual(r.returncode, EXIT_BUSY, r.stdout + r.stderr)
        self.assertTrue(r.stderr.startswith(
            "error: %s: another run_row.sh (pid %d, started " %
            (self.ws, run.pid)), r.stderr)
        self.assertIn("it is gone but a stage command it started still runs",
                      r.stderr)
        self.assertIsNone(self.stamp("align_sides"))
        self.release("align_sides")
        t0 = time.time()
        while not process_gone(stage_pid) and time.time() - t0 < 10:
            time.sleep(0.02)
        self.assertTrue(process_gone(stage_pid))
        self.clear_calls()
        r = self.run_row()
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        self.assertIn("semantics_back: up to date, skipped", r.stdout)
        self.assertIn("align_sides: done in", r.stdout)
        self.assertEqual(self.calls()[0], "align_sides", r.stdout)

    def test_sigterm_stops_the_stage_command_and_keeps_finished_stages(self):
        self.write_config({"align_sides": {"args": ["--fake_flag", "1"]}})
        run = self.start_row(hold="align_sides")
        stage_pid = self.wait_started("align_sides", run)
        os.kill(run.pid, signal.SIGTERM)  # run_row alone, as `kill PID`
        out, err = self.finish(run)
        self.assertEqual(run.returncode, 128 + signal.SIGTERM, out + err)
        self.assertIn("finished stages are kept", err)
        self.assertTrue(process_gone(stage_pid))
        self.assertIsNone(self.stamp("align_sides"))
        self.release("align_sides")
        self.clear_calls()
        r = self.run_row()  # not locked: the stage command went with it
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        self.assertEqual(self.calls()[0], "align_sides", r.stdout)


if __name__ == "__main__":
    unittest.main(verbosity=2)
