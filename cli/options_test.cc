#include "cli/options.h"

#include <gtest/gtest.h>

#include <vector>

namespace treemorph::cli {
namespace {

std::vector<char*> Argv(std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  return argv;
}

TEST(Options, ParsesTypedValuesAndDefaults) {
  std::string input, output = "out";
  double sigma = 0.5;
  int n = 3;
  bool verbose = false;
  Options options("cmd", "test");
  options.AddRequired("input_path", &input, "in");
  options.Add("output_path", &output, "out");
  options.Add("sigma", &sigma, "s");
  options.Add("n", &n, "n");
  options.Add("verbose", &verbose, "v");
  std::vector<std::string> args = {"cmd", "--input_path", "a b", "--sigma",
                                   "1.25", "--n=7", "--verbose"};
  auto argv = Argv(args);
  ASSERT_TRUE(options.Parse(static_cast<int>(argv.size()), argv.data()));
  EXPECT_EQ(input, "a b");
  EXPECT_EQ(output, "out");
  EXPECT_DOUBLE_EQ(sigma, 1.25);
  EXPECT_EQ(n, 7);
  EXPECT_TRUE(verbose);
}

TEST(Options, RejectsBadInput) {
  auto parse = [](std::vector<std::string> args) {
    std::string input;
    double x = 0;
    int n = 0;
    bool b = false;
    Options options("cmd", "test");
    options.AddRequired("input_path", &input, "in");
    options.Add("x", &x, "x");
    options.Add("n", &n, "n");
    options.Add("b", &b, "b");
    args.insert(args.begin(), "cmd");
    auto argv = Argv(args);
    options.Parse(static_cast<int>(argv.size()), argv.data());
  };
  EXPECT_THROW(parse({}), std::invalid_argument);  // missing required
  EXPECT_THROW(parse({"--input_path", "a", "--bogus", "1"}),
               std::invalid_argument);
  EXPECT_THROW(parse({"--input_path", "a", "--x", "1.5z"}),
               std::invalid_argument);
  EXPECT_THROW(parse({"--input_path", "a", "--n", "2.5"}),
               std::invalid_argument);
  EXPECT_THROW(parse({"--input_path", "a", "--b", "maybe"}),
               std::invalid_argument);
  EXPECT_THROW(parse({"--input_path"}), std::invalid_argument);
  EXPECT_THROW(parse({"--input_path", "a", "stray"}), std::invalid_argument);
  EXPECT_NO_THROW(parse({"--input_path", "a", "--x", "-2e-3"}));
}

}  // namespace
}  // namespace treemorph::cli
