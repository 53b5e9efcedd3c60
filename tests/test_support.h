#pragma once

// Helpers shared by the test suite.

#include <Eigen/Core>
#include <gtest/gtest.h>

#include <cmath>

#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "colmap_ext/error.h"

namespace ceres {
class CostFunction;
}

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

namespace internal {

// "\"a\", \"b\"": the needles of a failure message.
std::string QuotedList(const std::vector<std::string>& needles);

// Runs f() and expects it to throw E whose message contains every one of
// `needles`; returns the exception, or nullopt (a test failure) when f()
// returned. An exception of another type passes through.
template <typename E, typename F>
std::optional<E> ExpectThrowContaining(F&& f,
                                       const std::vector<std::string>& needles,
                                       const char* type_name) {
  try {
    f();
  } catch (const E& e) {
    const std::string what = e.what();
    for (const std::string& n : needles) {
      EXPECT_NE(what.find(n), std::string::npos)
          << "\"" << n << "\" not in: " << what;
    }
    return e;
  }
  ADD_FAILURE() << "no " << type_name << " containing " << QuotedList(needles);
  return std::nullopt;
}

}  // namespace internal

// Expects f() to throw std::invalid_argument whose message contains `text`
// (the Options::Check() convention: the message names the bad field).
template <typename F>
void ExpectInvalidArgumentNaming(F&& f, const std::string& text) {
  internal::ExpectThrowContaining<std::invalid_argument>(
      std::forward<F>(f), {text}, "std::invalid_argument");
}

// Expects f() to throw InputError whose message contains every one of
// `needles` (typically the file's name and the problem).
template <typename F>
void ExpectInputError(F&& f, const std::vector<std::string>& needles) {
  internal::ExpectThrowContaining<InputError>(std::forward<F>(f), needles,
                                              "InputError");
}

// The same, and that the error is about `path`: InputError::path() is
// `path`, so the message starts with it.
template <typename F>
void ExpectInputErrorAt(const std::string& path, F&& f,
                        const std::vector<std::string>& needles) {
  std::vector<std::string> all = {path};
  all.insert(all.end(), needles.begin(), needles.end());
  const std::optional<InputError> e =
      internal::ExpectThrowContaining<InputError>(std::forward<F>(f), all,
                                                  "InputError");
  if (e) {
    EXPECT_EQ(e->path(), path) << e->what();
  }
}

// How close an autodiff Jacobian entry a must be to its central-difference
// value n: |a - n| <= relative * (the scale below).
struct JacobianTolerance {
  enum class Scale {
    kOnePlusAutodiff,  // 1 + |a|
    kOnePlusNumeric,   // 1 + |n|
    kAtLeastOne,       // max(1, |a|)
    kBlockMax,         // max(1e-6, the largest |a| of a's parameter block)
  };
  double relative = 1e-6;
  Scale scale = Scale::kAtLeastOne;
  // Bound on each |residual_a - residual_n|; nullopt: not compared.
  std::optional<double> residual = 1e-12;
};

// Evaluates `autodiff` and `numeric` (the same functor, the same residual
// count and parameter blocks) at `parameters` and expects their residuals
// and Jacobians to agree within `tolerance`.
void ExpectJacobiansMatch(const ceres::CostFunction& autodiff,
                          const ceres::CostFunction& numeric,
                          const double* const* parameters,
                          const JacobianTolerance& tolerance);

// The regression inputs of the fuzzing findings of one harness:
// SOURCE/fuzz/corpus/<harness>/regress_* (fuzz/README.md), sorted. Each
// library's tests feed them to the reader and expect InputError.
std::vector<std::string> FuzzRegressionInputs(const std::string& harness);

}  // namespace treemorph::test
