// libFuzzer target: the .tir reader (tire/tir_file.hpp) and, on every file it
// accepts, the Magic Formula built from it and evaluated at a few points.
//
// Contract checked: any byte string either parses or throws InputError (any
// other exception, a crash or a sanitizer report is a finding); a file that
// parses still parses after replace_tir_values rewrites one of its values.
#include <cstddef>
#include <cstdint>
#include <string>

#include "common/error.hpp"
#include "tire/magic_formula.hpp"
#include "tire/tir_file.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  griplab::TirFile tir;
  try {
    tir = griplab::parse_tir_text(text, "fuzz.tir");
  } catch (const griplab::InputError&) {
    return 0;
  }
  // Rewriting a value keeps a valid file valid.
  const std::string rewritten = griplab::replace_tir_values(text, {{"PDX1", 1.0}, {"LMUX", 0.9}});
  try {
    griplab::parse_tir_text(rewritten, "fuzz.tir (rewritten)");
  } catch (const griplab::InputError&) {
    __builtin_trap();
  }
  try {
    const griplab::MagicFormula mf(tir);
    const double fz = mf.fz_nominal();
    for (double kappa : {-0.1, 0.0, 0.05})
      for (double alpha : {-0.05, 0.0, 0.1}) (void)mf.eval_d(fz, kappa, alpha, 0.01, mf.longvl());
    (void)mf.kxk(fz);
    (void)mf.kya(fz);
    (void)mf.effective_rolling_radius(fz, 30.0);
  } catch (const griplab::InputError&) {
  }
  return 0;
}
