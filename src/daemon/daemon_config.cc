#include "daemon/daemon_config.h"

#include "base/bounded_json.h"

#include <fstream>
#include <limits>
#include <set>
#include <sstream>
#include <stdexcept>

namespace scancell::daemon {
namespace {

using Json = nlohmann::json;

// Reads the keys of one JSON object, checking types and collecting the keys it did not know.
class ObjectReader {
 public:
  ObjectReader(const Json& object, std::string path, std::vector<std::string>& warnings)
      : object_(object), path_(std::move(path)), warnings_(warnings) {
    if (!object_.is_object()) throw std::invalid_argument(where() + " must be a JSON object");
  }
  ~ObjectReader() = default;

  void string(const char* key, std::string& out) {
    if (const Json* value = find(key)) {
      if (!value->is_string()) throw std::invalid_argument(where(key) + " must be a string");
      out = value->get<std::string>();
    }
  }

  void boolean(const char* key, bool& out) {
    if (const Json* value = find(key)) {
      if (!value->is_boolean()) throw std::invalid_argument(where(key) + " must be true or false");
      out = value->get<bool>();
    }
  }

  void string_list(const char* key, std::vector<std::string>& out) {
    if (const Json* value = find(key)) {
      if (!value->is_array()) throw std::invalid_argument(where(key) + " must be an array of strings");
      out.clear();
      for (const Json& item : *value) {
        if (!item.is_string() || item.get<std::string>().empty()) {
          throw std::invalid_argument(where(key) + " must hold non-empty strings");
        }
        out.push_back(item.get<std::string>());
      }
    }
  }

  template <typename Unsigned>
  void unsigned_integer(const char* key, Unsigned& out, std::uint64_t min, std::uint64_t max) {
    if (const Json* value = find(key)) {
      if (!value->is_number_integer() || (value->is_number_integer() && !value->is_number_unsigned() &&
                                          value->get<std::int64_t>() < 0)) {
        throw std::invalid_argument(where(key) + " must be a non-negative integer");
      }
      const std::uint64_t number = value->get<std::uint64_t>();
      if (number < min || number > max) {
        throw std::invalid_argument(where(key) + " = " + std::to_string(number) + " is outside [" +
                                    std::to_string(min) + ", " + std::to_string(max) + "]");
      }
      out = static_cast<Unsigned>(number);
    }
  }

  const Json* object(const char* key) {
    const Json* value = find(key);
    if (value && !value->is_object()) throw std::invalid_argument(where(key) + " must be a JSON object");
    return value;
  }

  std::string where(const std::string& key = {}) const {
    if (key.empty()) return path_.empty() ? "the config" : "'" + path_ + "'";
    return "'" + (path_.empty() ? key : path_ + "." + key) + "'";
  }

  void warn_unknown() const {
    for (const auto& [key, value] : object_.items()) {
      if (!known_.count(key)) warnings_.push_back("unknown config key " + where(key) + " ignored");
    }
  }

  std::string child_path(const char* key) const { return path_.empty() ? key : path_ + "." + key; }
  std::vector<std::string>& warnings() { return warnings_; }

 private:
  const Json* find(const char* key) {
    known_.insert(key);
    const auto it = object_.find(key);
    return it == object_.end() ? nullptr : &*it;
  }

  const Json& object_;
  std::string path_;
  std::vector<std::string>& warnings_;
  std::set<std::string> known_;
};

void read_device(ObjectReader& parent, const char* key, const std::vector<std::string>& drivers, DeviceConfig& out) {
  const Json* section = parent.object(key);
  if (!section) return;
  ObjectReader reader(*section, parent.child_path(key), parent.warnings());
  reader.string("driver", out.driver);
  bool known = false;
  for (const auto& driver : drivers) known = known || driver == out.driver;
  if (!known) {
    std::string list;
    for (const auto& driver : drivers) list += (list.empty() ? "" : ", ") + driver;
    throw std::invalid_argument(reader.where("driver") + " = \"" + out.driver + "\" is not one of: " + list);
  }
  // Everything else belongs to the driver, which checks it when it is created.
  out.settings = *section;
  out.settings.erase("driver");
}

}  // namespace

LoadedConfig parse_daemon_config(const Json& document) {
  LoadedConfig loaded;
  DaemonConfig& config = loaded.config;
  ObjectReader root(document, "", loaded.warnings);
  if (const Json* api = root.object("api")) {
    ObjectReader reader(*api, "api", loaded.warnings);
    reader.string("host", config.api.host);
    if (config.api.host.empty()) throw std::invalid_argument("'api.host' must not be empty");
    reader.unsigned_integer("port", config.api.port, 0, 65535);
    reader.unsigned_integer("max_line_bytes", config.api.max_line_bytes, 1024, 1u << 30);
    reader.unsigned_integer("max_queued_bytes", config.api.max_queued_bytes, 1024, std::uint64_t{1} << 34);
    reader.unsigned_integer("max_clients", config.api.max_clients, 1, 100000);
    reader.unsigned_integer("max_batch_entries", config.api.max_batch_entries, 1, 10000);
    reader.unsigned_integer("max_json_depth", config.api.max_json_depth, 2, 512);
    reader.unsigned_integer("idle_timeout_s", config.api.idle_timeout_s, 1, 86400);
    reader.string("token_file", config.api.token_file);
    if (config.api.max_queued_bytes < config.api.max_line_bytes) {
      throw std::invalid_argument("'api.max_queued_bytes' must be at least 'api.max_line_bytes'");
    }
    reader.warn_unknown();
  }
  if (const Json* web = root.object("web")) {
    ObjectReader reader(*web, "web", loaded.warnings);
    config.web.enabled = true;
    reader.boolean("enabled", config.web.enabled);
    reader.string("host", config.web.host);
    if (config.web.host.empty()) throw std::invalid_argument("'web.host' must not be empty");
    reader.unsigned_integer("port", config.web.port, 0, 65535);
    reader.string_list("allowed_hosts", config.web.allowed_hosts);
    reader.unsigned_integer("max_header_bytes", config.web.max_header_bytes, 512, 1u << 20);
    reader.unsigned_integer("max_connections", config.web.max_connections, 1, 100000);
    reader.string("console_directory", config.web.console_directory);
    reader.warn_unknown();
  }
  root.string("state_directory", config.state_directory);
  if (config.state_directory.empty()) throw std::invalid_argument("'state_directory' must not be empty");
  root.string("log_level", config.log_level);
  static const std::set<std::string> levels = {"trace", "debug", "info", "warn", "error", "critical", "off"};
  if (!levels.count(config.log_level)) {
    throw std::invalid_argument("'log_level' = \"" + config.log_level +
                                "\" is not one of trace, debug, info, warn, error, critical, off");
  }
  if (const Json* cell = root.object("cell")) {
    if (cell->contains("name")) {
      if (!(*cell)["name"].is_string()) throw std::invalid_argument("'cell.name' must be a string");
      config.cell_name = (*cell)["name"].get<std::string>();
    }
    // The rest describes the cell for the jobs, which check it (jobs::parse_cell_setup).
    config.cell = *cell;
  }
  if (const Json* devices = root.object("devices")) {
    ObjectReader reader(*devices, "devices", loaded.warnings);
    read_device(reader, "camera", {"none", "simulated", "aravis"}, config.camera);
    read_device(reader, "robot", {"none", "simulated", "abb"}, config.robot);
    read_device(reader, "turntable", {"none", "simulated", "modbus"}, config.turntable);
    read_device(reader, "stage", {"none", "simulated", "modbus"}, config.stage);
    reader.warn_unknown();
  }
  if (const Json* safety = root.object("safety")) config.safety = *safety;
  root.warn_unknown();
  return loaded;
}

LoadedConfig load_daemon_config(const std::string& path) {
  std::ifstream file(path);
  if (!file) throw std::invalid_argument("cannot open config file " + path);
  file.close();
  Json document;
  try {
    document = base::read_json_file(path, base::kApiJsonLimits);
  } catch (const base::JsonInputError& error) {
    throw std::invalid_argument("config file " + std::string(error.what()));
  }
  try {
    return parse_daemon_config(document);
  } catch (const std::invalid_argument& error) {
    throw std::invalid_argument("config file " + path + ": " + error.what());
  }
}

nlohmann::json to_json(const DaemonConfig& config) {
  auto device = [](const DeviceConfig& d) {
    Json out = d.settings;
    out["driver"] = d.driver;
    return out;
  };
  return Json{{"api",
               {{"host", config.api.host},
                {"port", config.api.port},
                {"max_line_bytes", config.api.max_line_bytes},
                {"max_queued_bytes", config.api.max_queued_bytes},
                {"max_clients", config.api.max_clients},
                {"max_batch_entries", config.api.max_batch_entries},
                {"max_json_depth", config.api.max_json_depth},
                {"idle_timeout_s", config.api.idle_timeout_s},
                {"token_file", config.api.token_file}}},
              {"web",
               {{"enabled", config.web.enabled},
                {"host", config.web.host},
                {"port", config.web.port},
                {"allowed_hosts", config.web.allowed_hosts},
                {"max_header_bytes", config.web.max_header_bytes},
                {"max_connections", config.web.max_connections},
                {"console_directory", config.web.console_directory}}},
              {"state_directory", config.state_directory},
              {"log_level", config.log_level},
              {"cell", [&] {
                 Json cell = config.cell;
                 cell["name"] = config.cell_name;
                 return cell;
               }()},
              {"safety", config.safety},
              {"devices",
               {{"camera", device(config.camera)},
                {"robot", device(config.robot)},
                {"turntable", device(config.turntable)},
                {"stage", device(config.stage)}}}};
}

}  // namespace scancell::daemon
