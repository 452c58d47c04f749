// The scenario's "controller" object: mode names, tuning keys with units,
// and one-line errors that name the key and the valid values.
#include <gtest/gtest.h>

#include <string>

#include "common/error.hpp"
#include "common/json_io.hpp"
#include "controllers/controller.hpp"

namespace griplab {
namespace {

std::string error_of(const std::string& text) {
  const Json j = parse_json_text(text, "s.json");
  JsonObject o(j, "s.json", "controller");
  ControllerParams p;
  try {
    parse_controller_keys(o, &p);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(ControllerKeys, ModesAndTuningKeys) {
  const Json j = parse_json_text(
      R"({"abs": "peak_aware", "tcs": "estimator_aware", "esc": "oracle", "abs_slip_threshold": 0.1,
          "abs_dump_rate_bar_per_s": 2000, "rear_select_low": false, "esc_cornering_stiffness_front_N_per_rad": 90000})",
      "s.json");
  JsonObject o(j, "s.json", "controller");
  ControllerParams p;
  parse_controller_keys(o, &p);
  EXPECT_EQ(p.abs, AbsMode::kPeakAware);
  EXPECT_EQ(p.tcs, TcsMode::kEstimatorAware);
  EXPECT_EQ(p.esc, EscMode::kOracle);
  EXPECT_EQ(p.abs_slip_threshold, 0.1);
  EXPECT_EQ(p.abs_dump_rate, 2000e5);  // bar/s -> Pa/s
  EXPECT_FALSE(p.rear_select_low);
  EXPECT_EQ(p.esc_cornering_stiffness_front, 90000.0);
  EXPECT_EQ(p.abs_decel_threshold, ControllerParams{}.abs_decel_threshold);  // untouched default
}

TEST(ControllerKeys, EveryModeNameRoundTrips) {
  for (AbsMode m : {AbsMode::kOff, AbsMode::kBaseline, AbsMode::kPeakAware, AbsMode::kOracle})
    EXPECT_EQ(parse_abs_mode(to_string(m)), m);
  for (TcsMode m : {TcsMode::kOff, TcsMode::kBaseline, TcsMode::kEstimatorAware, TcsMode::kOracle})
    EXPECT_EQ(parse_tcs_mode(to_string(m)), m);
  for (EscMode m : {EscMode::kOff, EscMode::kBaseline, EscMode::kEstimatorAware, EscMode::kOracle})
    EXPECT_EQ(parse_esc_mode(to_string(m)), m);
}

TEST(ControllerKeys, BadModeNamesTheKeyAndTheValidValues) {
  const std::string e = error_of(R"({"abs": "fuzzy"})");
  EXPECT_NE(e.find("controller.abs"), std::string::npos) << e;
  EXPECT_NE(e.find("fuzzy"), std::string::npos) << e;
  EXPECT_NE(e.find("off, baseline, peak_aware, oracle"), std::string::npos) << e;
  EXPECT_EQ(e.find('\n'), std::string::npos);
  const std::string t = error_of(R"({"tcs": "peak_aware"})");
  EXPECT_NE(t.find("controller.tcs"), std::string::npos) << t;
  EXPECT_NE(t.find("off, baseline, estimator_aware, oracle"), std::string::npos) << t;
  const std::string s = error_of(R"({"esc": "on"})");
  EXPECT_NE(s.find("controller.esc"), std::string::npos) << s;
}

TEST(ControllerKeys, UnknownKeyAndBadValuesAreErrors) {
  const std::string u = error_of(R"({"abs": "baseline", "abs_slip": 0.1})");
  EXPECT_NE(u.find("abs_slip"), std::string::npos) << u;
  const std::string r = error_of(R"({"abs_slip_threshold": 1.5})");
  EXPECT_NE(r.find("controller.abs_slip_threshold"), std::string::npos) << r;
  const std::string n = error_of(R"({"abs_dump_rate_bar_per_s": -3})");
  EXPECT_NE(n.find("abs_dump_rate_bar_per_s"), std::string::npos) << n;
  const std::string ty = error_of(R"({"abs_speed_gain_per_s": "fast"})");
  EXPECT_NE(ty.find("abs_speed_gain_per_s"), std::string::npos) << ty;
  EXPECT_EQ(error_of(R"({"abs": "oracle", "esc": "baseline"})"), "");
}

}  // namespace
}  // namespace griplab
