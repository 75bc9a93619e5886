// 3-vectors as (N, 3) datasets of result.h5, optionally scaled (the input-unit copies).
#pragma once

#include "engine/vec3.hpp"
#include "server/h5/h5_file.hpp"

#include <string>
#include <vector>

namespace dem::server {

inline void write_rows3(H5File& f, const std::string& path, const std::vector<engine::Vec3>& v,
                        double scale = 1.0) {
    std::vector<double> flat;
    flat.reserve(3 * v.size());
    for (const engine::Vec3& x : v) {
        flat.push_back(x.x * scale);
        flat.push_back(x.y * scale);
        flat.push_back(x.z * scale);
    }
    f.write_rows(path, flat.data(), v.size(), 3);
}

} // namespace dem::server
