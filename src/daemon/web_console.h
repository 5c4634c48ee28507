#pragma once
// The browser console's HTTP server (src/web) as the daemon starts it: from the config's "web" object,
// with the TCP API's limits for its WebSocket clients, the same method table and the same notifications.

#include <memory>

#include <boost/asio/io_context.hpp>

#include "api/json_rpc.h"
#include "api/json_rpc_server.h"
#include "daemon/daemon_config.h"
#include "web/web_server.h"

namespace scancell::daemon {

// Starts the server when the config has a "web" object (else returns null) and adds its port to the
// TCP API's server.hello (`http_port`), which is how clients learn that clouds come over HTTP. Call before
// the JsonRpcServer is made from `api_options`. Throws std::runtime_error when the port cannot be bound.
std::unique_ptr<web::WebServer> start_web_console(boost::asio::io_context& io, const DaemonConfig& config,
                                                  const api::MethodTable& methods, api::ServerOptions& api_options);

// Every notification the TCP API broadcasts (job.changed, device.state) goes to the WebSocket clients too.
void forward_notifications(api::JsonRpcServer& server, web::WebServer& web_server);

}  // namespace scancell::daemon
