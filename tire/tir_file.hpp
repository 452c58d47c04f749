// Reader of TYDEX / MF-Tyre property files (.tir).
//
// Sections [NAME], `$` and `!` comments, quoted strings, the [UNITS] block,
// table sections such as [SHAPE] (skipped). A malformed line is an
// InputError "file:line: what". A key the model does not use is reported once
// (unused_keys), not fatal; a coefficient the file does not give is 0, as MF
// tools do (README).
#pragma once

#include <string>
#include <vector>

namespace griplab {

// Every coefficient of MF 5.2 / 6.1 / 6.2 that GripLab uses, named as in the
// book and the file. Missing keys are 0 (the L* scaling factors default to 1).
struct TirFile {
  std::string path;
  std::string property_file_format;  // "PAC2002", "MF_05", "MF_61", ...
  int fittyp = 0;                    // 6, 21, 61, 62
  bool tyreside_left = true;         // TYRESIDE
  std::vector<std::string> unused_keys;  // keys present in the file but not used by the model

  // The coefficients. The helper that implements the model defines the full
  // list here (MODEL, DIMENSION, VERTICAL, OPERATING_CONDITIONS, INERTIA,
  // STRUCTURAL, ranges, SCALING, LONGITUDINAL, OVERTURNING, LATERAL,
  // ROLLING, ALIGNING), as doubles named exactly as the .tir keys.
  double LONGVL = 0, VXLOW = 0, UNLOADED_RADIUS = 0, WIDTH = 0, FNOMIN = 0, NOMPRES = 0;
  double VERTICAL_STIFFNESS = 0, VERTICAL_DAMPING = 0;
};

TirFile load_tir_file(const std::string& path);
TirFile parse_tir_text(const std::string& text, const std::string& origin);
// Writes a .tir: `base` text with the given keys' values replaced (keeps everything else).
std::string replace_tir_values(const std::string& base_text, const std::vector<std::pair<std::string, double>>& values);

}  // namespace griplab
