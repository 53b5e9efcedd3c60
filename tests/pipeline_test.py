#!/usr/bin/python3
"""Unit tests of scripts/pipeline.py (run_row.sh's stage runner) that need
no build: the stage list is one source (pipeline.build_stages) that the
README's stage table and the Snakefile's rules are checked against, and the
configuration checks give the errors they promise.

  /usr/bin/python3 tests/pipeline_test.py
"""
import copy
import json
import os
import re
import shutil
import sys
import tempfile
import unittest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, "scripts"))
import pipeline  # noqa: E402


def make_row(root, annotated, ground_truth=False):
    """A row folder with the files build_stages looks at (no frames)."""
    row = os.path.join(root, "row")
    for side in pipeline.SIDES:
        os.makedirs(os.path.join(row, side, "color"))
        os.makedirs(os.path.join(row, side, "depth"))
        if annotated:
            d = os.path.join(row, side, "annotations")
            os.makedirs(d)
            with open(os.path.join(d, "000001.json"), "w") as f:
                json.dump({"shapes": [{"label": "trunk:T-01"}]}, f)
    with open(os.path.join(row, "rig.json"), "w") as f:
        f.write("{}")
    if ground_truth:
        with open(os.path.join(row, "ground_truth.json"), "w") as f:
            f.write("{}")
    return row


class StageListTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.mkdtemp(prefix="pipeline_test_")
        self.addCleanup(shutil.rmtree, self.tmp)
        os.environ["TREEMORPH"] = shutil.which("true")

    def stage_names(self, mode, annotated, ground_truth=False):
        root = os.path.join(self.tmp, "%s_%d_%d" % (mode or "default",
                                                    annotated, ground_truth))
        row = make_row(root, annotated, ground_truth)
        cfg = copy.deepcopy(pipeline.DEFAULT_CONFIG)
        cfg["annotations"]["mode"] = mode
        return [s.name for s in
                pipeline.build_stages(row, os.path.join(root, "ws"), cfg)]

    def all_stage_names(self):
        names = []
        for mode, annotated, gt in (("", True, False), ("", False, False),
                                    ("both", True, True)):
            for n in self.stage_names(mode, annotated, gt):
                if n not in names:
                    names.append(n)
        return names

    def test_modes_choose_their_stages(self):
        manual = self.stage_names("", True)
        auto = self.stage_names("", False)
        both = self.stage_names("both", True)
        self.assertNotIn("associate_trunks", manual)
        self.assertIn("associate_trunks", auto)
        self.assertIn("detect_trunks_back", auto)
        self.assertIn("check_annotations", both)
        self.assertNotIn("evaluate", manual)  # no ground_truth.json
        self.assertEqual(self.stage_names("", True, True)[-1], "evaluate")
        # The automatic path runs before the depth refinement it feeds.
        self.assertLess(auto.index("associate_trunks"),
                        auto.index("refine_depth_front"))
        for names in (manual, auto, both):
            self.assertEqual(names[0], "validate")
            self.assertEqual(len(names), len(set(names)))

    def test_readme_table_lists_every_stage(self):
        with open(os.path.join(REPO, "README.md")) as f:
            readme = f.read()
        # The table under "| stage | command | writes into WORKSPACE |".
        lines = readme.splitlines()
        start = lines.index("| stage | command | writes into WORKSPACE |")
        table = set()
        for line in lines[start + 2:]:
            if not line.startswith("|"):
                break
            m = re.match(r"^\| (`[a-z_/]+`(?:, `[a-z_/]+`)*) \|", line)
            if not m:
                continue
            for name in re.findall(r"`([a-z_/]+)`", m.group(1)):
                if name.endswith("_front/back"):
                    base = name[:-len("_front/back")]
                    table.update([base + "_front", base + "_back"])
                else:
                    table.add(name)
        stages = set(self.all_stage_names())
        self.assertEqual(stages - table, set(),
                         "stages missing from the README's stage table")
        self.assertEqual(table - stages, set(),
                         "README stages that pipeline.py does not run")

    def test_snakefile_runs_the_pipeline_stages(self):
        with open(os.path.join(REPO, "scripts", "Snakefile")) as f:
            snake = f.read()
        rules = set()
        for name in re.findall(r'stage\("([a-z_{}.]+)"\)', snake):
            if "{wildcards.side}" in name:
                rules.update(name.replace("{wildcards.side}", s)
                             for s in pipeline.SIDES)
            else:
                rules.add(name)
        stages = set(self.all_stage_names())
        self.assertEqual(rules - stages, set(),
                         "Snakefile stages that pipeline.py does not know")
        # What the Snakefile leaves out: the evaluation against ground truth
        # (synthetic rows; run_row.sh runs it) and check_annotations (the
        # 'both' mode, a comparison of the two annotation paths).
        self.assertEqual(stages - rules, {"evaluate", "check_annotations"})


class ConfigTest(unittest.TestCase):
    def check_fails(self, cfg, needle):
        with self.assertRaises(pipeline.StageError) as e:
            pipeline.check_config(cfg, "WS/config.json")
        self.assertIn("WS/config.json", str(e.exception))
        self.assertIn(needle, str(e.exception))

    def test_defaults_pass(self):
        pipeline.check_config(pipeline.DEFAULT_CONFIG, "WS/config.json")

    def test_bad_configs_name_the_key(self):
        self.check_fails({"recnstruct": {}}, "unknown key 'recnstruct'")
        self.check_fails({"reconstruct": {"sift": 1}},
                         "unknown key 'reconstruct.sift'")
        self.check_fails({"reconstruct": []}, "'reconstruct' must be an object")
        self.check_fails({"fuse_cloud": {"args": "--voxel_m 0.02"}},
                         "'fuse_cloud.args' must be a list of strings")
        self.check_fails({"reconstruct": {"sift_max_features": -1}},
                         "'reconstruct.sift_max_features' must be >= 0")
        self.check_fails({"reconstruct": {"sift_max_features": True}},
                         "must be a number")
        self.check_fails({"num_threads": 1.5}, "must be an integer >= 0")

    def test_merge_defaults_keeps_user_values_and_fills_the_rest(self):
        user = {"reconstruct": {"sfm": "stock"}}
        cfg = pipeline.merge_defaults(user, pipeline.DEFAULT_CONFIG)
        self.assertEqual(cfg["reconstruct"]["sfm"], "stock")
        self.assertEqual(cfg["reconstruct"]["sift_max_features"],
                         pipeline.DEFAULT_CONFIG["reconstruct"]
                         ["sift_max_features"])
        self.assertEqual(user, {"reconstruct": {"sfm": "stock"}})  # unchanged

    def test_annotation_mode(self):
        tmp = tempfile.mkdtemp(prefix="pipeline_test_")
        self.addCleanup(shutil.rmtree, tmp)
        annotated = make_row(os.path.join(tmp, "a"), True)
        bare = make_row(os.path.join(tmp, "b"), False)
        self.assertEqual(pipeline.annotation_mode(annotated, {}), "manual")
        self.assertEqual(pipeline.annotation_mode(bare, {}), "auto")
        self.assertEqual(pipeline.annotation_mode(bare, {"mode": "manual"}),
                         "manual")
        with self.assertRaises(pipeline.StageError):
            pipeline.annotation_mode(bare, {"mode": "automatic"})


if __name__ == "__main__":
    unittest.main()
