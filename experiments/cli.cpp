#include "experiments/cli.hpp"

#include <CLI/CLI.hpp>

#include <cstdio>
#include <cstring>
#include <exception>
#include <string>

#include "common/error.hpp"

namespace griplab {

namespace {

struct Command {
  const char* name;
  int (*fn)(int, char**);
  const char* help;
};

constexpr Command kCommands[] = {
    {"run", cmd_run, "one closed-loop run of a scenario"},
    {"compare", cmd_compare, "scenarios x controller configurations, a comparison table"},
    {"campaign", cmd_campaign, "Monte Carlo campaign (shardable)"},
    {"merge", cmd_merge, "merge campaign shard outputs"},
    {"estimate", cmd_estimate, "offline EKBF over a sensor log"},
    {"extract", cmd_extract, "force-slip data, Magic Formula fit and peak friction from an output"},
    {"tire", cmd_tire, "evaluate the steady-state tire model of a .tir"},
    {"observability", cmd_observability, "local observability of the estimator's states"},
    {"plot", cmd_plot, "PNG plots of a run, comparison, campaign or extract directory"},
    {"replay", cmd_replay, "a measured log's inputs through the plant, measured against simulated"},
};

void usage(std::FILE* out) {
  std::fprintf(out, "usage: griplab COMMAND [ARGS...]   (griplab COMMAND --help for its options)\n\ncommands:\n");
  for (const auto& c : kCommands) std::fprintf(out, "  %-14s %s\n", c.name, c.help);
}

}  // namespace

void parse_args(CLI::App& app, int argc, char** argv) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    std::fputs(app.help().c_str(), stdout);
    throw;
  } catch (const CLI::CallForAllHelp&) {
    std::fputs(app.help("", CLI::AppFormatMode::All).c_str(), stdout);
    throw;
  }
}

int cli_main(int argc, char** argv) {
  if (argc < 2) {
    usage(stderr);
    return 2;
  }
  if (!std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h") || !std::strcmp(argv[1], "help")) {
    usage(stdout);
    return 0;
  }
  for (const auto& c : kCommands) {
    if (std::strcmp(argv[1], c.name) != 0) continue;
    try {
      return c.fn(argc - 1, argv + 1);
    } catch (const CLI::ParseError& e) {
      if (e.get_exit_code() == 0) return 0;  // --help
      std::fprintf(stderr, "griplab %s: %s\n", c.name, e.what());
      return 2;
    } catch (const InputError& e) {
      std::fprintf(stderr, "griplab %s: %s\n", c.name, e.what());
      return 2;
    } catch (const std::exception& e) {
      std::fprintf(stderr, "griplab %s: internal error: %s\n", c.name, e.what());
      return 1;
    }
  }
  std::fprintf(stderr, "griplab: unknown command '%s'\n", argv[1]);
  usage(stderr);
  return 2;
}

}  // namespace griplab
