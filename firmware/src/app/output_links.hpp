// The platform's links for the [[outputs]] entries: Linux UDP sockets and ttys.
//
// The composition root lends one to OutputSet::open(); it keeps no state, so one
// instance serves any number of opens.
#pragma once

#include "outputs/output_links.hpp"

namespace tagtruth::firmware {

class PlatformOutputLinks final : public OutputLinks {
 public:
  [[nodiscard]] UdpOutputLink createUdp(const OutputConfig& config, std::string_view destination,
                                        int default_port, std::string& error) override;
  [[nodiscard]] std::unique_ptr<hal::SerialLink> createSerial(const OutputConfig& config,
                                                              std::size_t tx_capacity,
                                                              std::string& error) override;
};

}  // namespace tagtruth::firmware
