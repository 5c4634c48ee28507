// The JSON-RPC server over a real TCP connection, in process: framing, oversize lines, slow clients.
#include "api/json_rpc_server.h"

#include <gtest/gtest.h>

#include <future>
#include <thread>

#include <boost/asio/io_context.hpp>
#include <boost/asio/post.hpp>

#include "support/line_client.h"

namespace scancell::api {
namespace {

class ServerFixture : public ::testing::Test {
 protected:
  void SetUp() override {
    methods.add("server.ping", [](const Json&, const CallContext&) { return Json{{"pong", true}}; });
    ServerOptions options;
    options.port = 0;
    options.max_line_bytes = 4096;
    options.max_queued_bytes = 64 * 1024;
    options.max_clients = 4;
    server.emplace(io, options, methods);
    thread = std::thread([this] { io.run(); });
  }
  void TearDown() override {
    boost::asio::post(io, [this] { server->stop(); });
    io.stop();
    thread.join();
  }
  boost::asio::io_context io;
  MethodTable methods;
  std::optional<JsonRpcServer> server;
  std::thread thread;
};

TEST_F(ServerFixture, HelloThenPing) {
  testing::LineClient client("127.0.0.1", server->port());
  const auto hello = client.read_json();
  ASSERT_TRUE(hello);
  EXPECT_EQ((*hello)["method"], "server.hello");
  EXPECT_EQ((*hello)["params"]["protocol_version"], kProtocolVersion);
  EXPECT_EQ(client.call("server.ping")["result"]["pong"], true);
}

TEST_F(ServerFixture, SeveralRequestsInOneSegmentAndOneRequestSplitAcrossSegments) {
  testing::LineClient client("127.0.0.1", server->port());
  client.read_json();
  client.send_raw("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"server.ping\"}\n{\"jsonrpc\":\"2.0\",\"id\":2,\"meth");
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  client.send_raw("od\":\"server.ping\"}\r\n");
  EXPECT_EQ((*client.read_json())["id"], 1);
  EXPECT_EQ((*client.read_json())["id"], 2);
}

TEST_F(ServerFixture, OversizeLineIsRefusedAndTheConnectionGoesOn) {
  testing::LineClient client("127.0.0.1", server->port());
  client.read_json();
  client.send_line(std::string(100000, 'x'));
  const auto refusal = client.read_json();
  ASSERT_TRUE(refusal);
  EXPECT_EQ((*refusal)["error"]["code"], error_code::kMessageTooLarge);
  EXPECT_EQ(client.call("server.ping")["result"]["pong"], true);
}

TEST_F(ServerFixture, ClientsBeyondTheLimitAreRefused) {
  std::vector<std::unique_ptr<testing::LineClient>> clients;
  for (int i = 0; i < 4; ++i) {
    clients.push_back(std::make_unique<testing::LineClient>("127.0.0.1", server->port()));
    ASSERT_TRUE(clients.back()->read_json());
  }
  testing::LineClient extra("127.0.0.1", server->port());
  const auto refusal = extra.read_json();
  ASSERT_TRUE(refusal);
  EXPECT_EQ((*refusal)["error"]["code"], error_code::kBusy);
}

TEST_F(ServerFixture, AClientThatDoesNotReadIsDropped) {
  testing::LineClient client("127.0.0.1", server->port());
  // Pipeline many pings without reading: once more than max_queued_bytes of replies wait beyond what the
  // kernel buffers hold, the server drops the client instead of buffering without bound.
  const std::string ping = "{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"server.ping\"}\n";
  std::string burst;
  for (int i = 0; i < 1000; ++i) burst += ping;
  bool dropped = false;
  for (int round = 0; round < 400 && !dropped; ++round) {
    try {
      client.send_raw(burst);
    } catch (const std::exception&) {
      dropped = true;
    }
  }
  if (!dropped) {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    std::promise<std::size_t> count;
    boost::asio::post(io, [&] { count.set_value(server->client_count()); });
    dropped = count.get_future().get() == 0;
  }
  EXPECT_TRUE(dropped);
}

}  // namespace
}  // namespace scancell::api
