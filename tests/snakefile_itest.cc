// scripts/Snakefile (the batch workflow for clusters) on two `tiny` rows with
// Debian's snakemake, local executor: every rule runs, both rows are
// measured, the combined measurements.csv has a `row` column with both rows'
// trees; the rows are symbolic links, as gathered recordings usually are.
// A folder without rows is an error for both entry points. And
// scripts/run_batch.sh on rows plus a broken one: the broken row is
// reported, the others finish.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "tests/test_support.h"

namespace treemorph {
namespace {

namespace fs = std::filesystem;
using test::RunCommand;
using test::ShellQuote;

std::string ReadText(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

size_t CountLinesStartingWith(const std::string& text,
                              const std::string& prefix) {
  size_t n = 0;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind(prefix, 0) == 0) ++n;
  }
  return n;
}

// Two `tiny` rows, written elsewhere and gathered into `rows` by symbolic
// links, the usual way to collect recordings (Snakemake's glob_wildcards
// does not follow links: the Snakefile once planned no row at all here).
void MakeLinkedRows(const std::string& recordings, const std::string& rows) {
  fs::create_directories(rows);
  for (int seed : {4, 5}) {
    const std::string name = "row" + std::to_string(seed);
    const auto synth = RunCommand(
        ShellQuote(test::TreemorphExecutable()) +
        " synth --preset tiny --seed " + std::to_string(seed) + " --output " +
        ShellQuote(recordings + "/" + name));
    ASSERT_EQ(synth.exit_code, 0) << synth.output;
    fs::create_directory_symlink(recordings + "/" + name, rows + "/" + name);
  }
}

// The last lines of every stage log under OUT/<row>/logs/ that reports an
// error: snakemake's own output names a failed job's log but not its
// content.
std::string FailedStageLogs(const std::string& out) {
  std::string text;
  if (!fs::exists(out)) return text;
  for (const auto& e : fs::recursive_directory_iterator(out)) {
    if (!e.is_regular_file() || e.path().extension() != ".log" ||
        e.path().parent_path().filename() != "logs") {
      continue;
    }
    const std::string log = ReadText(e.path().string());
    if (log.find("error") == std::string::npos) continue;
    const size_t from = log.size() > 3000 ? log.size() - 3000 : 0;
    text += "\n--- " + e.path().string() + " (last lines) ---\n" +
            log.substr(from);
  }
  return text;
}

TEST(Batch, SnakefileRunsTwoTinyRows) {
  if (test::ColmapExecutable().empty()) GTEST_SKIP() << "colmap not found";
  if (RunCommand("command -v snakemake").exit_code != 0) {
    GTEST_SKIP() << "snakemake not installed (scripts/install_deps.sh)";
  }
  test::TempDir dir("treemorph_snakefile");
  const std::string rows = dir / "rows", out = dir / "out";
  MakeLinkedRows(dir / "recordings", rows);
  const auto run = RunCommand(
      "cd " + ShellQuote(dir.path()) + " && TREEMORPH=" +
      ShellQuote(test::TreemorphExecutable()) + " snakemake -s " +
      ShellQuote(test::SourceDir() + "/scripts/Snakefile") +
      " --cores 2 --config rows=" + ShellQuote(rows) + " out=" +
      ShellQuote(out) + " threads=1");
  ASSERT_EQ(run.exit_code, 0) << run.output << FailedStageLogs(out);
  const std::string csv = ReadText(out + "/measurements.csv");
  ASSERT_EQ(csv.rfind("row,tree_id,", 0), 0u) << csv;
  EXPECT_GE(CountLinesStartingWith(csv, "row4,"), 3u) << csv;
  EXPECT_GE(CountLinesStartingWith(csv, "row5,"), 3u) << csv;
  for (const char* r : {"row4", "row5"}) {
    EXPECT_TRUE(fs::exists(out + "/" + r + "/report.html")) << r;
  }
  // Nothing left to do on a second call.
  const auto again = RunCommand(
      "cd " + ShellQuote(dir.path()) + " && TREEMORPH=" +
      ShellQuote(test::TreemorphExecutable()) + " snakemake -s " +
      ShellQuote(test::SourceDir() + "/scripts/Snakefile") +
      " --cores 2 --config rows=" + ShellQuote(rows) + " out=" +
      ShellQuote(out) + " threads=1");
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("Nothing to be done"), std::string::npos)
      << again.output;
}

// A folder without rows is an error for both entry points, not a
// "successful" run with an empty measurements.csv.
TEST(Batch, NoRowsIsAnErrorForBothEntryPoints) {
  test::TempDir dir("treemorph_no_rows");
  const std::string rows = dir / "rows";
  fs::create_directories(rows + "/not_a_row");  // no rig.json
  const std::string expected = "no row folders";
  if (RunCommand("command -v snakemake").exit_code == 0) {
    const auto snake = RunCommand(
        "cd " + ShellQuote(dir.path()) + " && snakemake -s " +
        ShellQuote(test::SourceDir() + "/scripts/Snakefile") +
        " -n --cores 1 --config rows=" + ShellQuote(rows) +
        " out=" + ShellQuote(dir / "out"));
    EXPECT_NE(snake.exit_code, 0) << snake.output;
    EXPECT_NE(snake.output.find(expected), std::string::npos) << snake.output;
    EXPECT_FALSE(fs::exists(dir / "out/measurements.csv"));
  }
  const auto batch = RunCommand(
      ShellQuote(test::SourceDir() + "/scripts/run_batch.sh") + " " +
      ShellQuote(rows) + " " + ShellQuote(dir / "out_batch"));
  EXPECT_EQ(batch.exit_code, 2) << batch.output;
  EXPECT_NE(batch.output.find(expected), std::string::npos) << batch.output;
}

TEST(Batch, RunBatchReportsABrokenRowAndFinishesTheOthers) {
  if (test::ColmapExecutable().empty()) GTEST_SKIP() << "colmap not found";
  test::TempDir dir("treemorph_run_batch");
  const std::string rows = dir / "rows", out = dir / "out";
  const auto synth = RunCommand(
      ShellQuote(test::TreemorphExecutable()) +
      " synth --preset tiny --seed 6 --output " + ShellQuote(rows + "/good"));
  ASSERT_EQ(synth.exit_code, 0) << synth.output;
  // A row whose rig.json is not JSON.
  fs::create_directories(rows + "/broken/front/color");
  std::ofstream(rows + "/broken/rig.json") << "{ not json";
  const auto run = RunCommand(
      "TREEMORPH=" + ShellQuote(test::TreemorphExecutable()) + " " +
      ShellQuote(test::SourceDir() + "/scripts/run_batch.sh") + " " +
      ShellQuote(rows) + " " + ShellQuote(out) + " -j 2");
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_NE(run.output.find("broken FAILED"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("rig.json"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("good ok"), std::string::npos) << run.output;
  const std::string csv = ReadText(out + "/measurements.csv");
  EXPECT_GE(CountLinesStartingWith(csv, "good,"), 3u) << csv;
  EXPECT_EQ(CountLinesStartingWith(csv, "broken,"), 0u);
  const std::string status = ReadText(out + "/batch.csv");
  EXPECT_NE(status.find("broken,failed"), std::string::npos) << status;
  EXPECT_NE(status.find("good,ok"), std::string::npos) << status;
}

}  // namespace
}  // namespace treemorph
