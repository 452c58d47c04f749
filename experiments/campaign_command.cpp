// griplab campaign CAMPAIGN.json [--out DIR] [--jobs N] [--shard K/N] [--resume]
#include <CLI/CLI.hpp>

#include <algorithm>
#include <atomic>
#include <csignal>
#include <cstdio>
#include <thread>

#include "experiments/campaign.hpp"
#include "experiments/cli.hpp"

namespace griplab {

namespace {

std::atomic<bool> g_stop{false};

// First SIGINT/SIGTERM: start no new run, record the ones in flight, write
// the outputs and exit. A second one kills at once (nothing is lost either
// way: every recorded run is in runs.jsonl already).
extern "C" void on_signal(int sig) {
  g_stop.store(true);
  std::signal(sig, SIG_DFL);
}

void print_summary(const Json& s) {
  const char* keys[] = {"stopping_distance_m", "stopping_distance_ratio", "wheel_lock_time_s", "lateral_deviation_m"};
  std::printf("%-26s %5s %6s", "controller", "runs", "failed");
  for (const char* k : keys) std::printf("  %-28s", k);
  std::printf("\n");
  for (const auto& c : s["controllers"]) {
    std::printf("%-26s %5d %6d", c["label"].get<std::string>().c_str(), c["runs"].get<int>(), c["failed"].get<int>());
    for (const char* k : keys) {
      char cell[64] = "-";
      if (c["metrics"].contains(k)) {
        const Json& m = c["metrics"][k];
        if (m["mean"].is_number() && m["ci95"].is_array())
          std::snprintf(cell, sizeof cell, "%.3f [%.3f, %.3f]", m["mean"].get<double>(), m["ci95"][0].get<double>(), m["ci95"][1].get<double>());
        else if (m["mean"].is_number())
          std::snprintf(cell, sizeof cell, "%.3f", m["mean"].get<double>());
      }
      std::printf("  %-28s", cell);
    }
    std::printf("\n");
  }
}

}  // namespace

int cmd_campaign(int argc, char** argv) {
  CLI::App app{"Monte Carlo campaign: samples of the scenario keys drawn from the distributions of `vary`, every controller configuration "
               "on the same samples; writes runs.csv, runs.jsonl and summary.json (mean, sd, 95 % CI, paired differences)",
               "griplab campaign"};
  std::string file, out = "out/campaign", shard_text = "0/1";
  int jobs = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  bool resume = false;
  app.add_option("campaign", file, "campaign file (JSON)")->required();
  app.add_option("--out", out, "output directory [out/campaign]");
  app.add_option("--jobs", jobs, "parallel runs [number of cores]")->check(CLI::PositiveNumber);
  app.add_option("--shard", shard_text, "run only slice K of N (0-based): the samples with index % N == K [0/1]");
  app.add_flag("--resume", resume, "complete the campaign already in DIR (after a kill): keep its runs, run the missing ones");
  parse_args(app, argc, argv);

  CampaignOptions opt;
  opt.out = out;
  opt.jobs = jobs;
  opt.shard = parse_shard(shard_text);
  opt.resume = resume;
  opt.stop = &g_stop;
  const Campaign c = load_campaign(file);

  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  const CampaignReport rep = run_campaign(c, opt);
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);

  print_summary(load_json_file(out + "/summary.json"));
  if (rep.failed > 0) std::printf("%d of %d runs failed (their error is in the error column of runs.csv)\n", rep.failed, rep.done);
  if (!rep.complete()) {
    std::fprintf(stderr, "griplab campaign: interrupted: %d of %d runs recorded in %s; complete it with: griplab campaign %s --out %s%s --resume\n",
                 rep.done, rep.expected, out.c_str(), file.c_str(), out.c_str(),
                 opt.shard.n > 1 ? (" --shard " + shard_text).c_str() : "");
    return 130;
  }
  std::printf("%d runs (%d now) written to %s (runs.csv, runs.jsonl, summary.json)\n", rep.done, rep.ran, out.c_str());
  return 0;
}

}  // namespace griplab
