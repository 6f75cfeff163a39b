#pragma once
// Materials as a person writes them: in a rig file's [sim.scene] (or anywhere a material is a
// configuration value) and on a command line.
//   "clay" | "paint" | "metal" | "mixed" | "patches"
//   [rho_d, c_xy, c_z, N]
//   { model = "lafortune", diffuse = C, lobes = [{ cx = C, cy = C, cz = C, n = C }, ...] }
//   { model = "ggx", roughness = R | [Rx, Ry], ior = 1.5 | eta = C, k = C,
//     base = "lambert" | "oren-nayar", albedo = C, sigma_deg = S }
//   { model = "merl", file = "x.binary", lookup = "trilinear" | "nearest" }
//   { model = "mixed", above = M, below = M }
//   { model = "patches", materials = [M, ...] }
// A C is one number or three (red, green, blue); an M any form but mixed and patches; a file is
// relative to the configuration file's folder; `model` is "lafortune" where it is left out.

#include <cstdint>
#include <memory>
#include <string>

#include "gonio/base/config_table.h"
#include "gonio/sim/materials.h"

namespace gonio::sim {

// The material at `key` of `table` (its default: "mixed"). `seed` draws patches. Throws
// base::ConfigError naming the file, line and key.
std::shared_ptr<const SceneMaterial> read_material(base::config::Table& table, const std::string& key,
                                                   std::uint64_t seed);

// The same from a command line's word: a name, four numbers "rho_d,c_xy,c_z,N", or a TOML file
// whose top-level table is a material table. Throws base::ConfigError.
std::shared_ptr<const SceneMaterial> material_from_spec(const std::string& spec, std::uint64_t seed = 1);

}  // namespace gonio::sim
