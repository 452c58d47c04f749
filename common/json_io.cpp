#include "common/json_io.hpp"

#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/error.hpp"

namespace griplab {

namespace {

// nlohmann reports a byte offset; users want line and column.
std::string line_col(const std::string& text, std::size_t byte) {
  std::size_t line = 1, col = 1;
  for (std::size_t i = 0; i < text.size() && i + 1 < byte; ++i) {
    if (text[i] == '\n') {
      ++line;
      col = 1;
    } else {
      ++col;
    }
  }
  return std::to_string(line) + ":" + std::to_string(col);
}

// The shortest decimal of a number, as the user would have written it ("-5", "0.25").
std::string shortest(double d) {
  char buf[32];
  auto res = std::to_chars(buf, buf + sizeof buf, d);
  return std::string(buf, res.ptr);
}

}  // namespace

Json parse_json_text(const std::string& text, const std::string& origin) {
  try {
    return Json::parse(text);
  } catch (const Json::parse_error& e) {
    std::string what = e.what();
    // Strip nlohmann's "[json.exception.parse_error.101] parse error at line 1, column 2: " prefix
    // (the message itself may hold ": ", as in "last read: 'x'").
    std::size_t pos = what.find(", column ");
    if (pos != std::string::npos) pos = what.find(": ", pos);
    if (pos == std::string::npos) pos = what.find("] ") == std::string::npos ? std::string::npos : what.find(": ", what.find("] "));
    std::string msg = pos == std::string::npos ? what : what.substr(pos + 2);
    throw InputError(origin + ":" + line_col(text, e.byte) + ": invalid JSON: " + msg);
  } catch (const Json::out_of_range& e) {
    // A number too large for a double (1e400): nlohmann gives no position, so find the literal.
    std::string what = e.what();
    std::string where = origin;
    auto q1 = what.find('\'');
    auto q2 = q1 == std::string::npos ? std::string::npos : what.find('\'', q1 + 1);
    if (q2 != std::string::npos) {
      std::size_t at = text.find(what.substr(q1 + 1, q2 - q1 - 1));
      if (at != std::string::npos) where += ":" + line_col(text, at + 1);
    }
    throw InputError(where + ": invalid JSON: number out of range, expected a finite number" +
                     (q2 != std::string::npos ? ", got " + what.substr(q1 + 1, q2 - q1 - 1) : std::string()));
  }
}

Json load_json_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open file");
  std::stringstream ss;
  ss << in.rdbuf();
  std::string text = ss.str();
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) throw InputError(path + ": empty file, expected a JSON object");
  return parse_json_text(text, path);
}

std::string json_type_name(const Json& j) {
  switch (j.type()) {
    case Json::value_t::null: return "null";
    case Json::value_t::boolean: return "a boolean";
    case Json::value_t::number_integer:
    case Json::value_t::number_unsigned:
    case Json::value_t::number_float: return "a number";
    case Json::value_t::string: return "a string";
    case Json::value_t::array: return "an array";
    case Json::value_t::object: return "an object";
    default: return "an unsupported value";
  }
}

std::string resolve_path(const std::string& file, const std::string& rel) {
  namespace fs = std::filesystem;
  fs::path p(rel);
  if (p.is_absolute()) return p.lexically_normal().string();
  fs::path base = fs::path(file).parent_path();
  fs::path out = base.empty() ? p : base / p;
  std::error_code ec;
  fs::path abs = fs::absolute(out, ec);
  return (ec ? out : abs).lexically_normal().string();
}

JsonObject::JsonObject(const Json& j, std::string file, std::string path)
    : j_(&j), file_(std::move(file)), path_(std::move(path)) {
  if (!j.is_object()) throw InputError(format_location(file_, path_.empty() ? "(top level)" : path_, "expected an object, got " + json_type_name(j)));
}

std::string JsonObject::key_path(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

void JsonObject::fail(const std::string& key, const std::string& msg) const { throw_input_error(file_, key_path(key), msg); }

bool JsonObject::has(const std::string& key) const { return j_->contains(key); }

void JsonObject::accept(const std::string& key) { used_.insert(key); }

const Json& JsonObject::get(const std::string& key, bool& found) {
  used_.insert(key);
  auto it = j_->find(key);
  found = it != j_->end();
  static const Json kNull;
  return found ? *it : kNull;
}

double JsonObject::number(const std::string& key) {
  bool found = false;
  const Json& v = get(key, found);
  if (!found) fail(key, "missing required key, expected a number");
  if (!v.is_number()) fail(key, "expected a number, got " + json_type_name(v));
  double d = v.get<double>();
  if (!std::isfinite(d)) fail(key, "expected a finite number");
  return d;
}

double JsonObject::number_or(const std::string& key, double def) { return has(key) ? number(key) : (used_.insert(key), def); }

double JsonObject::positive(const std::string& key) {
  double d = number(key);
  if (!(d > 0.0)) fail(key, "expected a positive number, got " + shortest(d));
  return d;
}

double JsonObject::positive_or(const std::string& key, double def) { return has(key) ? positive(key) : (used_.insert(key), def); }

double JsonObject::nonnegative_or(const std::string& key, double def) {
  if (!has(key)) {
    used_.insert(key);
    return def;
  }
  double d = number(key);
  if (d < 0.0) fail(key, "expected a number >= 0, got " + shortest(d));
  return d;
}

int JsonObject::integer_or(const std::string& key, int def) {
  bool found = false;
  const Json& v = get(key, found);
  if (!found) return def;
  if (v.is_number_float()) fail(key, "expected an integer, got " + v.dump());
  if (!v.is_number_integer() && !v.is_number_unsigned()) fail(key, "expected an integer, got " + json_type_name(v));
  // get<int>() would wrap a large value silently.
  if (v.is_number_unsigned() ? v.get<std::uint64_t>() > static_cast<std::uint64_t>(std::numeric_limits<int>::max())
                             : (v.get<std::int64_t>() > std::numeric_limits<int>::max() || v.get<std::int64_t>() < std::numeric_limits<int>::min()))
    fail(key, "expected an integer between " + std::to_string(std::numeric_limits<int>::min()) + " and " + std::to_string(std::numeric_limits<int>::max()) + ", got " + v.dump());
  return v.get<int>();
}

std::string JsonObject::string(const std::string& key) {
  bool found = false;
  const Json& v = get(key, found);
  if (!found) fail(key, "missing required key, expected a string");
  if (!v.is_string()) fail(key, "expected a string, got " + json_type_name(v));
  return v.get<std::string>();
}

std::string JsonObject::string_or(const std::string& key, const std::string& def) { return has(key) ? string(key) : (used_.insert(key), def); }

bool JsonObject::boolean_or(const std::string& key, bool def) {
  bool found = false;
  const Json& v = get(key, found);
  if (!found) return def;
  if (!v.is_boolean()) fail(key, "expected a boolean, got " + json_type_name(v));
  return v.get<bool>();
}

std::vector<double> JsonObject::numbers(const std::string& key) {
  bool found = false;
  const Json& v = get(key, found);
  if (!found) fail(key, "missing required key, expected an array of numbers");
  if (!v.is_array()) fail(key, "expected an array of numbers, got " + json_type_name(v));
  std::vector<double> out;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!v[i].is_number()) fail(key + "[" + std::to_string(i) + "]", "expected a number, got " + json_type_name(v[i]));
    double d = v[i].get<double>();
    if (!std::isfinite(d)) fail(key + "[" + std::to_string(i) + "]", "expected a finite number");
    out.push_back(d);
  }
  return out;
}

JsonObject JsonObject::object(const std::string& key) {
  bool found = false;
  const Json& v = get(key, found);
  if (!found) fail(key, "missing required key, expected an object");
  if (!v.is_object()) fail(key, "expected an object, got " + json_type_name(v));
  return JsonObject(v, file_, key_path(key));
}

const Json& JsonObject::raw(const std::string& key) {
  bool found = false;
  const Json& v = get(key, found);
  if (!found) fail(key, "missing required key");
  return v;
}

void JsonObject::finish() const {
  for (auto it = j_->begin(); it != j_->end(); ++it)
    if (!used_.count(it.key())) fail(it.key(), "unknown key");
}

}  // namespace griplab
