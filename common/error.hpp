// Errors that cross the user boundary.
//
// InputError: a bad file, key or argument. Its message is one line naming the
// file, the key (dotted path) or line:column, and what was expected; the CLI
// prints it to stderr and exits with code 2. Anything else that escapes is an
// internal failure (exit code 1).
#pragma once

#include <stdexcept>
#include <string>

namespace griplab {

class InputError : public std::runtime_error {
 public:
  explicit InputError(const std::string& what_arg) : std::runtime_error(what_arg) {}
};

// "file: key: message", leaving out empty parts.
std::string format_location(const std::string& file, const std::string& key, const std::string& msg);

[[noreturn]] void throw_input_error(const std::string& file, const std::string& key, const std::string& msg);

}  // namespace griplab
