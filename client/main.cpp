// dem-client: the command-line client of demd (JSON-RPC over TCP). See docs/service.md; the
// commands are client/commands.cpp's table.
#include "client/commands.hpp"
#include "client/exit_codes.hpp"
#include "client/options.hpp"
#include "client/rpc_client.hpp"
#include "proto/version.hpp"

#include <nlohmann/json.hpp>

#include <iostream>
#include <string>

using nlohmann::json;
using namespace dem::client;

int main(int argc, char** argv) {
    Options o;
    try {
        o = parse_options(argc, argv);
    } catch (const std::exception& e) {
        std::cerr << "dem-client: " << e.what() << "\n" << usage_text();
        return exit_usage;
    }
    if (o.command == "help") {
        std::cout << usage_text();
        return exit_ok;
    }
    if (o.command == "client-version") {
        std::cout << "dem-client " << dem::proto::version() << "\n";
        return exit_ok;
    }
    if (o.command.empty()) {
        std::cerr << usage_text();
        return exit_usage;
    }
    auto fail = [&](int code, const std::string& kind, const std::string& message,
                    const json& details = json::object()) {
        if (o.json_output)
            std::cout << json{{"error",
                               {{"code", kind}, {"message", message}, {"details", details}}}}
                             .dump()
                      << std::endl;
        std::cerr << "dem-client: " << message << "\n";
        return code;
    };
    try {
        RpcClient rpc(parse_server(o.server), o.token);
        const Command* command = find_command(o.command);
        if (!command)
            throw UsageError("unknown command '" + o.command + "'");
        Session session{o, rpc};
        return command->run(session);
    } catch (const UsageError& e) {
        std::cerr << "dem-client: " << e.what() << "\n" << usage_text();
        return exit_usage;
    } catch (const RemoteError& e) {
        return fail(exit_for(e), e.code, e.message, e.details);
    } catch (const ConnectionError& e) {
        return fail(exit_connection, "connection", e.what());
    } catch (const std::invalid_argument& e) {
        std::cerr << "dem-client: " << e.what() << "\n";
        return exit_usage;
    } catch (const std::exception& e) {
        return fail(exit_error, "error", e.what());
    }
}
