// griplab merge DIR... --out DIR [--partial]
#include <CLI/CLI.hpp>

#include <cstdio>

#include "experiments/campaign.hpp"
#include "experiments/cli.hpp"

namespace griplab {

int cmd_merge(int argc, char** argv) {
  CLI::App app{"Merges the output directories of a campaign's shards (griplab campaign --shard K/N) into one campaign result: "
               "runs sorted by sample and controller, summary recomputed",
               "griplab merge"};
  std::vector<std::string> dirs;
  std::string out;
  bool partial = false;
  app.add_option("dirs", dirs, "shard output directories")->required();
  app.add_option("--out", out, "merged output directory")->required();
  app.add_flag("--partial", partial, "merge even if runs are missing (summary.json says complete: false)");
  parse_args(app, argc, argv);
  const CampaignReport rep = merge_campaign_dirs(dirs, out, partial);
  std::printf("merged %zu directories: %d of %d runs (%d failed) written to %s\n", dirs.size(), rep.done, rep.expected, rep.failed, out.c_str());
  return 0;
}

}  // namespace griplab
