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
    if (!request.contains("ms") || !request["ms"].is_number_integer())
      throw jobs::InvalidJob("'ms' must be an integer");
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

// Writes a picture file as a job does (jobs/job_pictures.h) and lists it, one that was not made, and one
// whose path leaves reports/ (as a hand-edited database could have it).
class PictureJob : public jobs::JobKind {
 public:
  explicit PictureJob(std::filesystem::path state, std::string content)
      : state_(std::move(state)), content_(std::move(content)) {}
  std::string name() const override { return "pictures"; }
  bool uses_hardware() const override { return false; }
  void validate(const Json&) const override {}
  Json run(jobs::JobContext& context, const Json&) override {
    const std::string path = "reports/job-" + std::to_string(context.job_id()) + "-report.png";
    std::ofstream(state_ / path, std::ios::binary) << content_;
    return {{"pictures",
             {{{"name", "report"}, {"path", path}, {"bytes", content_.size()}},
              {{"name", "stripe"}, {"error", "the job kept no camera frame"}},
              {{"name", "outside"}, {"path", "clouds/c.ply"}}}}};
  }

 private:
  std::filesystem::path state_;
  std::string content_;
};

// Base64 decoded test-side, independent of the encoder under test (a lookup table).
std::string decode_base64(const std::string& data) {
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
  return decoded;
}

std::string crc32_of(const std::string& data) {
  const uLong crc = ::crc32(0L, reinterpret_cast<const Bytef*>(data.data()), static_cast<uInt>(data.size()));
  char hex[9];
  std::snprintf(hex, sizeof hex, "%08lx", static_cast<unsigned long>(crc));
  return hex;
}

// Some bytes that are not all alike (so a chunk at the wrong offset shows).
std::string test_content(std::size_t size) {
  std::string content(size, '\0');
  for (std::size_t i = 0; i < content.size(); ++i) content[i] = static_cast<char>((i * 7919) % 251);
  return content;
}

class CellMethodsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    runner.add_kind(std::make_unique<SleepJob>());
    runner.add_kind(std::make_unique<PictureJob>(directory.path(), picture_content));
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
    return Json::parse(*methods.handle_line(request.dump(), {}).text);
  }
  int error_code_of(const Json& reply) { return reply.contains("error") ? reply["error"]["code"].get<int>() : 0; }
  // Reads a file through `method` in chunks of `length`, checking each chunk's length and CRC-32.
  std::string read_in_chunks(const std::string& method, Json params, std::int64_t length) {
    std::string reassembled;
    std::int64_t offset = 0;
    for (int chunk = 0; chunk < 10; ++chunk) {
      params["offset"] = offset;
      params["length"] = length;
      const Json reply = call(method, params)["result"];
      const std::string decoded = decode_base64(reply["data"]);
      EXPECT_EQ(decoded.size(), reply["length"].get<std::size_t>());
      EXPECT_EQ(reply["crc32"], crc32_of(decoded));
      reassembled += decoded;
      offset += static_cast<std::int64_t>(decoded.size());
      if (reply["eof"]) break;
    }
    return reassembled;
  }

  testing::TempDirectory directory;
  const std::string picture_content = test_content(700'000);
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
  EXPECT_EQ(error_code_of(call("job.submit", {{"job", {{"kind", "sleep"}, {"ms", "1"}}}}, true)),
            error_code::kInvalidParams);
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
  const std::string content = test_content(1'300'000);
  std::ofstream(directory / "clouds" / "c.ply", std::ios::binary) << content;
  store::CloudRecord record;
  record.path = "clouds/c.ply";
  record.format = "ply";
  record.frame = "base";
  const auto id = store.add_cloud(record);
  const Json info = call("cloud.info", {{"id", id}})["result"];
  EXPECT_EQ(info["file_bytes"], content.size());

  EXPECT_EQ(read_in_chunks("cloud.read", {{"id", id}}, 500000), content);
  EXPECT_EQ(error_code_of(call("cloud.read", {{"id", id}, {"length", 10'000'000}})), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("cloud.read", {{"id", id}, {"offset", 99'000'000}})), error_code::kInvalidParams);

  const std::string target = (directory / "exported.ply").string();
  EXPECT_EQ(error_code_of(call("cloud.export", {{"id", id}, {"path", "relative.ply"}}, true)),
            error_code::kInvalidParams);
  EXPECT_EQ(call("cloud.export", {{"id", id}, {"path", target}}, true)["result"]["bytes"], content.size());
  EXPECT_EQ(error_code_of(call("cloud.export", {{"id", id}, {"path", target}}, true)), error_code::kInvalidParams);
  EXPECT_TRUE(call("cloud.export", {{"id", id}, {"path", target}, {"overwrite", true}}, true).contains("result"));
}

TEST_F(CellMethodsTest, PicturesOfAJobAreListedAndReadInChunksWithChecksums) {
  const auto id = call("job.submit", {{"job", {{"kind", "pictures"}}}}, true)["result"]["id"].get<std::int64_t>();
  for (int i = 0; i < 400 && store.job(id)->state != "succeeded"; ++i) std::this_thread::sleep_for(5ms);
  ASSERT_EQ(store.job(id)->state, "succeeded");
  const Json listed = call("picture.list", {{"job_id", id}})["result"];
  ASSERT_EQ(listed["pictures"].size(), 3u) << listed.dump();
  EXPECT_EQ(listed["pictures"][0]["name"], "report");
  EXPECT_EQ(listed["pictures"][0]["path"], "reports/job-" + std::to_string(id) + "-report.png");
  EXPECT_EQ(listed["pictures"][1]["error"], "the job kept no camera frame");
  // A path outside reports/ is not served, even though the file exists.
  EXPECT_FALSE(listed["pictures"][2].contains("path"));
  EXPECT_EQ(listed["pictures"][2]["error"], "not a picture of the state directory");
  EXPECT_EQ(read_in_chunks("picture.read", {{"job_id", id}, {"name", "report"}}, 300000), picture_content);
}

TEST_F(CellMethodsTest, PictureMethodsRefuseBadInputClearly) {
  std::ofstream(directory / "clouds" / "c.ply") << "ply";
  const auto id = call("job.submit", {{"job", {{"kind", "pictures"}}}}, true)["result"]["id"].get<std::int64_t>();
  for (int i = 0; i < 400 && store.job(id)->state != "succeeded"; ++i) std::this_thread::sleep_for(5ms);
  const auto message_of = [](const Json& reply) { return reply["error"]["message"].get<std::string>(); };
  EXPECT_EQ(error_code_of(call("picture.list", {{"job_id", 999}})), error_code::kJobNotFound);
  EXPECT_EQ(error_code_of(call("picture.list")), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("picture.list", {{"job_id", "one"}})), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("picture.list", {{"job_id", id}, {"junk", 1}})), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("picture.read", {{"job_id", id}})), error_code::kInvalidParams);
  const Json unknown = call("picture.read", {{"job_id", id}, {"name", "nope"}});
  EXPECT_EQ(error_code_of(unknown), error_code::kNotFound);
  EXPECT_NE(message_of(unknown).find("it has: report, stripe, outside"), std::string::npos) << unknown.dump();
  const Json not_made = call("picture.read", {{"job_id", id}, {"name", "stripe"}});
  EXPECT_EQ(error_code_of(not_made), error_code::kNotFound);
  EXPECT_NE(message_of(not_made).find("the job kept no camera frame"), std::string::npos);
  EXPECT_EQ(error_code_of(call("picture.read", {{"job_id", id}, {"name", "outside"}})), error_code::kNotFound);
  EXPECT_EQ(error_code_of(call("picture.read", {{"job_id", id}, {"name", "report"}, {"offset", -1}})),
            error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("picture.read", {{"job_id", id}, {"name", "report"}, {"offset", 800'000}})),
            error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("picture.read", {{"job_id", id}, {"name", "report"}, {"length", 10'000'000}})),
            error_code::kInvalidParams);
  // A job without pictures lists none; a deleted file is reported missing.
  const auto sleep_id =
      call("job.submit", {{"job", {{"kind", "sleep"}, {"ms", 0}}}}, true)["result"]["id"].get<std::int64_t>();
  EXPECT_TRUE(call("picture.list", {{"job_id", sleep_id}})["result"]["pictures"].empty());
  std::filesystem::remove(directory / ("reports/job-" + std::to_string(id) + "-report.png"));
  EXPECT_EQ(call("picture.list", {{"job_id", id}})["result"]["pictures"][0]["error"], "the file is missing");
  EXPECT_EQ(error_code_of(call("picture.read", {{"job_id", id}, {"name", "report"}})), error_code::kNotFound);
}

// camera.preview (issue 18): exposure_us and gain need the token (they change the camera), a plain
// preview does not; bad values are invalid params; a daemon without a camera preview says so.
TEST_F(CellMethodsTest, CameraPreviewTokenRulesAndBadInput) {
  EXPECT_EQ(error_code_of(call("camera.preview")), error_code::kDeviceNotReady);
  EXPECT_EQ(error_code_of(call("camera.preview", {{"exposure_us", 2000}})), error_code::kUnauthorised);
  EXPECT_EQ(error_code_of(call("camera.preview", {{"gain", 1.0}})), error_code::kUnauthorised);
  EXPECT_EQ(error_code_of(call("camera.preview", {{"exposure_us", 2000}, {"token", "wrong"}})),
            error_code::kUnauthorised);
  EXPECT_EQ(error_code_of(call("camera.preview", {{"exposure_us", 2000}}, true)), error_code::kDeviceNotReady);
  EXPECT_EQ(error_code_of(call("camera.preview", {{"exposure_us", -5}}, true)), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("camera.preview", {{"gain", "high"}}, true)), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("camera.preview", {{"max_width_px", 100000}})), error_code::kInvalidParams);
  EXPECT_EQ(error_code_of(call("camera.preview", {{"exposure", 2000}})), error_code::kInvalidParams);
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
