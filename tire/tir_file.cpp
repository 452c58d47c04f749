// .tir reader (see tir_file.hpp).
#include "tire/tir_file.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <unordered_map>

#include "common/error.hpp"

namespace griplab {

namespace {

using KeyTable = std::unordered_map<std::string, double TirFile::*>;

const KeyTable& key_table() {
  static const KeyTable table = {
#define GRIPLAB_TIR_ENTRY(k) {#k, &TirFile::k},
      GRIPLAB_TIR_KEYS(GRIPLAB_TIR_ENTRY)
#undef GRIPLAB_TIR_ENTRY
  };
  return table;
}

std::string upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

std::string trim(const std::string& s) {
  std::size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}

// The scaling factors are the short L* names (LMUX, LKY, LSGKP, ...).
bool is_scaling_key(const std::string& k) { return !k.empty() && k[0] == 'L' && k.size() <= 5; }

// Parses a whole token as a number (Fortran 'D' exponents accepted).
bool parse_number(const std::string& token, double* out) {
  if (token.empty()) return false;
  std::string t = token;
  for (char& c : t)
    if (c == 'D' || c == 'd') c = 'e';
  char* end = nullptr;
  const double v = std::strtod(t.c_str(), &end);
  if (end == t.c_str() || *end != '\0') return false;
  *out = v;
  return true;
}

// One logical line of a .tir: the part before any comment, or an error.
struct Line {
  std::string content;  // trimmed, comment removed
  std::size_t comment_pos = std::string::npos;  // where the comment starts in the raw line
  bool unterminated_quote = false;
};

Line strip_comment(const std::string& raw) {
  Line l;
  char quote = 0;
  std::size_t i = 0;
  for (; i < raw.size(); ++i) {
    const char c = raw[i];
    if (quote) {
      if (c == quote) quote = 0;
    } else if (c == '\'' || c == '"') {
      quote = c;
    } else if (c == '$' || c == '!') {
      l.comment_pos = i;
      break;
    }
  }
  l.unterminated_quote = quote != 0;
  l.content = trim(raw.substr(0, i));
  return l;
}

std::vector<std::string> split_lines(const std::string& text) {
  std::vector<std::string> lines;
  std::string cur;
  for (char c : text) {
    if (c == '\n') {
      lines.push_back(cur);
      cur.clear();
    } else if (c != '\r') {
      cur.push_back(c);
    }
  }
  if (!cur.empty()) lines.push_back(cur);
  return lines;
}

bool is_key_name(const std::string& k) {
  if (k.empty()) return false;
  for (char c : k)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_')) return false;
  return true;
}

bool all_numbers(const std::string& s) {
  std::istringstream in(s);
  std::string tok;
  bool any = false;
  double v;
  while (in >> tok) {
    if (!parse_number(tok, &v)) return false;
    any = true;
  }
  return any;
}

[[noreturn]] void fail(const std::string& origin, std::size_t line, const std::string& what) {
  throw InputError(origin + ":" + std::to_string(line) + ": " + what);
}

bool unit_ok(const std::string& key, const std::string& value) {
  const std::string v = upper(value);
  if (key == "LENGTH") return v == "METER" || v == "METERS" || v == "M" || v == "METRE";
  if (key == "FORCE") return v == "NEWTON" || v == "NEWTONS" || v == "N";
  if (key == "ANGLE") return v == "RADIAN" || v == "RADIANS" || v == "RAD";
  if (key == "MASS") return v == "KG" || v == "KILOGRAM";
  if (key == "TIME") return v == "SECOND" || v == "SECONDS" || v == "S" || v == "SEC";
  return true;
}

}  // namespace

const std::vector<std::string>& tir_model_keys() {
  static const std::vector<std::string> keys = {
#define GRIPLAB_TIR_NAME(k) #k,
      GRIPLAB_TIR_KEYS(GRIPLAB_TIR_NAME)
#undef GRIPLAB_TIR_NAME
  };
  return keys;
}

bool TirFile::has(const std::string& key) const {
  return std::binary_search(present_keys.begin(), present_keys.end(), key);
}

double TirFile::get(const std::string& key) const {
  const auto it = key_table().find(key);
  if (it == key_table().end()) throw InputError("tire: unknown Magic Formula coefficient '" + key + "'");
  return this->*(it->second);
}

void TirFile::set(const std::string& key, double value) {
  const auto it = key_table().find(key);
  if (it == key_table().end()) throw InputError("tire: unknown Magic Formula coefficient '" + key + "'");
  this->*(it->second) = value;
}

TirFile parse_tir_text(const std::string& text, const std::string& origin) {
  TirFile t;
  t.path = origin;
  const auto lines = split_lines(text);
  std::map<std::string, std::size_t> key_line;  // every key seen -> its line
  std::string section;
  bool in_table = false;
  bool fittyp_given = false;

  for (std::size_t n = 0; n < lines.size(); ++n) {
    const std::size_t lineno = n + 1;
    for (std::size_t i = 0; i < lines[n].size(); ++i) {
      const unsigned char c = static_cast<unsigned char>(lines[n][i]);
      if ((c < 0x20 && c != '\t') || c == 0x7f) {
        char byte[8];
        std::snprintf(byte, sizeof byte, "0x%02x", c);
        fail(origin, lineno, "column " + std::to_string(i + 1) + ": control byte " + byte + ", expected a text .tir file");
      }
    }
    const Line l = strip_comment(lines[n]);
    if (l.unterminated_quote) fail(origin, lineno, "unterminated quoted string");
    const std::string& s = l.content;
    if (s.empty()) continue;
    if (s.front() == '[') {
      if (s.back() != ']' || s.size() < 3) fail(origin, lineno, "malformed section header '" + s + "' (expected [NAME])");
      section = upper(trim(s.substr(1, s.size() - 2)));
      in_table = false;
      continue;
    }
    if (s.front() == '{') {  // table header, e.g. [SHAPE] {radial width}
      in_table = true;
      continue;
    }
    const std::size_t eq = s.find('=');
    if (eq == std::string::npos) {
      if (in_table && all_numbers(s)) continue;
      fail(origin, lineno, "malformed line '" + s + "' (expected KEY = VALUE)");
    }
    in_table = false;
    const std::string key = upper(trim(s.substr(0, eq)));
    const std::string value = trim(s.substr(eq + 1));
    if (!is_key_name(key)) fail(origin, lineno, "malformed key '" + trim(s.substr(0, eq)) + "' (expected KEY = VALUE)");
    if (value.empty()) fail(origin, lineno, key + ": missing value");
    const bool quoted = value.front() == '\'' || value.front() == '"';
    if (quoted && (value.size() < 2 || value.back() != value.front()))
      fail(origin, lineno, key + ": malformed quoted string " + value);
    const std::string str = quoted ? trim(value.substr(1, value.size() - 2)) : value;
    double num = 0.0;
    const bool is_num = !quoted && parse_number(value, &num);

    if (section == "MDI_HEADER") continue;
    if (section == "UNITS") {
      if (!unit_ok(key, str))
        fail(origin, lineno, key + ": unsupported unit '" + str + "' (GripLab reads SI .tir files: meter, newton, radian, kg, second)");
      continue;
    }
    const auto prev = key_line.find(key);
    if (prev != key_line.end())
      fail(origin, lineno, key + ": given twice (first at line " + std::to_string(prev->second) + ")");
    key_line[key] = lineno;

    if (key == "FITTYP") {
      if (!is_num) fail(origin, lineno, "FITTYP: expected a number, got '" + value + "'");
      // Range first: casting a value outside int (1e300, nan) is undefined.
      const int f = num >= 0.0 && num <= 100.0 ? static_cast<int>(num) : -1;
      if (static_cast<double>(f) != num || (f != 6 && f != 21 && f != 61 && f != 62))
        fail(origin, lineno, "FITTYP: unsupported Magic Formula version " + value + " (expected 6, 21, 61 or 62)");
      t.fittyp = f;
      fittyp_given = true;
    } else if (key == "TYRESIDE") {
      const std::string side = upper(str);
      if (side == "LEFT" || side == "SYMMETRIC") t.tyreside_left = true;
      else if (side == "RIGHT") t.tyreside_left = false;
      else fail(origin, lineno, "TYRESIDE: expected 'LEFT' or 'RIGHT', got " + value);
    } else if (key == "PROPERTY_FILE_FORMAT") {
      t.property_file_format = str;
    } else {
      const auto it = key_table().find(key);
      if (it == key_table().end()) {
        t.unused_keys.push_back(key);
        continue;
      }
      if (!is_num) fail(origin, lineno, key + ": expected a number, got '" + value + "'");
      // strtod reads nan, inf and overflows (1e999) as numbers.
      if (!std::isfinite(num)) fail(origin, lineno, key + ": expected a finite number, got '" + value + "'");
      t.*(it->second) = num;
      t.present_keys.push_back(key);
    }
  }
  std::sort(t.present_keys.begin(), t.present_keys.end());
  if (key_line.empty())
    throw InputError(origin + ": no tire keys (empty or truncated file), expected a tire property file (.tir: [SECTION] and KEY = VALUE lines)");
  const std::size_t last = std::max<std::size_t>(lines.size(), 1);

  if (!fittyp_given) {
    const std::string f = upper(t.property_file_format);
    if (f == "PAC2002" || f == "MF_05" || f == "MF_52" || f == "MF5.2") t.fittyp = 6;
    else if (f == "MF_61") t.fittyp = 61;
    else if (f == "MF_62") t.fittyp = 62;
    else
      fail(origin, last, "FITTYP missing and PROPERTY_FILE_FORMAT '" + t.property_file_format +
                             "' names no Magic Formula version (expected FITTYP = 6, 21, 61 or 62)");
  }
  // Required keys: without them the model is undefined (a truncated file ends here).
  for (const char* k : {"FNOMIN", "UNLOADED_RADIUS", "LONGVL", "PCX1", "PDX1", "PKX1", "PCY1", "PDY1", "PKY1"})
    if (!t.has(k)) fail(origin, last, std::string("missing required key ") + k + " (truncated file?)");
  auto positive = [&](const char* k) {
    if (t.get(k) > 0.0) return;
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", t.get(k));
    fail(origin, key_line[k], std::string(k) + ": expected a positive number, got " + buf);
  };
  positive("FNOMIN");
  positive("UNLOADED_RADIUS");
  positive("LONGVL");

  // Defaults of keys the file does not give (README.md, "Tire model").
  for (const auto& k : tir_model_keys()) {
    if (t.has(k)) continue;
    if (is_scaling_key(k)) t.set(k, k == "LMUV" ? 0.0 : 1.0);
  }
  if (!t.has("Q_RE0")) t.Q_RE0 = 1.0;
  if (t.is_mf52()) {
    // MF 5.2 / PAC2002: the cornering stiffness peaks at twice PKY2 Fz0 (fixed
    // factor 2 of the 5.2 equation), and the camber factors are LGAY, LGAZ.
    if (!t.has("PKY4")) t.PKY4 = 2.0;
    if (!t.has("LKYC")) t.LKYC = t.LGAY;
    if (!t.has("LKZC")) t.LKZC = t.LGAZ;
  }
  if (!(t.LFZO > 0.0)) fail(origin, key_line["LFZO"], "LFZO: expected a positive number");
  return t;
}

TirFile load_tir_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open tire property file");
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse_tir_text(ss.str(), path);
}

std::string replace_tir_values(const std::string& base_text, const std::vector<std::pair<std::string, double>>& values) {
  std::map<std::string, double> todo;
  for (const auto& kv : values) todo[upper(kv.first)] = kv.second;
  auto fmt = [](double v) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return std::string(buf);
  };
  std::string out;
  for (const std::string& raw : split_lines(base_text)) {
    const Line l = strip_comment(raw);
    const std::size_t eq = l.content.find('=');
    if (eq != std::string::npos && l.content.front() != '[') {
      const std::string key = upper(trim(l.content.substr(0, eq)));
      const auto it = todo.find(key);
      if (it != todo.end()) {
        const std::size_t raw_eq = raw.find('=');
        std::string line = raw.substr(0, raw_eq + 1) + " " + fmt(it->second);
        if (l.comment_pos != std::string::npos) line += "  " + raw.substr(l.comment_pos);
        out += line + "\n";
        todo.erase(it);
        continue;
      }
    }
    out += raw + "\n";
  }
  for (const auto& kv : todo) out += kv.first + " = " + fmt(kv.second) + "\n";
  return out;
}

}  // namespace griplab
