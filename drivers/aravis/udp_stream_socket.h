#pragma once
// The GigE Vision stream's UDP socket as the kernel sees it. Aravis keeps its socket private and sizes the
// receive buffer only when the first frame's leader is processed (arvgvstream.c, _update_socket, 0.8.26 and
// still upstream), so the first burst of every stream lands in the default 208 KiB buffer and a full frame
// (~1 MiB and more) can overflow it before the receiver thread has run once: one frame lost at a stream's
// start. The socket is found here by its local port (arv_gv_stream_get_port) through the kernel's socket
// table and this process's descriptors, so the driver can size it before AcquisitionStart and read the
// kernel's own drop count for it. Plain text parsing: the kernel's formats (/proc/net/udp, udp4_format_sock
// in net/ipv4/udp.c) have no library reader.

#include <cstdint>
#include <optional>
#include <string_view>

namespace scancell::drivers::aravis {

// One socket's line of /proc/net/udp or /proc/net/udp6.
struct UdpSocketEntry {
  std::uint64_t inode = 0;
  std::uint64_t drops = 0;  // datagrams thrown away because the receive buffer was full
};

// The first socket bound to local `port` in a /proc/net/udp or udp6 text; lines that do not parse are skipped.
std::optional<UdpSocketEntry> udp_socket_in(std::string_view proc_net_udp_text, std::uint16_t port);

// The same, in this process's network namespace (/proc/self/net/udp, then udp6).
std::optional<UdpSocketEntry> udp_socket(std::uint16_t port);

// This process's descriptor of the socket with that inode (/proc/self/fd links "socket:[inode]").
std::optional<int> descriptor_of_socket(std::uint64_t inode);

// net.core.rmem_max in bytes (/proc/sys/net/core/rmem_max), the ceiling of SO_RCVBUF without CAP_NET_ADMIN.
std::optional<std::uint64_t> receive_buffer_ceiling_bytes();

// Asks for `bytes` of receive buffer on `fd` (SO_RCVBUF: the kernel caps it at rmem_max and doubles it for
// its bookkeeping) and returns what the socket has afterwards (SO_RCVBUF read back); nothing on failure.
std::optional<std::uint64_t> set_receive_buffer(int fd, std::uint64_t bytes);

}  // namespace scancell::drivers::aravis
