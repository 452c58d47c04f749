// Reader of TYDEX / MF-Tyre property files (.tir).
//
// Sections [NAME], `$` and `!` comments, quoted strings, the [UNITS] block
// (SI only: meter, newton, radian(s), kg, second; anything else is an error),
// table sections such as [SHAPE] (a `{...}` header and rows of numbers,
// skipped). A malformed line is an InputError "file:line: what". A key the
// model does not use is listed once in unused_keys, not fatal; a coefficient
// the file does not give is 0, as MF tools do, except the scaling factors L*
// (1; LMUV 0) and Q_RE0 (1) (README.md, "Tire model").
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace griplab {

// Every numeric .tir key the model reads, grouped as the file sections.
#define GRIPLAB_TIR_KEYS(X)                                                                       \
  /* MODEL */ X(LONGVL) X(VXLOW)                                                                   \
  /* DIMENSION */ X(UNLOADED_RADIUS) X(WIDTH) X(ASPECT_RATIO) X(RIM_RADIUS) X(RIM_WIDTH)           \
  /* OPERATING_CONDITIONS */ X(INFLPRES) X(NOMPRES)                                                \
  /* INERTIA */ X(MASS) X(IXX) X(IYY)                                                              \
  /* VERTICAL */ X(FNOMIN) X(VERTICAL_STIFFNESS) X(VERTICAL_DAMPING) X(BREFF) X(DREFF) X(FREFF)   \
  X(Q_RE0) X(Q_V1) X(PFZ1)                                                                         \
  /* STRUCTURAL */ X(LONGITUDINAL_STIFFNESS) X(LATERAL_STIFFNESS) X(PCFX1) X(PCFX2) X(PCFX3)      \
  X(PCFY1) X(PCFY2) X(PCFY3)                                                                       \
  /* ranges */ X(KPUMIN) X(KPUMAX) X(ALPMIN) X(ALPMAX) X(CAMMIN) X(CAMMAX) X(FZMIN) X(FZMAX)       \
  X(PRESMIN) X(PRESMAX)                                                                            \
  /* SCALING_COEFFICIENTS */ X(LFZO) X(LCX) X(LMUX) X(LEX) X(LKX) X(LHX) X(LVX) X(LCY) X(LMUY)    \
  X(LEY) X(LKY) X(LKYC) X(LKZC) X(LHY) X(LVY) X(LTR) X(LRES) X(LXAL) X(LYKA) X(LVYKA) X(LS)      \
  X(LMX) X(LVMX) X(LMY) X(LMUV) X(LSGKP) X(LSGAL) X(LGAX) X(LGAY) X(LGAZ)                         \
  /* LONGITUDINAL_COEFFICIENTS */ X(PCX1) X(PDX1) X(PDX2) X(PDX3) X(PEX1) X(PEX2) X(PEX3) X(PEX4) \
  X(PKX1) X(PKX2) X(PKX3) X(PHX1) X(PHX2) X(PVX1) X(PVX2) X(PPX1) X(PPX2) X(PPX3) X(PPX4)        \
  X(RBX1) X(RBX2) X(RBX3) X(RCX1) X(REX1) X(REX2) X(RHX1) X(PTX1) X(PTX2) X(PTX3)                \
  /* OVERTURNING_COEFFICIENTS */ X(QSX1) X(QSX2) X(QSX3) X(QSX4) X(QSX5) X(QSX6) X(QSX7) X(QSX8)  \
  X(QSX9) X(QSX10) X(QSX11) X(QSX12) X(QSX13) X(QSX14) X(PPMX1)                                   \
  /* LATERAL_COEFFICIENTS */ X(PCY1) X(PDY1) X(PDY2) X(PDY3) X(PEY1) X(PEY2) X(PEY3) X(PEY4)      \
  X(PEY5) X(PKY1) X(PKY2) X(PKY3) X(PKY4) X(PKY5) X(PKY6) X(PKY7) X(PHY1) X(PHY2) X(PHY3)        \
  X(PVY1) X(PVY2) X(PVY3) X(PVY4) X(PPY1) X(PPY2) X(PPY3) X(PPY4) X(PPY5) X(RBY1) X(RBY2)        \
  X(RBY3) X(RBY4) X(RCY1) X(REY1) X(REY2) X(RHY1) X(RHY2) X(RVY1) X(RVY2) X(RVY3) X(RVY4)        \
  X(RVY5) X(RVY6) X(PTY1) X(PTY2)                                                                  \
  /* ROLLING_COEFFICIENTS */ X(QSY1) X(QSY2) X(QSY3) X(QSY4) X(QSY5) X(QSY6) X(QSY7) X(QSY8)      \
  /* ALIGNING_COEFFICIENTS */ X(QBZ1) X(QBZ2) X(QBZ3) X(QBZ4) X(QBZ5) X(QBZ6) X(QBZ9) X(QBZ10)     \
  X(QCZ1) X(QDZ1) X(QDZ2) X(QDZ3) X(QDZ4) X(QDZ6) X(QDZ7) X(QDZ8) X(QDZ9) X(QDZ10) X(QDZ11)      \
  X(QEZ1) X(QEZ2) X(QEZ3) X(QEZ4) X(QEZ5) X(QHZ1) X(QHZ2) X(QHZ3) X(QHZ4) X(PPZ1) X(PPZ2)        \
  X(SSZ1) X(SSZ2) X(SSZ3) X(SSZ4)

// Every coefficient of MF 5.2 / 6.1 / 6.2 that GripLab uses, named as in the
// book and the file (SI units as the file gives them). Missing keys are 0;
// the L* scaling factors default to 1 (LMUV to 0) and Q_RE0 to 1.
struct TirFile {
  std::string path;
  std::string property_file_format;  // "PAC2002", "MF_05", "USER", ... ("" if absent)
  int fittyp = 0;                    // 6, 21 (MF 5.2 / PAC2002), 61, 62
  bool tyreside_left = true;         // TYRESIDE
  std::vector<std::string> unused_keys;   // keys present in the file but not used by the model
  std::vector<std::string> present_keys;  // model keys the file gives (sorted)

#define GRIPLAB_TIR_MEMBER(k) double k = 0;
  GRIPLAB_TIR_KEYS(GRIPLAB_TIR_MEMBER)
#undef GRIPLAB_TIR_MEMBER

  // True for MF 5.2 / PAC2002 (FITTYP 6 or 21).
  bool is_mf52() const { return fittyp == 6 || fittyp == 21; }
  // Whether the file gave `key` (a model key, upper case).
  bool has(const std::string& key) const;
  // Value of a model key by name; throws InputError for a name not in the list.
  double get(const std::string& key) const;
  void set(const std::string& key, double value);
};

// Names of all numeric model keys (the GRIPLAB_TIR_KEYS list).
const std::vector<std::string>& tir_model_keys();

TirFile load_tir_file(const std::string& path);
TirFile parse_tir_text(const std::string& text, const std::string& origin);
// Writes a .tir: `base` text with the given keys' values replaced (keeps
// everything else, comments included); a key not in `base` is appended to
// the end of the text. Throws InputError if `base` is malformed.
std::string replace_tir_values(const std::string& base_text, const std::vector<std::pair<std::string, double>>& values);

}  // namespace griplab
