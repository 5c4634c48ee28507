// The API's methods against a real store and job runner, through MethodTable (no sockets).
#include "api/cell_methods.h"

#include <gtest/gtest.h>
#include <zlib.h>

#include <fstream>
#include <thread>

#include "jobs/job_runner.h"
#include "store/cell_store.h"
#include "support/temp_directory.h"

namespace scancell::api {
namespace {

using namespace std::chrono_literals;

class SleepJob : public jobs::JobKind {
 public:
  std::string name() const override { return "sleep"; }
  bool uses_hardware() const override { return true; }
  void validate(const Json& request) const override {
    for (const auto& [key, value] : request.items()) {
      if (key != "ms") throw jobs::InvalidJob("unknown field '" + key + "' in a sleep job");
    }
    if (!request.contains("ms") || !request["ms"].is_number_integer()) throw jobs::InvalidJob("'ms' must be an integer");
    if (request["ms"] > 60000) throw jobs::UnsafeMotion("a sleep of more than a minute is unsafe");
  }
  Json run(jobs::JobContext& context, const Json& request) override {
    for (int i = 0; i < request["ms"].get<int>(); i += 5) {
      context.check_cancelled();
      std::this_thread::sleep_for(5ms);
    }
    return {{"slept_ms", request["ms"]}};
  }
};

class CellMethodsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    runner.add_kind(std::make_unique<SleepJob>());
    runner.start();
    methods.set_token("t0ken");
    CellInfo info;
    info.cell_name = "unit cell";
    info.version = "test";
    info.device_status = [] { return Json{{"robot", {{"state", "ready"}}}}; };
    register_cell_methods(methods, runner, store, info);
  }
  Json call(const std::string& method, Json params = Json::object(), bool with_token = false) {
    if (with_token) params["token"] = "t0ken";
    const Json request = {{"jsonrpc", "2.0"}, {"id", 1}, {"method", method}, {"params", params}};
    return Json::parse(*methods.handle_line(request.dump(), {}));
  }
  int error_code_of(const Json& reply) { return reply.contains("error") ? reply["error"]["code"].get<int>() : 0; }

  testing::TempDirectory directory;
  store::CellStore store{directory.path()};
  jobs::JobRunner runner{store};
  MethodTable methods;
};

TEST_F(CellMethodsTest, StatusShowsCellDevicesAndCalibrations) {
  store.activate_calibration(store.add_calibration("tcp", {{"x", 1}}));
  const Json status = call("cell.status")["result"];
  EXPECT_EQ(status["cell"], "unit cell");
  EXPECT_EQ(status["state"], "idle");
  EXPECT_EQ(status["devices"]["robot"]["state"], "ready");
  EXPECT_EQ(status["active_calibrations"]["tcp"]["version"], 1);
  EXPECT_EQ(call("devices.status")["result"]["robot"]["state"], "ready");
}

TEST_F(CellMethodsTest, SubmitGetListCancel) {
  const Json submitted = call("job.submit", {{"job", {{"kind", "sleep"}, {"ms", 2000}}}}, true);
  ASSERT_TRUE(submitted.contains("result")) << submitted.dump();
  const auto id = submitted["result"]["id"].get<std::int64_t>();
  EXPECT_EQ(call("job.get", {{"id", id}})["result"]["kind"], "sleep");
  EXPECT_EQ(call("job.list")["result"]["jobs"].size(), 1u);
  EXPECT_EQ(call("job.list", {{"state", "succeeded"}})["result"]["jobs"].size(), 0u);
  EXPECT_TRUE(call("job.cancel", {{"id", id}}, true)["result"]["cancel_requested"]);
  for (int i = 0; i < 200 && call("job.get", {{"id", id}})["result"]["state"] != "cancelled"; ++i) {
    std::this_thread::sleep_for(10ms);
  }
  EXPECT_EQ(call("job.get", {{"id", id}})["result"]["state"], "cancelled");
  EXPECT_EQ(error_code_of(call("job.cancel", {{"id", id}}, true)), error_code::kBusy);
}

TEST_F(CellMethodsTest, BadInputGetsClearErrorsAndChangesNothing) {
  EXPECT_EQ(error_code_of(call("job.submit", {{"job", {{"kind", "sleep"}, {"ms", 1}}}})), error_code::kUnauthorised);
  EXPECT_EQ(error_code_of(call("job.submit", {{"job", {{"kind", "sleep"}, {"ms", "1"}}}}, true)), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("job.submit", {{"job", {{"kind", "sleep"}, {"ms", 1}, {"msx", 1}}}}, true)),
            error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("job.submit", {{"job", {{"kind", "sleep"}, {"ms", 100000}}}}, true)),
            error_code::kUnsafeMotion);
  EXPECT_EQ(error_code_of(call("job.submit", {{"job", {{"kind", "teleport"}}}}, true)), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("job.submit", {{"job", "sleep"}}, true)), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("job.submit", {{"jobs", {{"kind", "sleep"}}}}, true)), error_code::kInvalidParams);
  EXPECT_TRUE(store.jobs().empty());
  EXPECT_EQ(error_code_of(call("job.get", {{"id", 99}})), error_code::kJobNotFound);
  EXPECT_EQ(error_code_of(call("job.get", {{"id", -1}})), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("job.get", {{"id", "1"}})), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("job.get")), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("job.list", {{"state", "sleeping"}})), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("job.list", {{"limit", 0}})), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("job.resume", {{"id", 1}}, true)), error_code::kJobNotFound);
  EXPECT_EQ(error_code_of(call("calibration.activate", {{"id", 5}}, true)), error_code::kNotFound);
  EXPECT_EQ(error_code_of(call("calibration.list", {{"kind", "colour"}})), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("cloud.read", {{"id", 3}})), error_code::kNotFound);
  EXPECT_EQ(error_code_of(call("server.ping", {{"extra", 1}})), error_code::kInvalidParams);
}

TEST_F(CellMethodsTest, CalibrationsListGetActivate) {
  const auto first = store.add_calibration("scanner", {{"fx", 3293.8}});
  const auto second = store.add_calibration("scanner", {{"fx", 3293.9}});
  EXPECT_EQ(call("calibration.list", {{"kind", "scanner"}})["result"]["calibrations"].size(), 2u);
  EXPECT_FALSE(call("calibration.list")["result"]["calibrations"][0].contains("data"));
  EXPECT_EQ(call("calibration.get", {{"id", first}})["result"]["data"]["fx"], 3293.8);
  EXPECT_EQ(error_code_of(call("calibration.activate", {{"id", second}})), error_code::kUnauthorised);
  EXPECT_FALSE(store.active_calibration("scanner"));
  EXPECT_TRUE(call("calibration.activate", {{"id", second}}, true)["result"]["active"]);
  EXPECT_EQ(store.active_calibration("scanner")->id, second);
}

TEST_F(CellMethodsTest, CloudReadInChunksWithChecksums) {
  std::string content(1'300'000, '\0');
  for (std::size_t i = 0; i < content.size(); ++i) content[i] = static_cast<char>((i * 7919) % 251);
  std::ofstream(directory / "clouds" / "c.ply", std::ios::binary) << content;
  store::CloudRecord record;
  record.path = "clouds/c.ply";
  record.format = "ply";
  record.frame = "base";
  const auto id = store.add_cloud(record);
  const Json info = call("cloud.info", {{"id", id}})["result"];
  EXPECT_EQ(info["file_bytes"], content.size());

  std::string reassembled;
  std::int64_t offset = 0;
  for (int chunk = 0; chunk < 10; ++chunk) {
    const Json reply = call("cloud.read", {{"id", id}, {"offset", offset}, {"length", 500000}})["result"];
    const std::string data = reply["data"];
    // Decode base64 (test-side, independent of the encoder under test: via a lookup table).
    std::string decoded;
    int value = 0, bits = -8;
    for (char c : data) {
      if (c == '=') break;
      const auto position = std::string("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/").find(c);
      value = (value << 6) + static_cast<int>(position);
      bits += 6;
      if (bits >= 0) {
        decoded.push_back(static_cast<char>((value >> bits) & 0xFF));
        bits -= 8;
      }
    }
    EXPECT_EQ(decoded.size(), reply["length"].get<std::size_t>());
    const uLong crc = ::crc32(0L, reinterpret_cast<const Bytef*>(decoded.data()), static_cast<uInt>(decoded.size()));
    char hex[9];
    std::snprintf(hex, sizeof hex, "%08lx", static_cast<unsigned long>(crc));
    EXPECT_EQ(reply["crc32"], hex);
    reassembled += decoded;
    offset += static_cast<std::int64_t>(decoded.size());
    if (reply["eof"]) break;
  }
  EXPECT_EQ(reassembled, content);
  EXPECT_EQ(error_code_of(call("cloud.read", {{"id", id}, {"length", 10'000'000}})), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("cloud.read", {{"id", id}, {"offset", 99'000'000}})), error_code::kInvalidParams);

  const std::string target = (directory / "exported.ply").string();
  EXPECT_EQ(error_code_of(call("cloud.export", {{"id", id}, {"path", "relative.ply"}}, true)), error_code::kInvalidParams);
  EXPECT_EQ(call("cloud.export", {{"id", id}, {"path", target}}, true)["result"]["bytes"], content.size());
  EXPECT_EQ(error_code_of(call("cloud.export", {{"id", id}, {"path", target}}, true)), error_code::kInvalidParams);
  EXPECT_TRUE(call("cloud.export", {{"id", id}, {"path", target}, {"overwrite", true}}, true).contains("result"));
}

TEST(Base64, MatchesRfc4648Vectors) {
  EXPECT_EQ(base64_encode(""), "");
  EXPECT_EQ(base64_encode("f"), "Zg==");
  EXPECT_EQ(base64_encode("fo"), "Zm8=");
  EXPECT_EQ(base64_encode("foo"), "Zm9v");
  EXPECT_EQ(base64_encode("foob"), "Zm9vYg==");
  EXPECT_EQ(base64_encode("fooba"), "Zm9vYmE=");
  EXPECT_EQ(base64_encode("foobar"), "Zm9vYmFy");
}

}  // namespace
}  // namespace scancell::api
