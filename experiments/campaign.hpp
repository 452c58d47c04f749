// Monte Carlo campaigns (griplab campaign / griplab merge; SPEC "The campaign
// file, and what a campaign writes").
//
// A campaign is a base scenario, N samples of the scenario keys drawn from
// distributions (`vary`), and controller configurations that all run on the
// same samples. Sample i's values come from a generator seeded by the
// campaign seed and i only (a counter-based hash, SplitMix64), so a sample is
// the same whatever the sharding, the number of jobs or the order of runs.
//
// Campaign file: { "name": str, "description": str, "scenario": path (relative
// to the campaign file), "samples": int > 0, "seed": int >= 0,
// "vary": { "dotted.key": { "uniform": [lo, hi] } | { "normal": [mean, sd] }
// | { "choice": [a, b, ...] } }, "controllers": [ {label, controller keys} ],
// "set": { "dotted.key": value } (optional, applied to every run) }.
//
// Output directory (every file but the append log written atomically):
//   campaign.json  the campaign as loaded, with the shard this DIR holds
//   runs.jsonl     one JSON object per run: the append log while running
//                  (one write() of a full line per run to an O_APPEND file),
//                  rewritten sorted by (sample, controller) when complete
//   runs.csv       one row per run, sorted: sample, controller, seed, the
//                  varied keys, the scalar metrics by dotted name, error
//   summary.json   per controller: count, mean, sd, 95 % CI of each metric;
//                  paired differences between controllers on the same samples
// Shard K/N holds the samples with index % N == K (interleaved, so every
// shard gets a like mix of samples).
#pragma once

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "common/json_io.hpp"
#include "experiments/runner.hpp"
#include "experiments/scenario_json.hpp"
#include "experiments/suite.hpp"

namespace griplab {

struct Distribution {
  enum class Kind { uniform, normal, choice };
  Kind kind = Kind::uniform;
  double a = 0.0, b = 0.0;    // uniform [a, b]; normal mean a, sd b
  std::vector<Json> choices;  // choice: the values, any JSON
};

struct VaryKey {
  std::string key;  // dotted scenario key (road.mu, vehicle.mass_kg, ...)
  Distribution dist;
};

struct Campaign {
  std::string file;      // the campaign file
  std::string name;
  std::string scenario;  // absolute path of the base scenario
  int samples = 0;
  std::uint64_t seed = 0;
  std::vector<VaryKey> vary;                  // sorted by key
  std::vector<ControllerConfig> controllers;  // in file order
  std::vector<Override> overrides;            // "set", applied before vary
  Json definition;                            // canonical JSON of all the above (identifies the campaign)
};

// Loads and validates: every key, every distribution, and the base scenario
// loaded once per controller with every varied key at a representative value
// (so a typo fails before anything runs). InputError naming file and key.
Campaign load_campaign(const std::string& path);
// Parses without loading the scenario (as merge reads a DIR's campaign.json).
Campaign parse_campaign(const Json& j, const std::string& file);
// The scenario loads of load_campaign.
void validate_campaign_scenario(const Campaign& c);

struct Shard {
  int k = 0, n = 1;  // this is slice k of n (0-based)
  bool holds(int sample) const { return sample % n == k; }
};
// Parses "K/N" (InputError unless 0 <= K < N).
Shard parse_shard(const std::string& text);

// One sample: its scenario seed and the drawn value of each vary key (same order as Campaign::vary).
struct Sample {
  int index = 0;
  std::uint64_t seed = 0;  // < 2^53, so exact in every reader
  std::vector<Json> values;
};
Sample draw_sample(const Campaign& c, int index);

// The result of one (sample, controller) run.
struct RunRecord {
  int sample = 0;
  int controller = 0;  // index into Campaign::controllers
  std::uint64_t seed = 0;
  std::vector<Json> values;                             // as Sample::values
  std::vector<std::pair<std::string, Json>> metrics;    // flattened scalar metrics (dotted names), number or null
  std::string error;                                    // empty when the run succeeded
};

// The base scenario JSON (vehicle resolved, "set" applied), loaded once per campaign.
Json campaign_base_scenario(const Campaign& c);
// Runs one sample with one controller; never throws for a failing run (an
// exception, a NaN/Inf in the loop or in a metric sets `error`).
// `cache` (optional) shares the friction tables between the runs of one process.
RunRecord run_campaign_sample(const Campaign& c, const Json& base, const Sample& s, int controller, RunCache* cache = nullptr);

// One JSON line (no newline) and back; parse returns false on a malformed or
// foreign line.
std::string record_to_json_line(const Campaign& c, const RunRecord& r);
bool record_from_json_line(const Campaign& c, const std::string& line, RunRecord& r);

// runs.csv and summary.json from records (sorted here by sample, controller).
std::string campaign_csv(const Campaign& c, std::vector<RunRecord> records);
Json campaign_summary(const Campaign& c, std::vector<RunRecord> records, int expected_runs);

struct CampaignOptions {
  std::string out = "out/campaign";
  int jobs = 1;
  Shard shard;
  bool resume = false;
  const std::atomic<bool>* stop = nullptr;  // set (e.g. by SIGINT): start no new run
};

struct CampaignReport {
  int expected = 0;  // runs in this shard
  int done = 0;      // recorded (before + now)
  int ran = 0;       // run by this call
  int failed = 0;    // recorded with an error
  bool complete() const { return done == expected; }
};

// Runs the shard's missing runs and writes DIR. Without `resume`, DIR must
// not hold runs already (InputError); with it, the recorded runs are kept and
// a truncated last line of runs.jsonl is dropped.
CampaignReport run_campaign(const Campaign& c, const CampaignOptions& opt);

// Reads a campaign DIR (campaign.json and runs.jsonl).
struct CampaignDir {
  Campaign campaign;
  Shard shard;
  std::vector<RunRecord> records;
};
CampaignDir read_campaign_dir(const std::string& dir);

// Merges shard DIRs of one campaign into `out` (runs sorted, summary
// recomputed). InputError if they are of different campaigns, if a run
// appears twice with different results, or (unless `partial`) if runs are missing.
CampaignReport merge_campaign_dirs(const std::vector<std::string>& dirs, const std::string& out, bool partial = false);

// Student-t quantile (two-sided 95 % CI half width = t_quantile(0.975, n-1) * sd / sqrt(n)).
double t_quantile(double p, double dof);

}  // namespace griplab
