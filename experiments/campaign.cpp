#include "experiments/campaign.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <stdexcept>

#include "common/csv_io.hpp"
#include "common/error.hpp"
#include "experiments/parallel.hpp"
#include "experiments/runner.hpp"
#include "experiments/scenario.hpp"

namespace griplab {

namespace fs = std::filesystem;
using OJson = nlohmann::ordered_json;

namespace {

// ---------------------------------------------------------------- random draws
// SplitMix64 (Steele, Lea, Flood 2014): a counter-based generator, so the
// stream of (campaign seed, sample, key) needs no state shared between runs.
std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

std::uint64_t fnv1a(const std::string& s) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char ch : s) h = (h ^ ch) * 0x100000001b3ULL;
  return h;
}

// The draws of one vary key for one sample: independent of the other keys,
// so adding a key to `vary` leaves the others' values unchanged.
class Stream {
 public:
  Stream(std::uint64_t seed, int sample, const std::string& key)
      : state_(splitmix64(seed ^ splitmix64(fnv1a(key) ^ splitmix64(static_cast<std::uint64_t>(sample))))) {}
  std::uint64_t next() { return splitmix64(state_++); }
  double uniform01() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }  // [0, 1)
  double normal() {  // Box-Muller
    const double u1 = 1.0 - uniform01(), u2 = uniform01();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
  }

 private:
  std::uint64_t state_;
};

// ---------------------------------------------------------------- helpers
std::string errno_text() { return std::strerror(errno); }

bool is_runtime_metric(const std::string& name) { return name.rfind("runtime.", 0) == 0; }

void flatten(const Json& j, const std::string& prefix, std::vector<std::pair<std::string, Json>>& out) {
  // Top-level scalars first, then each nested object, in metrics.json order.
  for (auto it = j.begin(); it != j.end(); ++it) {
    const Json& v = it.value();
    if (v.is_number()) out.emplace_back(prefix + it.key(), v);
    else if (v.is_boolean()) out.emplace_back(prefix + it.key(), Json(v.get<bool>() ? 1 : 0));
    else if (v.is_null()) out.emplace_back(prefix + it.key(), Json(nullptr));
  }
  for (auto it = j.begin(); it != j.end(); ++it)
    if (it.value().is_object()) flatten(it.value(), prefix + it.key() + ".", out);
}

std::string csv_cell(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string o = "\"";
  for (char ch : s) {
    if (ch == '"') o += '"';
    o += ch;
  }
  return o + "\"";
}

std::string value_cell(const Json& v) {
  if (v.is_number_unsigned()) return std::to_string(v.get<std::uint64_t>());
  if (v.is_number_integer()) return std::to_string(v.get<std::int64_t>());
  if (v.is_number()) {
    std::string s;
    append_number(s, v.get<double>());
    return s;
  }
  if (v.is_null()) return "";
  if (v.is_string()) return csv_cell(v.get<std::string>());
  return csv_cell(v.dump());
}

void sort_records(std::vector<RunRecord>& r) {
  std::sort(r.begin(), r.end(), [](const RunRecord& a, const RunRecord& b) {
    return a.sample != b.sample ? a.sample < b.sample : a.controller < b.controller;
  });
}

// The metric names over all records, in first-appearance order (records sorted).
std::vector<std::string> metric_names(const std::vector<RunRecord>& records) {
  std::vector<std::string> names;
  std::map<std::string, int> seen;
  for (const auto& r : records)
    for (const auto& m : r.metrics)
      if (seen.emplace(m.first, 0).second) names.push_back(m.first);
  return names;
}

// Holds an exclusive lock on DIR/.lock for the lifetime of the object, so that
// two processes never append to one campaign directory.
class DirLock {
 public:
  explicit DirLock(const std::string& dir) {
    const std::string p = dir + "/.lock";
    fd_ = ::open(p.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0) throw InputError(p + ": cannot open: " + errno_text());
    int tries = 0;
    while (::flock(fd_, LOCK_EX | LOCK_NB) != 0 && ++tries < 100) ::usleep(50000);
    if (tries >= 100) {
      ::close(fd_);
      throw InputError(dir + ": another griplab campaign or merge is writing this directory");
    }
  }
  ~DirLock() { ::close(fd_); }
  DirLock(const DirLock&) = delete;
  DirLock& operator=(const DirLock&) = delete;

 private:
  int fd_ = -1;
};

std::string read_text(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw InputError(path + ": cannot read");
  std::ostringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// Splits the log into complete lines; `complete_bytes` is the length up to
// the last newline (a truncated last line, from a kill in mid-write, is beyond it).
std::vector<std::string> log_lines(const std::string& text, std::size_t& complete_bytes) {
  std::vector<std::string> lines;
  std::size_t start = 0;
  complete_bytes = 0;
  for (std::size_t i = 0; i < text.size(); ++i)
    if (text[i] == '\n') {
      if (i > start) lines.push_back(text.substr(start, i - start));
      start = i + 1;
      complete_bytes = start;
    }
  return lines;
}

OJson campaign_dir_header(const Campaign& c, const Shard& sh, const std::vector<std::string>& merged_from) {
  OJson h;
  h["griplab_campaign"] = 1;
  h["shard"] = {sh.k, sh.n};
  if (!merged_from.empty()) h["merged_from"] = merged_from;
  h["definition"] = OJson::parse(c.definition.dump());
  return h;
}

void write_outputs(const Campaign& c, std::vector<RunRecord> records, int expected, const std::string& out, bool rewrite_log) {
  sort_records(records);
  write_file_atomic(out + "/runs.csv", campaign_csv(c, records));
  write_file_atomic(out + "/summary.json", campaign_summary(c, records, expected).dump(2) + "\n");
  if (rewrite_log) {
    std::string log;
    for (const auto& r : records) log += record_to_json_line(c, r) + "\n";
    write_file_atomic(out + "/runs.jsonl", log);
  }
}

// Mean, sd, 95 % CI of the finite values.
OJson stats(const std::vector<double>& v) {
  OJson s;
  const std::size_t n = v.size();
  s["count"] = n;
  if (n == 0) {
    s["mean"] = nullptr;
    s["sd"] = nullptr;
    s["ci95"] = nullptr;
    return s;
  }
  double sum = 0.0;
  for (double x : v) sum += x;
  const double mean = sum / static_cast<double>(n);
  s["mean"] = mean;
  if (n < 2) {
    s["sd"] = nullptr;
    s["ci95"] = nullptr;
    return s;
  }
  double ss = 0.0;
  for (double x : v) ss += (x - mean) * (x - mean);
  const double sd = std::sqrt(ss / static_cast<double>(n - 1));
  const double half = t_quantile(0.975, static_cast<double>(n - 1)) * sd / std::sqrt(static_cast<double>(n));
  s["sd"] = sd;
  s["ci95"] = {mean - half, mean + half};
  return s;
}

// Regularized incomplete beta I_x(a, b) by its continued fraction (Lentz;
// Numerical Recipes 3rd ed., sec. 6.4).
double beta_cf(double a, double b, double x) {
  const double tiny = 1e-300, eps = 1e-15;
  double c = 1.0, d = 1.0 - (a + b) * x / (a + 1.0);
  if (std::abs(d) < tiny) d = tiny;
  d = 1.0 / d;
  double h = d;
  for (int m = 1; m <= 300; ++m) {
    const double m2 = 2.0 * m;
    double aa = m * (b - m) * x / ((a - 1.0 + m2) * (a + m2));
    d = 1.0 + aa * d;
    if (std::abs(d) < tiny) d = tiny;
    c = 1.0 + aa / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    h *= d * c;
    aa = -(a + m) * (a + b + m) * x / ((a + m2) * (a + 1.0 + m2));
    d = 1.0 + aa * d;
    if (std::abs(d) < tiny) d = tiny;
    c = 1.0 + aa / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double del = d * c;
    h *= del;
    if (std::abs(del - 1.0) < eps) break;
  }
  return h;
}

double incomplete_beta(double a, double b, double x) {
  if (x <= 0.0) return 0.0;
  if (x >= 1.0) return 1.0;
  const double lbt = std::lgamma(a + b) - std::lgamma(a) - std::lgamma(b) + a * std::log(x) + b * std::log1p(-x);
  if (x < (a + 1.0) / (a + b + 2.0)) return std::exp(lbt) * beta_cf(a, b, x) / a;
  return 1.0 - std::exp(lbt) * beta_cf(b, a, 1.0 - x) / b;
}

// Student-t CDF for t >= 0.
double t_cdf_upper_half(double t, double dof) { return 1.0 - 0.5 * incomplete_beta(0.5 * dof, 0.5, dof / (dof + t * t)); }

Json parse_pair(JsonObject& d, const std::string& name, const std::string& file, const std::string& key) {
  const Json& v = d.raw(name);
  if (!v.is_array() || v.size() != 2 || !v[0].is_number() || !v[1].is_number())
    throw_input_error(file, key + "." + name, "expected an array of two numbers");
  return v;
}

}  // namespace

// ---------------------------------------------------------------- t quantile
double t_quantile(double p, double dof) {
  if (!(p > 0.0 && p < 1.0) || !(dof > 0.0)) return std::nan("");
  if (p < 0.5) return -t_quantile(1.0 - p, dof);
  if (p == 0.5) return 0.0;
  double lo = 0.0, hi = 1.0;
  while (t_cdf_upper_half(hi, dof) < p && hi < 1e12) hi *= 2.0;
  for (int i = 0; i < 200 && hi - lo > 1e-13 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    (t_cdf_upper_half(mid, dof) < p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

// ---------------------------------------------------------------- loading
Shard parse_shard(const std::string& text) {
  const auto slash = text.find('/');
  auto bad = [&] { throw InputError("--shard " + text + ": expected K/N with 0 <= K < N (e.g. 0/4)"); };
  if (slash == std::string::npos || slash == 0 || slash + 1 >= text.size()) bad();
  Shard s;
  try {
    std::size_t used = 0;
    s.k = std::stoi(text.substr(0, slash), &used);
    if (used != slash) bad();
    s.n = std::stoi(text.substr(slash + 1), &used);
    if (used != text.size() - slash - 1) bad();
  } catch (const std::logic_error&) {
    bad();
  }
  if (s.n < 1 || s.k < 0 || s.k >= s.n) bad();
  return s;
}

Campaign parse_campaign(const Json& j, const std::string& file) {
  if (!j.is_object()) throw InputError(file + ": expected a JSON object at the top level");
  JsonObject o(j, file, "");
  Campaign c;
  c.file = file;
  c.name = o.string_or("name", fs::path(file).stem().string());
  const std::string description = o.string_or("description", "");
  c.scenario = fs::path(resolve_path(file, o.string("scenario"))).lexically_normal().string();

  const Json& ns = o.raw("samples");
  if (!ns.is_number_integer() || ns.get<long long>() < 1 || ns.get<long long>() > 100000000)
    o.fail("samples", "expected an integer from 1 to 100000000, got " + (ns.is_number() ? ns.dump() : json_type_name(ns)));
  c.samples = ns.get<int>();
  if (o.has("seed")) {
    const Json& sd = o.raw("seed");
    if (!(sd.is_number_unsigned() || (sd.is_number_integer() && sd.get<long long>() >= 0)))
      o.fail("seed", "expected a non-negative integer, got " + (sd.is_number() ? sd.dump() : json_type_name(sd)));
    c.seed = sd.get<std::uint64_t>();
  } else {
    o.accept("seed");
    c.seed = 1;
  }

  Json vary_def = Json::object();
  if (o.has("vary")) {
    const Json& vary = o.raw("vary");
    if (!vary.is_object()) o.fail("vary", "expected an object of dotted scenario keys and distributions");
    for (auto it = vary.begin(); it != vary.end(); ++it) {
      const std::string key = it.key(), where = "vary." + key;
      if (key.empty() || key.front() == '.' || key.back() == '.' || key.find("..") != std::string::npos)
        throw_input_error(file, where, "expected a dotted scenario key such as road.mu");
      if (key == "seed") throw_input_error(file, where, "each sample gets its own seed (drawn from the campaign seed); vary other keys");
      if (!it.value().is_object() || it.value().size() != 1)
        throw_input_error(file, where, "expected one distribution: {\"uniform\": [lo, hi]}, {\"normal\": [mean, sd]} or {\"choice\": [a, b, ...]}");
      JsonObject d(it.value(), file, where);
      VaryKey vk;
      vk.key = key;
      Json def = it.value();
      if (d.has("uniform")) {
        const Json v = parse_pair(d, "uniform", file, where);
        vk.dist.kind = Distribution::Kind::uniform;
        vk.dist.a = v[0].get<double>();
        vk.dist.b = v[1].get<double>();
        if (!std::isfinite(vk.dist.a) || !std::isfinite(vk.dist.b) || vk.dist.a > vk.dist.b)
          throw_input_error(file, where + ".uniform", "expected [lo, hi] with lo <= hi");
      } else if (d.has("normal")) {
        const Json v = parse_pair(d, "normal", file, where);
        vk.dist.kind = Distribution::Kind::normal;
        vk.dist.a = v[0].get<double>();
        vk.dist.b = v[1].get<double>();
        if (!std::isfinite(vk.dist.a) || !std::isfinite(vk.dist.b) || vk.dist.b < 0.0)
          throw_input_error(file, where + ".normal", "expected [mean, sd] with sd >= 0");
      } else if (d.has("choice")) {
        const Json& v = d.raw("choice");
        if (!v.is_array() || v.empty()) throw_input_error(file, where + ".choice", "expected a non-empty array of values");
        vk.dist.kind = Distribution::Kind::choice;
        for (const auto& x : v) {
          // A file named by a choice is relative to the campaign file.
          if (x.is_string() && (key == "vehicle" || key == "vehicle.tire"))
            vk.dist.choices.push_back(fs::path(resolve_path(file, x.get<std::string>())).lexically_normal().string());
          else
            vk.dist.choices.push_back(x);
        }
        def = Json{{"choice", vk.dist.choices}};
      } else {
        throw_input_error(file, where, "unknown distribution '" + it.value().begin().key() + "': expected uniform, normal or choice");
      }
      d.finish();
      vary_def[key] = def;
      c.vary.push_back(std::move(vk));
    }
  } else {
    o.accept("vary");
  }
  std::sort(c.vary.begin(), c.vary.end(), [](const VaryKey& a, const VaryKey& b) { return a.key < b.key; });

  const Json& ctrl = o.raw("controllers");
  c.controllers = parse_controller_configs(ctrl, file, "controllers");
  for (const auto& cc : c.controllers)
    for (const auto& ov : cc.overrides)
      for (const auto& vk : c.vary)
        if (vk.key == ov.key) throw_input_error(file, "vary." + vk.key, "is also set by a controller configuration (" + cc.label + ")");

  Json set = Json::object();
  if (o.has("set")) {
    set = o.raw("set");
    if (!set.is_object()) o.fail("set", "expected an object of dotted keys and values");
    for (auto it = set.begin(); it != set.end(); ++it) {
      if (it.key() == "seed") throw_input_error(file, "set.seed", "each sample gets its own seed; set the campaign's \"seed\" instead");
      c.overrides.push_back(Override{it.key(), it.value().dump()});
    }
  } else {
    o.accept("set");
  }
  o.finish();

  c.definition = Json{{"name", c.name}, {"description", description}, {"scenario", c.scenario}, {"samples", c.samples},
                      {"seed", c.seed}, {"vary", vary_def}, {"controllers", ctrl}, {"set", set}};
  return c;
}

Json campaign_base_scenario(const Campaign& c) {
  try {
    return load_scenario_json(c.scenario, c.overrides);
  } catch (const InputError& e) {
    throw InputError(format_location(c.file, "scenario", e.what()));
  }
}

void validate_campaign_scenario(const Campaign& c) {
  const Json base = campaign_base_scenario(c);
  auto check = [&](const Json& sj, const std::string& key) {
    try {
      parse_scenario(sj, c.scenario);
    } catch (const InputError& e) {
      throw InputError(format_location(c.file, key, e.what()));
    }
  };
  // Each varied key at its representative values (the ends of a uniform, the
  // mean of a normal, every choice), alone, so a bad key is named.
  std::vector<Json> first(c.vary.size());
  for (std::size_t i = 0; i < c.vary.size(); ++i) {
    const auto& d = c.vary[i].dist;
    std::vector<Json> reps;
    if (d.kind == Distribution::Kind::uniform) reps = {Json(d.a), Json(d.b)};
    else if (d.kind == Distribution::Kind::normal) reps = {Json(d.a)};
    else reps = d.choices;
    first[i] = reps.front();
    for (const auto& v : reps) {
      Json sj = base;
      try {
        apply_override(sj, Override{c.vary[i].key, v.dump()}, c.scenario);
      } catch (const InputError& e) {
        throw InputError(format_location(c.file, "vary." + c.vary[i].key, e.what()));
      }
      check(sj, "vary." + c.vary[i].key + " = " + v.dump());
    }
  }
  // Each controller configuration with every varied key set.
  for (std::size_t k = 0; k < c.controllers.size(); ++k) {
    Json sj = base;
    for (std::size_t i = 0; i < c.vary.size(); ++i) apply_override(sj, Override{c.vary[i].key, first[i].dump()}, c.scenario);
    const std::string where = "controllers[" + std::to_string(k) + "]";
    try {
      for (const auto& ov : c.controllers[k].overrides) apply_override(sj, ov, c.scenario);
    } catch (const InputError& e) {
      throw InputError(format_location(c.file, where, e.what()));
    }
    check(sj, where);
  }
}

Campaign load_campaign(const std::string& path) {
  Campaign c = parse_campaign(load_json_file(path), path);
  validate_campaign_scenario(c);
  return c;
}

// ---------------------------------------------------------------- samples and runs
Sample draw_sample(const Campaign& c, int index) {
  Sample s;
  s.index = index;
  s.seed = Stream(c.seed, index, "seed").next() >> 11;
  s.values.reserve(c.vary.size());
  for (const auto& vk : c.vary) {
    Stream st(c.seed, index, vk.key);
    const auto& d = vk.dist;
    switch (d.kind) {
      case Distribution::Kind::uniform: s.values.emplace_back(d.a + (d.b - d.a) * st.uniform01()); break;
      case Distribution::Kind::normal: s.values.emplace_back(d.a + d.b * st.normal()); break;
      case Distribution::Kind::choice:
        s.values.push_back(d.choices[static_cast<std::size_t>(st.uniform01() * static_cast<double>(d.choices.size()))]);
        break;
    }
  }
  return s;
}

RunRecord run_campaign_sample(const Campaign& c, const Json& base, const Sample& s, int controller, RunCache* cache) {
  RunRecord r;
  r.sample = s.index;
  r.controller = controller;
  r.seed = s.seed;
  r.values = s.values;
  try {
    Json sj = base;
    for (std::size_t i = 0; i < c.vary.size(); ++i) apply_override(sj, Override{c.vary[i].key, s.values[i].dump()}, c.scenario);
    sj["seed"] = s.seed;
    for (const auto& ov : c.controllers[static_cast<std::size_t>(controller)].overrides) apply_override(sj, ov, c.scenario);
    const Scenario sc = parse_scenario(sj, c.scenario);
    const RunResult res = run_scenario(sc, RunOptions{false, cache});
    flatten(res.metrics, "", r.metrics);
    if (!res.finite) r.error = "NaN or Inf reached the plant";
    for (const auto& m : r.metrics)
      if (m.second.is_number() && !std::isfinite(m.second.get<double>()) && r.error.empty()) r.error = "metric " + m.first + " is not finite";
  } catch (const std::exception& e) {
    r.error = e.what();
    if (r.error.empty()) r.error = "exception";
  } catch (...) {
    r.error = "unknown exception";
  }
  return r;
}

// ---------------------------------------------------------------- records
std::string record_to_json_line(const Campaign& c, const RunRecord& r) {
  OJson j;
  j["sample"] = r.sample;
  j["controller"] = c.controllers[static_cast<std::size_t>(r.controller)].label;
  j["seed"] = r.seed;
  OJson values = OJson::object();
  for (std::size_t i = 0; i < c.vary.size() && i < r.values.size(); ++i) values[c.vary[i].key] = OJson::parse(r.values[i].dump());
  j["values"] = values;
  OJson metrics = OJson::object();
  for (const auto& m : r.metrics) {
    if (m.second.is_number() && !std::isfinite(m.second.get<double>())) metrics[m.first] = nullptr;
    else metrics[m.first] = OJson::parse(m.second.dump());
  }
  j["metrics"] = metrics;
  j["error"] = r.error;
  return j.dump();
}

bool record_from_json_line(const Campaign& c, const std::string& line, RunRecord& r) {
  const OJson j = OJson::parse(line, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return false;
  if (!j.contains("sample") || !j["sample"].is_number_integer() || !j.contains("controller") || !j["controller"].is_string() ||
      !j.contains("seed") || !j["seed"].is_number_unsigned() || !j.contains("values") || !j["values"].is_object() ||
      !j.contains("metrics") || !j["metrics"].is_object() || !j.contains("error") || !j["error"].is_string())
    return false;
  r = RunRecord{};
  r.sample = j["sample"].get<int>();
  if (r.sample < 0 || r.sample >= c.samples) return false;
  const std::string label = j["controller"].get<std::string>();
  r.controller = -1;
  for (std::size_t k = 0; k < c.controllers.size(); ++k)
    if (c.controllers[k].label == label) r.controller = static_cast<int>(k);
  if (r.controller < 0) return false;
  r.seed = j["seed"].get<std::uint64_t>();
  for (const auto& vk : c.vary) {
    if (!j["values"].contains(vk.key)) return false;
    r.values.push_back(Json::parse(j["values"][vk.key].dump()));
  }
  for (auto it = j["metrics"].begin(); it != j["metrics"].end(); ++it) {
    if (!it.value().is_number() && !it.value().is_null()) return false;
    r.metrics.emplace_back(it.key(), Json::parse(it.value().dump()));
  }
  r.error = j["error"].get<std::string>();
  return true;
}

std::string campaign_csv(const Campaign& c, std::vector<RunRecord> records) {
  sort_records(records);
  const std::vector<std::string> names = metric_names(records);
  std::string out = "sample,controller,seed";
  for (const auto& vk : c.vary) out += "," + csv_cell(vk.key);
  for (const auto& n : names) out += "," + csv_cell(n);
  out += ",error\n";
  for (const auto& r : records) {
    out += std::to_string(r.sample) + "," + csv_cell(c.controllers[static_cast<std::size_t>(r.controller)].label) + "," + std::to_string(r.seed);
    for (std::size_t i = 0; i < c.vary.size(); ++i) out += "," + (i < r.values.size() ? value_cell(r.values[i]) : std::string());
    std::map<std::string, const Json*> by_name;
    for (const auto& m : r.metrics) by_name[m.first] = &m.second;
    for (const auto& n : names) {
      out += ",";
      auto it = by_name.find(n);
      if (it != by_name.end()) out += value_cell(*it->second);
    }
    out += "," + csv_cell(r.error) + "\n";
  }
  return out;
}

Json campaign_summary(const Campaign& c, std::vector<RunRecord> records, int expected_runs) {
  sort_records(records);
  const std::vector<std::string> names = metric_names(records);
  const std::size_t nc = c.controllers.size();
  // value[k][sample] per metric, of the successful runs only.
  std::vector<std::map<int, const RunRecord*>> by_ctrl(nc);
  int failed = 0;
  for (const auto& r : records) {
    if (!r.error.empty()) ++failed;
    else by_ctrl[static_cast<std::size_t>(r.controller)][r.sample] = &r;
  }
  auto metric = [](const RunRecord& r, const std::string& n) {
    for (const auto& m : r.metrics)
      if (m.first == n) return m.second.is_number() ? m.second.get<double>() : std::nan("");
    return std::nan("");
  };

  OJson s;
  s["campaign"] = c.name;
  s["samples"] = c.samples;
  s["runs_expected"] = expected_runs;
  s["runs"] = records.size();
  s["failed"] = failed;
  s["complete"] = static_cast<int>(records.size()) == expected_runs;
  OJson ctrls = OJson::array();
  for (std::size_t k = 0; k < nc; ++k) {
    OJson cj;
    cj["label"] = c.controllers[k].label;
    int runs = 0, fails = 0;
    for (const auto& r : records)
      if (r.controller == static_cast<int>(k)) {
        ++runs;
        fails += r.error.empty() ? 0 : 1;
      }
    cj["runs"] = runs;
    cj["failed"] = fails;
    OJson ms = OJson::object();
    for (const auto& n : names) {
      std::vector<double> v;
      for (const auto& e : by_ctrl[k]) {
        const double x = metric(*e.second, n);
        if (std::isfinite(x)) v.push_back(x);
      }
      ms[n] = stats(v);
    }
    cj["metrics"] = ms;
    ctrls.push_back(cj);
  }
  s["controllers"] = ctrls;
  // Paired differences b - a on the samples where both ran and the metric is defined.
  OJson paired = OJson::array();
  for (std::size_t a = 0; a < nc; ++a)
    for (std::size_t b = a + 1; b < nc; ++b) {
      OJson pj;
      pj["a"] = c.controllers[a].label;
      pj["b"] = c.controllers[b].label;
      pj["difference"] = "b - a";
      OJson ms = OJson::object();
      for (const auto& n : names) {
        std::vector<double> d;
        for (const auto& e : by_ctrl[a]) {
          auto it = by_ctrl[b].find(e.first);
          if (it == by_ctrl[b].end()) continue;
          const double xa = metric(*e.second, n), xb = metric(*it->second, n);
          if (std::isfinite(xa) && std::isfinite(xb)) d.push_back(xb - xa);
        }
        ms[n] = stats(d);
      }
      pj["metrics"] = ms;
      paired.push_back(pj);
    }
  s["paired"] = paired;
  return Json::parse(s.dump());
}

// ---------------------------------------------------------------- directories
CampaignDir read_campaign_dir(const std::string& dir) {
  const std::string hp = dir + "/campaign.json";
  if (!fs::exists(hp)) throw InputError(dir + ": not a campaign directory (no campaign.json)");
  const Json h = load_json_file(hp);
  if (!h.is_object() || !h.contains("griplab_campaign") || !h.contains("definition") || !h.contains("shard") || !h["shard"].is_array() ||
      h["shard"].size() != 2 || !h["shard"][0].is_number_integer() || !h["shard"][1].is_number_integer())
    throw InputError(hp + ": expected the campaign.json that griplab campaign writes");
  CampaignDir d;
  d.campaign = parse_campaign(h["definition"], hp);
  d.shard.k = h["shard"][0].get<int>();
  d.shard.n = h["shard"][1].get<int>();
  if (d.shard.n < 1 || d.shard.k < 0 || d.shard.k >= d.shard.n) throw InputError(hp + ": shard: expected [K, N] with 0 <= K < N");
  const std::string lp = dir + "/runs.jsonl";
  if (!fs::exists(lp)) return d;
  std::size_t complete = 0;
  const auto lines = log_lines(read_text(lp), complete);
  std::map<std::pair<int, int>, bool> seen;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    RunRecord r;
    if (!record_from_json_line(d.campaign, lines[i], r) || !d.shard.holds(r.sample)) {
      std::fprintf(stderr, "%s:%zu: skipping a malformed or foreign run record\n", lp.c_str(), i + 1);
      continue;
    }
    if (!seen.emplace(std::make_pair(r.sample, r.controller), true).second) continue;  // first record wins
    d.records.push_back(std::move(r));
  }
  sort_records(d.records);
  return d;
}

namespace {

// Appends one line with one write() (retrying only the rest of a short write).
bool append_line(int fd, const std::string& line) {
  std::size_t off = 0;
  while (off < line.size()) {
    const ssize_t w = ::write(fd, line.data() + off, line.size() - off);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) return false;
    off += static_cast<std::size_t>(w);
  }
  return true;
}

// Runs todo[t] for t = first, first + stride, ...; appends each record to the
// log. Returns an error text ("" when fine).
std::string run_worker(const Campaign& c, const Json& base, const std::vector<std::pair<int, int>>& todo, std::size_t first, std::size_t stride,
                       int fd, const std::string& lp, const std::atomic<bool>* stop, bool progress) {
  const bool tty = progress && stderr_is_tty();
  const auto t0 = std::chrono::steady_clock::now();
  auto last_sync = t0;
  std::size_t done = 0;
  RunCache cache;  // one per worker process: the friction tables are built once
  for (std::size_t t = first; t < todo.size(); t += stride) {
    if (stop && stop->load()) break;
    const RunRecord r = run_campaign_sample(c, base, draw_sample(c, todo[t].first), todo[t].second, &cache);
    // One write() of the whole line to an O_APPEND file: a kill leaves either
    // the full line or a truncated last line, which resume drops.
    if (!append_line(fd, record_to_json_line(c, r) + "\n")) return lp + ": cannot append: " + errno_text();
    // The kernel keeps written data through a kill of this process; a sync
    // now and then bounds the loss on a machine crash.
    const auto now = std::chrono::steady_clock::now();
    if (now - last_sync > std::chrono::seconds(2)) {
      ::fdatasync(fd);
      last_sync = now;
    }
    ++done;
    if (tty) {
      const double el = std::chrono::duration<double>(now - t0).count();
      const std::size_t n = todo.size();
      std::fprintf(stderr, "\rcampaign %zu/%zu  %.0f s elapsed, ETA %.0f s ", done, n, el, el / static_cast<double>(done) * static_cast<double>(n - done));
      if (done == n) std::fprintf(stderr, "\n");
    }
  }
  return "";
}

// --jobs N > 1: N worker processes (fork), each appending to the same
// O_APPEND log. Processes rather than threads: a run shares nothing with
// another then, whatever the libraries below keep in globals (ODE's default
// threading implementation is one per process), and a crash in one run
// takes down one worker, not the campaign. Workers die with this process
// (PR_SET_PDEATHSIG), so a kill -9 of the campaign leaves no orphan.
std::string run_worker_processes(const Campaign& c, const Json& base, const std::vector<std::pair<int, int>>& todo, int workers, int fd,
                                 const std::string& lp, const std::atomic<bool>* stop) {
  const pid_t parent = ::getpid();
  std::fflush(stdout);
  std::fflush(stderr);
  std::vector<pid_t> pids;
  for (int w = 0; w < workers; ++w) {
    const pid_t pid = ::fork();
    if (pid < 0) {
      for (pid_t p : pids) ::kill(p, SIGKILL);
      throw std::runtime_error(std::string("fork: ") + errno_text());
    }
    if (pid == 0) {
      ::prctl(PR_SET_PDEATHSIG, SIGKILL);
      if (::getppid() != parent) ::_exit(1);
      std::string err;
      try {
        err = run_worker(c, base, todo, static_cast<std::size_t>(w), static_cast<std::size_t>(workers), fd, lp, stop, false);
      } catch (...) {
        err = "worker failed";
      }
      ::fdatasync(fd);
      ::_exit(err.empty() ? 0 : 3);
    }
    pids.push_back(pid);
  }
  // Wait, forward a stop request, show progress from the log's line count.
  const bool tty = stderr_is_tty();
  const auto t0 = std::chrono::steady_clock::now();
  std::size_t lines_done = 0;
  off_t read_off = 0;
  {
    struct stat st {};
    if (::stat(lp.c_str(), &st) == 0) read_off = st.st_size;
  }
  bool forwarded = false;
  std::string problem;
  std::size_t alive = pids.size();
  std::vector<bool> reaped(pids.size(), false);
  while (alive > 0) {
    for (std::size_t i = 0; i < pids.size(); ++i) {
      if (reaped[i]) continue;
      int status = 0;
      const pid_t r = ::waitpid(pids[i], &status, WNOHANG);
      if (r == pids[i]) {
        reaped[i] = true;
        --alive;
        if (WIFSIGNALED(status))
          problem = "a worker process died by signal " + std::to_string(WTERMSIG(status)) + "; --resume reruns its missing runs";
        else if (WIFEXITED(status) && WEXITSTATUS(status) != 0)
          problem = "a worker process failed (" + lp + ": cannot append?)";
      }
    }
    if (stop && stop->load() && !forwarded) {
      for (std::size_t i = 0; i < pids.size(); ++i)
        if (!reaped[i]) ::kill(pids[i], SIGTERM);
      forwarded = true;
    }
    if (tty) {
      const int rfd = ::open(lp.c_str(), O_RDONLY | O_CLOEXEC);
      if (rfd >= 0) {
        char buf[65536];
        ssize_t n;
        while ((n = ::pread(rfd, buf, sizeof buf, read_off)) > 0) {
          lines_done += static_cast<std::size_t>(std::count(buf, buf + n, '\n'));
          read_off += n;
        }
        ::close(rfd);
      }
      const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const std::size_t nt = todo.size(), d = std::min(lines_done, nt);
      std::fprintf(stderr, "\rcampaign %zu/%zu  %.0f s elapsed, ETA %.0f s ", d, nt, el, d ? el / static_cast<double>(d) * static_cast<double>(nt - d) : 0.0);
    }
    if (alive > 0) ::usleep(50000);
  }
  if (tty) std::fprintf(stderr, "\n");
  return problem;
}

}  // namespace

CampaignReport run_campaign(const Campaign& c, const CampaignOptions& opt) {
  const std::string& out = opt.out;
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) throw InputError(out + ": cannot create the directory: " + ec.message());
  DirLock lock(out);

  const std::string hp = out + "/campaign.json", lp = out + "/runs.jsonl";
  const std::string header = campaign_dir_header(c, opt.shard, {}).dump(2) + "\n";
  std::vector<RunRecord> records;
  const bool has_runs = fs::exists(lp) && fs::file_size(lp) > 0;
  if (fs::exists(hp) || has_runs) {
    if (!opt.resume)
      throw InputError(out + ": holds a campaign already; pass --resume to complete it, or choose another --out");
    if (!fs::exists(hp)) throw InputError(hp + ": missing (runs.jsonl without its campaign.json)");
    const CampaignDir prev = read_campaign_dir(out);
    if (prev.campaign.definition != c.definition)
      throw InputError(hp + ": was written by a different campaign definition than " + c.file + "; resume with the same file, or choose another --out");
    if (prev.shard.k != opt.shard.k || prev.shard.n != opt.shard.n)
      throw InputError(hp + ": holds shard " + std::to_string(prev.shard.k) + "/" + std::to_string(prev.shard.n) + ", not " +
                       std::to_string(opt.shard.k) + "/" + std::to_string(opt.shard.n));
    records = prev.records;
    // Drop a truncated last line (a kill in mid-write) so the next append starts a line.
    if (has_runs) {
      std::size_t complete = 0;
      log_lines(read_text(lp), complete);
      if (complete < fs::file_size(lp)) {
        if (::truncate(lp.c_str(), static_cast<off_t>(complete)) != 0) throw std::runtime_error(lp + ": cannot truncate: " + errno_text());
        std::fprintf(stderr, "%s: dropped a truncated last line\n", lp.c_str());
      }
    }
  } else {
    write_file_atomic(hp, header);
  }

  std::vector<std::vector<bool>> done(static_cast<std::size_t>(c.samples), std::vector<bool>(c.controllers.size(), false));
  for (const auto& r : records) done[static_cast<std::size_t>(r.sample)][static_cast<std::size_t>(r.controller)] = true;
  std::vector<std::pair<int, int>> todo;
  int expected = 0;
  for (int i = opt.shard.k; i < c.samples; i += opt.shard.n)
    for (std::size_t k = 0; k < c.controllers.size(); ++k) {
      ++expected;
      if (!done[static_cast<std::size_t>(i)][k]) todo.emplace_back(i, static_cast<int>(k));
    }

  CampaignReport rep;
  rep.expected = expected;
  if (!todo.empty()) {
    const Json base = campaign_base_scenario(c);
    const int fd = ::open(lp.c_str(), O_WRONLY | O_APPEND | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0) throw std::runtime_error(lp + ": cannot open: " + errno_text());
    const int workers = std::max(1, std::min(opt.jobs, static_cast<int>(todo.size())));
    std::string problem;
    if (workers == 1) problem = run_worker(c, base, todo, 0, 1, fd, lp, opt.stop, true);
    else problem = run_worker_processes(c, base, todo, workers, fd, lp, opt.stop);
    ::fdatasync(fd);
    ::close(fd);
    if (!problem.empty()) std::fprintf(stderr, "griplab campaign: %s\n", problem.c_str());
    // The records are what the log holds (the same whether run now or resumed).
    const std::size_t before = records.size();
    records = read_campaign_dir(out).records;
    rep.ran = static_cast<int>(records.size() - before);
  }
  rep.done = static_cast<int>(records.size());
  for (const auto& r : records) rep.failed += r.error.empty() ? 0 : 1;
  write_outputs(c, records, expected, out, rep.complete());
  return rep;
}

CampaignReport merge_campaign_dirs(const std::vector<std::string>& dirs, const std::string& out, bool partial) {
  if (dirs.empty()) throw InputError("merge: expected at least one campaign directory");
  std::vector<CampaignDir> in;
  for (const auto& d : dirs) in.push_back(read_campaign_dir(d));
  const Campaign& c = in.front().campaign;
  for (std::size_t i = 1; i < in.size(); ++i)
    if (in[i].campaign.definition != c.definition)
      throw InputError(dirs[i] + "/campaign.json: a different campaign definition than " + dirs[0] + "/campaign.json");

  // Union of the runs; a run in two directories must agree (wall-clock metrics aside).
  std::map<std::pair<int, int>, std::pair<RunRecord, std::size_t>> runs;
  for (std::size_t i = 0; i < in.size(); ++i)
    for (auto& r : in[i].records) {
      const auto key = std::make_pair(r.sample, r.controller);
      auto it = runs.find(key);
      if (it == runs.end()) {
        runs.emplace(key, std::make_pair(r, i));
        continue;
      }
      const RunRecord& o = it->second.first;
      bool same = o.seed == r.seed && o.values == r.values && o.error == r.error;
      std::vector<std::pair<std::string, Json>> ma, mb;
      for (const auto& m : o.metrics)
        if (!is_runtime_metric(m.first)) ma.push_back(m);
      for (const auto& m : r.metrics)
        if (!is_runtime_metric(m.first)) mb.push_back(m);
      same = same && ma == mb;
      if (!same)
        throw InputError("merge: sample " + std::to_string(r.sample) + ", controller " + c.controllers[static_cast<std::size_t>(r.controller)].label +
                         " differs between " + dirs[it->second.second] + " and " + dirs[i]);
    }
  std::vector<RunRecord> records;
  for (auto& e : runs) records.push_back(e.second.first);
  const int expected = c.samples * static_cast<int>(c.controllers.size());
  if (!partial && static_cast<int>(records.size()) != expected) {
    int first_missing = -1;
    std::size_t first_ctrl = 0;
    for (int i = 0; i < c.samples && first_missing < 0; ++i)
      for (std::size_t k = 0; k < c.controllers.size(); ++k)
        if (!runs.count(std::make_pair(i, static_cast<int>(k)))) {
          first_missing = i;
          first_ctrl = k;
          break;
        }
    throw InputError("merge: " + std::to_string(expected - static_cast<int>(records.size())) + " of " + std::to_string(expected) +
                     " runs are missing (first: sample " + std::to_string(first_missing) + ", controller " + c.controllers[first_ctrl].label +
                     "); run or resume the missing shards, or pass --partial");
  }

  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) throw InputError(out + ": cannot create the directory: " + ec.message());
  DirLock lock(out);
  const std::string hp = out + "/campaign.json";
  if (fs::exists(hp)) {
    // Only an earlier merge of the same campaign may be replaced.
    const Json h = load_json_file(hp);
    if (!h.is_object() || !h.contains("merged_from") || !h.contains("definition") || h["definition"] != c.definition)
      throw InputError(out + ": holds a campaign run already (not an earlier merge of this campaign); choose another --out");
  }
  std::vector<std::string> abs_dirs;
  for (const auto& d : dirs) abs_dirs.push_back(fs::absolute(d).lexically_normal().string());
  write_file_atomic(hp, campaign_dir_header(c, Shard{}, abs_dirs).dump(2) + "\n");
  write_outputs(c, records, expected, out, true);
  CampaignReport rep;
  rep.expected = expected;
  rep.done = static_cast<int>(records.size());
  for (const auto& r : records) rep.failed += r.error.empty() ? 0 : 1;
  return rep;
}

}  // namespace griplab
