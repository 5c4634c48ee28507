#include "drivers/abb/scanlink_transport.h"

#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "drivers/device_error.h"

namespace scancell::drivers::abb {
namespace {

int milliseconds_until(Deadline deadline) {
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - HostClock::now()).count();
  return left <= 0 ? 0 : static_cast<int>(std::min<long long>(left, 1 << 30));
}

}  // namespace

TcpScanlinkTransport::TcpScanlinkTransport(std::string host, std::uint16_t command_port, std::uint16_t stream_port)
    : host_(std::move(host)), command_port_(command_port), stream_port_(stream_port) {}

std::string TcpScanlinkTransport::label(ScanlinkPort port) const {
  return port == ScanlinkPort::command ? "command port " + std::to_string(command_port_)
                                       : "stream port " + std::to_string(stream_port_);
}

int TcpScanlinkTransport::open(ScanlinkPort port, const std::string& device, Deadline deadline) {
  const std::string label = this->label(port);
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* addresses = nullptr;
  const std::string service = std::to_string(port == ScanlinkPort::command ? command_port_ : stream_port_);
  if (const int rc = ::getaddrinfo(host_.c_str(), service.c_str(), &hints, &addresses); rc != 0) {
    throw DeviceError(device, DeviceErrorKind::link_lost,
                      label + ": cannot resolve '" + host_ + "': " + ::gai_strerror(rc));
  }
  std::string failure = "no address";
  int fd = -1;
  bool timed_out = false;
  for (addrinfo* address = addresses; address && fd < 0; address = address->ai_next) {
    fd = ::socket(address->ai_family, address->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, address->ai_protocol);
    if (fd < 0) {
      failure = std::strerror(errno);
      continue;
    }
    int rc = ::connect(fd, address->ai_addr, address->ai_addrlen);
    if (rc != 0 && errno == EINPROGRESS) {
      pollfd waiting{fd, POLLOUT, 0};
      rc = ::poll(&waiting, 1, milliseconds_until(deadline));
      if (rc == 0) {
        timed_out = true;
        failure = "no answer";
        rc = -1;
      } else if (rc > 0) {
        int error = 0;
        socklen_t length = sizeof error;
        ::getsockopt(fd, SOL_SOCKET, SO_ERROR, &error, &length);
        rc = error == 0 ? 0 : -1;
        if (error != 0) failure = std::strerror(error);
      } else {
        failure = std::strerror(errno);
      }
    } else if (rc != 0) {
      failure = std::strerror(errno);
    }
    if (rc != 0) {
      ::close(fd);
      fd = -1;
    }
  }
  ::freeaddrinfo(addresses);
  if (fd < 0) {
    throw DeviceError(device, timed_out ? DeviceErrorKind::timeout : DeviceErrorKind::link_lost,
                      label + ": cannot connect to " + host_ + ":" + service + ": " + failure);
  }
  ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) & ~O_NONBLOCK);
  const int one = 1;
  ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  return fd;
}

}  // namespace scancell::drivers::abb
