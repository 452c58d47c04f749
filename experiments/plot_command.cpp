// griplab plot DIR [--recursive]: PNG plots of a run, comparison, campaign or
// extract directory (README.md, "griplab plot").
//
// The plotting is done by experiments/plot/griplab_plot.py (matplotlib, Agg
// backend) run with /usr/bin/python3, Debian's interpreter, so that Debian's
// python3-matplotlib is found even when another python3 comes first on PATH.
// The script is looked up next to the installed binary
// (<prefix>/share/griplab/plot/) and then in the source tree. It writes the
// PNG files into DIR and reports bad input on one stderr line with exit code 2.
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "common/error.hpp"
#include "experiments/cli.hpp"

extern char** environ;

namespace griplab {

namespace {

namespace fs = std::filesystem;

// The directory of the running executable ("" if unknown).
fs::path executable_dir() {
  std::error_code ec;
  fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  return ec ? fs::path() : exe.parent_path();
}

std::string find_plot_script() {
  std::vector<fs::path> candidates;
  const fs::path exe_dir = executable_dir();
  if (!exe_dir.empty()) candidates.push_back(exe_dir.parent_path() / "share" / "griplab" / "plot" / "griplab_plot.py");
#ifdef GRIPLAB_SOURCE_DIR
  candidates.push_back(fs::path(GRIPLAB_SOURCE_DIR) / "experiments" / "plot" / "griplab_plot.py");
#endif
  std::error_code ec;
  for (const auto& c : candidates)
    if (fs::is_regular_file(c, ec)) return c.string();
  std::string tried;
  for (const auto& c : candidates) tried += (tried.empty() ? "" : ", ") + c.string();
  throw InputError("the plot script griplab_plot.py was not found (looked in " + tried + "); reinstall griplab");
}

std::string find_python() {
  if (::access("/usr/bin/python3", X_OK) == 0) return "/usr/bin/python3";
  throw InputError("/usr/bin/python3 not found: install the Debian packages python3 and python3-matplotlib");
}

}  // namespace

int cmd_plot(int argc, char** argv) {
  CLI::App app{"PNG plots of a run (signals.csv), comparison (compare.csv), campaign (runs.csv) or extract "
               "(extract.json) directory, written into that directory",
               "griplab plot"};
  std::string dir;
  bool recursive = false;
  app.add_option("DIR", dir, "the output directory to plot")->required();
  app.add_flag("--recursive", recursive, "also plot every run found in the subdirectories of DIR");
  parse_args(app, argc, argv);

  std::error_code ec;
  if (!fs::exists(dir, ec)) throw InputError(dir + ": no such directory");
  if (!fs::is_directory(dir, ec)) throw InputError(dir + ": not a directory, expected an output directory");

  const std::string python = find_python();
  const std::string script = find_plot_script();
  std::vector<std::string> args = {python, script, dir};
  if (recursive) args.emplace_back("--recursive");
  std::vector<char*> cargv;
  for (auto& a : args) cargv.push_back(a.data());
  cargv.push_back(nullptr);

  pid_t pid = 0;
  int rc = ::posix_spawn(&pid, python.c_str(), nullptr, nullptr, cargv.data(), environ);
  if (rc != 0) throw InputError(python + ": cannot run: " + std::strerror(rc));
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) throw std::runtime_error(std::string("waitpid: ") + std::strerror(errno));
  }
  if (WIFEXITED(status)) {
    const int code = WEXITSTATUS(status);
    // 0: written; 2: bad input, the script has printed the one-line message.
    if (code == 0 || code == 2) return code;
    throw std::runtime_error(script + " failed with exit code " + std::to_string(code));
  }
  throw std::runtime_error(script + " was killed by signal " + std::to_string(WTERMSIG(status)));
}

}  // namespace griplab
