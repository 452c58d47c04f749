#include "common/error.hpp"

namespace griplab {

std::string format_location(const std::string& file, const std::string& key, const std::string& msg) {
  std::string out;
  if (!file.empty()) out += file + ": ";
  if (!key.empty()) out += key + ": ";
  out += msg;
  // One line: a message never carries a newline to the user.
  for (char& c : out)
    if (c == '\n' || c == '\r') c = ' ';
  return out;
}

void throw_input_error(const std::string& file, const std::string& key, const std::string& msg) {
  throw InputError(format_location(file, key, msg));
}

}  // namespace griplab
