// libFuzzer target: the CSV reader (common/csv_io) and the sensor-log readers
// (experiments/log_io): the SPEC log, a CSV and a VBO log through a mapping,
// and the mapping file itself.
//
// The first byte chooses the reader; the rest is the file. The log readers
// take a path, so the input is written to a file of this process in the
// temporary folder first. Contract: each reader returns or throws InputError;
// a log that reads has strictly increasing, finite time.
#include <unistd.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

#include "common/csv_io.hpp"
#include "common/error.hpp"
#include "experiments/log_io.hpp"

namespace {

std::string temp_path(const char* ext) {
  return (std::filesystem::temp_directory_path() / ("griplab_log_fuzz_" + std::to_string(::getpid()) + ext)).string();
}

void write(const std::string& path, const std::string& text) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) __builtin_trap();
  std::fwrite(text.data(), 1, text.size(), f);
  std::fclose(f);
}

griplab::LogMapping mapping(const std::string& format) {
  griplab::LogMapping m;
  m.format = format;
  m.file = "fuzz_map.json";
  m.wheel_radius = 0.3;
  m.time = {"time", "t", format == "vbo" ? "hhmmss" : "ms", 1.0, 0.0, 0.0};
  m.channels = {{"AX", "ax", "g", 1.0, 0.0, 0.0}, {"WS", "omega_fl", "km/h", 1.0, 0.0, 2.0}, {"P", "pbrake_fl", "bar", 1.0, 0.0, 0.0}};
  return m;
}

void check(const griplab::SensorLog& log) {
  for (std::size_t i = 0; i < log.frames.size(); ++i) {
    if (!std::isfinite(log.frames[i].t)) __builtin_trap();
    if (i > 0 && !(log.frames[i].t > log.frames[i - 1].t)) __builtin_trap();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const int mode = data[0] % 5;
  const std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
  try {
    switch (mode) {
      case 0: {
        griplab::CsvReadOptions opt;
        opt.allow_empty_cells = (data[0] & 0x80) != 0;
        (void)griplab::parse_csv(text, "fuzz.csv", opt);
        break;
      }
      case 1: {
        const std::string p = temp_path(".csv");
        write(p, text);
        check(griplab::read_spec_log(p));
        break;
      }
      case 2: {
        const std::string p = temp_path(".csv");
        write(p, text);
        check(griplab::read_mapped_log(p, mapping("csv")));
        break;
      }
      case 3: {
        const std::string p = temp_path(".vbo");
        write(p, text);
        check(griplab::read_mapped_log(p, mapping("vbo")));
        break;
      }
      case 4: {
        const std::string p = temp_path(".json");
        write(p, text);
        (void)griplab::load_log_mapping(p);
        break;
      }
    }
  } catch (const griplab::InputError&) {
  }
  return 0;
}
