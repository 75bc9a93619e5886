// dem-client's command table (client/commands.hpp): the commands docs/service.md lists are the
// table's, with the same arguments, and --help shows each one.
#include "client/commands.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>

namespace {

using dem::client::Command;

// docs/service.md's "## dem-client" list: each `name synopsis` of its first column, by name.
std::map<std::string, std::string> documented_commands() {
    std::ifstream f(std::string(DEM_SOURCE_DIR) + "/docs/service.md");
    std::map<std::string, std::string> found;
    bool inside = false;
    for (std::string line; std::getline(f, line);) {
        if (line == "## dem-client")
            inside = true;
        else if (line.rfind("#", 0) == 0)
            inside = false;
        if (!inside || line.rfind("| `", 0) != 0)
            continue;
        const std::string first = line.substr(2, line.find(" |", 2) - 2);
        for (std::size_t open = first.find('`'); open != std::string::npos;) {
            const std::size_t close = first.find('`', open + 1);
            const std::string usage = first.substr(open + 1, close - open - 1);
            found[usage.substr(0, usage.find(' '))] = usage;
            open = first.find('`', close + 1);
        }
    }
    return found;
}

std::string usage_of(const Command& c) {
    return c.synopsis.empty() ? std::string(c.name)
                              : std::string(c.name) + " " + std::string(c.synopsis);
}

TEST(ClientCommands, TableIsTheDocumentedList) {
    const auto documented = documented_commands();
    ASSERT_GE(documented.size(), 17u) << "docs/service.md: the dem-client list was not found";
    std::set<std::string> names;
    for (const Command& c : dem::client::commands()) {
        EXPECT_TRUE(names.insert(std::string(c.name)).second) << c.name << " twice";
        EXPECT_NE(c.run, nullptr) << c.name;
        EXPECT_FALSE(c.summary.empty()) << c.name;
        const auto doc = documented.find(std::string(c.name));
        ASSERT_NE(doc, documented.end()) << c.name << " is not in docs/service.md";
        EXPECT_EQ(doc->second, usage_of(c));
    }
    for (const auto& [name, usage] : documented)
        EXPECT_TRUE(names.count(name)) << usage << ": in docs/service.md, not in the table";
}

TEST(ClientCommands, LookupByName) {
    for (const Command& c : dem::client::commands())
        EXPECT_EQ(dem::client::find_command(c.name), &c);
    EXPECT_EQ(dem::client::find_command("frobnicate"), nullptr);
    EXPECT_EQ(dem::client::find_command(""), nullptr);
    EXPECT_EQ(dem::client::find_command("help"), nullptr); // --help is an option, not a row
}

TEST(ClientCommands, HelpShowsEveryCommand) {
    const std::string help = dem::client::usage_text();
    EXPECT_EQ(help.rfind("usage: dem-client ", 0), 0u) << help;
    for (const Command& c : dem::client::commands()) {
        const std::string row = "\n  " + usage_of(c);
        const std::size_t at = help.find(row);
        ASSERT_NE(at, std::string::npos) << c.name << " is not in --help:\n" << help;
        EXPECT_TRUE(help[at + row.size()] == ' ' || help[at + row.size()] == '\n') << c.name;
    }
    // The rows are wrapped at 92 columns (the options and exit codes after them are fixed text).
    std::istringstream lines(help.substr(0, help.find("\nOptions:")));
    for (std::string line; std::getline(lines, line);)
        EXPECT_LE(line.size(), 92u) << line;
}

} // namespace
