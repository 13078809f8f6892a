#include "app/output_links.hpp"

#include "tagtruth/platform/linux/serial_port.hpp"
#include "tagtruth/platform/linux/udp_link.hpp"

namespace tagtruth::firmware {

UdpOutputLink PlatformOutputLinks::createUdp(const OutputConfig& config,
                                             std::string_view destination, int default_port,
                                             std::string& error) {
  platform::UdpLinkOptions options;
  options.multicast_ttl = config.ttl;
  options.interface = config.interface;
  auto link = platform::UdpLink::create(destination, default_port, options, error);
  UdpOutputLink out;
  if (!link) return out;
  out.address = link->address();
  out.multicast = link->isMulticast();
  out.link = std::move(link);
  return out;
}

std::unique_ptr<hal::SerialLink> PlatformOutputLinks::createSerial(const OutputConfig& config,
                                                                   std::size_t tx_capacity,
                                                                   std::string& error) {
  return platform::SerialPort::create(config.destination, config.baud, tx_capacity, error);
}

}  // namespace tagtruth::firmware
