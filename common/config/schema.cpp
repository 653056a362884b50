#include "common/config/schema.hpp"

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include <fmt/format.h>

namespace livemap::config {

std::filesystem::path ParseContext::resolve(const std::string& p) const {
  std::filesystem::path path(p);
  if (path.is_absolute() || p.empty()) return path;
  return (base_dir() / path).lexically_normal();
}

void ParseContext::error(const YAML::Node& at, const std::string& field, const std::string& message) {
  const YAML::Mark mark = at.Mark();
  if (mark.line >= 0 && !mark.is_null()) {
    errors_.push_back(fmt::format("{}:{}:{}: {}: {}", file_.string(), mark.line + 1, mark.column + 1,
                                  field, message));
  } else {
    error_here(field, message);
  }
}

void ParseContext::error_here(const std::string& field, const std::string& message) {
  errors_.push_back(fmt::format("{}: {}: {}", file_.string(), field, message));
}

std::string format_number(double v) {
  if (std::isfinite(v) && v == std::floor(v) && std::fabs(v) < 1e15) {
    return fmt::format("{}", static_cast<int64_t>(v));
  }
  return fmt::format("{:g}", v);
}

std::string range_text(const std::optional<double>& min, const std::optional<double>& max,
                       bool min_exclusive) {
  if (min && max) return fmt::format("{}{}, {}]", min_exclusive ? "(" : "[", format_number(*min), format_number(*max));
  if (min) return fmt::format("{} {}", min_exclusive ? ">" : "≥", format_number(*min));
  if (max) return fmt::format("≤ {}", format_number(*max));
  return "";
}

std::string describe_value(const YAML::Node& node) {
  switch (node.Type()) {
    case YAML::NodeType::Null: return "nothing";
    case YAML::NodeType::Scalar: return "\"" + node.Scalar() + "\"";
    case YAML::NodeType::Sequence: return "a list of " + std::to_string(node.size());
    case YAML::NodeType::Map: return "a mapping";
    case YAML::NodeType::Undefined: return "nothing";
  }
  return "?";
}

std::optional<double> read_double(const YAML::Node& n, const std::string& path, ParseContext& ctx) {
  if (!n.IsScalar()) {
    ctx.error(n, path, "must be a number, got " + describe_value(n));
    return std::nullopt;
  }
  const std::string& s = n.Scalar();
  double v = 0;
  std::size_t used = 0;
  try {
    v = std::stod(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != s.size()) {
    ctx.error(n, path, "value \"" + s + "\" is not a number");
    return std::nullopt;
  }
  if (!std::isfinite(v)) {
    ctx.error(n, path, "value \"" + s + "\" is not a finite number");
    return std::nullopt;
  }
  return v;
}

std::optional<int64_t> read_integer(const YAML::Node& n, const std::string& path, ParseContext& ctx) {
  if (!n.IsScalar()) {
    ctx.error(n, path, "must be an integer, got " + describe_value(n));
    return std::nullopt;
  }
  const std::string& s = n.Scalar();
  std::size_t used = 0;
  int64_t v = 0;
  try {
    v = std::stoll(s, &used, 10);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != s.size()) {
    ctx.error(n, path, "value \"" + s + "\" is not an integer");
    return std::nullopt;
  }
  return v;
}

std::optional<bool> read_bool(const YAML::Node& n, const std::string& path, ParseContext& ctx) {
  if (n.IsScalar()) {
    const std::string& s = n.Scalar();
    if (s == "true" || s == "True" || s == "yes" || s == "on") return true;
    if (s == "false" || s == "False" || s == "no" || s == "off") return false;
  }
  ctx.error(n, path, "must be true or false, got " + describe_value(n));
  return std::nullopt;
}

std::optional<std::string> read_text(const YAML::Node& n, const std::string& path, ParseContext& ctx) {
  if (!n.IsScalar()) {
    ctx.error(n, path, "must be a string, got " + describe_value(n));
    return std::nullopt;
  }
  return n.Scalar();
}

bool check_range(double v, const NumberOpts& o, const YAML::Node& n, const std::string& path,
                 ParseContext& ctx) {
  const std::string unit = o.unit.empty() ? "" : " " + o.unit;
  if (o.min && (o.min_exclusive ? v <= *o.min : v < *o.min)) {
    ctx.error(n, path, fmt::format("value {} is below the {} {}{}", format_number(v),
                                   o.min_exclusive ? "exclusive minimum" : "minimum",
                                   format_number(*o.min), unit));
    return false;
  }
  if (o.max && v > *o.max) {
    ctx.error(n, path, fmt::format("value {} is above the maximum {}{}", format_number(v),
                                   format_number(*o.max), unit));
    return false;
  }
  return true;
}

std::optional<YAML::Node> load_yaml_file(const std::filesystem::path& file, ParseContext& ctx,
                                         const std::string& field) {
  std::ifstream in(file);
  if (!in) {
    ctx.error_here(field.empty() ? "file" : field, "cannot open \"" + file.string() + "\"");
    return std::nullopt;
  }
  std::stringstream text;
  text << in.rdbuf();
  try {
    return YAML::Load(text.str());
  } catch (const YAML::Exception& e) {
    ctx.error_here(fmt::format("line {} column {}", e.mark.line + 1, e.mark.column + 1),
                 "YAML syntax error: " + e.msg);
    return std::nullopt;
  }
}

Status apply_override(YAML::Node& root, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    return make_error(ErrorCode::kInvalidArgument,
                      "override \"" + assignment + "\" must look like key.path=value");
  }
  const std::string key_path = assignment.substr(0, eq);
  YAML::Node value;
  try {
    value = YAML::Load(assignment.substr(eq + 1));
  } catch (const YAML::Exception& e) {
    return make_error(ErrorCode::kInvalidArgument,
                      "override \"" + assignment + "\": value is not valid YAML: " + e.msg);
  }
  std::vector<std::string> keys;
  std::stringstream ss(key_path);
  for (std::string k; std::getline(ss, k, '.');) {
    if (k.empty()) {
      return make_error(ErrorCode::kInvalidArgument, "override \"" + assignment + "\": empty key");
    }
    keys.push_back(k);
  }
  // yaml-cpp nodes are handles: descend with copies that alias the same tree.
  std::vector<YAML::Node> chain{root};
  for (std::size_t i = 0; i + 1 < keys.size(); ++i) {
    YAML::Node parent = chain.back();
    if (!parent.IsMap() && !parent.IsNull()) {
      return make_error(ErrorCode::kInvalidArgument,
                        "override \"" + assignment + "\": \"" + keys[i] + "\" is not under a mapping");
    }
    YAML::Node next = parent[keys[i]];
    if (next.IsScalar()) {
      // An object given by file path cannot be edited in place.
      return make_error(ErrorCode::kInvalidArgument,
                        "override \"" + assignment + "\": \"" + keys[i] + "\" is a scalar, not a mapping");
    }
    chain.push_back(next);
  }
  chain.back()[keys.back()] = value;
  return ok();
}

namespace {

void collect(const SchemaBase* s, std::vector<const SchemaBase*>& order, std::set<const SchemaBase*>& seen) {
  if (!seen.insert(s).second) return;
  order.push_back(s);
  for (const SchemaBase* c : s->children()) collect(c, order, seen);
}

std::string cell(std::string s) {
  for (std::size_t pos = 0; (pos = s.find('|', pos)) != std::string::npos; pos += 2) s.replace(pos, 1, "\\|");
  return s;
}

}  // namespace

std::string reference_markdown(const std::vector<const SchemaBase*>& roots, const std::string& title) {
  std::vector<const SchemaBase*> order;
  std::set<const SchemaBase*> seen;
  for (const SchemaBase* r : roots) collect(r, order, seen);
  std::string out = "# " + title + "\n\n";
  out += "Generated by `livemap-config reference` from the schema in `common/config/`; do not edit by hand.\n";
  out += "Relative paths are resolved against the directory of the file that holds them. A field whose\n";
  out += "type is `object` takes an inline mapping or the path of a YAML file holding that object.\n";
  out += "Unknown keys are errors.\n";
  for (const SchemaBase* s : order) {
    out += "\n## `" + s->name() + "`\n\n" + s->description() + "\n\n";
    out += "| key | type | unit | default | range | description |\n|---|---|---|---|---|---|\n";
    for (const FieldDoc& d : s->docs()) {
      std::string type = d.nested.empty() ? d.type : d.type + " `" + d.nested + "`";
      out += fmt::format("| `{}` | {} | {} | {} | {} | {} |\n", d.key, cell(type), cell(d.unit),
                         d.required ? "**required**" : cell(d.default_text), cell(d.range),
                         cell(d.description));
    }
  }
  return out;
}

}  // namespace livemap::config
