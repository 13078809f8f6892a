// What the platform accepts, asked while the configuration is parsed so that a refusal
// names the file and the line. Declared here and defined by the composition root
// (app/system_config.cpp), so config/ includes no platform header.
#pragma once

#include <string>

namespace tagtruth::firmware {

// [camera] pixel_format: "auto" or a format the V4L2 camera can convert.
[[nodiscard]] bool platformAcceptsPixelFormat(const std::string& name);
// [[outputs]] destination of a UDP output: HOST[:PORT]; false with why.
[[nodiscard]] bool platformAcceptsUdpDestination(const std::string& destination, int default_port,
                                                 std::string& why);
// [[outputs]] baud: a rate the serial port can be set to.
[[nodiscard]] bool platformAcceptsSerialBaud(int baud);

}  // namespace tagtruth::firmware
