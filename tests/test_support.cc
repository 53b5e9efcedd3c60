#include "tests/test_support.h"

#include <ceres/cost_function.h>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <stdexcept>

namespace treemorph::test {
namespace fs = std::filesystem;

TempDir::TempDir(const std::string& prefix) {
  std::random_device rd;
  for (int attempt = 0; attempt < 100; ++attempt) {
    const fs::path p = fs::temp_directory_path() /
                       (prefix + "_" + std::to_string(::getpid()) + "_" +
                        std::to_string(rd()));
    std::error_code ec;
    if (fs::create_directory(p, ec)) {
      path_ = p.string();
      return;
    }
  }
  throw std::runtime_error("cannot create a temporary folder");
}

TempDir::~TempDir() {
  if (std::getenv("TREEMORPH_KEEP_TEST_DIRS")) return;
  std::error_code ec;
  fs::remove_all(path_, ec);
}

std::string SourceDir() { return TREEMORPH_SOURCE_DIR; }
std::string BinaryDir() { return TREEMORPH_BINARY_DIR; }
std::string TreemorphExecutable() { return BinaryDir() + "/treemorph"; }
std::string ColmapExecutable() { return COLMAP_EXECUTABLE; }

std::optional<std::string> RealDataDir() {
  std::vector<fs::path> candidates;
  if (const char* env = std::getenv("TREEMORPH_SHARED_DIR")) {
    candidates.push_back(fs::path(env) / "data" / "real");
  }
  candidates.push_back(fs::path(SourceDir()).parent_path() / "shared" /
                       "data" / "real");
  for (const auto& c : candidates) {
    if (fs::is_directory(c)) return fs::canonical(c).string();
  }
  return std::nullopt;
}

CommandResult RunCommand(const std::string& command_line) {
  CommandResult result;
  const std::string full = "GLOG_logtostderr=1 " + command_line + " 2>&1";
  FILE* pipe = ::popen(full.c_str(), "r");
  if (!pipe) return result;
  std::array<char, 4096> buffer;
  size_t n;
  while ((n = std::fread(buffer.data(), 1, buffer.size(), pipe)) > 0) {
    result.output.append(buffer.data(), n);
  }
  const int status = ::pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

std::string ShellQuote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') {
      out += "'\\''";
    } else {
      out += c;
    }
  }
  return out + "'";
}

namespace internal {

std::string QuotedList(const std::vector<std::string>& needles) {
  std::string s;
  for (const std::string& n : needles) {
    s += (s.empty() ? "\"" : ", \"") + n + "\"";
  }
  return s;
}

}  // namespace internal

void ExpectJacobiansMatch(const ceres::CostFunction& autodiff,
                          const ceres::CostFunction& numeric,
                          const double* const* parameters,
                          const JacobianTolerance& tolerance) {
  ASSERT_EQ(autodiff.num_residuals(), numeric.num_residuals());
  ASSERT_EQ(autodiff.parameter_block_sizes(), numeric.parameter_block_sizes());
  const int m = autodiff.num_residuals();
  const std::vector<int32_t>& sizes = autodiff.parameter_block_sizes();
  const size_t num_blocks = sizes.size();
  std::vector<double> ra(m), rn(m);
  std::vector<std::vector<double>> ja(num_blocks), jn(num_blocks);
  std::vector<double*> pa(num_blocks), pn(num_blocks);
  for (size_t b = 0; b < num_blocks; ++b) {
    ja[b].resize(m * sizes[b]);
    jn[b].resize(m * sizes[b]);
    pa[b] = ja[b].data();
    pn[b] = jn[b].data();
  }
  ASSERT_TRUE(autodiff.Evaluate(parameters, ra.data(), pa.data()));
  ASSERT_TRUE(numeric.Evaluate(parameters, rn.data(), pn.data()));
  if (tolerance.residual) {
    for (int i = 0; i < m; ++i) {
      EXPECT_NEAR(ra[i], rn[i], *tolerance.residual) << "residual " << i;
    }
  }
  using Scale = JacobianTolerance::Scale;
  for (size_t b = 0; b < num_blocks; ++b) {
    double block_max = 1e-6;
    for (double a : ja[b]) block_max = std::max(block_max, std::abs(a));
    for (size_t i = 0; i < ja[b].size(); ++i) {
      const double a = ja[b][i], n = jn[b][i];
      double scale = block_max;
      switch (tolerance.scale) {
        case Scale::kOnePlusAutodiff:
          scale = 1 + std::abs(a);
          break;
        case Scale::kOnePlusNumeric:
          scale = 1 + std::abs(n);
          break;
        case Scale::kAtLeastOne:
          scale = std::max(1.0, std::abs(a));
          break;
        case Scale::kBlockMax:
          break;
      }
      EXPECT_NEAR(a, n, tolerance.relative * scale)
          << "block " << b << " entry " << i;
    }
  }
}

std::vector<std::string> FuzzRegressionInputs(const std::string& harness) {
  namespace fs = std::filesystem;
  std::vector<std::string> out;
  const fs::path dir = fs::path(TREEMORPH_SOURCE_DIR) / "fuzz" / "corpus" / harness;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (entry.is_regular_file() && name.rfind("regress_", 0) == 0) {
      out.push_back(entry.path().string());
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace treemorph::test
