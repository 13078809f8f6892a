#include "app/sim_placement.hpp"

#include "tagtruth/platform/sim/sim_camera.hpp"

namespace tagtruth::firmware {

PlacementDriver simPlacementDriver(platform::sim::SimCamera& sim, const core::TagLayout& plate) {
  return [&sim, &plate](std::size_t /*placement*/, const PlacementSpec& nominal) {
    sim.showCalibrationPlate(towerSlotOf(nominal), plate);
  };
}

}  // namespace tagtruth::firmware
