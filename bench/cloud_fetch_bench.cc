// Issue 18: fetching a cloud over HTTP (src/web: GET /clouds/N.ply, sendfile) against the JSON-RPC
// cloud.read (base64 chunks of 512 KiB), in the same binary, on the same file, both servers as scancelld
// runs them (the real cloud.info/cloud.read methods over a real CellStore), on loopback.
//
// The file: 128 MiB of seeded random bytes behind a complete cloud record with its CRC-32, written once
// under $TMPDIR (page-cached after the first pass: "disk speed" here is the page cache's, as for a cloud
// a scan has just written). Each iteration fetches the whole file on a new connection. Variants:
//   /0: the bytes only (HTTP: read and dropped; cloud.read: each reply parsed and its data base64-decoded,
//       which is the least a client does to get the bytes);
//   /1: verified as scancell_client.py does: the whole file's CRC-32 (zlib) and, for cloud.read, each
//       chunk's as well.
#include <unistd.h>

#include <array>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>

#include <benchmark/benchmark.h>
#include <zlib.h>
#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read_until.hpp>
#include <boost/asio/streambuf.hpp>
#include <boost/asio/write.hpp>

#include "api/cell_methods.h"
#include "api/json_rpc_server.h"
#include "base/crc32.h"
#include "jobs/job_runner.h"
#include "store/cell_store.h"
#include "web/web_server.h"

namespace {

namespace fs = std::filesystem;
using boost::asio::ip::tcp;
using scancell::api::Json;

constexpr std::size_t kFileBytes = 128u << 20;

std::uint32_t crc_of(const char* data, std::size_t n, std::uint32_t crc) {
  return static_cast<std::uint32_t>(crc32(crc, reinterpret_cast<const Bytef*>(data), static_cast<uInt>(n)));
}

// Standard base64 (RFC 4648) decoding, table-driven (what any client's library does).
std::string base64_decode(const std::string& text) {
  static const auto table = [] {
    std::array<int, 256> t{};
    t.fill(-1);
    const char* alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    for (int i = 0; i < 64; ++i) t[static_cast<unsigned char>(alphabet[i])] = i;
    return t;
  }();
  std::string out;
  out.reserve(text.size() / 4 * 3);
  std::uint32_t buffer = 0;
  int bits = 0;
  for (const char c : text) {
    const int value = table[static_cast<unsigned char>(c)];
    if (value < 0) continue;  // '=' padding
    buffer = (buffer << 6) | static_cast<std::uint32_t>(value);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<char>((buffer >> bits) & 0xff));
    }
  }
  return out;
}

struct Daemon {
  Daemon() {
    directory = fs::temp_directory_path() / ("scancell-cloud-fetch-bench-" + std::to_string(::getpid()));
    fs::create_directories(directory / "clouds");
    {
      std::mt19937_64 generator(18);
      std::vector<std::uint64_t> words(kFileBytes / 8);
      for (auto& word : words) word = generator();
      std::ofstream(directory / "clouds/bench.ply", std::ios::binary)
          .write(reinterpret_cast<const char*>(words.data()), static_cast<std::streamsize>(kFileBytes));
    }
    crc_hex = scancell::base::crc32_hex_of_file(directory / "clouds/bench.ply");
    store = std::make_unique<scancell::store::CellStore>(directory);
    scancell::store::CloudRecord record;
    record.path = "clouds/bench.ply";
    record.format = "ply";
    record.frame = "base";
    cloud_id = store->add_cloud(record);
    store->update_cloud(cloud_id, kFileBytes / 12, kFileBytes, true, crc_hex);
    runner = std::make_unique<scancell::jobs::JobRunner>(*store);
    scancell::api::CellInfo info;
    info.cell_name = "bench";
    info.version = "bench";
    info.device_status = [] { return Json::object(); };
    info.uptime_s = [] { return 0.0; };
    scancell::api::register_cell_methods(methods, *runner, *store, info);
    scancell::api::ServerOptions api_options;
    api_options.port = 0;
    api = std::make_unique<scancell::api::JsonRpcServer>(io, api_options, methods);
    scancell::web::WebOptions web_options;
    web_options.port = 0;
    web_options.state_directory = directory;
    web_options.console_directory = directory;
    web = std::make_unique<scancell::web::WebServer>(io, web_options, methods);
    thread = std::thread([this] { io.run(); });
  }
  ~Daemon() {
    io.stop();
    thread.join();
    web.reset();
    api.reset();
    runner.reset();
    store.reset();
    fs::remove_all(directory);
  }

  fs::path directory;
  std::string crc_hex;
  std::int64_t cloud_id = 0;
  std::unique_ptr<scancell::store::CellStore> store;
  std::unique_ptr<scancell::jobs::JobRunner> runner;
  scancell::api::MethodTable methods;
  boost::asio::io_context io;
  std::unique_ptr<scancell::api::JsonRpcServer> api;
  std::unique_ptr<scancell::web::WebServer> web;
  std::thread thread;
};

Daemon& daemon() {
  static Daemon instance;
  return instance;
}

void BM_CloudFetchHttp(benchmark::State& state) {
  Daemon& cell = daemon();
  const bool verify = state.range(0) != 0;
  boost::asio::io_context io;
  std::vector<char> buffer(4 << 20);
  const std::string request = "GET /clouds/" + std::to_string(cell.cloud_id) +
                              ".ply HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(cell.web->port()) +
                              "\r\nConnection: close\r\n\r\n";
  for (auto _ : state) {
    tcp::socket socket(io);
    socket.connect(tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), cell.web->port()));
    boost::asio::write(socket, boost::asio::buffer(request));
    std::size_t total = 0;
    std::size_t header_end = std::string::npos;
    std::string header;
    std::uint32_t crc = 0;
    boost::system::error_code error;
    for (;;) {
      const std::size_t n = socket.read_some(boost::asio::buffer(buffer), error);
      if (header_end == std::string::npos) {
        header.append(buffer.data(), n);
        header_end = header.find("\r\n\r\n");
        if (header_end != std::string::npos && verify) {
          crc = crc_of(header.data() + header_end + 4, header.size() - header_end - 4, crc);
        }
        if (header_end != std::string::npos) total += header.size() - header_end - 4;
      } else {
        if (verify) crc = crc_of(buffer.data(), n, crc);
        total += n;
      }
      if (error) break;
    }
    if (total != kFileBytes) {
      state.SkipWithError("HTTP fetch: wrong length");
      break;
    }
    if (verify) {
      char hex[9];
      std::snprintf(hex, sizeof hex, "%08x", crc);
      if (cell.crc_hex != hex) {
        state.SkipWithError("HTTP fetch: CRC mismatch");
        break;
      }
    }
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * kFileBytes));
}

void BM_CloudReadJsonRpc(benchmark::State& state) {
  Daemon& cell = daemon();
  const bool verify = state.range(0) != 0;
  boost::asio::io_context io;
  for (auto _ : state) {
    tcp::socket socket(io);
    socket.connect(tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), cell.api->port()));
    boost::asio::streambuf input;
    boost::asio::read_until(socket, input, '\n');  // server.hello
    input.consume(input.size());
    std::size_t offset = 0;
    std::uint32_t crc = 0;
    int id = 1;
    bool ok = true;
    for (;;) {
      const std::string line = Json{{"jsonrpc", "2.0"},
                                    {"id", id++},
                                    {"method", "cloud.read"},
                                    {"params", {{"id", cell.cloud_id}, {"offset", offset}, {"length", 524288}}}}
                                   .dump() +
                               "\n";
      boost::asio::write(socket, boost::asio::buffer(line));
      const std::size_t n = boost::asio::read_until(socket, input, '\n');
      const std::string reply_text(boost::asio::buffers_begin(input.data()),
                                   boost::asio::buffers_begin(input.data()) + n);
      input.consume(n);
      const Json reply = Json::parse(reply_text);
      const Json& result = reply.at("result");
      const std::string data = base64_decode(result.at("data").get<std::string>());
      if (verify) {
        char hex[9];
        std::snprintf(hex, sizeof hex, "%08x", crc_of(data.data(), data.size(), 0));
        if (result.at("crc32").get<std::string>() != hex) ok = false;
        crc = crc_of(data.data(), data.size(), crc);
      }
      offset += data.size();
      if (result.at("eof").get<bool>() || data.empty()) break;
    }
    if (!ok || offset != kFileBytes) {
      state.SkipWithError("cloud.read: wrong data");
      break;
    }
    if (verify) {
      char hex[9];
      std::snprintf(hex, sizeof hex, "%08x", crc);
      if (cell.crc_hex != hex) {
        state.SkipWithError("cloud.read: CRC mismatch");
        break;
      }
    }
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * kFileBytes));
}

BENCHMARK(BM_CloudFetchHttp)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);
BENCHMARK(BM_CloudReadJsonRpc)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(2.0);

}  // namespace
