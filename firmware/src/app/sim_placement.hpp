// The simulator as the calibration's PlacementDriver: before each placement it seats the
// simulated plate in the tower slot of the placement's nominal attitude
// (platform::sim::SimCamera::showCalibrationPlate). Besides the composition root this is
// the only calibration code that knows the simulator.
#pragma once

#include "calibration/procedure.hpp"
#include "tagtruth/core/vision/tag_layout.hpp"

namespace tagtruth::platform::sim {
class SimCamera;
}

namespace tagtruth::firmware {

// sim and plate are borrowed: both must outlive the driver. The plate is seated physically
// in the nominal slot; what a user types is the attitude they claim for it, so a wrong
// entry shows as a disagreement.
[[nodiscard]] PlacementDriver simPlacementDriver(platform::sim::SimCamera& sim,
                                                 const core::TagLayout& plate);

}  // namespace tagtruth::firmware
