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
    methods.add("robot.move", [](const Json&, const CallContext&) { return Json("moved"); },
                {.requires_token = true, .token_params = {}});
    methods.add("job.get", [](const Json&, const CallContext&) -> Json {
      throw RpcError(error_code::kJobNotFound, "job not found: 7", Json{{"id", 7}});
    });
    methods.set_token("s3cret");
  }
  Json call(const std::string& line) {
    auto reply = methods.handle_line(line, {}, limits);
    EXPECT_TRUE(reply.text.has_value());
    return reply.text ? Json::parse(*reply.text) : Json();
  }
  MethodTable methods;
  LineLimits limits;
};

// `[` × n + `]` × n.
std::string nested_arrays(std::size_t n) { return std::string(n, '[') + std::string(n, ']'); }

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
  EXPECT_FALSE(methods.handle_line(R"({"jsonrpc":"2.0","method":"math.add","params":{"a":1,"b":1}})", {}).text);
  EXPECT_FALSE(methods.handle_line(R"({"jsonrpc":"2.0","method":"no.such"})", {}).text);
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

// Issue 14: 400 000 levels in params or in id used to parse, then overflow the stack when the value was
// copied. The depth is now refused while parsing, at the first level too many.
TEST_F(MethodTableTest, DeepNestingIsRefusedWhileParsing) {
  for (const std::string& line :
       {R"({"jsonrpc":"2.0","id":1,"method":"math.add","params":)" + nested_arrays(400000) + "}",
        R"({"jsonrpc":"2.0","id":)" + nested_arrays(400000) + R"(,"method":"math.add"})", nested_arrays(400000),
        std::string(400000, '[')}) {
    const Json reply = call(line);
    EXPECT_EQ(reply["error"]["code"], error_code::kInvalidRequest) << reply.dump();
    EXPECT_NE(reply["error"]["message"].get<std::string>().find("nested deeper than 64 levels"), std::string::npos)
        << reply.dump();
  }
  // At the limit it parses (and is then refused for what it is, not for its depth).
  const Json at_limit =
      call(R"({"jsonrpc":"2.0","id":1,"method":"math.add","params":{"a":)" + nested_arrays(62) + "}}");
  EXPECT_EQ(at_limit["error"]["code"], error_code::kInvalidParams) << at_limit.dump();
}

TEST_F(MethodTableTest, ABatchIsLimitedInEntries) {
  limits.max_batch_entries = 3;
  std::string batch = "[";
  for (int i = 0; i < 4; ++i)
    batch += std::string(i ? "," : "") + R"({"jsonrpc":"2.0","id":1,"method":"math.add","params":{"a":1,"b":1}})";
  const Json reply = call(batch + "]");
  EXPECT_EQ(reply["error"]["code"], error_code::kInvalidRequest);
  EXPECT_NE(reply["error"]["message"].get<std::string>().find("more than the maximum of 3"), std::string::npos);
}

// The replies of a batch count against the client's budget as they are made: a batch whose replies would
// pass it stops there, without running the rest and without building them.
TEST_F(MethodTableTest, ABatchStopsAtTheReplyBudget) {
  int calls = 0;
  methods.add("big.read", [&calls](const Json&, const CallContext&) {
    ++calls;
    return Json(std::string(10000, 'x'));
  });
  std::string batch = "[";
  for (int i = 0; i < 50; ++i) batch += std::string(i ? "," : "") + R"({"jsonrpc":"2.0","id":1,"method":"big.read"})";
  batch += "]";
  limits.max_reply_bytes = 55000;
  const LineReply reply = methods.handle_line(batch, {}, limits);
  EXPECT_TRUE(reply.over_budget);
  EXPECT_FALSE(reply.text);
  EXPECT_EQ(calls, 6);  // five replies fit, the sixth would not: the other 44 never ran
  limits.max_reply_bytes = 1 << 20;
  calls = 0;
  const LineReply whole = methods.handle_line(batch, {}, limits);
  EXPECT_FALSE(whole.over_budget);
  ASSERT_TRUE(whole.text);
  EXPECT_EQ(Json::parse(*whole.text).size(), 50u);
  EXPECT_EQ(calls, 50);
}

TEST_F(MethodTableTest, ParamsByPositionAreRefusedAndAnEmptyArrayIsNoParams) {
  const Json by_position = call(R"({"jsonrpc":"2.0","id":1,"method":"math.add","params":[1,2]})");
  EXPECT_EQ(by_position["error"]["code"], error_code::kInvalidParams);
  EXPECT_NE(by_position["error"]["message"].get<std::string>().find("named parameters"), std::string::npos);
  methods.add("server.ping", [](const Json& params, const CallContext&) { return Json(params.is_object()); });
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","id":1,"method":"server.ping","params":[]})")["result"], true);
}

TEST_F(MethodTableTest, ANumberTooLargeIsAParseErrorThatSaysWhere) {
  const Json reply = call(R"({"jsonrpc":"2.0","id":1,"method":"math.add","params":{"a":1e400,"b":1}})");
  EXPECT_EQ(reply["error"]["code"], error_code::kParseError);
  EXPECT_NE(reply["error"]["message"].get<std::string>().find("params.a"), std::string::npos) << reply.dump();
}

}  // namespace
}  // namespace scancell::api
