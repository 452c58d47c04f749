// JSON files under the SPEC conventions.
//
// - A key that carries a dimensional quantity ends with its unit
//   (`mass_kg`, `speed_kph`); the reader of a file converts to SI once.
// - An unknown key is an error naming the file and the dotted key path.
// - A wrong type names the key and the expected type.
// Every error is an InputError with a one-line message.
#pragma once

#include <nlohmann/json.hpp>

#include <set>
#include <string>
#include <vector>

namespace griplab {

using Json = nlohmann::json;

// Parses a file; a syntax error reads "file:line:col: what".
Json load_json_file(const std::string& path);
// Parses text that came from `origin` (a file name or "--set KEY").
Json parse_json_text(const std::string& text, const std::string& origin);

// A view of one JSON object that records which keys were read, so that
// finish() can reject the ones nobody asked for.
class JsonObject {
 public:
  // `path` is the dotted path of this object inside the file ("" for the root).
  JsonObject(const Json& j, std::string file, std::string path);

  bool has(const std::string& key) const;

  double number(const std::string& key);                    // required, finite
  double number_or(const std::string& key, double def);     // optional
  double positive(const std::string& key);                  // required, > 0
  double positive_or(const std::string& key, double def);   // optional, > 0
  double nonnegative_or(const std::string& key, double def);
  int integer_or(const std::string& key, int def);
  std::string string(const std::string& key);
  std::string string_or(const std::string& key, const std::string& def);
  bool boolean_or(const std::string& key, bool def);
  std::vector<double> numbers(const std::string& key);      // required array of numbers
  JsonObject object(const std::string& key);                // required object
  const Json& raw(const std::string& key);                  // required, any type

  // Rejects any key that was not read. Call after reading everything.
  void finish() const;
  // Marks a key as known without reading it (handled elsewhere).
  void accept(const std::string& key);

  std::string key_path(const std::string& key) const;
  const std::string& file() const { return file_; }
  const Json& json() const { return *j_; }
  [[noreturn]] void fail(const std::string& key, const std::string& msg) const;

 private:
  const Json& get(const std::string& key, bool& found);
  const Json* j_;
  std::string file_;
  std::string path_;
  std::set<std::string> used_;
};

// Name of a JSON value's type as a user reads it ("a number", "a string", ...).
std::string json_type_name(const Json& j);

// Resolves `rel` against the directory of `file` (absolute paths pass through).
std::string resolve_path(const std::string& file, const std::string& rel);

}  // namespace griplab
