// Sensor logs: SPEC CSV (empty cells = absent), mapping files (units, scale,
// offset, km/h wheel speeds through the radius, spikes), Racelogic VBO, and
// the real logs of shared/data/external when present.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

#include <unistd.h>

#include "common/error.hpp"
#include "common/units.hpp"
#include "experiments/log_io.hpp"

namespace griplab {
namespace {

namespace fs = std::filesystem;

std::string write_tmp(const std::string& name, const std::string& text) {
  const fs::path d = fs::temp_directory_path() / ("griplab_log_io_test_" + std::to_string(::getpid()));
  fs::create_directories(d);
  const std::string p = (d / name).string();
  std::ofstream(p, std::ios::binary) << text;
  return p;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

const std::string kHeader = "t,ax,ay,r,p,omega_fl,omega_fr,omega_rl,omega_rr,steer_sw,pbrake_fl,pbrake_fr,pbrake_rl,pbrake_rr";

TEST(LogIo, SpecLogEmptyCellsClearValidBits) {
  const std::string p = write_tmp("spec.csv", kHeader + ",vx\n" +
                                                  "0,0.5,-0.25,0.01,0.002,70,71,72,73,0.1,1e5,1e5,2e4,2e4,\n" +
                                                  "0.005,,,,,70.5,,72,73,,1e5,,2e4,2e4,27.5\n");
  const SensorLog log = read_spec_log(p);
  ASSERT_EQ(log.frames.size(), 2u);
  const SensorFrame& a = log.frames[0];
  EXPECT_TRUE(a.has(kHasAx) && a.has(kHasAy) && a.has(kHasR) && a.has(kHasP) && a.has(kHasSteer) && a.has(kHasPressure));
  EXPECT_FALSE(a.has(kHasVx));
  EXPECT_EQ(a.ax, 0.5);
  EXPECT_EQ(a.omega[3], 73.0);
  EXPECT_EQ(a.pbrake[2], 2e4);
  const SensorFrame& b = log.frames[1];
  EXPECT_FALSE(b.has(kHasAx) || b.has(kHasR) || b.has(kHasSteer));
  EXPECT_TRUE(b.has(omega_bit(0)));
  EXPECT_FALSE(b.has(omega_bit(1)));
  EXPECT_FALSE(b.has(kHasPressure));  // one of the four pressures absent
  EXPECT_TRUE(b.has(kHasVx));
  EXPECT_EQ(b.vx, 27.5);
  EXPECT_EQ(b.t, 0.005);
  EXPECT_TRUE(log.present & kHasVx);
  EXPECT_FALSE(log.present & kHasVy);
}

TEST(LogIo, SpecLogErrorsNameColumnOrLine) {
  std::string e = error_of([] { read_spec_log(write_tmp("m.csv", "t,ax,ay,r,omega_fl,omega_fr,omega_rl,omega_rr,steer_sw,pbrake_fl,pbrake_fr,pbrake_rl,pbrake_rr\n0,0,0,0,1,1,1,1,0,0,0,0,0\n")); });
  EXPECT_NE(e.find("missing required column 'p'"), std::string::npos) << e;
  e = error_of([] { read_spec_log(write_tmp("t.csv", kHeader + "\n0,0,0,0,0,1,1,1,1,0,0,0,0,0\n0.2,0,0,0,0,1,1,1,1,0,0,0,0,0\n0.1,0,0,0,0,1,1,1,1,0,0,0,0,0\n")); });
  EXPECT_NE(e.find("t.csv:4"), std::string::npos) << e;
  EXPECT_NE(e.find("does not increase"), std::string::npos) << e;
  e = error_of([] { read_spec_log(write_tmp("n.csv", kHeader + "\n0,0,abc,0,0,1,1,1,1,0,0,0,0,0\n")); });
  EXPECT_NE(e.find("'ay'"), std::string::npos) << e;
  e = error_of([] { read_spec_log(write_tmp("u.csv", kHeader + ",speed\n0,0,0,0,0,1,1,1,1,0,0,0,0,0,3\n")); });
  EXPECT_NE(e.find("unknown column 'speed'"), std::string::npos) << e;
}

TEST(LogIo, MappingConvertsUnitsScaleOffsetAndWheelRadius) {
  const std::string map = write_tmp("map.json", R"({
    "wheel_radius_m": 0.3,
    "time": { "from": "time_ms", "unit": "ms" },
    "channels": [
      { "from": "acc_g", "to": "ax", "unit": "g" },
      { "from": "lat", "to": "ay", "unit": "m/s^2", "scale": -1 },
      { "from": "yaw", "to": "r", "unit": "deg/s" },
      { "from": "v_fl", "to": "omega_fl", "unit": "km/h" },
      { "from": "press", "to": "pbrake_fl", "unit": "bar", "offset": -1 },
      { "from": "press", "to": "pbrake_fr", "unit": "bar", "offset": -1 },
      { "from": "press", "to": "pbrake_rl", "unit": "bar", "offset": -1 },
      { "from": "press", "to": "pbrake_rr", "unit": "bar", "offset": -1 },
      { "from": "sw", "to": "steer_sw", "unit": "deg" } ] })");
  const std::string log = write_tmp("mapped.csv", "time_ms,acc_g,lat,yaw,v_fl,press,sw,note\n1000,0.5,2,90,36,3,-45,x\n1020,,2,90,36,3,-45,y\n");
  const SensorLog l = read_sensor_log(log, map);
  ASSERT_EQ(l.frames.size(), 2u);
  EXPECT_DOUBLE_EQ(l.t0, 1.0);
  EXPECT_NEAR(l.frames[1].t, 0.02, 1e-12);  // 1.020 s - 1.000 s in doubles
  const SensorFrame& f = l.frames[0];
  EXPECT_DOUBLE_EQ(f.ax, 0.5 * 9.80665);
  EXPECT_DOUBLE_EQ(f.ay, -2.0);
  EXPECT_DOUBLE_EQ(f.r, kPi / 2.0);
  EXPECT_DOUBLE_EQ(f.omega[0], 10.0 / 0.3);  // 36 km/h = 10 m/s on 0.3 m
  EXPECT_DOUBLE_EQ(f.pbrake[3], 2e5);
  EXPECT_DOUBLE_EQ(f.steer_sw, -kPi / 4.0);
  EXPECT_FALSE(l.frames[1].has(kHasAx));
  EXPECT_FALSE(l.present & kHasP);
  EXPECT_FALSE(l.present & omega_bit(1));
  // Missing channels are reported, not invented.
  bool p_missing = false;
  for (const auto& m : l.missing) p_missing = p_missing || m == "p";
  EXPECT_TRUE(p_missing);
}

TEST(LogIo, MappingErrors) {
  std::string e = error_of([] { load_log_mapping(write_tmp("m1.json", R"({"channels":[{"from":"a","to":"omega_fl","unit":"km/h"}]})")); });
  EXPECT_NE(e.find("wheel_radius_m"), std::string::npos) << e;
  e = error_of([] { load_log_mapping(write_tmp("m2.json", R"({"channels":[{"from":"a","to":"ax","unit":"deg"}]})")); });
  EXPECT_NE(e.find("unit"), std::string::npos) << e;
  e = error_of([] { load_log_mapping(write_tmp("m3.json", R"({"channels":[{"from":"a","to":"ax","units":"g"}]})")); });
  EXPECT_NE(e.find("units"), std::string::npos) << e;
  e = error_of([] { load_log_mapping(write_tmp("m4.json", R"({"channels":[{"from":"a","to":"accel"}]})")); });
  EXPECT_NE(e.find("accel"), std::string::npos) << e;
  const std::string map = write_tmp("m5.json", R"({"time":{"from":"t"},"channels":[{"from":"nope","to":"ax"}]})");
  e = error_of([&] { read_sensor_log(write_tmp("l5.csv", "t,a\n0,1\n"), map); });
  EXPECT_NE(e.find("'nope'"), std::string::npos) << e;
}

TEST(LogIo, SpikesAreMarkedAbsent) {
  const std::string map = write_tmp("sp.json", R"({"channels":[{"from":"s","to":"steer_sw","unit":"rad","max_step":0.5}]})");
  const SensorLog l = read_sensor_log(write_tmp("sp.csv", "t,s\n0,0.1\n1,0.11\n2,3.0\n3,0.12\n4,0.13\n5,0.14\n"), map);
  EXPECT_TRUE(l.frames[1].has(kHasSteer));
  EXPECT_FALSE(l.frames[2].has(kHasSteer));
  EXPECT_TRUE(l.frames[3].has(kHasSteer));
  EXPECT_EQ(l.rejected_spikes, 1);
}

TEST(LogIo, DuplicateNamesAndQuotedRows) {
  const std::string map = write_tmp("adma.json", R"({"time":{"from":"stamp"},"channels":[{"from":"acc_body.y","to":"ay","unit":"g"},{"from":"rate_body.z","to":"r","unit":"deg/s"}]})");
  const std::string log = write_tmp("adma.csv", "stamp,acc_body,x,y,z,rate_body,x,y,z,name\n\"5,,0.1,0.2,1.0,,1,2,3,\"\"\"\"adma\"\"\"\"\"\n\"6,,0.1,0.3,1.0,,1,2,4,\"\"\"\"adma\"\"\"\"\"\n");
  const SensorLog l = read_sensor_log(log, map);
  ASSERT_EQ(l.frames.size(), 2u);
  EXPECT_DOUBLE_EQ(l.frames[1].ay, 0.3 * 9.80665);
  EXPECT_DOUBLE_EQ(l.frames[1].r, deg_to_rad(4.0));
}

TEST(LogIo, VboFileRead) {
  const std::string vbo = write_tmp("a.vbo", "File created\n\n[header]\nsats\ntime\n\n[column names]\nsats time Yaw_Rate X_Accel \n\n[data]\n"
                                             "018 092424.280 +1.0E+00 -5.0E-01\n018 092424.290 +2.0E+00 +5.0E-01\n");
  const VboTable t = read_vbo(vbo);
  ASSERT_EQ(t.names.size(), 4u);
  EXPECT_EQ(t.names[2], "Yaw_Rate");
  EXPECT_EQ(t.columns[3][0], -0.5);
  const std::string map = write_tmp("vbo.json", R"({"time":{"from":"time","unit":"hhmmss"},"channels":[{"from":"Yaw_Rate","to":"r","unit":"deg/s"},{"from":"X_Accel","to":"ax","unit":"g"}]})");
  const SensorLog l = read_sensor_log(vbo, map);
  ASSERT_EQ(l.frames.size(), 2u);
  EXPECT_NEAR(l.t0, 9 * 3600 + 24 * 60 + 24.28, 1e-9);
  EXPECT_NEAR(l.frames[1].t, 0.01, 1e-9);
  EXPECT_DOUBLE_EQ(l.frames[1].r, deg_to_rad(2.0));
  EXPECT_NE(error_of([&] { read_sensor_log(vbo); }).find("--mapping"), std::string::npos);
  EXPECT_NE(error_of([] { read_vbo(write_tmp("b.vbo", "[column names]\na b\n[data]\n1 2 3\n")); }).find("b.vbo:4"), std::string::npos);
}

// The real logs with the repository's mapping files.
TEST(LogIo, ExternalLogsWithRepositoryMappings) {
  const std::string ext = std::string(GRIPLAB_SHARED_DIR) + "/data/external";
  const std::string maps = std::string(GRIPLAB_SOURCE_DIR) + "/data/logs";
  if (!fs::exists(ext + "/UAHL-RevStED/OBD_Sample.csv")) GTEST_SKIP() << "no shared data";
  const SensorLog obd = read_sensor_log(ext + "/UAHL-RevStED/OBD_Sample.csv", maps + "/uahl_obd_mapping.json");
  EXPECT_GT(obd.frames.size(), 900u);
  EXPECT_NEAR((obd.frames.back().t - obd.frames.front().t) / (obd.frames.size() - 1), 0.02, 1e-3);  // 50 Hz
  EXPECT_FALSE(obd.present & kHasAx);
  EXPECT_FALSE(obd.present & kHasP);
  EXPECT_TRUE(obd.present & omega_bit(3));
  const SensorLog v40 = read_sensor_log(ext + "/KTH_SD2231_VolvoV40_VBOX/SWD_80kph.VBO", maps + "/volvo_v40_vbo_mapping.json");
  EXPECT_GT(v40.frames.size(), 1000u);
  EXPECT_FALSE(v40.present & omega_bit(0));
  EXPECT_FALSE(v40.present & kHasPressure);
  EXPECT_TRUE(v40.present & kHasP);
  EXPECT_GT(v40.rejected_spikes, 0);
}

}  // namespace
}  // namespace griplab
