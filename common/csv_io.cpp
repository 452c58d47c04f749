#include "common/csv_io.hpp"

#include <unistd.h>

#include <atomic>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "common/error.hpp"

namespace griplab {

int CsvTable::find(std::string_view name) const {
  for (std::size_t i = 0; i < header.size(); ++i)
    if (header[i] == name) return static_cast<int>(i);
  return -1;
}

const std::vector<double>& CsvTable::col(std::string_view name) const {
  int i = find(name);
  if (i < 0) throw InputError(file + ": missing required column '" + std::string(name) + "'");
  return columns[static_cast<std::size_t>(i)];
}

namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '"')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r' || s.back() == '"')) s.remove_suffix(1);
  return s;
}

std::vector<std::pair<std::string_view, std::size_t>> split(std::string_view line) {
  std::vector<std::pair<std::string_view, std::size_t>> cells;  // cell, 1-based column of its start
  std::size_t start = 0;
  for (std::size_t i = 0; i <= line.size(); ++i) {
    if (i == line.size() || line[i] == ',') {
      cells.emplace_back(line.substr(start, i - start), start + 1);
      start = i + 1;
    }
  }
  return cells;
}

}  // namespace

CsvTable parse_csv(const std::string& text, const std::string& origin, const CsvReadOptions& opt) {
  CsvTable t;
  t.file = origin;
  std::size_t pos = 0, lineno = 0;
  bool have_header = false;
  while (pos <= text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    std::string_view line(text.data() + pos, end - pos);
    ++lineno;
    pos = end + 1;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (trim(line).empty() || line.front() == opt.comment) {
      if (end == text.size()) break;
      continue;
    }
    auto cells = split(line);
    const std::string where = origin + ":" + std::to_string(lineno);
    if (!have_header) {
      for (auto& [c, col] : cells) {
        std::string name(trim(c));
        if (name.empty()) throw InputError(where + ":" + std::to_string(col) + ": empty column name in header");
        if (t.find(name) >= 0) throw InputError(where + ":" + std::to_string(col) + ": duplicate column '" + name + "'");
        t.header.push_back(name);
      }
      t.columns.resize(t.header.size());
      have_header = true;
    } else {
      if (cells.size() != t.header.size())
        throw InputError(where + ": expected " + std::to_string(t.header.size()) + " fields, got " + std::to_string(cells.size()));
      for (std::size_t c = 0; c < cells.size(); ++c) {
        std::string_view s = trim(cells[c].first);
        double v = 0.0;
        if (s.empty()) {
          if (!opt.allow_empty_cells)
            throw InputError(where + ":" + std::to_string(cells[c].second) + ": empty value in column '" + t.header[c] + "', expected a number");
          v = std::nan("");
        } else {
          if (s.front() == '+') s.remove_prefix(1);
          auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
          if (ec != std::errc() || p != s.data() + s.size())
            throw InputError(where + ":" + std::to_string(cells[c].second) + ": expected a number in column '" + t.header[c] + "', got '" +
                             std::string(s) + "'");
        }
        t.columns[c].push_back(v);
      }
    }
    if (end == text.size()) break;
  }
  if (!have_header) throw InputError(origin + ": empty file, expected a header row");
  return t;
}

CsvTable read_csv(const std::string& path, const CsvReadOptions& opt) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_csv(ss.str(), path, opt);
}

void append_number(std::string& out, double v) {
  if (std::isnan(v)) {
    out += "nan";
    return;
  }
  char buf[32];
  auto [p, ec] = std::to_chars(buf, buf + sizeof buf, v);
  out.append(buf, p);
}

CsvWriter::CsvWriter(std::vector<std::string> header) : header_(std::move(header)) {
  for (std::size_t i = 0; i < header_.size(); ++i) {
    if (i) buf_ += ',';
    buf_ += header_[i];
  }
  buf_ += '\n';
}

void CsvWriter::reserve_rows(std::size_t n) { buf_.reserve(buf_.size() + n * header_.size() * 12); }

void CsvWriter::row(const double* values, std::size_t n) {
  if (n != header_.size()) throw std::logic_error("CsvWriter::row: wrong number of values");
  for (std::size_t i = 0; i < n; ++i) {
    if (i) buf_ += ',';
    if (std::isnan(values[i])) buf_ += nan_text_;
    else append_number(buf_, values[i]);
  }
  buf_ += '\n';
}

void CsvWriter::write(const std::string& path) const { write_file_atomic(path, buf_); }

void write_file_atomic(const std::string& path, std::string_view content) {
  namespace fs = std::filesystem;
  fs::path target(path);
  fs::path tmp = target;
  // Unique per process and per call, so that threads writing the same path
  // (compare --jobs) never share a temporary file.
  static std::atomic<unsigned long> counter{0};
  tmp += ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter.fetch_add(1));
  {
    std::FILE* f = std::fopen(tmp.c_str(), "wb");
    if (!f) throw std::runtime_error(path + ": cannot write file");
    bool ok = std::fwrite(content.data(), 1, content.size(), f) == content.size();
    ok = (std::fflush(f) == 0) && ok;
    ok = (std::fclose(f) == 0) && ok;
    if (!ok) {
      std::remove(tmp.c_str());
      throw std::runtime_error(path + ": write failed");
    }
  }
  std::error_code ec;
  fs::rename(tmp, target, ec);
  if (ec) {
    fs::remove(tmp);
    throw std::runtime_error(path + ": cannot rename temporary file: " + ec.message());
  }
}

}  // namespace griplab
