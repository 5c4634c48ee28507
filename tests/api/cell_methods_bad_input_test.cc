// Every API method's bad inputs (issue 7): wrong types, values out of range, missing and unknown
// parameters, missing, wrong and mistyped tokens, objects that do not exist or are in the wrong state, and
// an oversize line. Each gets the error code api/PROTOCOL.md documents, with a message, and changes
// nothing: the store's jobs, calibrations, clouds and files are the same after every refused call.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <thread>

#include <boost/asio/io_context.hpp>
#include <boost/asio/post.hpp>

#include "api/cell_methods.h"
#include "api/json_rpc_server.h"
#include "jobs/job_runner.h"
#include "store/cell_store.h"
#include "support/line_client.h"
#include "support/temp_directory.h"

namespace scancell::api {
namespace {

using namespace std::chrono_literals;
namespace fs = std::filesystem;

constexpr const char* kToken = "bad-input-token";

// A hardware job that stops for the operator, so a job in each interesting state exists.
class OperatorStepJob : public jobs::JobKind {
 public:
  std::string name() const override { return "operator_step"; }
  bool uses_hardware() const override { return true; }
  void validate(const Json& request) const override {
    if (!request.empty()) throw jobs::InvalidJob("an operator_step job takes no fields");
  }
  Json run(jobs::JobContext& context, const Json&) override {
    context.wait_for_operator("press resume");
    return {{"resumed", true}};
  }
};

struct BadCall {
  std::string method;
  Json params;
  int code;
};

class CellMethodsBadInput : public ::testing::Test {
 protected:
  void SetUp() override {
    runner.add_kind(std::make_unique<OperatorStepJob>());
    runner.start();
    methods.set_token(kToken);
    CellInfo info;
    info.cell_name = "bad input cell";
    info.device_status = [] { return Json{{"robot", {{"state", "ready"}}}}; };
    register_cell_methods(methods, runner, store, info);
    // A finished job, a job waiting for the operator, a calibration (not active) and a cloud with its file.
    finished_job = submit();
    wait_for_state(finished_job, "waiting_for_operator");
    EXPECT_TRUE(call("job.resume", {{"id", finished_job}, {"token", kToken}}).contains("result"));
    wait_for_state(finished_job, "succeeded");
    waiting_job = submit();
    wait_for_state(waiting_job, "waiting_for_operator");
    calibration = store.add_calibration("scanner", {{"fx_px", 3293.8}});
    std::ofstream(directory / "clouds" / "c.ply", std::ios::binary) << std::string(1000, 'p');
    store::CloudRecord record;
    record.path = "clouds/c.ply";
    record.format = "ply";
    record.frame = "base";
    cloud = store.add_cloud(record);
    std::ofstream(directory / "existing.ply") << "keep me";
  }
  void TearDown() override {
    if (store.job(waiting_job) && store.job(waiting_job)->state == "waiting_for_operator") {
      call("job.cancel", with_token({{"id", waiting_job}}));
    }
    runner.stop();
  }

  std::int64_t submit() {
    const Json reply = call("job.submit", {{"job", {{"kind", "operator_step"}}}, {"token", kToken}});
    EXPECT_TRUE(reply.contains("result")) << reply.dump();
    return reply.contains("result") ? reply["result"]["id"].get<std::int64_t>() : 0;
  }
  void wait_for_state(std::int64_t id, const std::string& state) {
    for (int i = 0; i < 2000 && store.job(id)->state != state; ++i) std::this_thread::sleep_for(5ms);  // ≤ 10 s
    ASSERT_EQ(store.job(id)->state, state);
  }
  Json call(const std::string& method, const Json& params) {
    const Json request = {{"jsonrpc", "2.0"}, {"id", 1}, {"method", method}, {"params", params}};
    return Json::parse(*methods.handle_line(request.dump(), {}).text);
  }
  // What a refused call must leave alone: every record's identity and state, and every file.
  Json snapshot() const {
    Json state = Json::object();
    for (const auto& job : store.jobs()) state["jobs"].push_back({job.id, job.kind, job.state});
    for (const auto& c : store.calibrations()) state["calibrations"].push_back({c.id, c.kind, c.active});
    for (const auto& c : store.clouds()) state["clouds"].push_back({c.id, c.path, c.point_count, c.complete});
    for (const auto& entry : fs::recursive_directory_iterator(directory.path())) {
      if (entry.is_regular_file() && entry.path().extension() != ".db" && entry.path().extension() != ".db-wal" &&
          entry.path().extension() != ".db-shm") {
        state["files"][entry.path().lexically_relative(directory.path()).string()] = entry.file_size();
      }
    }
    return state;
  }
  void expect_refused(const std::vector<BadCall>& calls) {
    const Json before = snapshot();
    for (const auto& bad : calls) {
      const Json reply = call(bad.method, bad.params);
      ASSERT_TRUE(reply.contains("error"))
          << bad.method << " " << bad.params.dump() << " was accepted: " << reply.dump();
      EXPECT_EQ(reply["error"]["code"], bad.code) << bad.method << " " << bad.params.dump() << ": " << reply.dump();
      EXPECT_FALSE(reply["error"]["message"].get<std::string>().empty()) << bad.method << " " << bad.params.dump();
      EXPECT_EQ(snapshot(), before) << bad.method << " " << bad.params.dump() << " changed something";
    }
  }
  static Json with_token(Json params) {
    params["token"] = kToken;
    return params;
  }

  testing::TempDirectory directory;
  store::CellStore store{directory.path()};
  jobs::JobRunner runner{store};
  MethodTable methods;
  std::int64_t finished_job = 0, waiting_job = 0, calibration = 0, cloud = 0;
};

TEST_F(CellMethodsBadInput, TokenMethodsRefuseAMissingWrongOrMistypedToken) {
  const std::vector<std::pair<std::string, Json>> token_methods = {
      {"job.submit", {{"job", {{"kind", "operator_step"}}}}},
      {"job.cancel", {{"id", waiting_job}}},
      {"job.resume", {{"id", waiting_job}}},
      {"calibration.activate", {{"id", calibration}}},
      {"cloud.export", {{"id", cloud}, {"path", (directory / "out.ply").string()}}},
  };
  std::vector<BadCall> calls;
  for (const auto& [method, params] : token_methods) {
    for (const Json& token :
         {Json(), Json("wrong"), Json(""), Json(12345), Json::array({kToken}), Json(std::string(kToken) + " ")}) {
      Json p = params;
      if (!token.is_null()) p["token"] = token;
      calls.push_back({method, p, error_code::kUnauthorised});
    }
  }
  expect_refused(calls);
  EXPECT_EQ(store.job(waiting_job)->state, "waiting_for_operator");
  EXPECT_FALSE(store.active_calibration("scanner"));
}

TEST_F(CellMethodsBadInput, EveryMethodRefusesUnknownParametersAndNonObjectParams) {
  const std::vector<std::pair<std::string, Json>> valid = {
      {"server.ping", Json::object()},
      {"cell.status", Json::object()},
      {"devices.status", Json::object()},
      {"job.submit", with_token({{"job", {{"kind", "operator_step"}}}})},
      {"job.get", {{"id", finished_job}}},
      {"job.list", Json::object()},
      {"job.cancel", with_token({{"id", waiting_job}})},
      {"job.resume", with_token({{"id", waiting_job}})},
      {"calibration.list", Json::object()},
      {"calibration.get", {{"id", calibration}}},
      {"calibration.activate", with_token({{"id", calibration}})},
      {"cloud.list", Json::object()},
      {"cloud.info", {{"id", cloud}}},
      {"cloud.read", {{"id", cloud}}},
      {"cloud.export", with_token({{"id", cloud}, {"path", (directory / "out.ply").string()}})},
  };
  std::vector<BadCall> calls;
  for (const auto& [method, params] : valid) {
    Json typo = params;
    typo["idd"] = 1;  // a typo must never be ignored
    calls.push_back({method, typo, error_code::kInvalidParams});
    if (!params.contains("token")) {
      calls.push_back({method, Json::array({1}), error_code::kInvalidParams});  // positional params
    }
  }
  expect_refused(calls);
}

TEST_F(CellMethodsBadInput, JobMethodsRefuseBadTypesRangesAndStates) {
  const std::vector<Json> bad_ids = {Json("1"),        Json(0),       Json(-3),
                                     Json(1.5),        Json(1e30),    Json(true),
                                     Json::array({1}), Json(nullptr), Json(9223372036854775808ull)};
  std::vector<BadCall> calls;
  for (const Json& id : bad_ids) {
    calls.push_back({"job.get", {{"id", id}}, error_code::kInvalidParams});
    calls.push_back({"job.cancel", with_token({{"id", id}}), error_code::kInvalidParams});
    calls.push_back({"job.resume", with_token({{"id", id}}), error_code::kInvalidParams});
  }
  calls.push_back({"job.get", Json::object(), error_code::kInvalidParams});
  calls.push_back({"job.cancel", with_token({}), error_code::kInvalidParams});
  calls.push_back({"job.resume", with_token({}), error_code::kInvalidParams});
  calls.push_back({"job.get", {{"id", 999}}, error_code::kJobNotFound});
  calls.push_back({"job.cancel", with_token({{"id", 999}}), error_code::kJobNotFound});
  calls.push_back({"job.resume", with_token({{"id", 999}}), error_code::kJobNotFound});
  calls.push_back({"job.cancel", with_token({{"id", finished_job}}), error_code::kBusy});
  calls.push_back({"job.resume", with_token({{"id", finished_job}}), error_code::kBusy});
  // job.submit: the job object and its kind.
  for (const Json& job : {Json(), Json("operator_step"), Json::array({"operator_step"}), Json(7)}) {
    Json params = with_token({});
    if (!job.is_null()) params["job"] = job;
    calls.push_back({"job.submit", params, error_code::kInvalidParams});
  }
  for (const Json& kind : {Json(), Json(3), Json(""), Json("teleport"), Json::object()}) {
    Json job = Json::object();
    if (!kind.is_null()) job["kind"] = kind;
    calls.push_back({"job.submit", with_token({{"job", job}}), error_code::kInvalidParams});
  }
  calls.push_back(
      {"job.submit", with_token({{"job", {{"kind", "operator_step"}, {"speed", 5}}}}), error_code::kInvalidParams});
  // job.list: the state filter and the limit.
  for (const Json& state : {Json(5), Json("sleeping"), Json::array()}) {
    calls.push_back({"job.list", {{"state", state}}, error_code::kInvalidParams});
  }
  for (const Json& limit : {Json(0), Json(-1), Json(10001), Json(2.5), Json("10"), Json(true)}) {
    calls.push_back({"job.list", {{"limit", limit}}, error_code::kInvalidParams});
  }
  expect_refused(calls);
  // The limits themselves are accepted.
  EXPECT_TRUE(call("job.list", {{"limit", 1}}).contains("result"));
  EXPECT_TRUE(call("job.list", {{"limit", 10000}}).contains("result"));
  // And the waiting job still resumes: the refused calls did not break it.
  EXPECT_TRUE(call("job.resume", with_token({{"id", waiting_job}})).contains("result"));
  wait_for_state(waiting_job, "succeeded");
}

TEST_F(CellMethodsBadInput, CalibrationMethodsRefuseBadKindsIdsAndUnknownOnes) {
  std::vector<BadCall> calls;
  for (const Json& kind : {Json(3), Json("colour"), Json(true), Json::array({"tcp"})}) {
    calls.push_back({"calibration.list", {{"kind", kind}}, error_code::kInvalidParams});
  }
  for (const Json& id : {Json("1"), Json(0), Json(-1), Json(2.0), Json(nullptr)}) {
    calls.push_back({"calibration.get", {{"id", id}}, error_code::kInvalidParams});
    calls.push_back({"calibration.activate", with_token({{"id", id}}), error_code::kInvalidParams});
  }
  calls.push_back({"calibration.get", Json::object(), error_code::kInvalidParams});
  calls.push_back({"calibration.activate", with_token({}), error_code::kInvalidParams});
  calls.push_back({"calibration.get", {{"id", 777}}, error_code::kNotFound});
  calls.push_back({"calibration.activate", with_token({{"id", 777}}), error_code::kNotFound});
  expect_refused(calls);
  EXPECT_FALSE(store.active_calibration("scanner"));
}

TEST_F(CellMethodsBadInput, CloudMethodsRefuseBadIdsRangesAndPaths) {
  std::vector<BadCall> calls;
  for (const Json& id : {Json("1"), Json(0), Json(-2), Json(1.25)}) {
    calls.push_back({"cloud.list", {{"job_id", id}}, error_code::kInvalidParams});
    calls.push_back({"cloud.info", {{"id", id}}, error_code::kInvalidParams});
    calls.push_back({"cloud.read", {{"id", id}}, error_code::kInvalidParams});
    calls.push_back({"cloud.export", with_token({{"id", id}, {"path", (directory / "o.ply").string()}}),
                     error_code::kInvalidParams});
  }
  calls.push_back({"cloud.info", Json::object(), error_code::kInvalidParams});
  calls.push_back({"cloud.read", Json::object(), error_code::kInvalidParams});
  calls.push_back({"cloud.info", {{"id", 555}}, error_code::kNotFound});
  calls.push_back({"cloud.read", {{"id", 555}}, error_code::kNotFound});
  calls.push_back(
      {"cloud.export", with_token({{"id", 555}, {"path", (directory / "o.ply").string()}}), error_code::kNotFound});
  for (const Json& offset : {Json(-1), Json("0"), Json(0.5), Json(1001), Json(9223372036854775808ull)}) {
    calls.push_back({"cloud.read", {{"id", cloud}, {"offset", offset}}, error_code::kInvalidParams});
  }
  for (const Json& length : {Json(0), Json(-5), Json(kMaxCloudChunkBytes + 1), Json("10"), Json(1.5)}) {
    calls.push_back({"cloud.read", {{"id", cloud}, {"length", length}}, error_code::kInvalidParams});
  }
  const std::string existing = (directory / "existing.ply").string();
  for (const Json& path : {Json(), Json(""), Json("relative.ply"), Json(5),
                           Json((directory / "no" / "such.ply").string()), Json(existing)}) {
    Json params = with_token({{"id", cloud}});
    if (!path.is_null()) params["path"] = path;
    calls.push_back({"cloud.export", params, error_code::kInvalidParams});
  }
  calls.push_back({"cloud.export", with_token({{"id", cloud}, {"path", existing}, {"overwrite", "yes"}}),
                   error_code::kInvalidParams});
  expect_refused(calls);
  std::ifstream kept(existing);
  std::string content;
  std::getline(kept, content);
  EXPECT_EQ(content, "keep me");
  // The edges are accepted: the whole file in one read, and a read at its very end.
  EXPECT_TRUE(call("cloud.read", {{"id", cloud}, {"length", kMaxCloudChunkBytes}}).contains("result"));
  EXPECT_EQ(call("cloud.read", {{"id", cloud}, {"offset", 1000}})["result"]["eof"], true);
}

TEST_F(CellMethodsBadInput, OversizeLineWithAValidSubmitIsRefusedAndSubmitsNothing) {
  boost::asio::io_context io;
  ServerOptions options;
  options.port = 0;
  options.max_line_bytes = 4096;
  JsonRpcServer server(io, options, methods);
  std::thread thread([&io] { io.run(); });
  const Json before = snapshot();
  {
    testing::LineClient client("127.0.0.1", server.port());
    ASSERT_TRUE(client.read_json());  // server.hello
    // A well-formed job.submit with the right token, padded past the limit by a long (refused) field.
    const Json request = {
        {"jsonrpc", "2.0"},
        {"id", 1},
        {"method", "job.submit"},
        {"params", {{"token", kToken}, {"job", {{"kind", "operator_step"}}}, {"padding", std::string(8000, 'x')}}}};
    client.send_line(request.dump());
    const auto refusal = client.read_json();
    ASSERT_TRUE(refusal);
    EXPECT_EQ((*refusal)["error"]["code"], error_code::kMessageTooLarge);
    // The connection goes on: the next request is answered.
    const Json small = {{"jsonrpc", "2.0"}, {"id", 2}, {"method", "job.get"}, {"params", {{"id", finished_job}}}};
    client.send_line(small.dump());
    const auto answer = client.read_json();
    ASSERT_TRUE(answer);
    EXPECT_EQ((*answer)["result"]["state"], "succeeded");
  }
  EXPECT_EQ(snapshot(), before);
  boost::asio::post(io, [&server] { server.stop(); });
  io.stop();
  thread.join();
}

}  // namespace
}  // namespace scancell::api
