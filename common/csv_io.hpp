// CSV with one header row, and files written atomically.
//
// Reading: every cell must be a number (empty cells allowed only where the
// caller says so, read as NaN); an error names "file:line:col" and the column.
// Writing: rows are formatted into one buffer (shortest round-trip decimal,
// so a value read back is bit-identical) and the file is written to a
// temporary name and renamed, so a reader never sees half a file.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace griplab {

struct CsvTable {
  std::string file;
  std::vector<std::string> header;
  std::vector<std::vector<double>> columns;  // columns[c][row]

  std::size_t rows() const { return columns.empty() ? 0 : columns[0].size(); }
  int find(std::string_view name) const;  // -1 if absent
  // The column of that name; InputError naming the file and column if absent.
  const std::vector<double>& col(std::string_view name) const;
};

struct CsvReadOptions {
  bool allow_empty_cells = false;  // empty cell -> NaN
  char comment = '#';              // lines starting with it are skipped
};

CsvTable read_csv(const std::string& path, const CsvReadOptions& opt = {});
CsvTable parse_csv(const std::string& text, const std::string& origin, const CsvReadOptions& opt = {});

// Appends the shortest decimal that reads back to exactly `v` ("nan" for NaN).
void append_number(std::string& out, double v);

class CsvWriter {
 public:
  CsvWriter() = default;
  explicit CsvWriter(std::vector<std::string> header);
  // Text written for a NaN value ("nan" by default; "" writes an empty cell).
  void set_nan_text(std::string text) { nan_text_ = std::move(text); }
  std::size_t columns() const { return header_.size(); }
  void reserve_rows(std::size_t n);
  // Appends one row; `values` must have columns() entries.
  void row(const double* values, std::size_t n);
  void row(const std::vector<double>& values) { row(values.data(), values.size()); }
  const std::string& text() const { return buf_; }
  void write(const std::string& path) const;

 private:
  std::vector<std::string> header_;
  std::string buf_;
  std::string nan_text_ = "nan";
};

// Writes `content` to `path` through a temporary file in the same directory
// and a rename. Throws std::runtime_error on I/O failure.
void write_file_atomic(const std::string& path, std::string_view content);

}  // namespace griplab
