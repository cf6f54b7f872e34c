#include "lapose/util/config.h"

#include <fstream>
#include <opencv2/core.hpp>
#include <sstream>

#include "lapose/util/error.h"

namespace lapose {
namespace {

Json FromFileNode(const cv::FileNode& node) {
  if (node.isMap()) {
    Json out = Json::object();
    for (auto it = node.begin(); it != node.end(); ++it) {
      out[(*it).name()] = FromFileNode(*it);
    }
    return out;
  }
  if (node.isSeq()) {
    Json out = Json::array();
    for (auto it = node.begin(); it != node.end(); ++it) out.push_back(FromFileNode(*it));
    return out;
  }
  if (node.isInt()) return static_cast<int>(node);
  if (node.isReal()) return static_cast<double>(node);
  if (node.isString()) {
    // cv::FileStorage has no boolean type: YAML true/false arrive as strings.
    const std::string s = node.string();
    if (s == "true" || s == "True") return true;
    if (s == "false" || s == "False") return false;
    return s;
  }
  return nullptr;
}

std::string Scalar(const Json& j) {
  if (j.is_string()) {
    // Quote always: keeps "1" a string and survives ':' and '#'.
    return j.dump();
  }
  if (j.is_null()) return "null";
  return j.dump();
}

void Emit(const Json& j, int indent, std::ostringstream& os) {
  const std::string pad(indent, ' ');
  for (auto it = j.begin(); it != j.end(); ++it) {
    const Json& v = it.value();
    if (v.is_object() && !v.empty()) {
      os << pad << it.key() << ":\n";
      Emit(v, indent + 2, os);
    } else if (v.is_array()) {
      bool flat = true;
      for (const auto& e : v) flat = flat && !e.is_object() && !e.is_array();
      if (flat) {
        os << pad << it.key() << ": [";
        for (size_t i = 0; i < v.size(); ++i) os << (i ? ", " : "") << Scalar(v[i]);
        os << "]\n";
      } else {
        os << pad << it.key() << ":\n";
        for (const auto& e : v) {
          if (e.is_object()) {
            // "- " followed by the first key, the rest indented under it.
            std::ostringstream inner;
            Emit(e, indent + 4, inner);
            std::string s = inner.str();
            s.replace(0, indent + 4, pad + "  - ");
            os << s;
          } else {
            os << pad << "  - " << e.dump() << "\n";
          }
        }
      }
    } else if (v.is_object()) {
      os << pad << it.key() << ": {}\n";
    } else {
      os << pad << it.key() << ": " << Scalar(v) << "\n";
    }
  }
}

}  // namespace

Json LoadConfigFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError("cannot open config file '" + path + "': check the path and permissions");
  std::stringstream ss;
  ss << in.rdbuf();
  std::string text = ss.str();
  const size_t first = text.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) throw InputError("config file '" + path + "' is empty");
  if (text[first] == '{') {
    try {
      return Json::parse(text);
    } catch (const nlohmann::json::parse_error& e) {
      throw InputError("config file '" + path + "' is not valid JSON: " + e.what());
    }
  }
  // OpenCV's YAML reader insists on its "%YAML:1.0" directive; plain YAML files
  // written by people rarely carry it.
  if (text.rfind("%YAML", 0) != 0) text = "%YAML:1.0\n" + text;
  try {
    cv::FileStorage fs(text, cv::FileStorage::READ | cv::FileStorage::MEMORY | cv::FileStorage::FORMAT_YAML);
    if (!fs.isOpened()) throw InputError("config file '" + path + "' could not be parsed as YAML");
    return FromFileNode(fs.root());
  } catch (const cv::Exception& e) {
    throw InputError("config file '" + path + "' is not valid YAML: " + e.err);
  }
}

std::string ToYaml(const Json& j) {
  std::ostringstream os;
  Emit(j, 0, os);
  return os.str();
}

JsonFields::JsonFields(const Json& j, std::string where) : j_(j), where_(std::move(where)) {
  if (!j_.is_object()) throw InputError(where_ + ": expected a mapping of keys to values, got " + j_.dump());
}

void JsonFields::Finish() const {
  std::string unknown;
  for (auto it = j_.begin(); it != j_.end(); ++it) {
    if (!seen_.count(it.key())) unknown += (unknown.empty() ? "'" : ", '") + it.key() + "'";
  }
  if (!unknown.empty()) {
    std::string known;
    for (const auto& k : seen_) known += (known.empty() ? "" : ", ") + k;
    throw InputError(where_ + ": unknown key(s) " + unknown + "; known keys are: " + known);
  }
}

void JsonFields::Fail(const char* key, const Json& value) const {
  throw InputError(where_ + "." + key + ": value " + value.dump() + " has the wrong type");
}

}  // namespace lapose
