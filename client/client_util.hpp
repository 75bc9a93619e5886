// Small helpers of dem-client (kept here: the client depends on proto only, not on demd).
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <string_view>

namespace dem::client {

std::optional<std::string> base64_decode(std::string_view text);

class Sha256 {
public:
    Sha256();
    ~Sha256();
    Sha256(const Sha256&) = delete;
    Sha256& operator=(const Sha256&) = delete;
    void update(std::string_view data);
    std::string hex(); // finishes the digest

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

std::string random_key(); // 32 hex digits from the kernel's random source

} // namespace dem::client
