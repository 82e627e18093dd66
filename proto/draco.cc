// shellmesh: Draco 1.5.5 behind the C interface of draco.h: header pre-filter, in-process
// decode, sandboxed decode in a forked child (RLIMIT_AS / RLIMIT_CPU, result over a pipe;
// the same child also runs the OBJ, OFF, PLY and STL readers for untrusted bytes) and
// edgebreaker encoding. No Draco type or C++ exception crosses the interface.
extern "C" {
#include "draco.h"
#include "../core/alloc.h"
}
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <atomic>
#include <memory>
#include <new>
#include <string>
#include <vector>
#include <fcntl.h>
#include <poll.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/signalfd.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>
#include "draco/compression/decode.h"
#include "draco/compression/encode.h"
#include "draco/mesh/mesh.h"

namespace {

// Most vertices / faces a stream may claim per byte that follows the header. Measured:
// real meshes stay below 10 faces per byte; a 700x700 flat grid quantised to 1 bit (the
// extreme of regular connectivity with constant positions) reaches 553 faces per byte.
const uint64_t kMaxPerByte = 1024;
const uint64_t kSlack = 256;
const size_t kMiB = 1024 * 1024;

// ---- pre-filter: a bounds-checked reader over the first bytes ----

struct Cursor {
    const unsigned char *p, *end, *base;
    bool ok;
    size_t pos() const { return (size_t)(p - base); }
    size_t rest() const { return (size_t)(end - p); }
    uint8_t u8()
    {
        if (!ok || p >= end) {
            ok = false;
            return 0;
        }
        return *p++;
    }
    // Draco's varint for uint32: LEB128, at most 5 bytes, high bits dropped.
    uint32_t varint()
    {
        uint64_t v = 0;
        for (int i = 0; i < 5; i++) {
            uint8_t b = u8();
            if (!ok)
                return 0;
            v |= (uint64_t)(b & 0x7f) << (7 * i);
            if (!(b & 0x80))
                return (uint32_t)v;
        }
        ok = false;
        return 0;
    }
    void skip(size_t k)
    {
        if (!ok || k > rest())
            ok = false;
        else
            p += k;
    }
};

// Walks one metadata block (entries then sub-blocks) without allocating; depth-limited,
// since Draco's own metadata decoder recurses once per level and sizes a vector from each
// entry's claimed length before reading it.
bool sm__skip_metadata(Cursor &c, int depth)
{
    if (depth > 32)
        return false;
    uint32_t entries = c.varint();
    if (!c.ok || entries > c.rest())
        return false;
    for (uint32_t i = 0; i < entries && c.ok; i++) {
        c.skip(c.u8());              // name
        uint32_t size = c.varint();  // value bytes, must be non-zero
        if (!c.ok || size == 0)
            return false;
        c.skip(size);
    }
    uint32_t subs = c.varint();
    if (!c.ok || subs > c.rest())
        return false;
    for (uint32_t i = 0; i < subs && c.ok; i++) {
        c.skip(c.u8());
        if (!sm__skip_metadata(c, depth + 1))
            return false;
    }
    return c.ok;
}

bool sm__plausible(uint64_t count, size_t rest)
{
    return count <= kMaxPerByte * (uint64_t)rest + kSlack;
}

// ---- decoding into flat arrays ----

enum { SM__CHILD_OK = 0, SM__CHILD_PARSE = 2, SM__CHILD_NOMEM = 3, SM__CHILD_EXCEPTION = 4 };

// Decodes buf into xyz floats (3 per position value) and triangles of position-value
// indices. Returns SM__CHILD_OK or SM__CHILD_PARSE with err set; may throw bad_alloc.
int sm__decode_arrays(const void *buf, size_t n, std::vector<float> &pos,
                      std::vector<uint32_t> &tri, std::string &err)
{
    draco::DecoderBuffer in;
    in.Init(static_cast<const char *>(buf), n);
    draco::Decoder dec;
    auto res = dec.DecodeMeshFromBuffer(&in);
    if (!res.ok()) {
        err = res.status().error_msg_string();
        if (err.empty())
            err = "decoder error";
        return SM__CHILD_PARSE;
    }
    std::unique_ptr<draco::Mesh> mesh = std::move(res).value();
    if (!mesh) {
        err = "decoder returned no mesh";
        return SM__CHILD_PARSE;
    }
    const draco::PointAttribute *pa = mesh->GetNamedAttribute(draco::GeometryAttribute::POSITION);
    if (!pa) {
        err = "mesh has no position attribute";
        return SM__CHILD_PARSE;
    }
    if (pa->num_components() < 3) {
        err = "position attribute has " + std::to_string(pa->num_components()) +
              " components, needs 3";
        return SM__CHILD_PARSE;
    }
    const size_t nv = pa->size();
    const size_t nt = mesh->num_faces();
    const size_t np = mesh->num_points();
    pos.resize(3 * nv);
    for (size_t i = 0; i < nv; i++) {
        float xyz[4] = {0, 0, 0, 0};
        if (!pa->ConvertValue<float>(draco::AttributeValueIndex((uint32_t)i), 3, xyz)) {
            err = "cannot read position value " + std::to_string(i);
            return SM__CHILD_PARSE;
        }
        pos[3 * i] = xyz[0];
        pos[3 * i + 1] = xyz[1];
        pos[3 * i + 2] = xyz[2];
    }
    tri.resize(3 * nt);
    const bool identity = pa->is_mapping_identity();
    const size_t map_size = pa->indices_map_size();
    for (size_t f = 0; f < nt; f++) {
        const draco::Mesh::Face &face = mesh->face(draco::FaceIndex((uint32_t)f));
        for (int k = 0; k < 3; k++) {
            uint32_t pt = face[k].value();
            // Out-of-range points are passed on as an invalid index for sm_repair().
            uint32_t v = UINT32_MAX;
            if (pt < np && (identity || pt < map_size))
                v = pa->mapped_index(draco::PointIndex(pt)).value();
            tri[3 * f + (size_t)k] = v;
        }
    }
    return SM__CHILD_OK;
}

// Checks decoded counts against the limits and the input size.
sm_status sm__check_counts(uint64_t nv, uint64_t nt, size_t n, const sm_read_limits *lim,
                           const char *fmt, sm_report *r)
{
    if (lim && lim->max_vertices && nv > lim->max_vertices) {
        sm_report_error(r, "%s: decoded %llu vertices exceed the max_vertices limit of %zu",
                        fmt, (unsigned long long)nv, lim->max_vertices);
        return SM_ELIMIT;
    }
    if (lim && lim->max_triangles && nt > lim->max_triangles) {
        sm_report_error(r,
                        "%s: decoded %llu triangles exceed the max_triangles limit of %zu",
                        fmt, (unsigned long long)nt, lim->max_triangles);
        return SM_ELIMIT;
    }
    if (nv > UINT32_MAX || nt > UINT32_MAX / 3 || !sm__plausible(nv, n) ||
        !sm__plausible(nt, n)) {
        sm_report_error(r,
                        "%s: decoded %llu vertices and %llu triangles from %zu bytes, more "
                        "than %llu per byte",
                        fmt, (unsigned long long)nv, (unsigned long long)nt, n,
                        (unsigned long long)kMaxPerByte);
        return SM_EPARSE;
    }
    return SM_OK;
}

// Copies one chunk of coordinates into m->v starting at vertex v0; refuses NaN / Inf.
template <typename T>
sm_status sm__store_positions(sm_mesh *m, size_t v0, const T *xyz, size_t count,
                              const char *fmt, sm_report *r)
{
    for (size_t i = 0; i < 3 * count; i++) {
        if (!std::isfinite(xyz[i])) {
            sm_report_error(r, "%s: vertex %zu has a non-finite coordinate", fmt, v0 + i / 3);
            return SM_ENONFINITE;
        }
        m->v[3 * v0 + i] = (double)xyz[i];
    }
    return SM_OK;
}

// The format's name in messages.
const char *sm__format_name(sm_mesh_format f)
{
    switch (f) {
    case SM_MESH_OBJ: return "OBJ";
    case SM_MESH_OFF: return "OFF";
    case SM_MESH_PLY: return "PLY";
    case SM_MESH_STL: return "STL";
    case SM_MESH_DRACO: return "Draco";
    default: return "mesh";
    }
}

// ---- sandbox ----

// Child -> caller: the header, then (code OK) 3 nv doubles and 3 nt uint32 indices, or
// (code PARSE) nv bytes of message; nt is then the reader's sm_status.
struct WireHeader {
    uint32_t magic;   // kWireMagic
    uint32_t code;    // SM__CHILD_*
    uint64_t nv, nt;  // arrays that follow when code == OK; else nv = message length
};
const uint32_t kWireMagic = 0x53444332;   // "SDC2"

// What a child decodes: the format and the reader limits (max_bytes is checked before).
struct Task {
    uint32_t format;   // sm_mesh_format
    uint64_t max_vertices, max_triangles;
};

// Bytes the child held per decoded vertex (Draco: float positions; the readers: double).
uint64_t sm__vertex_bytes(uint32_t format) { return format == SM_MESH_DRACO ? 12 : 24; }

bool sm__write_all(int fd, const void *buf, size_t n)
{
    const char *p = static_cast<const char *>(buf);
    while (n > 0) {
        ssize_t k = write(fd, p, n);
        if (k < 0 && errno == EINTR)
            continue;
        if (k <= 0)
            return false;
        p += k;
        n -= (size_t)k;
    }
    return true;
}

// Runs in the forked child: limits, decode, results down the pipe, _exit. Never returns.
[[noreturn]] void sm__child(int wfd, int max_fd, const struct rlimit *as,
                            const struct rlimit *cpu, const Task &task, const void *buf,
                            size_t n, pid_t parent)
{
    // Never outlive the caller: if the daemon dies (SIGKILL, crash) while this child
    // decodes, the kernel kills the child too, instead of leaving it behind for good (the
    // parent's wall-clock kill then cannot happen). Checked again after arming, in case the
    // parent died in between.
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (getppid() != parent)
        _exit(120);
    static const int sigs[] = {SIGPIPE, SIGXCPU, SIGSEGV, SIGBUS, SIGABRT, SIGTERM,
                               SIGINT,  SIGHUP,  SIGCHLD, SIGUSR1, SIGUSR2, SIGALRM};
    sigset_t none;
    struct rlimit core = {0, 0};
    // Keep only stdio and the pipe (as fd 3): the parent's other descriptors (sockets,
    // other decodes' pipes) must not stay open in here.
    if (wfd != 3) {
        if (dup2(wfd, 3) < 0)
            _exit(120);
        wfd = 3;
    }
    if (close_range(4, ~0U, 0) != 0)
        for (int fd = 4; fd < max_fd; fd++)
            close(fd);
    for (int s : sigs)
        signal(s, SIG_DFL);
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, nullptr);
    if (setrlimit(RLIMIT_AS, as) != 0 || setrlimit(RLIMIT_CPU, cpu) != 0)
        _exit(121);
    setrlimit(RLIMIT_CORE, &core);

    WireHeader h = {kWireMagic, SM__CHILD_OK, 0, 0};
    std::string err;
    int code = SM__CHILD_EXCEPTION;
    try {
        if (task.format != SM_MESH_DRACO) {
            sm_read_limits lim = {0, (size_t)task.max_vertices, (size_t)task.max_triangles};
            sm_report rep;
            sm_mesh *m = nullptr;
            sm_report_init(&rep);
            sm_status st = sm_read_mesh_memory(buf, n, (sm_mesh_format)task.format, &lim, &m,
                                               &rep);
            if (st == SM_OK) {
                h.nv = m->nv;
                h.nt = m->nt;
                bool ok = sm__write_all(wfd, &h, sizeof h) &&
                          sm__write_all(wfd, m->v, m->nv * 3 * sizeof(double)) &&
                          sm__write_all(wfd, m->t, m->nt * 3 * sizeof(uint32_t));
                _exit(ok ? SM__CHILD_OK : 122);
            }
            if (st == SM_ENOMEM)
                _exit(SM__CHILD_NOMEM);
            code = SM__CHILD_PARSE;
            err = rep.error[0] ? rep.error : sm_status_str(st);
            h.nt = (uint64_t)st;
        } else {
            std::vector<float> pos;
            std::vector<uint32_t> tri;
            code = sm__decode_arrays(buf, n, pos, tri, err);
            h.nt = SM_EPARSE;
            if (code == SM__CHILD_OK) {
                h.nv = pos.size() / 3;
                h.nt = tri.size() / 3;
                bool ok = sm__write_all(wfd, &h, sizeof h);
                double chunk[3 * 1024];
                for (size_t v0 = 0; ok && v0 < h.nv; v0 += 1024) {
                    size_t k = h.nv - v0 < 1024 ? (size_t)(h.nv - v0) : 1024;
                    for (size_t i = 0; i < 3 * k; i++)
                        chunk[i] = (double)pos[3 * v0 + i];
                    ok = sm__write_all(wfd, chunk, 3 * k * sizeof(double));
                }
                ok = ok && sm__write_all(wfd, tri.data(), tri.size() * sizeof(uint32_t));
                _exit(ok ? SM__CHILD_OK : 122);
            }
        }
    } catch (const std::bad_alloc &) {
        code = SM__CHILD_NOMEM;
        err.clear();
    } catch (...) {
        code = SM__CHILD_EXCEPTION;
        err.clear();
    }
    h.code = (uint32_t)code;
    if (code != SM__CHILD_PARSE)
        h.nt = 0;
    h.nv = err.size() > 255 ? 255 : err.size();
    if (sm__write_all(wfd, &h, sizeof h))
        sm__write_all(wfd, err.data(), (size_t)h.nv);
    _exit(code);
}

double sm__now()
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

// Waits until fd is readable (or at its end) before the deadline: 1 readable, 0 poll error,
// -1 timeout.
int sm__wait_readable(int fd, double deadline)
{
    for (;;) {
        double left = deadline - sm__now();
        struct pollfd pfd = {fd, POLLIN, 0};
        if (left <= 0)
            return -1;
        int pr = poll(&pfd, 1, (int)(left * 1000.0) + 1);
        if (pr < 0 && errno == EINTR)
            continue;
        if (pr < 0)
            return 0;
        if (pr > 0)
            return 1;
        // pr == 0: the loop re-checks the deadline
    }
}

// Reads exactly n bytes before the deadline. Returns 1 on success, 0 on EOF / error,
// -1 on timeout.
int sm__read_all(int fd, void *buf, size_t n, double deadline)
{
    char *p = static_cast<char *>(buf);
    while (n > 0) {
        int w = sm__wait_readable(fd, deadline);
        if (w != 1)
            return w;
        ssize_t k = read(fd, p, n);
        if (k < 0 && (errno == EINTR || errno == EAGAIN))
            continue;
        if (k <= 0)
            return 0;
        p += k;
        n -= (size_t)k;
    }
    return 1;
}

// Address space already mapped (bytes), from /proc/self/statm; 0 if unknown.
size_t sm__mapped_bytes()
{
    char buf[128];
    size_t pages = 0;
    int fd = open("/proc/self/statm", O_RDONLY | O_CLOEXEC);
    if (fd < 0)
        return 0;
    ssize_t k = read(fd, buf, sizeof buf - 1);
    close(fd);
    if (k <= 0)
        return 0;
    buf[k] = '\0';
    if (sscanf(buf, "%zu", &pages) != 1)
        return 0;
    long ps = sysconf(_SC_PAGESIZE);
    return pages * (size_t)(ps > 0 ? ps : 4096);
}

sm_status sm__child_status(int status, bool have_status, bool timed_out,
                           const sm_draco_sandbox *sb, const char *who, sm_report *r)
{
    const unsigned long mib = (unsigned long)(sb->max_memory / kMiB);
    if (timed_out) {
        sm_report_error(r, "%s did not finish within its wall-clock limit of %u s "
                           "and was killed", who, 2 * sb->cpu_seconds + 5);
        return SM_ELIMIT;
    }
    if (!have_status) {
        sm_report_error(r, "%s ended without a result (exit status unavailable)", who);
        return SM_EINTERNAL;
    }
    if (WIFSIGNALED(status)) {
        int sig = WTERMSIG(status);
        const char *name = sigabbrev_np(sig);
        if (sig == SIGXCPU || sig == SIGKILL) {
            sm_report_error(r, "%s exceeded its CPU limit of %u s (SIG%s)",
                            who, sb->cpu_seconds, name ? name : "?");
            return SM_ELIMIT;
        }
        sm_report_error(r,
                        "%s crashed with signal %d (SIG%s): the input is malformed "
                        "or needs more than its memory limit of %lu MiB",
                        who, sig, name ? name : "?", mib);
        return SM_EPARSE;
    }
    int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    if (code == SM__CHILD_NOMEM) {
        sm_report_error(r, "%s exceeded its memory limit of %lu MiB", who, mib);
        return SM_ELIMIT;
    }
    if (code == SM__CHILD_EXCEPTION) {
        sm_report_error(r, "%s threw an exception on this input", who);
        return SM_EPARSE;
    }
    if (code == 121) {
        sm_report_error(r, "Draco sandbox: cannot set the child's resource limits");
        return SM_EINTERNAL;
    }
    sm_report_error(r,
                    "%s failed (exit status %d), most likely at its memory limit "
                    "of %lu MiB",
                    who, code, mib);
    return SM_ELIMIT;
}


// RLIMIT_AS = base + max_memory and RLIMIT_CPU = cpu_seconds for a decoding child, within
// this process's own hard limits; *max_fd bounds the descriptors the child closes.
bool sm__child_limits(const sm_draco_sandbox &sb, size_t base, struct rlimit *as,
                      struct rlimit *cpu, int *max_fd)
{
    struct rlimit as_old, cpu_old, nofile;
    if (getrlimit(RLIMIT_AS, &as_old) != 0 || getrlimit(RLIMIT_CPU, &cpu_old) != 0)
        return false;
    as->rlim_cur = as->rlim_max = (rlim_t)(base + sb.max_memory);
    if (as_old.rlim_max != RLIM_INFINITY && as->rlim_max > as_old.rlim_max)
        as->rlim_cur = as->rlim_max = as_old.rlim_max;
    cpu->rlim_cur = sb.cpu_seconds;
    cpu->rlim_max = (rlim_t)sb.cpu_seconds + 1;
    if (cpu_old.rlim_max != RLIM_INFINITY && cpu->rlim_max > cpu_old.rlim_max) {
        cpu->rlim_max = cpu_old.rlim_max;
        if (cpu->rlim_cur > cpu->rlim_max)
            cpu->rlim_cur = cpu->rlim_max;
    }
    *max_fd = 1024;
    if (getrlimit(RLIMIT_NOFILE, &nofile) == 0 && nofile.rlim_cur != RLIM_INFINITY)
        *max_fd = nofile.rlim_cur > 65536 ? 65536 : (int)nofile.rlim_cur;
    return true;
}

// ---- the zygote: a single-threaded process that forks the decoding children ----
//
// fork() in a multi-threaded process copies only the calling thread: locks that other
// threads held (in malloc, in a sanitizer's allocator, in the C++ runtime) stay locked in
// the child forever. The daemon therefore starts this helper while it is still single-
// threaded, and every later decode asks it for a child. One request = one SOCK_SEQPACKET
// message on the shared control socket: a ZygoteReq plus three descriptors (a memfd with the
// stream, the write end of the result pipe, the caller's end of a private reply socket).
// On the reply socket the zygote answers "started" with the child's pid, then "exited"
// with its wait status; a byte written by the caller (or the caller closing it) kills the
// child, which the zygote does only while the child is unreaped, so a pid is never reused
// under a kill. The zygote ends when the control socket closes or the daemon dies.

const uint32_t kZygoteMagic = 0x5a59474f;   // "ZYGO"
const size_t kZygoteMaxKids = 512;

struct ZygoteReq {
    uint32_t magic;
    uint32_t cpu_seconds;
    uint64_t n;            // bytes of the stream in the memfd
    uint64_t max_memory;
    Task task;
};

enum { kZStarted = 1, kZExited = 2, kZFailed = 3 };
struct ZygoteMsg {
    int32_t kind;     // kZ*
    int32_t pid;      // kZStarted
    int32_t status;   // kZExited: waitpid status
    int32_t err;      // kZFailed: errno of fork
};

std::atomic<int> g_zygote_fd{-1};
pid_t g_zygote_pid = -1;

void sm__zsend(int fd, const ZygoteMsg &m)
{
    while (send(fd, &m, sizeof m, MSG_NOSIGNAL | MSG_DONTWAIT) < 0 && errno == EINTR) {
    }
}

// The decoding child, forked by the zygote: maps the stream, then runs as sm__child().
[[noreturn]] void sm__zygote_kid(int memfd, int wfd, const ZygoteReq &q, pid_t zygote)
{
    void *buf = mmap(nullptr, (size_t)q.n, PROT_READ, MAP_PRIVATE, memfd, 0);
    if (buf == MAP_FAILED)
        _exit(123);
    close(memfd);
    sm_draco_sandbox sb = {(size_t)q.max_memory, q.cpu_seconds};
    struct rlimit as, cpu;
    int max_fd;
    if (!sm__child_limits(sb, sm__mapped_bytes(), &as, &cpu, &max_fd))
        _exit(121);
    sm__child(wfd, max_fd, &as, &cpu, q.task, buf, (size_t)q.n, zygote);
}

[[noreturn]] void sm__zygote_main(int ctl, pid_t daemon)
{
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (getppid() != daemon)
        _exit(0);
    prctl(PR_SET_NAME, "shelld-draco", 0, 0, 0);
    // the daemon's terminal signals are its own business: this process ends with it
    signal(SIGINT, SIG_IGN);
    signal(SIGTERM, SIG_IGN);
    signal(SIGHUP, SIG_IGN);
    signal(SIGPIPE, SIG_IGN);
    sigset_t chld;
    sigemptyset(&chld);
    sigaddset(&chld, SIGCHLD);
    sigprocmask(SIG_BLOCK, &chld, nullptr);
    int sfd = signalfd(-1, &chld, SFD_CLOEXEC | SFD_NONBLOCK);
    if (sfd < 0)
        _exit(1);
    {   // keep stdio, the control socket and the signalfd only
        int lo = ctl < sfd ? ctl : sfd, hi = ctl < sfd ? sfd : ctl;
        if (lo > 3)
            close_range(3, (unsigned)lo - 1, 0);
        if (hi > lo + 1)
            close_range((unsigned)lo + 1, (unsigned)hi - 1, 0);
        close_range((unsigned)hi + 1, ~0U, 0);
    }
    const pid_t self = getpid();
    struct Kid {
        pid_t pid;
        int reply;
        bool killed;
    };
    std::vector<Kid> kids;
    std::vector<struct pollfd> pf;
    std::vector<size_t> which;
    kids.reserve(kZygoteMaxKids);
    for (;;) {
        pf.clear();
        which.clear();
        pf.push_back({ctl, POLLIN, 0});
        pf.push_back({sfd, POLLIN, 0});
        for (size_t i = 0; i < kids.size(); i++)
            if (!kids[i].killed) {
                pf.push_back({kids[i].reply, POLLIN, 0});
                which.push_back(i);
            }
        if (poll(pf.data(), pf.size(), -1) < 0) {
            if (errno == EINTR)
                continue;
            _exit(1);
        }
        // kill requests first: those children are unreaped until the waitpid loop below
        for (size_t j = 2; j < pf.size(); j++)
            if (pf[j].revents) {
                Kid &k = kids[which[j - 2]];
                kill(k.pid, SIGKILL);
                k.killed = true;
            }
        if (pf[1].revents) {
            struct signalfd_siginfo si;
            while (read(sfd, &si, sizeof si) == (ssize_t)sizeof si) {
            }
        }
        int status;
        pid_t w;
        while ((w = waitpid(-1, &status, WNOHANG)) > 0)
            for (size_t i = 0; i < kids.size(); i++)
                if (kids[i].pid == w) {
                    sm__zsend(kids[i].reply, {kZExited, w, status, 0});
                    close(kids[i].reply);
                    kids[i] = kids.back();
                    kids.pop_back();
                    break;
                }
        if (!pf[0].revents)
            continue;
        ZygoteReq q;
        int fds[3] = {-1, -1, -1}, nfd = 0;
        alignas(struct cmsghdr) char cbuf[CMSG_SPACE(sizeof fds)];
        struct iovec iov = {&q, sizeof q};
        struct msghdr mh;
        memset(&mh, 0, sizeof mh);
        mh.msg_iov = &iov;
        mh.msg_iovlen = 1;
        mh.msg_control = cbuf;
        mh.msg_controllen = sizeof cbuf;
        ssize_t got = recvmsg(ctl, &mh, MSG_CMSG_CLOEXEC);
        if (got < 0 && (errno == EINTR || errno == EAGAIN))
            continue;
        if (got <= 0) {   // the daemon closed the socket (or is gone): end, children too
            for (const Kid &k : kids)
                kill(k.pid, SIGKILL);
            while (waitpid(-1, &status, 0) > 0 || errno == EINTR) {
            }
            _exit(0);
        }
        for (struct cmsghdr *c = CMSG_FIRSTHDR(&mh); c; c = CMSG_NXTHDR(&mh, c))
            if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_RIGHTS) {
                size_t k = (c->cmsg_len - CMSG_LEN(0)) / sizeof(int);
                for (size_t i = 0; i < k; i++) {
                    int fd;
                    memcpy(&fd, CMSG_DATA(c) + i * sizeof(int), sizeof fd);
                    if (nfd < 3)
                        fds[nfd++] = fd;
                    else
                        close(fd);
                }
            }
        bool ok = got == (ssize_t)sizeof q && nfd == 3 && !(mh.msg_flags & MSG_CTRUNC) &&
                  q.magic == kZygoteMagic && q.n > 0 && q.n <= ((uint64_t)1 << 40);
        if (ok && kids.size() >= kZygoteMaxKids) {
            sm__zsend(fds[2], {kZFailed, 0, 0, EAGAIN});
            ok = false;
        }
        if (!ok) {
            for (int i = 0; i < nfd; i++)
                close(fds[i]);
            continue;
        }
        pid_t pid = fork();
        if (pid == 0) {
            close(ctl);
            close(sfd);
            close(fds[2]);
            sm__zygote_kid(fds[0], fds[1], q, self);
        }
        close(fds[0]);
        close(fds[1]);
        if (pid < 0) {
            sm__zsend(fds[2], {kZFailed, 0, 0, errno});
            close(fds[2]);
            continue;
        }
        sm__zsend(fds[2], {kZStarted, pid, 0, 0});
        kids.push_back({pid, fds[2], false});
    }
}

// Reads one ZygoteMsg before the deadline: 1 ok, 0 EOF / error, -1 timeout.
int sm__zrecv(int fd, ZygoteMsg *m, double deadline)
{
    for (;;) {
        int w = sm__wait_readable(fd, deadline);
        if (w != 1)
            return w;
        ssize_t k = recv(fd, m, sizeof *m, 0);
        if (k < 0 && (errno == EINTR || errno == EAGAIN))
            continue;
        return k == (ssize_t)sizeof *m ? 1 : 0;
    }
}

// A decoding child and how to reach it: forked here (reply < 0) or by the zygote.
struct Kid {
    pid_t pid = -1;
    int rfd = -1;     // the result pipe's read end
    int reply = -1;   // the zygote's reply socket, -1 for a child of this process
};

enum LaunchResult { kLaunched, kNoZygote, kLaunchFailed, kLaunchNoMem };

// Asks the zygote for a child decoding buf. kNoZygote: none is running (or it is gone),
// so the caller forks itself.
LaunchResult sm__zygote_launch(const Task &task, const void *buf, size_t n,
                               const sm_draco_sandbox &sb, Kid *kid, sm_report *r)
{
    int zfd = g_zygote_fd.load();
    if (zfd < 0)
        return kNoZygote;
    int mfd = memfd_create("shellmesh-draco", MFD_CLOEXEC);
    if (mfd < 0) {
        sm_report_error(r, "Draco sandbox: memfd_create failed: %s", strerror(errno));
        return errno == ENOMEM || errno == EMFILE ? kLaunchNoMem : kNoZygote;
    }
    if (!sm__write_all(mfd, buf, n)) {
        sm_report_error(r, "Draco sandbox: cannot hand the stream to the decoder: %s",
                        strerror(errno));
        close(mfd);
        return kLaunchFailed;
    }
    int pfd[2], sp[2];
    if (pipe2(pfd, O_CLOEXEC) != 0) {
        sm_report_error(r, "Draco sandbox: pipe failed: %s", strerror(errno));
        close(mfd);
        return kLaunchFailed;
    }
    if (socketpair(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0, sp) != 0) {
        sm_report_error(r, "Draco sandbox: socketpair failed: %s", strerror(errno));
        close(mfd);
        close(pfd[0]);
        close(pfd[1]);
        return kLaunchFailed;
    }
    ZygoteReq q = {kZygoteMagic, sb.cpu_seconds, (uint64_t)n, (uint64_t)sb.max_memory, task};
    int fds[3] = {mfd, pfd[1], sp[1]};
    alignas(struct cmsghdr) char cbuf[CMSG_SPACE(sizeof fds)];
    memset(cbuf, 0, sizeof cbuf);
    struct iovec iov = {&q, sizeof q};
    struct msghdr mh;
    memset(&mh, 0, sizeof mh);
    mh.msg_iov = &iov;
    mh.msg_iovlen = 1;
    mh.msg_control = cbuf;
    mh.msg_controllen = sizeof cbuf;
    struct cmsghdr *c = CMSG_FIRSTHDR(&mh);
    c->cmsg_level = SOL_SOCKET;
    c->cmsg_type = SCM_RIGHTS;
    c->cmsg_len = CMSG_LEN(sizeof fds);
    memcpy(CMSG_DATA(c), fds, sizeof fds);
    ssize_t sent;
    while ((sent = sendmsg(zfd, &mh, MSG_NOSIGNAL)) < 0 && errno == EINTR) {
    }
    close(mfd);
    close(pfd[1]);
    close(sp[1]);
    ZygoteMsg m;
    int rd = sent == (ssize_t)sizeof q ? sm__zrecv(sp[0], &m, sm__now() + 10.0) : 0;
    if (rd == 1 && m.kind == kZStarted && m.pid > 0) {
        kid->pid = m.pid;
        kid->rfd = pfd[0];
        kid->reply = sp[0];
        return kLaunched;
    }
    close(pfd[0]);
    close(sp[0]);
    if (rd == 1 && m.kind == kZFailed) {
        sm_report_error(r, "Draco sandbox: fork failed: %s", strerror(m.err));
        return m.err == ENOMEM || m.err == EAGAIN ? kLaunchNoMem : kLaunchFailed;
    }
    return kNoZygote;   // the zygote is gone or does not answer
}

// Forks the decoding child from this process.
LaunchResult sm__fork_launch(const Task &task, const void *buf, size_t n,
                             const sm_draco_sandbox &sb, Kid *kid, sm_report *r)
{
    // Everything the child needs is computed here, before fork: it then runs only
    // system calls and the decoder itself.
    struct rlimit as, cpu;
    int max_fd;
    if (!sm__child_limits(sb, sm__mapped_bytes(), &as, &cpu, &max_fd)) {
        sm_report_error(r, "Draco sandbox: getrlimit failed");
        return kLaunchFailed;
    }
    const pid_t self = getpid();
    int pfd[2];
    if (pipe2(pfd, O_CLOEXEC) != 0) {
        sm_report_error(r, "Draco sandbox: pipe failed: %s", strerror(errno));
        return kLaunchFailed;
    }
    pid_t pid = fork();
    if (pid < 0) {
        int e = errno;
        close(pfd[0]);
        close(pfd[1]);
        sm_report_error(r, "Draco sandbox: fork failed: %s", strerror(e));
        return e == ENOMEM || e == EAGAIN ? kLaunchNoMem : kLaunchFailed;
    }
    if (pid == 0) {
        close(pfd[0]);
        sm__child(pfd[1], max_fd, &as, &cpu, task, buf, n, self);
    }
    close(pfd[1]);
    kid->pid = pid;
    kid->rfd = pfd[0];
    kid->reply = -1;
    return kLaunched;
}

void sm__kid_kill(const Kid &k)
{
    if (k.reply < 0) {
        kill(k.pid, SIGKILL);
        return;
    }
    char b = 'k';
    while (send(k.reply, &b, 1, MSG_NOSIGNAL) < 0 && errno == EINTR) {
    }
}

// Waits for the child's end; false if its status cannot be had.
bool sm__kid_wait(const Kid &k, int *status)
{
    if (k.reply < 0) {
        pid_t w;
        while ((w = waitpid(k.pid, status, 0)) < 0 && errno == EINTR) {
        }
        return w == k.pid;
    }
    ZygoteMsg m;
    // the child is bounded by its own CPU limit and, when the caller gave up, killed
    double deadline = sm__now() + 60.0;
    int rd;
    while ((rd = sm__zrecv(k.reply, &m, deadline)) == 1 && m.kind != kZExited) {
    }
    close(k.reply);
    if (rd != 1)
        return false;
    *status = m.status;
    return true;
}

}  // namespace

extern "C" sm_status sm_draco_prefilter(const void *buf, size_t n, const sm_read_limits *lim,
                                        sm_report *r)
{
    try {
        if (!buf || n < 11) {
            sm_report_error(r, "Draco: %zu bytes are too short for a Draco header (11 bytes)",
                            buf ? n : 0);
            return SM_EPARSE;
        }
        if (lim && lim->max_bytes && n > lim->max_bytes) {
            sm_report_error(r, "Draco: %zu bytes exceed the max_bytes limit of %zu", n,
                            lim->max_bytes);
            return SM_ELIMIT;
        }
        Cursor c = {static_cast<const unsigned char *>(buf),
                    static_cast<const unsigned char *>(buf) + n,
                    static_cast<const unsigned char *>(buf), true};
        if (memcmp(c.p, "DRACO", 5) != 0) {
            sm_report_error(r, "Draco: no 'DRACO' magic at byte 0");
            return SM_EPARSE;
        }
        c.skip(5);
        unsigned major = c.u8(), minor = c.u8(), type = c.u8(), method = c.u8();
        unsigned flags = c.u8();
        flags |= (unsigned)c.u8() << 8;
        // The type first: Draco writes point clouds as version 2.3, and "a point cloud" is
        // the better reason.
        if (type != 1) {
            sm_report_error(r, "Draco byte 7: encoder type %u is not a triangle mesh (1)%s",
                            type, type == 0 ? "; the stream is a point cloud" : "");
            return SM_EPARSE;
        }
        if (major != 2 || minor != 2) {
            sm_report_error(r, "Draco byte 5: bitstream version %u.%u is not supported (2.2 "
                               "is)", major, minor);
            return SM_EPARSE;
        }
        if (method > 1) {
            sm_report_error(r, "Draco byte 8: unknown mesh encoding method %u", method);
            return SM_EPARSE;
        }
        if (flags & 0x8000) {
            size_t at = c.pos();
            Cursor m = c;
            // Attribute metadata: count, then (attribute id, block) pairs; then the
            // geometry's own block.
            uint32_t natt = m.varint();
            bool ok = m.ok && natt <= m.rest();
            for (uint32_t i = 0; ok && i < natt; i++) {
                m.varint();
                ok = m.ok && sm__skip_metadata(m, 0);
            }
            ok = ok && sm__skip_metadata(m, 0);
            if (!ok) {
                sm_report_error(r, "Draco byte %zu: malformed or too deeply nested metadata",
                                at);
                return SM_EPARSE;
            }
            c = m;
        }
        uint64_t faces, verts, extra = 0;
        size_t at = c.pos();
        if (method == 0) {   // sequential
            faces = c.varint();
            verts = c.varint();
            unsigned conn = c.u8();
            if (!c.ok) {
                sm_report_error(r, "Draco byte %zu: stream ends inside the connectivity header",
                                at);
                return SM_EPARSE;
            }
            if (conn > 1) {
                sm_report_error(r, "Draco byte %zu: unknown sequential connectivity method %u",
                                c.pos() - 1, conn);
                return SM_EPARSE;
            }
            if (conn == 1) {   // raw indices: their size is known exactly
                uint64_t per = verts < 256 ? 1 : verts < 65536 ? 2 : verts < (1u << 21) ? 1 : 4;
                if (faces > c.rest() / (3 * per)) {
                    sm_report_error(r,
                                    "Draco byte %zu: header claims %llu faces, but only %zu "
                                    "bytes follow",
                                    at, (unsigned long long)faces, c.rest());
                    return SM_EPARSE;
                }
            }
        } else {   // edgebreaker
            unsigned trav = c.u8();
            verts = c.varint();
            faces = c.varint();
            c.u8();   // attribute data count
            uint64_t symbols = c.varint();
            extra = c.varint();   // split symbols: extra vertices during decoding
            if (!c.ok) {
                sm_report_error(r, "Draco byte %zu: stream ends inside the edgebreaker header",
                                at);
                return SM_EPARSE;
            }
            if (trav > 2) {
                sm_report_error(r, "Draco byte %zu: unknown edgebreaker traversal %u", at, trav);
                return SM_EPARSE;
            }
            if (symbols > faces) {
                sm_report_error(r, "Draco byte %zu: %llu symbols for %llu faces", at,
                                (unsigned long long)symbols, (unsigned long long)faces);
                return SM_EPARSE;
            }
        }
        if (faces > UINT32_MAX / 3 || !sm__plausible(faces, c.rest()) ||
            !sm__plausible(verts + extra, c.rest())) {
            sm_report_error(r,
                            "Draco byte %zu: header claims %llu faces and %llu vertices, "
                            "implausible for the %zu bytes that follow (at most %llu per byte)",
                            at, (unsigned long long)faces, (unsigned long long)(verts + extra),
                            c.rest(), (unsigned long long)kMaxPerByte);
            return SM_EPARSE;
        }
        if (lim && lim->max_triangles && faces > lim->max_triangles) {
            sm_report_error(r, "Draco byte %zu: %llu faces exceed the max_triangles limit of %zu",
                            at, (unsigned long long)faces, lim->max_triangles);
            return SM_ELIMIT;
        }
        // Point / connectivity-vertex counts may exceed the final position count (seams,
        // split vertices): allow twice the limit here, the decoded count is checked exactly.
        if (lim && lim->max_vertices && verts > 2 * (uint64_t)lim->max_vertices) {
            sm_report_error(r, "Draco byte %zu: %llu vertices exceed the max_vertices limit of "
                               "%zu", at, (unsigned long long)verts, lim->max_vertices);
            return SM_ELIMIT;
        }
        return SM_OK;
    } catch (...) {
        sm_report_error(r, "Draco: internal error in the pre-filter");
        return SM_EINTERNAL;
    }
}

extern "C" sm_status sm_draco_decode(const void *buf, size_t n, const sm_read_limits *lim,
                                     sm_mesh **out, sm_report *r)
{
    *out = NULL;
    sm_status st = sm_draco_prefilter(buf, n, lim, r);
    if (st != SM_OK)
        return st;
    sm_mesh *m = NULL;
    try {
        std::vector<float> pos;
        std::vector<uint32_t> tri;
        std::string err;
        if (sm__decode_arrays(buf, n, pos, tri, err) != SM__CHILD_OK) {
            sm_report_error(r, "Draco: %s", err.c_str());
            return SM_EPARSE;
        }
        size_t nv = pos.size() / 3, nt = tri.size() / 3;
        st = sm__check_counts(nv, nt, n, lim, "Draco", r);
        if (st != SM_OK)
            return st;
        st = sm_mesh_create(nv, nt, &m);
        if (st != SM_OK) {
            sm_report_error(r, "Draco: out of memory for %zu vertices", nv);
            return st;
        }
        st = sm__store_positions(m, 0, pos.data(), nv, "Draco", r);
        if (st != SM_OK) {
            sm_mesh_destroy(m);
            return st;
        }
        if (nt)
            memcpy(m->t, tri.data(), tri.size() * sizeof(uint32_t));
        *out = m;
        return SM_OK;
    } catch (const std::bad_alloc &) {
        sm_mesh_destroy(m);
        sm_report_error(r, "Draco: out of memory while decoding");
        return SM_ENOMEM;
    } catch (...) {
        sm_mesh_destroy(m);
        sm_report_error(r, "Draco: decoder threw an exception");
        return SM_EPARSE;
    }
}

extern "C" sm_status sm_mesh_decode_safe(const void *buf, size_t n, sm_mesh_format f,
                                         const sm_read_limits *lim,
                                         const sm_draco_sandbox *sb_in, sm_mesh **out,
                                         sm_report *r)
{
    *out = NULL;
    sm_draco_sandbox sb = {(size_t)1 << 30, 10};
    if (sb_in) {
        if (sb_in->max_memory)
            sb.max_memory = sb_in->max_memory;
        if (sb_in->cpu_seconds)
            sb.cpu_seconds = sb_in->cpu_seconds;
    }
    if (f == SM_MESH_UNKNOWN)
        f = sm_mesh_format_sniff(buf, n);
    if (f != SM_MESH_OBJ && f != SM_MESH_OFF && f != SM_MESH_PLY && f != SM_MESH_STL &&
        f != SM_MESH_DRACO) {
        sm_report_error(r, "unrecognised mesh format (%zu bytes; expected OBJ, OFF, PLY, STL "
                           "or Draco)", n);
        return SM_EFORMAT;
    }
    const char *fmt = sm__format_name(f);
    const std::string who = f == SM_MESH_DRACO ? std::string("Draco decoder")
                                               : std::string(fmt) + " reader";
    sm_status st;
    if (f == SM_MESH_DRACO) {
        st = sm_draco_prefilter(buf, n, lim, r);
        if (st != SM_OK)
            return st;
    } else if (!buf || n == 0) {
        sm_report_error(r, "%s: the input is empty", fmt);
        return SM_EPARSE;
    } else if (lim && lim->max_bytes && n > lim->max_bytes) {
        sm_report_error(r, "%s: %zu bytes exceed the max_bytes limit of %zu", fmt, n,
                        lim->max_bytes);
        return SM_ELIMIT;
    }
    const Task task = {(uint32_t)f, lim ? (uint64_t)lim->max_vertices : 0,
                       lim ? (uint64_t)lim->max_triangles : 0};

    Kid kid;
    LaunchResult lr = sm__zygote_launch(task, buf, n, sb, &kid, r);
    if (lr == kNoZygote) {
        if (r)
            r->error[0] = '\0';
        lr = sm__fork_launch(task, buf, n, sb, &kid, r);
    }
    if (lr != kLaunched)
        return lr == kLaunchNoMem ? SM_ENOMEM : SM_EINTERNAL;
    const int rfd = kid.rfd;

    const double deadline = sm__now() + 2.0 * sb.cpu_seconds + 5.0;
    bool timed_out = false, killed = false;
    sm_mesh *m = NULL;
    WireHeader h;
    int rd = sm__read_all(rfd, &h, sizeof h, deadline);
    st = SM_EINTERNAL;
    if (rd == 1 && h.magic == kWireMagic && h.code == SM__CHILD_OK) {
        st = sm__check_counts(h.nv, h.nt, n, lim, fmt, r);
        // The child held the arrays under its limit: larger claims are not believed.
        const uint64_t vb = sm__vertex_bytes(task.format);
        if (st == SM_OK && (h.nv > sb.max_memory / vb || h.nt > sb.max_memory / 12 ||
                            vb * h.nv + 12 * h.nt > sb.max_memory)) {
            sm_report_error(r, "%s sandbox: child reported %llu vertices and %llu "
                               "triangles, more than its %lu MiB could hold", fmt,
                            (unsigned long long)h.nv, (unsigned long long)h.nt,
                            (unsigned long)(sb.max_memory / kMiB));
            st = SM_EPARSE;
        }
        if (st == SM_OK) {
            st = sm_mesh_create((size_t)h.nv, (size_t)h.nt, &m);
            if (st != SM_OK)
                sm_report_error(r, "%s: out of memory for %llu vertices", fmt,
                                (unsigned long long)h.nv);
        }
        // Positions in chunks (checked finite), then indices.
        double chunk[3 * 1024];
        for (size_t v0 = 0; st == SM_OK && v0 < h.nv; v0 += 1024) {
            size_t k = h.nv - v0 < 1024 ? (size_t)(h.nv - v0) : 1024;
            rd = sm__read_all(rfd, chunk, 3 * k * sizeof(double), deadline);
            if (rd != 1)
                st = SM_EINTERNAL;
            else
                st = sm__store_positions(m, v0, chunk, k, fmt, r);
        }
        if (st == SM_OK && h.nt > 0) {
            rd = sm__read_all(rfd, m->t, (size_t)h.nt * 3 * sizeof(uint32_t), deadline);
            if (rd != 1)
                st = SM_EINTERNAL;
        }
        if (st != SM_OK && st != SM_EINTERNAL) {
            sm__kid_kill(kid);   // refused result: stop the child writing
            killed = true;
        }
    } else if (rd == 1 && h.magic == kWireMagic && h.code == SM__CHILD_PARSE) {
        char msg[256];
        size_t len = h.nv < 255 ? (size_t)h.nv : 255;
        if (sm__read_all(rfd, msg, len, deadline) != 1)
            len = 0;
        msg[len] = '\0';
        // the reader's own status when it is one a reader returns, else a parse error
        st = h.nt == SM_EFORMAT || h.nt == SM_ELIMIT || h.nt == SM_ENONFINITE ||
                     h.nt == SM_EINDEX
                 ? (sm_status)h.nt
                 : SM_EPARSE;
        if (f == SM_MESH_DRACO)
            sm_report_error(r, "Draco: %s", len ? msg : "decoder error");
        else
            sm_report_error(r, "%s", len ? msg : sm_status_str(st));
    }
    if (rd == -1) {
        timed_out = true;
        sm__kid_kill(kid);
        killed = true;
    }
    close(rfd);

    int status = 0;
    bool have_status = sm__kid_wait(kid, &status);
    if (st == SM_EINTERNAL) {
        // No usable result: the child's end tells why.
        if (have_status && !killed && WIFEXITED(status) && WEXITSTATUS(status) == 0)
            sm_report_error(r, "%s sandbox: truncated result from the child", fmt);
        else
            st = sm__child_status(status, have_status, timed_out, &sb, who.c_str(), r);
        if (st == SM_OK)
            st = SM_EINTERNAL;
    } else if (st == SM_OK && have_status &&
               !(WIFEXITED(status) && WEXITSTATUS(status) == 0)) {
        st = sm__child_status(status, have_status, false, &sb, who.c_str(), r);
    }
    if (st != SM_OK) {
        sm_mesh_destroy(m);
        return st;
    }
    *out = m;
    return SM_OK;
}

extern "C" sm_status sm_draco_decode_safe(const void *buf, size_t n, const sm_read_limits *lim,
                                          const sm_draco_sandbox *sb, sm_mesh **out,
                                          sm_report *r)
{
    return sm_mesh_decode_safe(buf, n, SM_MESH_DRACO, lim, sb, out, r);
}

extern "C" sm_status sm_draco_zygote_start(sm_report *r)
{
    if (g_zygote_fd.load() >= 0)
        return SM_OK;
    int sp[2];
    if (socketpair(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0, sp) != 0) {
        sm_report_error(r, "Draco zygote: socketpair failed: %s", strerror(errno));
        return SM_EINTERNAL;
    }
    const pid_t self = getpid();
    pid_t pid = fork();
    if (pid < 0) {
        int e = errno;
        close(sp[0]);
        close(sp[1]);
        sm_report_error(r, "Draco zygote: fork failed: %s", strerror(e));
        return SM_EINTERNAL;
    }
    if (pid == 0) {
        close(sp[0]);
        sm__zygote_main(sp[1], self);
    }
    close(sp[1]);
    g_zygote_pid = pid;
    g_zygote_fd.store(sp[0]);
    return SM_OK;
}

extern "C" int sm_draco_zygote_pid(void) { return g_zygote_fd.load() >= 0 ? (int)g_zygote_pid : -1; }

extern "C" void sm_draco_zygote_stop(void)
{
    int fd = g_zygote_fd.exchange(-1);
    if (fd < 0)
        return;
    close(fd);   // the zygote sees the end of its control socket, kills its children, exits
    while (waitpid(g_zygote_pid, nullptr, 0) < 0 && errno == EINTR) {
    }
    g_zygote_pid = -1;
}

extern "C" sm_status sm_draco_encode(const sm_mesh *m, int qbits, void **buf, size_t *n,
                                     sm_report *r)
{
    *buf = NULL;
    *n = 0;
    if (!m || qbits < 0 || qbits > 30) {
        sm_report_error(r, "Draco encode: quantisation bits must be 0 (= 20) or 1..30, not %d",
                        qbits);
        return SM_EINVAL;
    }
    if (qbits == 0)
        qbits = 20;
    if (m->nv > UINT32_MAX || m->nt > UINT32_MAX / 3) {
        sm_report_error(r, "Draco encode: %zu vertices / %zu triangles are too many", m->nv,
                        m->nt);
        return SM_ELIMIT;
    }
    for (size_t i = 0; i < 3 * m->nv; i++)
        if (!std::isfinite(m->v[i]) || std::fabs(m->v[i]) > 3.0e38) {
            sm_report_error(r, "Draco encode: vertex %zu has a non-finite coordinate", i / 3);
            return SM_ENONFINITE;
        }
    for (size_t i = 0; i < 3 * m->nt; i++)
        if (m->t[i] >= m->nv) {
            sm_report_error(r, "Draco encode: triangle %zu has index %u >= %zu vertices", i / 3,
                            m->t[i], m->nv);
            return SM_EINDEX;
        }
    try {
        draco::Mesh dm;
        dm.set_num_points((uint32_t)m->nv);
        draco::GeometryAttribute ga;
        ga.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false,
                sizeof(float) * 3, 0);
        int id = dm.AddAttribute(ga, true, (uint32_t)m->nv);
        if (id < 0) {
            sm_report_error(r, "Draco encode: cannot add the position attribute");
            return SM_EINTERNAL;
        }
        draco::PointAttribute *pa = dm.attribute(id);
        for (size_t i = 0; i < m->nv; i++) {
            float p[3] = {(float)m->v[3 * i], (float)m->v[3 * i + 1], (float)m->v[3 * i + 2]};
            pa->SetAttributeValue(draco::AttributeValueIndex((uint32_t)i), p);
        }
        dm.SetNumFaces(m->nt);
        for (size_t f = 0; f < m->nt; f++) {
            draco::Mesh::Face face;
            for (int k = 0; k < 3; k++)
                face[k] = draco::PointIndex(m->t[3 * f + (size_t)k]);
            dm.SetFace(draco::FaceIndex((uint32_t)f), face);
        }
        draco::Encoder enc;
        enc.SetAttributeQuantization(draco::GeometryAttribute::POSITION, qbits);
        enc.SetSpeedOptions(3, 3);   // draco_encoder's default compression level 7
        enc.SetEncodingMethod(draco::MESH_EDGEBREAKER_ENCODING);
        draco::EncoderBuffer eb;
        draco::Status s = enc.EncodeMeshToBuffer(dm, &eb);
        if (!s.ok()) {
            sm_report_error(r, "Draco encode: %s", s.error_msg());
            return SM_EINTERNAL;
        }
        void *p = sm_malloc_array(eb.size(), 1);
        if (!p) {
            sm_report_error(r, "Draco encode: out of memory for %zu bytes", eb.size());
            return SM_ENOMEM;
        }
        memcpy(p, eb.data(), eb.size());
        *buf = p;
        *n = eb.size();
        return SM_OK;
    } catch (const std::bad_alloc &) {
        sm_report_error(r, "Draco encode: out of memory");
        return SM_ENOMEM;
    } catch (...) {
        sm_report_error(r, "Draco encode: the encoder threw an exception");
        return SM_EINTERNAL;
    }
}
