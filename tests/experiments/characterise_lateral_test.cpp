// Issue 8's targets on the shipped lateral characterisation
// (characterise_lateral.json, its estimator keys included): `griplab
// extract` on the run's estimates, the front axle's Magic Formula fit against
// the plant tire's rig sweep at the fit's load: peak friction within 5 %,
// slip angle of the peak within 10 %, curve RMSE at most 5 % of the peak over
// the excited range; the rear axle (not driven to its peak by this maneuver)
// within the RMSE target. On the default sedan and on two other vehicles with
// other tires, masses and geometry, which the scenario was not written for.
// The offline characterisation file (data/estimator/characterisation.json,
// for `griplab estimate --noise`) carries the same keys as the scenario.
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "common/json_io.hpp"
#include "experiments/extract.hpp"
#include "experiments/scenario.hpp"
#include "plant/vehicle_plant.hpp"
#include "scenario_runs.hpp"

namespace griplab {
namespace {

using test::kScenarios;

const std::string kFile = kScenarios + "characterise_lateral.json";
const std::string kData = std::string(GRIPLAB_SOURCE_DIR) + "/data/";

void check_vehicle(const std::string& vehicle) {
  std::vector<Override> ov;
  if (!vehicle.empty()) ov.push_back(Override{"vehicle", "\"" + kData + "vehicles/" + vehicle + ".json\""});
  const Scenario s = load_scenario(kFile, ov);
  const RunResult run = run_scenario(s);
  ASSERT_TRUE(run.finite);
  const auto dir = std::filesystem::temp_directory_path() /
                   ("griplab_characterise_lateral_" + vehicle + "_" + std::to_string(getpid()));
  std::filesystem::remove_all(dir);
  write_run_outputs(s, run, dir.string());
  const TirFile tire = load_tir_file(VehiclePlant(s.plant).vehicle().tire_file);
  const ExtractResult r = run_extract(read_extract_series(dir.string(), false), tire, tire, ExtractOptions{});
  std::filesystem::remove_all(dir);

  const ExtractEntry& f = r.axle[0];
  ASSERT_TRUE(f.fitted) << f.why_not;
  EXPECT_TRUE(f.peak_reached);
  ASSERT_GE(f.rig.size(), 2u);
  const RigComparison& fr = f.rig[1];  // at the fit's load
  std::printf("[ %s ] front peak %+.2f %%, slip of peak %+.2f %%, RMSE %.2f %% of peak\n",
              vehicle.empty() ? "sedan" : vehicle.c_str(), fr.mu_peak_error_percent,
              fr.slip_at_peak_error_percent, fr.rmse_percent_of_peak);
  EXPECT_LE(std::abs(fr.mu_peak_error_percent), 5.0);
  EXPECT_LE(std::abs(fr.slip_at_peak_error_percent), 10.0);
  EXPECT_LE(fr.rmse_percent_of_peak, 5.0);

  const ExtractEntry& rear = r.axle[1];
  ASSERT_TRUE(rear.fitted) << rear.why_not;
  ASSERT_GE(rear.rig.size(), 2u);
  std::printf("[ %s ] rear RMSE %.2f %% of peak over the excited range\n", vehicle.empty() ? "sedan" : vehicle.c_str(),
              rear.rig[1].rmse_percent_of_peak);
  EXPECT_LE(rear.rig[1].rmse_percent_of_peak, 5.0);
}

TEST(CharacteriseLateral, FrontAxleMeetsTheRigTargetsOnTheSedan) { check_vehicle(""); }
TEST(CharacteriseLateral, FrontAxleMeetsTheRigTargetsOnVolvoV40) { check_vehicle("volvo_v40"); }
TEST(CharacteriseLateral, FrontAxleMeetsTheRigTargetsOnUahlVehicle) { check_vehicle("uahl_vehicle"); }

TEST(CharacteriseLateral, OfflineCharacterisationFileHasTheScenariosEstimatorKeys) {
  const Json scenario = load_json_file(kFile);
  const Json file = load_json_file(kData + "estimator/characterisation.json");
  ASSERT_TRUE(scenario.contains("estimator"));
  EXPECT_EQ(scenario["estimator"], file);
  // And the keys are the estimator's: the scenario loads with them.
  EXPECT_NO_THROW(load_scenario(kFile));
}

}  // namespace
}  // namespace griplab
