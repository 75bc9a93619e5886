// Are the machine's first two CPUs independent cores? Runs the same small streaming loop (an
// array that fits in a core's L2) on CPU 0 alone, on CPU 1 alone, then on both at once in two
// processes, and prints the time per pass of each. Two SMT siblings of one physical core (as
// cloud "2 vCPU" machines often are) slow each other down when both run; two cores do not. This
// decides what a 2-thread speed-up can be on the machine, for any code.
//
// Then the time a cache line takes from one CPU to the other: two threads pinned to CPUs 0 and 1
// pass one atomic counter back and forth. Cores that share a cache pass it in tens of
// nanoseconds; on the 2-vCPU machines here it has been 50 ns one way on some days and 250 ns on
// others (the host places the vCPUs), and every line a program's two threads both write costs
// that much, so its 2-thread efficiency varies with it.
#include <pthread.h>
#include <sched.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string_view>
#include <thread>
#include <vector>

namespace {

bool pin_this_thread(int cpu) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cpu, &set);
    return pthread_setaffinity_np(pthread_self(), sizeof set, &set) == 0;
}

// Microseconds per pass of the loop, pinned to `cpu`. Scalar on purpose: one instruction stream
// that leaves most of a core idle, as most codes do.
__attribute__((optimize("no-tree-vectorize"))) double pass_time(int cpu) {
    if (!pin_this_thread(cpu))
        return -1;
    std::vector<double> a(40000, 1.0); // 320 KB
    constexpr int reps = 20000;
    const auto t0 = std::chrono::steady_clock::now();
    for (int r = 0; r < reps; ++r)
        for (double& x : a)
            x = x * 1.0000001 + 1e-9;
    const auto t1 = std::chrono::steady_clock::now();
    volatile double sink = a[7];
    (void)sink;
    return std::chrono::duration<double>(t1 - t0).count() / reps * 1e6;
}

// Runs pass_time(cpu) in a child process; the result comes back through a pipe.
pid_t start(int cpu, int fd[2]) {
    if (pipe(fd) != 0)
        std::exit(1);
    const pid_t pid = fork();
    if (pid == 0) {
        const double t = pass_time(cpu);
        if (write(fd[1], &t, sizeof t) != sizeof t)
            _exit(1);
        _exit(0);
    }
    return pid;
}

double finish(pid_t pid, int fd[2]) {
    double t = -1;
    if (read(fd[0], &t, sizeof t) != sizeof t)
        t = -1;
    waitpid(pid, nullptr, 0);
    close(fd[0]);
    close(fd[1]);
    return t;
}

// Nanoseconds a cache line takes from CPU 0 to CPU 1 or back: half a round trip of one atomic
// counter that each thread increments when it sees the other's value. Best of three rounds.
double line_transfer_ns() {
    constexpr int trips = 100000;
    double best = -1;
    for (int round = 0; round < 3; ++round) {
        std::atomic<int> counter{0};
        bool pinned = true;
        std::thread other([&] {
            pinned = pin_this_thread(1) && pinned;
            for (int i = 0; i < trips; ++i) {
                while (counter.load(std::memory_order_acquire) != 2 * i + 1) {
                }
                counter.store(2 * i + 2, std::memory_order_release);
            }
        });
        pinned = pin_this_thread(0) && pinned;
        const auto t0 = std::chrono::steady_clock::now();
        for (int i = 0; i < trips; ++i) {
            counter.store(2 * i + 1, std::memory_order_release);
            while (counter.load(std::memory_order_acquire) != 2 * i + 2) {
            }
        }
        const auto t1 = std::chrono::steady_clock::now();
        other.join();
        if (!pinned)
            return -1;
        const double ns = std::chrono::duration<double, std::nano>(t1 - t0).count() / trips / 2;
        best = best < 0 ? ns : std::min(best, ns);
    }
    return best;
}

} // namespace

int main(int argc, char** argv) {
    if (sysconf(_SC_NPROCESSORS_ONLN) < 2) {
        std::printf("core probe: one CPU only\n");
        return 0;
    }
    if (argc > 1 && std::string_view(argv[1]) == "--line") { // the transfer time only, in ns
        std::printf("%.0f\n", line_transfer_ns());
        return 0;
    }
    // Three rounds: the speed of a virtual CPU can change from one second to the next.
    std::printf(
        "core probe, us per pass of a 320 KB loop (alone on CPU 0 | alone on CPU 1 | both at "
        "once):");
    double alone = 0, both = 0;
    for (int round = 0; round < 3; ++round) {
        const double alone0 = pass_time(0), alone1 = pass_time(1);
        int fa[2], fb[2];
        const pid_t a = start(0, fa), b = start(1, fb);
        const double both0 = finish(a, fa), both1 = finish(b, fb);
        std::printf(" %.1f | %.1f | %.1f, %.1f;", alone0, alone1, both0, both1);
        alone += alone0 + alone1;
        both += both0 + both1;
    }
    std::printf(" both at once / alone: %.2f (1: independent cores; about 2: one core shared)\n",
                both / alone);
    std::printf("core probe, a cache line from CPU 0 to CPU 1: %.0f ns\n", line_transfer_ns());
    return 0;
}
