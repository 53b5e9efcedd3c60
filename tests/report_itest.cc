// scripts/make_report.py end to end: `treemorph measure_trees` measures a
// small synthetic row (two trees with a ground, one without -> failed), an
// alignment.json and a ground_truth.json are written here in the contract
// format, make_report.py writes the page, and headless chromium loads it:
// every <img> must have loaded (the page's own script marks them) and every
// number of the table must be the one of measurements.csv. Missing optional
// inputs give "Not available" sections; a missing or malformed required
// file is one line `error: <file>: <problem>` and exit status 1, and leaves
// an earlier report untouched.
//
// Skips when /usr/bin/python3 lacks numpy/matplotlib, and (the page-loading
// test only) when chromium is not installed.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <random>
#include <regex>
#include <sstream>

#include "tests/test_support.h"

namespace treemorph {
namespace {

namespace fs = std::filesystem;

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void WriteFile(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
}

bool HavePythonPlotting() {
  return test::RunCommand(
             "/usr/bin/python3 -c 'import numpy, matplotlib' >/dev/null")
             .exit_code == 0;
}

bool HaveChromium() {
  return test::RunCommand("command -v chromium >/dev/null").exit_code == 0;
}

std::string Script() { return test::SourceDir() + "/scripts/make_report.py"; }

// Three trees 2 m apart: trunk (radius 3 cm) and a ball crown (radius
// 0.45 / 0.55 / 0.5 m at 1.4 m), on flat ground z = 0. T-03 has no ground
// in trees.json, so it fails with "no_ground".
void WriteRow(const std::string& dir) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  std::ostringstream body;
  int n = 0;
  const double crown[3] = {0.45, 0.55, 0.5};
  for (int t = 0; t < 3; ++t) {
    const double x0 = 2.0 * t;
    for (int i = 0; i < 300; ++i, ++n) {
      const double a = M_PI * (u(rng) + 1);
      body << x0 + 0.03 * std::cos(a) << " " << 0.03 * std::sin(a) << " "
           << 0.35 * (u(rng) + 1) + 0.06 << " 120 80 40\n";
    }
    for (int made = 0; made < 3000;) {
      const double x = u(rng), y = u(rng), z = u(rng);
      if (x * x + y * y + z * z > 1) continue;
      body << x0 + crown[t] * x << " " << crown[t] * y << " "
           << 1.4 + crown[t] * z << " 30 160 40\n";
      ++made;
      ++n;
    }
  }
  for (int i = 0; i < 2000; ++i, ++n) {
    body << 4.0 * u(rng) + 2.0 << " " << 1.5 * u(rng) << " "
         << 0.005 * u(rng) << " 90 70 50\n";
  }
  WriteFile(dir + "/cloud.ply",
            "ply\nformat ascii 1.0\nelement vertex " + std::to_string(n) +
                "\nproperty float x\nproperty float y\nproperty float z\n"
                "property uchar red\nproperty uchar green\n"
                "property uchar blue\nend_header\n" +
                body.str());
  WriteFile(dir + "/trees.json", R"({"trees": [
    {"id": "T-01", "trunk": {"point": [0, 0, 0.3], "radius_m": 0.03,
      "diameter_m": 0.06, "diameter_front_m": 0.0612,
      "diameter_back_m": 0.0589},
     "ground": {"point": [0, 0, 0], "normal": [0, 0, 1]}},
    {"id": "T-02", "trunk": {"point": [2, 0, 0.3], "diameter_m": 0.0655},
     "ground": {"point": [2, 0, 0], "normal": [0, 0, 1]}},
    {"id": "T-03", "trunk": {"point": [4, 0, 0.3], "diameter_m": 0.058}}]})");
  // ground_truth.json (dataset-format.md): T-01 diameter 61 mm, so the
  // report's diameter error of T-01 is 60 - 61 = -1.0 mm.
  WriteFile(dir + "/ground_truth.json", R"({"world": "row frame", "trees": [
    {"id": "T-01", "trunk": {"base": [0, 0, 0], "axis": [0, 0, 1],
      "diameter_m": 0.061, "measurement_height_m": 0.3}, "height_m": 1.85,
     "canopy": {"volume_m3": 0.3817, "convex_hull_volume_m3": 0.37}},
    {"id": "T-02", "trunk": {"diameter_m": 0.064}, "height_m": 1.95,
     "canopy": {"volume_m3": 0.6969}},
    {"id": "T-03", "trunk": {"diameter_m": 0.057}}]})");
  // alignment.json as treemorph semantic_ba writes it (AlignmentToJson).
  fs::create_directories(dir + "/ws");
  WriteFile(dir + "/ws/alignment.json", R"({"trees": [
    {"tree_id": "T-01", "measurement_height_m": 0.3,
     "initial_distance_m": 0.0213, "initial_axis_angle_deg": 1.2,
     "semantic_ba_distance_m": 0.0021, "semantic_ba_axis_angle_deg": 0.1,
     "in_semantic_ba": true},
    {"tree_id": "T-02", "measurement_height_m": 0.3,
     "initial_distance_m": 0.0154, "initial_axis_angle_deg": 0.8,
     "semantic_ba_distance_m": 0.0032, "semantic_ba_axis_angle_deg": 0.2,
     "in_semantic_ba": true},
    {"tree_id": "T-03", "measurement_height_m": 0.3,
     "initial_distance_m": 0.031, "initial_axis_angle_deg": 2.0,
     "semantic_ba_distance_m": 0.0188, "semantic_ba_axis_angle_deg": 1.1,
     "in_semantic_ba": false}],
   "summary": {"initial": {"num_trees": 3, "mean_m": 0.0226, "max_m": 0.031,
                           "rms_m": 0.0235},
               "semantic_ba": {"num_trees": 3, "mean_m": 0.008,
                               "max_m": 0.0188, "rms_m": 0.011}},
   "iteration_costs": [812.5, 40.1, 3.2, 2.91, 2.9]})");
  // initial_transform.json as treemorph align_sides writes it (the part the
  // report reads: where the relative tilt came from).
  WriteFile(dir + "/ws/initial_transform.json",
            R"({"status": "ok", "report": {"num_pole_pairs": 2,
                "num_pole_pairs_used": 2}})");
}

// One measure_trees run shared by the tests of this file.
class ReportTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!HavePythonPlotting()) return;
    dir_ = new test::TempDir("report_itest");
    WriteRow(dir_->path());
    const auto r = test::RunCommand(
        test::ShellQuote(test::TreemorphExecutable()) + " measure_trees" +
        " --trees_path " + test::ShellQuote(*dir_ / "trees.json") +
        " --points_path " + test::ShellQuote(*dir_ / "cloud.ply") +
        " --output_path " + test::ShellQuote(*dir_ / "results") +
        " --alpha_radius_m 0.8");
    measure_ok_ = r.exit_code == 0;
    measure_output_ = r.output;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  void SetUp() override {
    if (!HavePythonPlotting()) {
      GTEST_SKIP() << "/usr/bin/python3 lacks numpy or matplotlib "
                      "(apt-get install python3-matplotlib)";
    }
    ASSERT_TRUE(measure_ok_) << measure_output_;
  }
  // A copy of the results folder the test may change.
  std::string CopyResults(const std::string& name) const {
    const std::string to = *dir_ / name;
    fs::copy(*dir_ / "results", to, fs::copy_options::recursive);
    return to;
  }
  static test::CommandResult MakeReport(const std::string& args) {
    return test::RunCommand("/usr/bin/python3 " + test::ShellQuote(Script()) +
                            " " + args);
  }
  static test::TempDir* dir_;
  static bool measure_ok_;
  static std::string measure_output_;
};
test::TempDir* ReportTest::dir_ = nullptr;
bool ReportTest::measure_ok_ = false;
std::string ReportTest::measure_output_;

std::vector<std::string> SplitCsvLine(const std::string& line) {
  // measurements.csv quotes only fields with , " or newline; the ids and
  // statuses of this test have none.
  std::vector<std::string> out;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, ',')) out.push_back(cell);
  if (!line.empty() && line.back() == ',') out.push_back("");
  return out;
}

// Decimal places of a displayed number ("61.2" -> 1, "87 %" -> 0).
int Decimals(const std::string& text) {
  const size_t dot = text.find('.');
  if (dot == std::string::npos) return 0;
  size_t end = dot + 1;
  while (end < text.size() && std::isdigit(text[end])) ++end;
  return static_cast<int>(end - dot - 1);
}

TEST_F(ReportTest, PageLoadsWithEveryFigureAndTheNumbersOfTheCsv) {
  if (!HaveChromium()) GTEST_SKIP() << "chromium is not installed";
  const std::string results = CopyResults("full");
  const auto r = MakeReport(
      "--results " + test::ShellQuote(results) + " --workspace " +
      test::ShellQuote(*dir_ / "ws") + " --ground_truth " +
      test::ShellQuote(*dir_ / "ground_truth.json") +
      " --row_name 'Test row 7'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("2 trees measured, 1 failed"), std::string::npos)
      << r.output;
  const std::string page = results + "/report.html";
  ASSERT_TRUE(fs::exists(page));
  for (const char* png : {"ground_truth", "segmentation_top",
                          "segmentation_side", "alpha_curves", "alignment"}) {
    EXPECT_TRUE(fs::exists(results + "/report_files/" + png + ".png")) << png;
  }
  const std::string html = ReadAll(page);
  EXPECT_EQ(html.find("Not available"), std::string::npos);
  EXPECT_NE(html.find("relative tilt was set by 2 trellis poles"),
            std::string::npos);

  // Headless chromium: the DOM after the load event.
  const std::string dom_path = *dir_ / "dom.html";
  const auto c = test::RunCommand(
      "timeout 50 sh -c " +
      test::ShellQuote("exec chromium --headless --no-sandbox --disable-gpu "
                       "--user-data-dir=" +
                       test::ShellQuote(*dir_ / "chromium_profile") +
                       " --dump-dom " + test::ShellQuote("file://" + page) +
                       " >" + test::ShellQuote(dom_path) + " 2>/dev/null"));
  ASSERT_EQ(c.exit_code, 0) << c.output;
  const std::string dom = ReadAll(dom_path);
  ASSERT_NE(dom.find("id=\"trees\""), std::string::npos) << dom.substr(0, 500);

  // Every image loaded (naturalWidth > 0), as the page's script recorded.
  std::smatch m;
  ASSERT_TRUE(std::regex_search(
      dom, m, std::regex("data-images-loaded=\"(\\d+)/(\\d+)\"")))
      << "the page's load script did not run";
  EXPECT_EQ(m[1].str(), m[2].str());
  EXPECT_EQ(m[2].str(), "5");
  const std::regex img_re("<img[^>]*>");
  int images = 0;
  for (auto it = std::sregex_iterator(dom.begin(), dom.end(), img_re);
       it != std::sregex_iterator(); ++it, ++images) {
    EXPECT_NE(it->str().find("data-loaded=\"1\""), std::string::npos)
        << it->str();
  }
  EXPECT_EQ(images, 5);

  // The table against measurements.csv, cell by cell.
  std::istringstream csv(ReadAll(results + "/measurements.csv"));
  std::string line;
  std::getline(csv, line);
  const std::vector<std::string> header = SplitCsvLine(line);
  const std::regex td_re(
      "<td[^>]*data-col=\"([a-z_0-9]+)\" data-value=\"([^\"]*)\""
      "(?: data-scale=\"([^\"]*)\")?[^>]*>(.*?)</td>");
  int rows = 0, ok = 0, checked_numbers = 0, csv_numbers = 0;
  while (std::getline(csv, line)) {
    if (line.empty()) continue;
    ++rows;
    const std::vector<std::string> cells = SplitCsvLine(line);
    ASSERT_EQ(cells.size(), header.size()) << line;
    std::map<std::string, std::string> want;
    for (size_t i = 0; i < header.size(); ++i) want[header[i]] = cells[i];
    ok += want["status"] == "ok";
    const std::string start = "<tr data-tree=\"" + want["tree_id"] + "\"";
    const size_t b = dom.find(start);
    ASSERT_NE(b, std::string::npos) << "no table row for " << want["tree_id"];
    const size_t e = dom.find("</tr>", b);
    const std::string tr = dom.substr(b, e - b);
    std::map<std::string, std::string> shown;
    for (auto it = std::sregex_iterator(tr.begin(), tr.end(), td_re);
         it != std::sregex_iterator(); ++it) {
      const std::smatch& td = *it;
      const std::string col = td[1], value = td[2], text = td[4];
      shown[col] = value;
      ASSERT_TRUE(want.count(col)) << col;
      EXPECT_EQ(value, want[col]) << want["tree_id"] << " " << col;
      if (col == "status" || col == "top_observed") continue;
      if (value.empty()) {
        EXPECT_EQ(text, "—") << want["tree_id"] << " " << col;
        continue;
      }
      // The displayed number, rounded, is the CSV value times the scale.
      const double scale = std::stod(td[3].str());
      const double displayed = std::strtod(text.c_str(), nullptr);
      const double tolerance =
          0.5 * std::pow(10.0, -Decimals(text)) * (1 + 1e-9) + 1e-12;
      EXPECT_NEAR(displayed, std::stod(value) * scale, tolerance)
          << want["tree_id"] << " " << col << ": '" << text << "'";
      ++checked_numbers;
    }
    // Every number column of the page is shown for every tree.
    for (const std::string col :
         {"trunk_diameter_m", "tree_height_m", "canopy_volume_alpha_m3",
          "canopy_volume_convex_hull_m3", "canopy_volume_cylinder_m3",
          "alpha_m", "canopy_width_along_m", "canopy_width_across_m",
          "canopy_base_height_m", "observed_canopy_share",
          "trunk_diameter_front_m", "trunk_diameter_back_m"}) {
      EXPECT_TRUE(shown.count(col)) << want["tree_id"] << " lacks " << col;
      csv_numbers += !want[col].empty();
    }
    EXPECT_TRUE(shown.count("status") && shown.count("top_observed"));
  }
  EXPECT_EQ(rows, 3);
  EXPECT_EQ(ok, 2);
  EXPECT_EQ(checked_numbers, csv_numbers);
  EXPECT_GE(csv_numbers, 2 * 9 + 3);  // T-01/T-02 measured, T-03 diameters
  // Header: row name and counts; the failed tree's reason; a ground-truth
  // error.
  EXPECT_NE(dom.find("<h1>Tree measurements: Test row 7</h1>"),
            std::string::npos);
  EXPECT_NE(dom.find("data-measured=\"2\" data-failed=\"1\""),
            std::string::npos);
  EXPECT_NE(dom.find("data-col=\"status\" data-value=\"no_ground\""),
            std::string::npos);
  ASSERT_TRUE(std::regex_search(
      dom, m,
      std::regex("<tr data-tree=\"T-01\">.*?data-gt-error=\"diameter\">"
                 "([^<]*)<")));
  EXPECT_EQ(m[1].str(), "-1.0");
}

TEST_F(ReportTest, MissingOptionalInputsSayNotAvailable) {
  const std::string results = CopyResults("bare");
  fs::remove(results + "/merged_cloud.ply");
  fs::remove(results + "/measurements.json");
  const auto r = MakeReport("--results " + test::ShellQuote(results) +
                            " --output " +
                            test::ShellQuote(*dir_ / "bare_page/r.html"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string html = ReadAll(*dir_ / "bare_page/r.html");
  for (const char* section : {"id=\"gt\"", "id=\"segmentation\"",
                              "id=\"alpha\"", "id=\"alignment\""}) {
    const size_t at = html.find(section);
    ASSERT_NE(at, std::string::npos) << section;
    const size_t next = html.find("<h2", at);
    EXPECT_NE(html.substr(at, next - at).find("Not available"),
              std::string::npos)
        << section;
  }
  EXPECT_NE(html.find("<tr data-tree=\"T-02\""), std::string::npos);
  EXPECT_TRUE(fs::is_directory(*dir_ / "bare_page/r_files"));
  EXPECT_EQ(html.find("<img"), std::string::npos);
}

TEST_F(ReportTest, BadMeasurementsAreOneErrorLine) {
  const std::string results = CopyResults("bad");
  // A good report first: failures later must leave it as it is.
  auto r = MakeReport("--results " + test::ShellQuote(results));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string good = ReadAll(results + "/report.html");
  const std::string csv_path = results + "/measurements.csv";
  const std::string csv = ReadAll(csv_path);

  auto expect_error = [&](const std::string& file, const std::string& what) {
    r = MakeReport("--results " + test::ShellQuote(results) +
                   " --workspace " + test::ShellQuote(results + "/ws"));
    EXPECT_EQ(r.exit_code, 1) << r.output;
    EXPECT_EQ(r.output.rfind("error: " + file + ": ", 0), 0u) << r.output;
    EXPECT_NE(r.output.find(what), std::string::npos) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1)
        << r.output;
    EXPECT_EQ(ReadAll(results + "/report.html"), good);
  };
  fs::remove(csv_path);
  expect_error(csv_path, "file not found");
  // A value that is not a number (T-01 is line 2).
  WriteFile(csv_path, std::regex_replace(csv, std::regex("\nT-01,[^,]*,"),
                                         "\nT-01,abc,"));
  expect_error(csv_path, "line 2: column trunk_diameter_m: 'abc'");
  WriteFile(csv_path, "tree_id,trunk_diameter_m,status\nT-01,0.06,ok\n");
  expect_error(csv_path, "tree_height_m");
  // Optional, but present and malformed: an error too.
  WriteFile(csv_path, csv);
  fs::create_directories(results + "/ws");
  WriteFile(results + "/ws/alignment.json", "{\"trees\": [");
  expect_error(results + "/ws/alignment.json", "malformed JSON");
  // No temporary folder is left behind.
  for (const auto& entry : fs::directory_iterator(results)) {
    EXPECT_EQ(entry.path().filename().string().rfind(".report_tmp", 0),
              std::string::npos)
        << entry.path();
  }
}

}  // namespace
}  // namespace treemorph
