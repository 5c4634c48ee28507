#include "api/json_rpc.h"

#include <spdlog/spdlog.h>

namespace scancell::api {
namespace {

Json error_object(int code, const std::string& message, const Json& data) {
  Json error = {{"code", code}, {"message", message}};
  if (!data.is_null()) error["data"] = data;
  return error;
}

Json error_reply(const Json& id, int code, const std::string& message, const Json& data = nullptr) {
  return Json{{"jsonrpc", "2.0"}, {"id", id}, {"error", error_object(code, message, data)}};
}

// Compares without leaking the position of the first difference through timing.
bool constant_time_equal(const std::string& a, const std::string& b) {
  unsigned char difference = a.size() == b.size() ? 0 : 1;
  const std::string& longer = a.size() >= b.size() ? a : b;
  for (std::size_t i = 0; i < longer.size(); ++i) {
    const unsigned char ca = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
    const unsigned char cb = i < b.size() ? static_cast<unsigned char>(b[i]) : 0;
    difference |= static_cast<unsigned char>(ca ^ cb);
  }
  return difference == 0;
}

}  // namespace

void MethodTable::add(const std::string& name, MethodHandler handler, MethodOptions options) {
  methods_[name] = Entry{std::move(handler), options};
}

void MethodTable::check_token(const Json& params) const {
  if (!params.is_object() || !params.contains("token")) {
    throw RpcError(error_code::kUnauthorised, "this method needs the daemon's token in params.token");
  }
  if (!params["token"].is_string()) throw RpcError(error_code::kUnauthorised, "params.token must be a string");
  if (token_.empty() || !constant_time_equal(params["token"].get<std::string>(), token_)) {
    throw RpcError(error_code::kUnauthorised, "wrong token");
  }
}

std::optional<Json> MethodTable::handle_request(const Json& request, const CallContext& context) const {
  // JSON-RPC 2.0 §4: id is a string, a number or null; a request without id is a notification.
  const bool has_id = request.is_object() && request.contains("id");
  const Json id = has_id ? request["id"] : Json(nullptr);
  if (!request.is_object()) return error_reply(nullptr, error_code::kInvalidRequest, "a request must be a JSON object");
  if (has_id && !(id.is_string() || id.is_number() || id.is_null())) {
    return error_reply(nullptr, error_code::kInvalidRequest, "id must be a string, a number or null");
  }
  if (!request.contains("jsonrpc") || request["jsonrpc"] != "2.0") {
    return error_reply(id, error_code::kInvalidRequest, "\"jsonrpc\" must be \"2.0\"");
  }
  if (!request.contains("method") || !request["method"].is_string()) {
    return error_reply(id, error_code::kInvalidRequest, "\"method\" must be a string");
  }
  const Json params = request.contains("params") ? request["params"] : Json::object();
  if (!params.is_object() && !params.is_array()) {
    return error_reply(id, error_code::kInvalidRequest, "\"params\" must be an object or an array");
  }
  const std::string method = request["method"].get<std::string>();
  const auto entry = methods_.find(method);
  if (entry == methods_.end()) {
    if (!has_id) return std::nullopt;
    return error_reply(id, error_code::kMethodNotFound, "method not found: " + method);
  }
  Json reply;
  try {
    if (entry->second.options.requires_token) check_token(params);
    Json result = entry->second.handler(params, context);
    reply = Json{{"jsonrpc", "2.0"}, {"id", id}, {"result", std::move(result)}};
  } catch (const RpcError& error) {
    reply = error_reply(id, error.code(), error.what(), error.data());
  } catch (const Json::exception& error) {
    // A handler that read a parameter of the wrong type.
    reply = error_reply(id, error_code::kInvalidParams, std::string("invalid params: ") + error.what());
  } catch (const std::exception& error) {
    spdlog::error("method {} failed: {}", method, error.what());
    reply = error_reply(id, error_code::kInternalError, std::string("internal error: ") + error.what());
  }
  if (!has_id) return std::nullopt;
  return reply;
}

std::optional<std::string> MethodTable::handle_line(const std::string& line, const CallContext& context) const {
  const Json message = Json::parse(line, nullptr, /*allow_exceptions=*/false);
  if (message.is_discarded()) {
    return error_reply(nullptr, error_code::kParseError, "parse error: the line is not valid JSON").dump();
  }
  if (message.is_array()) {
    if (message.empty()) return error_reply(nullptr, error_code::kInvalidRequest, "empty batch").dump();
    Json replies = Json::array();
    for (const Json& request : message) {
      if (auto reply = handle_request(request, context)) replies.push_back(std::move(*reply));
    }
    if (replies.empty()) return std::nullopt;
    return replies.dump(-1, ' ', false, Json::error_handler_t::replace);
  }
  auto reply = handle_request(message, context);
  if (!reply) return std::nullopt;
  return reply->dump(-1, ' ', false, Json::error_handler_t::replace);
}

std::string make_error_reply(const Json& id, int code, const std::string& message, const Json& data) {
  return error_reply(id, code, message, data).dump(-1, ' ', false, Json::error_handler_t::replace);
}

std::string make_notification(const std::string& method, const Json& params) {
  return Json{{"jsonrpc", "2.0"}, {"method", method}, {"params", params}}.dump(-1, ' ', false,
                                                                             Json::error_handler_t::replace);
}

}  // namespace scancell::api
