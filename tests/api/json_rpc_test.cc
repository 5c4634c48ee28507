#include "api/json_rpc.h"

#include <gtest/gtest.h>

namespace scancell::api {
namespace {

class MethodTableTest : public ::testing::Test {
 protected:
  void SetUp() override {
    methods.add("math.add", [](const Json& params, const CallContext&) {
      return Json(params.at("a").get<double>() + params.at("b").get<double>());
    });
    methods.add("robot.move", [](const Json&, const CallContext&) { return Json("moved"); }, {.requires_token = true});
    methods.add("job.get", [](const Json&, const CallContext&) -> Json {
      throw RpcError(error_code::kJobNotFound, "job not found: 7", Json{{"id", 7}});
    });
    methods.set_token("s3cret");
  }
  Json call(const std::string& line) {
    auto reply = methods.handle_line(line, {});
    EXPECT_TRUE(reply.has_value());
    return reply ? Json::parse(*reply) : Json();
  }
  MethodTable methods;
};

TEST_F(MethodTableTest, AnswersARequestWithItsId) {
  const Json reply = call(R"({"jsonrpc":"2.0","id":"x1","method":"math.add","params":{"a":2,"b":3}})");
  EXPECT_EQ(reply["id"], "x1");
  EXPECT_EQ(reply["result"], 5.0);
  EXPECT_FALSE(reply.contains("error"));
}

TEST_F(MethodTableTest, StandardErrors) {
  EXPECT_EQ(call("{not json")["error"]["code"], error_code::kParseError);
  EXPECT_TRUE(call("{not json")["id"].is_null());
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","id":1,"method":"no.such"})")["error"]["code"], error_code::kMethodNotFound);
  EXPECT_EQ(call(R"({"jsonrpc":"1.0","id":1,"method":"math.add"})")["error"]["code"], error_code::kInvalidRequest);
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","id":1,"method":5})")["error"]["code"], error_code::kInvalidRequest);
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","id":1,"method":"math.add","params":3})")["error"]["code"],
            error_code::kInvalidRequest);
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","id":{},"method":"math.add"})")["error"]["code"], error_code::kInvalidRequest);
  EXPECT_EQ(call("[]")["error"]["code"], error_code::kInvalidRequest);
  EXPECT_EQ(call("42")["error"]["code"], error_code::kInvalidRequest);
}

TEST_F(MethodTableTest, WrongParameterTypesAreInvalidParams) {
  const Json reply = call(R"({"jsonrpc":"2.0","id":1,"method":"math.add","params":{"a":"two","b":3}})");
  EXPECT_EQ(reply["error"]["code"], error_code::kInvalidParams);
}

TEST_F(MethodTableTest, ApplicationErrorsCarryTheirData) {
  const Json reply = call(R"({"jsonrpc":"2.0","id":9,"method":"job.get"})");
  EXPECT_EQ(reply["error"]["code"], error_code::kJobNotFound);
  EXPECT_EQ(reply["error"]["data"]["id"], 7);
}

TEST_F(MethodTableTest, TokenIsRequiredWhereAsked) {
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","id":1,"method":"robot.move"})")["error"]["code"], error_code::kUnauthorised);
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","id":1,"method":"robot.move","params":{"token":"wrong"}})")["error"]["code"],
            error_code::kUnauthorised);
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","id":1,"method":"robot.move","params":{"token":"s3cret"}})")["result"], "moved");
}

TEST_F(MethodTableTest, EmptyTokenRefusesEverything) {
  methods.set_token("");
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","id":1,"method":"robot.move","params":{"token":""}})")["error"]["code"],
            error_code::kUnauthorised);
}

TEST_F(MethodTableTest, NotificationsGetNoReply) {
  EXPECT_FALSE(methods.handle_line(R"({"jsonrpc":"2.0","method":"math.add","params":{"a":1,"b":1}})", {}));
  EXPECT_FALSE(methods.handle_line(R"({"jsonrpc":"2.0","method":"no.such"})", {}));
}

TEST_F(MethodTableTest, BatchesAnswerEachRequest) {
  const Json reply = call(R"([{"jsonrpc":"2.0","id":1,"method":"math.add","params":{"a":1,"b":1}},
                              {"jsonrpc":"2.0","method":"math.add","params":{"a":1,"b":1}},
                              {"jsonrpc":"2.0","id":2,"method":"no.such"}])");
  ASSERT_TRUE(reply.is_array());
  ASSERT_EQ(reply.size(), 2u);
  EXPECT_EQ(reply[0]["result"], 2.0);
  EXPECT_EQ(reply[1]["error"]["code"], error_code::kMethodNotFound);
}

}  // namespace
}  // namespace scancell::api
