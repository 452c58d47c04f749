// The built griplab binary turns a bad argument into exit code 2 and a
// one-line message on stderr (SPEC "Conventions"). Skipped until the binary
// is built (it lives in another test program's layer).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace {

namespace fs = std::filesystem;

const std::string kBinary = GRIPLAB_BINARY_DIR "/experiments/griplab";

struct Result {
  int code = -1;
  std::string err;
};

Result run(const std::string& args) {
  const fs::path err = fs::temp_directory_path() / ("griplab_cli_test_" + std::to_string(::getpid()) + ".err");
  const std::string cmd = "'" + kBinary + "' " + args + " >/dev/null 2>'" + err.string() + "'";
  const int st = std::system(cmd.c_str());
  Result r;
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  std::ifstream in(err);
  std::stringstream ss;
  ss << in.rdbuf();
  r.err = ss.str();
  fs::remove(err);
  return r;
}

bool one_line(const std::string& s) { return !s.empty() && s.back() == '\n' && s.find('\n') == s.size() - 1; }

class GriplabBinary : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kBinary)) GTEST_SKIP() << kBinary << " is not built yet";
  }
};

TEST_F(GriplabBinary, MissingDirectoryIsExitCode2OnOneLine) {
  Result r = run("plot /nonexistent/griplab_dir");
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(one_line(r.err)) << r.err;
  EXPECT_EQ(r.err, "griplab plot: /nonexistent/griplab_dir: no such directory\n");
}

TEST_F(GriplabBinary, BadOptionsAreExitCode2OnOneLine) {
  Result r = run("plot");
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(one_line(r.err)) << r.err;
  EXPECT_NE(r.err.find("DIR is required"), std::string::npos) << r.err;
  r = run("plot --no-such-option .");
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(one_line(r.err)) << r.err;
  EXPECT_NE(r.err.find("--no-such-option"), std::string::npos) << r.err;
}

TEST_F(GriplabBinary, UnknownCommandIsExitCode2AndNamesIt) {
  Result r = run("no_such_command");
  EXPECT_EQ(r.code, 2);
  // The first line names the command; the usage follows it.
  EXPECT_EQ(r.err.substr(0, r.err.find('\n')), "griplab: unknown command 'no_such_command'");
}

TEST_F(GriplabBinary, HelpIsExitCode0) {
  EXPECT_EQ(run("--help").code, 0);
  EXPECT_EQ(run("plot --help").code, 0);
}

}  // namespace
