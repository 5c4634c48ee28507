// scancelld: the scanning-cell daemon. Loads its config, serves JSON-RPC over TCP, tells systemd when it
// is ready and exits cleanly on SIGTERM.
//
// Devices, jobs and storage arrive with issues 6 and 7: for now cell.status reports each configured
// device as "not_connected", which is the truth.

#include <sys/stat.h>
#include <systemd/sd-daemon.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <string>

#include <boost/asio/io_context.hpp>
#include <boost/asio/signal_set.hpp>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "api/json_rpc.h"
#include "api/json_rpc_server.h"
#include "daemon/daemon_config.h"

namespace {

using scancell::api::Json;

constexpr const char* kVersion = "0.1.0";
constexpr const char* kDefaultConfigPath = "/etc/scancell/scancelld.json";

struct CommandLine {
  std::optional<std::string> config_path;
  std::optional<unsigned> port;
  std::optional<std::string> port_file;
  std::optional<std::string> state_directory;
  std::optional<std::string> log_level;
};

void print_usage(std::ostream& out) {
  out << "usage: scancelld [--config FILE] [--port N] [--port-file FILE] [--state-dir DIR] [--log-level LEVEL]\n"
         "  --config FILE     JSON config (default " << kDefaultConfigPath << "; built-in defaults when absent)\n"
         "  --port N          override api.port (0 = any free port)\n"
         "  --port-file FILE  write the bound port to FILE once listening\n"
         "  --state-dir DIR   override state_directory\n"
         "  --log-level L     override log_level (trace, debug, info, warn, error)\n"
         "  --version         print the version\n";
}

// A hand-written parser: five options do not justify linking Boost.ProgramOptions.
std::optional<CommandLine> parse_command_line(int argc, char** argv, int& exit_code) {
  CommandLine command_line;
  for (int i = 1; i < argc; ++i) {
    const std::string argument = argv[i];
    auto value = [&](const char* name) -> std::optional<std::string> {
      if (i + 1 >= argc) {
        std::cerr << "scancelld: " << name << " needs a value\n";
        return std::nullopt;
      }
      return std::string(argv[++i]);
    };
    std::optional<std::string> text;
    if (argument == "--help" || argument == "-h") {
      print_usage(std::cout);
      exit_code = 0;
      return std::nullopt;
    } else if (argument == "--version") {
      std::cout << "scancelld " << kVersion << "\n";
      exit_code = 0;
      return std::nullopt;
    } else if (argument == "--config" && (text = value("--config"))) {
      command_line.config_path = *text;
    } else if (argument == "--port" && (text = value("--port"))) {
      try {
        std::size_t used = 0;
        const unsigned long port = std::stoul(*text, &used);
        if (used != text->size() || port > 65535) throw std::out_of_range("port");
        command_line.port = static_cast<unsigned>(port);
      } catch (const std::exception&) {
        std::cerr << "scancelld: --port takes a number from 0 to 65535, not '" << *text << "'\n";
        exit_code = 2;
        return std::nullopt;
      }
    } else if (argument == "--port-file" && (text = value("--port-file"))) {
      command_line.port_file = *text;
    } else if (argument == "--state-dir" && (text = value("--state-dir"))) {
      command_line.state_directory = *text;
    } else if (argument == "--log-level" && (text = value("--log-level"))) {
      command_line.log_level = *text;
    } else {
      if (!text && (argument == "--config" || argument == "--port" || argument == "--port-file" ||
                    argument == "--state-dir" || argument == "--log-level")) {
        exit_code = 2;
        return std::nullopt;
      }
      std::cerr << "scancelld: unknown argument '" << argument << "'\n";
      print_usage(std::cerr);
      exit_code = 2;
      return std::nullopt;
    }
  }
  return command_line;
}

// The token for state-changing methods: the first line of api.token_file. A missing file leaves every
// such method refused; a file others can read is used, with a warning.
std::string read_token(const std::string& path) {
  struct stat info {};
  if (::stat(path.c_str(), &info) != 0) {
    spdlog::warn("no token file at {}: methods that move hardware or change state are refused", path);
    return {};
  }
  if ((info.st_mode & 077) != 0) spdlog::warn("token file {} is readable by others: make it mode 0600", path);
  std::ifstream file(path);
  std::string token;
  std::getline(file, token);
  while (!token.empty() && (token.back() == '\r' || token.back() == ' ')) token.pop_back();
  if (token.empty()) spdlog::warn("token file {} is empty: state-changing methods are refused", path);
  return token;
}

Json device_status(const scancell::daemon::DeviceConfig& device) {
  return Json{{"driver", device.driver}, {"state", "not_connected"}};
}

}  // namespace

int main(int argc, char** argv) {
  int exit_code = 0;
  const auto command_line = parse_command_line(argc, argv, exit_code);
  if (!command_line) return exit_code;

  auto logger = spdlog::stderr_color_mt("scancelld");
  spdlog::set_default_logger(logger);

  scancell::daemon::LoadedConfig loaded;
  try {
    if (command_line->config_path) {
      loaded = scancell::daemon::load_daemon_config(*command_line->config_path);
    } else if (std::filesystem::exists(kDefaultConfigPath)) {
      loaded = scancell::daemon::load_daemon_config(kDefaultConfigPath);
    } else {
      loaded = scancell::daemon::parse_daemon_config(Json::object());
      loaded.warnings.push_back(std::string("no config file at ") + kDefaultConfigPath + ": built-in defaults");
    }
    if (command_line->port) loaded.config.api.port = static_cast<std::uint16_t>(*command_line->port);
    if (command_line->state_directory) loaded.config.state_directory = *command_line->state_directory;
    if (command_line->log_level) {
      Json document = scancell::daemon::to_json(loaded.config);
      document["log_level"] = *command_line->log_level;
      loaded.config.log_level = scancell::daemon::parse_daemon_config(document).config.log_level;
    }
  } catch (const std::exception& error) {
    std::cerr << "scancelld: " << error.what() << "\n";
    return 1;
  }
  const scancell::daemon::DaemonConfig& config = loaded.config;
  spdlog::set_level(spdlog::level::from_str(config.log_level));
  for (const auto& warning : loaded.warnings) spdlog::warn("{}", warning);

  boost::asio::io_context io;
  const auto started = std::chrono::steady_clock::now();

  scancell::api::MethodTable methods;
  methods.set_token(read_token(config.api.token_file));
  methods.add("server.ping", [](const Json&, const scancell::api::CallContext&) {
    return Json{{"pong", true}};
  });
  methods.add("cell.status", [&config, started](const Json&, const scancell::api::CallContext&) {
    const double uptime_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    return Json{{"cell", config.cell_name},
                {"state", "idle"},
                {"version", kVersion},
                {"uptime_s", uptime_s},
                {"devices",
                 {{"camera", device_status(config.camera)},
                  {"robot", device_status(config.robot)},
                  {"turntable", device_status(config.turntable)},
                  {"stage", device_status(config.stage)}}}};
  });

  scancell::api::ServerOptions options;
  options.host = config.api.host;
  options.port = config.api.port;
  options.max_line_bytes = config.api.max_line_bytes;
  options.max_queued_bytes = config.api.max_queued_bytes;
  options.max_clients = config.api.max_clients;
  options.hello_params = Json{{"server", "scancelld"}, {"version", kVersion}};

  std::optional<scancell::api::JsonRpcServer> server;
  try {
    server.emplace(io, options, methods);
  } catch (const std::exception& error) {
    spdlog::critical("{}", error.what());
    return 1;
  }
  const std::string listening = "listening on " + config.api.host + ":" + std::to_string(server->port());
  spdlog::info("scancelld {} {}", kVersion, listening);
  if (command_line->port_file) {
    // Written to a temporary name and renamed, so a reader never sees a half-written number.
    const std::string temporary = *command_line->port_file + ".tmp";
    std::ofstream(temporary) << server->port() << "\n";
    std::filesystem::rename(temporary, *command_line->port_file);
  }

  boost::asio::signal_set signals(io, SIGTERM, SIGINT);
  signals.async_wait([&](const boost::system::error_code& error, int signal_number) {
    if (error) return;
    spdlog::info("signal {} received: shutting down", signal_number);
    sd_notify(0, "STOPPING=1");
    server->stop();
    io.stop();
  });

  sd_notifyf(0, "READY=1\nSTATUS=%s", listening.c_str());
  io.run();
  server.reset();
  spdlog::info("scancelld stopped");
  return 0;
}
