// Reading the GigE stream socket's kernel counters (drivers/aravis/udp_stream_socket.h): the /proc/net/udp
// parser on the kernel's own layout, and the lookups on a real socket of this process.
#include "drivers/aravis/udp_stream_socket.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

namespace scancell::drivers::aravis {
namespace {

// Two sockets as udp4_format_sock prints them (kernel 6.x), the second with 870 drops.
constexpr const char* kProcNetUdp =
    "   sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode ref "
    "pointer drops            \n"
    "  118: 00000000:0F74 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 812341 2 "
    "0000000000000000 0        \n"
    "  535: 0100007F:C317 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 812399 2 "
    "0000000000000000 870      \n";

TEST(UdpStreamSocket, FindsTheSocketByItsLocalPortWithItsInodeAndDrops) {
  const auto camera_side = udp_socket_in(kProcNetUdp, 3956);  // 0x0F74
  ASSERT_TRUE(camera_side);
  EXPECT_EQ(camera_side->inode, 812341u);
  EXPECT_EQ(camera_side->drops, 0u);
  const auto stream = udp_socket_in(kProcNetUdp, 0xC317);
  ASSERT_TRUE(stream);
  EXPECT_EQ(stream->inode, 812399u);
  EXPECT_EQ(stream->drops, 870u);
  EXPECT_FALSE(udp_socket_in(kProcNetUdp, 1234));
}

TEST(UdpStreamSocket, SkipsLinesThatDoNotParse) {
  EXPECT_FALSE(udp_socket_in("", 3956));
  EXPECT_FALSE(udp_socket_in("garbage\n\n  1: 00000000:0F74 short line\n", 3956));
  // A drops field that is not a number, then a good line for the same port.
  const std::string text = std::string("  1: 00000000:0F74 00000000:0000 07 0:0 00:0 0 0 0 5 2 0 x\n") +
                           "  2: 00000000:0F74 00000000:0000 07 0:0 00:0 0 0 0 6 2 0 3\n";
  const auto entry = udp_socket_in(text, 3956);
  ASSERT_TRUE(entry);
  EXPECT_EQ(entry->inode, 6u);
  EXPECT_EQ(entry->drops, 3u);
}

TEST(UdpStreamSocket, FindsAndSizesThisProcesssOwnSocket) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  ASSERT_GE(fd, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address), 0);
  socklen_t length = sizeof address;
  ASSERT_EQ(::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length), 0);
  const auto entry = udp_socket(ntohs(address.sin_port));
  ASSERT_TRUE(entry) << "port " << ntohs(address.sin_port) << " not in /proc/self/net/udp";
  EXPECT_EQ(entry->drops, 0u);
  const auto found = descriptor_of_socket(entry->inode);
  ASSERT_TRUE(found);
  EXPECT_EQ(*found, fd);
  const auto ceiling = receive_buffer_ceiling_bytes();
  ASSERT_TRUE(ceiling);
  // The kernel caps the request at rmem_max and reports twice what it grants.
  const auto got = set_receive_buffer(fd, 64 * 1024);
  ASSERT_TRUE(got);
  EXPECT_EQ(*got, 2 * std::min<std::uint64_t>(64 * 1024, *ceiling));
  const auto capped = set_receive_buffer(fd, 1ull << 40);
  ASSERT_TRUE(capped);
  EXPECT_EQ(*capped, 2 * *ceiling);
  ::close(fd);
}

}  // namespace
}  // namespace scancell::drivers::aravis
