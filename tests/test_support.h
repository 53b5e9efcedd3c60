#pragma once

// Helpers shared by the test suite.

#include <Eigen/Core>
#include <gtest/gtest.h>

#include <cmath>

#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace treemorph::test {

// n points of the sphere (centre, radius) on the Fibonacci lattice: nearly
// even spacing; the i-th at height z = 1 - (i + 0.5) 2 / n (in radii).
inline std::vector<Eigen::Vector3d> FibonacciSphere(
    int n, double radius, const Eigen::Vector3d& center) {
  std::vector<Eigen::Vector3d> points;
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (i + 0.5) * 2.0 / n;
    const double r = std::sqrt(1.0 - z * z);
    points.push_back(center + radius * Eigen::Vector3d(r * std::cos(golden * i),
                                                       r * std::sin(golden * i),
                                                       z));
  }
  return points;
}

// A fresh temporary folder, removed (with its contents) on destruction
// unless TREEMORPH_KEEP_TEST_DIRS is set in the environment.
class TempDir {
 public:
  explicit TempDir(const std::string& prefix = "treemorph_test");
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::string& path() const { return path_; }
  std::string operator/(const std::string& name) const {
    return path_ + "/" + name;
  }

 private:
  std::string path_;
};

// The project's source and build folders and the colmap binary, as
// configured by CMake.
std::string SourceDir();
std::string BinaryDir();
std::string TreemorphExecutable();
// Empty when CMake found no colmap binary.
std::string ColmapExecutable();

// ../shared/data/real beside the checkout (or $TREEMORPH_SHARED_DIR/data/real)
// when present; nullopt in a user's clone, where tests that need it skip.
std::optional<std::string> RealDataDir();

struct CommandResult {
  int exit_code = -1;
  std::string output;  // stdout and stderr, interleaved
};
// Runs a shell command line (with GLOG_logtostderr=1) and captures output.
CommandResult RunCommand(const std::string& command_line);

// Quotes a string for /bin/sh.
std::string ShellQuote(const std::string& s);

// Expects f() to throw std::invalid_argument whose message contains `text`
// (the Options::Check() convention: the message names the bad field).
template <typename F>
void ExpectInvalidArgumentNaming(F&& f, const std::string& text) {
  try {
    f();
    ADD_FAILURE() << "no std::invalid_argument naming " << text;
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
  }
}

}  // namespace treemorph::test
