#include "gonio/sim/material_config.h"

#include <filesystem>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include "gonio/sim/merl.h"

namespace gonio::sim {

namespace {
using base::config::Table;
constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kBig = 1e6;  // the reading's range; each model checks its own
constexpr const char* kForms = "clay, paint, metal, mixed, patches, [rho_d, c_xy, c_z, N] or a material table";

enum class Model { lafortune, ggx, merl, mixed, patches };
constexpr std::pair<Model, std::string_view> kModelNames[] = {{Model::lafortune, "lafortune"},
                                                              {Model::ggx, "ggx"},
                                                              {Model::merl, "merl"},
                                                              {Model::mixed, "mixed"},
                                                              {Model::patches, "patches"}};
constexpr const auto& enum_names(Model) {
  return kModelNames;
}

// One number or three (red, green, blue).
Rgb channels(Table& t, const std::string& key, Rgb fallback, bool required = false) {
  const toml::node* n = t.find(key);
  if (!n) {
    if (required) t.fail(nullptr, key, "missing");
    return fallback;
  }
  if (n->is_number()) {
    const double v = t.number(key, 0, -kBig, kBig);
    return {v, v, v};
  }
  const std::vector<double> v = t.numbers(key, {}, -kBig, kBig);
  if (v.size() == 1) return {v[0], v[0], v[0]};
  if (v.size() != 3) t.fail(n, key, "takes one number or three (red, green, blue)");
  return {v[0], v[1], v[2]};
}

// Runs `make`, turning what a model refuses into a message naming `key` of `t`.
template <class F>
auto checked(Table& t, const toml::node* at, const std::string& key, F make) {
  try {
    return make();
  } catch (const std::invalid_argument& e) {
    t.fail(at, key, e.what());
  }
}

std::shared_ptr<const Brdf> read_lafortune(Table& m) {
  const Rgb diffuse = channels(m, "diffuse", {0, 0, 0});
  std::vector<LafortuneLobe> lobes;
  if (const toml::node* l = m.find("lobes")) {
    if (!l->is_array()) m.fail(l, "lobes", "must be an array of tables");
    const toml::array& all = *l->as_array();
    for (std::size_t i = 0; i < all.size(); ++i) {
      const std::string name = "lobes[" + std::to_string(i) + "]";
      if (!all[i].is_table()) m.fail(&all[i], name, "must be a table { cx, cy, cz, n }");
      Table lobe(*all[i].as_table(), m.path(name), m.file());
      lobes.push_back({channels(lobe, "cx", {}, true), channels(lobe, "cy", {}, true), channels(lobe, "cz", {}, true),
                       channels(lobe, "n", {}, true)});
      lobe.no_unknown_keys();
    }
  }
  return std::make_shared<const LafortuneBrdf>(diffuse, std::move(lobes));
}

std::shared_ptr<const Brdf> read_ggx(Table& m) {
  Microfacet f;
  const toml::node* r = m.find("roughness");
  if (!r) m.fail(nullptr, "roughness", "missing");
  if (r->is_number()) {
    f.alpha_x = f.alpha_y = m.number("roughness", 0, -kBig, kBig);
  } else {
    const std::vector<double> v = m.numbers("roughness", {}, -kBig, kBig);
    if (v.size() != 2) m.fail(r, "roughness", "takes one number or two (along the tangent, across it)");
    f.alpha_x = v[0];
    f.alpha_y = v[1];
  }
  f.conductor = m.has("eta") || m.has("k");
  if (f.conductor && m.has("ior")) m.fail(m.find("ior"), "ior", "is a dielectric's; a conductor (eta, k) has none");
  if (f.conductor) {
    f.eta = channels(m, "eta", {}, true);
    f.k = channels(m, "k", {}, true);
  } else {
    f.ior = m.number("ior", f.ior, -kBig, kBig);
  }
  f.base = m.choice("base", f.base);
  f.albedo = channels(m, "albedo", f.albedo);
  if (m.has("sigma_deg") && f.base != Microfacet::Base::oren_nayar)
    m.fail(m.find("sigma_deg"), "sigma_deg", "is Oren-Nayar's: it needs base = \"oren-nayar\"");
  f.sigma = m.number("sigma_deg", 0, -kBig, kBig) * kDeg;
  return std::make_shared<const MicrofacetBrdf>(f);
}

std::shared_ptr<const Brdf> read_merl(Table& m) {
  const toml::node* n = m.find("file");
  std::filesystem::path file = m.text("file", "", true);
  if (file.is_relative()) file = std::filesystem::path(m.file()).parent_path() / file;
  const auto lookup = m.choice("lookup", MerlTable::Lookup::trilinear);
  try {
    return std::make_shared<const TabulatedBrdf>(std::make_shared<const MerlTable>(MerlTable::read(file)), lookup);
  } catch (const std::runtime_error& e) {
    m.fail(n, "file", e.what());
  }
}

// A region's BRDF: a bundled name, four numbers, or a table of one model.
std::shared_ptr<const Brdf> read_brdf(Table& t, const toml::node& n, const std::string& key, Model* model = nullptr) {
  if (n.is_string()) {
    const std::string name = *n.value<std::string>();
    for (const auto& b : bundled_materials())
      if (b.name == name) return LafortuneBrdf::one_lobe(b.beta[0], b.beta[1], b.beta[2], b.beta[3]);
    t.fail(&n, key, "'" + base::visible(name) + "' is not " + kForms);
  }
  if (n.is_array()) {
    std::vector<double> v;
    for (const auto& e : *n.as_array()) {
      if (!e.is_number()) t.fail(&e, key, "must be an array of numbers");
      v.push_back(*e.value<double>());
    }
    if (v.size() != 4) t.fail(&n, key, "takes rho_d, c_xy, c_z, N");
    return checked(t, &n, key, [&] { return one_lobe_material(v); });
  }
  if (!n.is_table()) t.fail(&n, key, std::string("must be ") + kForms);
  Table m(*n.as_table(), t.path(key), t.file());
  const Model kind = m.choice("model", Model::lafortune);
  if (model) *model = kind;
  // What a model refuses of its numbers is named as the material's.
  const std::shared_ptr<const Brdf> brdf = checked(t, &n, key, [&]() -> std::shared_ptr<const Brdf> {
    switch (kind) {
      case Model::lafortune:
        return read_lafortune(m);
      case Model::ggx:
        return read_ggx(m);
      case Model::merl:
        return read_merl(m);
      case Model::mixed:
      case Model::patches:
        break;
    }
    m.fail(m.find("model"), "model", "a region's material is one model, not mixed or patches");
  });
  m.no_unknown_keys();
  return brdf;
}

// The material `n`, the value of `key` of `t` (for messages).
std::shared_ptr<const SceneMaterial> read_material_node(Table& t, const toml::node* n, const std::string& key,
                                                        std::uint64_t seed) {
  if (n->is_string()) {
    const std::string name = *n->value<std::string>();
    if (name == "mixed" || name == "patches")
      return std::make_shared<const SceneMaterial>(SceneMaterial::named(name, seed));
  }
  if (n->is_table()) {
    Table m(*n->as_table(), t.path(key), t.file());
    const Model kind = m.choice("model", Model::lafortune);
    if (kind == Model::mixed) {
      const toml::node* above = m.find("above");
      const toml::node* below = m.find("below");
      if (!above) m.fail(nullptr, "above", "missing");
      if (!below) m.fail(nullptr, "below", "missing");
      auto material = SceneMaterial::mixed(read_brdf(m, *above, "above"), read_brdf(m, *below, "below"), "mixed");
      m.no_unknown_keys();
      return std::make_shared<const SceneMaterial>(std::move(material));
    }
    if (kind == Model::patches) {
      const toml::node* all = m.find("materials");
      if (!all || !all->is_array() || all->as_array()->empty())
        m.fail(all, "materials", "must be an array of one material or more");
      std::vector<std::shared_ptr<const Brdf>> brdfs;
      for (std::size_t i = 0; i < all->as_array()->size(); ++i)
        brdfs.push_back(read_brdf(m, (*all->as_array())[i], "materials[" + std::to_string(i) + "]"));
      m.no_unknown_keys();
      return std::make_shared<const SceneMaterial>(SceneMaterial::patches(std::move(brdfs), seed, "patches"));
    }
  }
  Model model = Model::lafortune;
  auto brdf = read_brdf(t, *n, key, &model);
  std::string description;
  if (n->is_array()) {
    std::ostringstream d;
    const auto b = *brdf->one_lobe();
    d << "[" << b[0] << ", " << b[1] << ", " << b[2] << ", " << b[3] << "]";
    description = d.str();
  } else {
    description = n->is_string() ? *n->value<std::string>() : std::string(base::enum_name(model));
  }
  return std::make_shared<const SceneMaterial>(SceneMaterial::uniform(std::move(brdf), description));
}
}  // namespace

std::shared_ptr<const SceneMaterial> read_material(Table& t, const std::string& key, std::uint64_t seed) {
  const toml::node* n = t.find(key);
  if (!n) return std::make_shared<const SceneMaterial>(SceneMaterial::named("mixed", seed));
  return read_material_node(t, n, key, seed);
}

std::shared_ptr<const SceneMaterial> material_from_spec(const std::string& spec, std::uint64_t seed) {
  // Four numbers, comma-separated.
  if (spec.find(',') != std::string::npos) {
    std::vector<double> v;
    std::istringstream in(spec);
    std::string word;
    while (std::getline(in, word, ',')) {
      std::size_t used = 0;
      double x = 0;
      try {
        x = std::stod(word, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used == 0 || used != word.size())
        throw base::ConfigError("material '" + base::visible(spec) + "': '" + base::visible(word) +
                                "' is not a number");
      v.push_back(x);
    }
    try {
      return std::make_shared<const SceneMaterial>(SceneMaterial::numbers(v));
    } catch (const std::invalid_argument& e) {
      throw base::ConfigError("material '" + base::visible(spec) + "': " + e.what());
    }
  }
  std::error_code ec;
  if (std::filesystem::is_regular_file(spec, ec)) {
    const toml::table root = base::config::parse(base::config::read_file(spec, "material file"), spec);
    // The file's top-level table is the material, named "material" in messages.
    Table file(root, "", spec);
    return read_material_node(file, &root, "material", seed);
  }
  toml::table holder;
  holder.insert("material", spec);
  Table t(holder, "", "the command line");
  return read_material(t, "material", seed);
}

}  // namespace gonio::sim
