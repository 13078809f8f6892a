// The calibration store's flash (calibration/calibration_store_access.hpp): an MTD
// partition or an image file. Part of the composition root (app/system.hpp).
#include <memory>
#include <string>

#include "calibration/calibration_store_access.hpp"
#include "tagtruth/platform/flash/file_flash.hpp"
#include "tagtruth/platform/flash/mtd_flash.hpp"

namespace tagtruth::firmware {

std::unique_ptr<hal::FlashDevice> openCalibrationFlash(const std::string& store_path, bool create,
                                                       std::string& message) {
  const std::string mtd_prefix = kCalibrationMtdPrefix;
  if (store_path.rfind(mtd_prefix, 0) == 0) {
    std::unique_ptr<platform::flash::MtdFlash> mtd =
        platform::flash::MtdFlash::open(store_path.substr(mtd_prefix.size()), message);
    return mtd;
  }
  std::unique_ptr<platform::flash::FileFlash> file = platform::flash::FileFlash::open(
      store_path, platform::flash::kDefaultImageGeometry, create, message);
  return file;
}

std::uint64_t calibrationImageBytes() {
  return platform::flash::kDefaultImageGeometry.totalBytes();
}

}  // namespace tagtruth::firmware
