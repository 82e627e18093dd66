/* shellmesh: mesh reader front end (see read.h): format from the file name or the first
 * bytes, whole-file reading under the max_bytes cap, and dispatch to the format parsers. */
#include "read_impl.h"
#include <errno.h>
#include <fcntl.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include "../core/alloc.h"
#include "draco.h"

sm_mesh_format sm_mesh_format_from_name(const char *path)
{
    static const struct { const char *ext; sm_mesh_format f; } exts[] = {
        {"obj", SM_MESH_OBJ}, {"off", SM_MESH_OFF}, {"ply", SM_MESH_PLY},
        {"stl", SM_MESH_STL}, {"drc", SM_MESH_DRACO},
    };
    const char *dot, *slash;
    if (!path)
        return SM_MESH_UNKNOWN;
    dot = strrchr(path, '.');
    slash = strrchr(path, '/');
    if (!dot || (slash && slash > dot))
        return SM_MESH_UNKNOWN;
    for (size_t i = 0; i < sizeof exts / sizeof exts[0]; i++)
        if (sm__tok_is_ci(dot + 1, dot + strlen(dot), exts[i].ext))
            return exts[i].f;
    return SM_MESH_UNKNOWN;
}

/* First token of the first line that is neither blank nor a '#' comment, within the first
 * 4 KiB. */
static int sm__first_word(const char *s, size_t n, const char **ts, const char **te)
{
    const char *p = s, *end = s + (n < 4096 ? n : 4096);
    while (p < end) {
        const char *le = p;
        while (le < end && *le != '\n' && *le != '\r')
            le++;
        {
            const char *q = p;
            if (sm__tok(&q, le, ts, te) && **ts != '#')
                return 1;
        }
        p = le < end ? le + 1 : le;
    }
    return 0;
}

sm_mesh_format sm_mesh_format_sniff(const void *buf, size_t n)
{
    const unsigned char *u = buf;
    const char *s = buf, *ts, *te;
    static const char *const obj_words[] = {"v", "vt", "vn", "vp", "f", "o", "g", "s",
                                            "mtllib", "usemtl", "l", "p"};
    if (!buf || n == 0)
        return SM_MESH_UNKNOWN;
    if (n >= 5 && memcmp(u, "DRACO", 5) == 0)
        return SM_MESH_DRACO;
    if (n >= 4 && memcmp(u, "ply", 3) == 0 && (u[3] == '\n' || u[3] == '\r'))
        return SM_MESH_PLY;
    if (n >= 84 && (uint64_t)84 + 50 * ((uint64_t)u[80] | (uint64_t)u[81] << 8 |
                                        (uint64_t)u[82] << 16 | (uint64_t)u[83] << 24) ==
                       (uint64_t)n)
        return SM_MESH_STL;
    if (!sm__first_word(s, n, &ts, &te))
        return SM_MESH_UNKNOWN;
    if (sm__tok_is(ts, te, "solid"))
        return SM_MESH_STL;
    if (te - ts >= 3 && memcmp(te - 3, "OFF", 3) == 0 && te - ts <= 7)
        return SM_MESH_OFF;
    for (size_t i = 0; i < sizeof obj_words / sizeof obj_words[0]; i++)
        if (sm__tok_is(ts, te, obj_words[i]))
            return SM_MESH_OBJ;
    return SM_MESH_UNKNOWN;
}

sm_status sm_read_mesh_memory(const void *buf, size_t n, sm_mesh_format f,
                              const sm_read_limits *lim, sm_mesh **out, sm_report *r)
{
    sm_status st;
    *out = NULL;
    if (!buf && n > 0) {
        sm_report_error(r, "read: NULL buffer");
        return SM_EINVAL;
    }
    if (lim && lim->max_bytes && n > lim->max_bytes) {
        sm_report_error(r, "input of %zu bytes exceeds the max_bytes limit of %zu", n,
                        lim->max_bytes);
        return SM_ELIMIT;
    }
    if (f == SM_MESH_UNKNOWN)
        f = sm_mesh_format_sniff(buf, n);
    switch (f) {
    case SM_MESH_OBJ: st = sm__read_obj(buf, n, lim, out, r); break;
    case SM_MESH_OFF: st = sm__read_off(buf, n, lim, out, r); break;
    case SM_MESH_PLY: st = sm__read_ply(buf, n, lim, out, r); break;
    case SM_MESH_STL: st = sm__read_stl(buf, n, lim, out, r); break;
    case SM_MESH_DRACO: st = sm_draco_decode(buf, n, lim, out, r); break;
    default:
        sm_report_error(r, "unrecognised mesh format (%zu bytes; expected OBJ, OFF, PLY, STL "
                           "or Draco)", n);
        return SM_EFORMAT;
    }
    return st;
}

/* Reads the whole file into a malloc'ed buffer, refusing more than max_bytes (0 = no cap). */
static sm_status sm__read_file(const char *path, size_t max_bytes, char **data, size_t *len,
                               sm_report *r)
{
    char err[128];
    struct stat sb;
    char *buf = NULL;
    size_t cap, n = 0;
    sm_status st = SM_EIO;
    int fd;
    *data = NULL;
    *len = 0;
    fd = open(path, O_RDONLY | O_CLOEXEC);
    if (fd < 0) {
        sm_report_error(r, "cannot open '%s': %s", path, strerror_r(errno, err, sizeof err));
        return SM_EIO;
    }
    if (fstat(fd, &sb) != 0) {
        sm_report_error(r, "cannot stat '%s': %s", path, strerror_r(errno, err, sizeof err));
        goto done;
    }
    if (S_ISDIR(sb.st_mode)) {
        sm_report_error(r, "'%s' is a directory", path);
        goto done;
    }
    if (S_ISREG(sb.st_mode) && max_bytes && (uint64_t)sb.st_size > (uint64_t)max_bytes) {
        st = SM_ELIMIT;
        sm_report_error(r, "'%s' has %lld bytes, more than the max_bytes limit of %zu", path,
                        (long long)sb.st_size, max_bytes);
        goto done;
    }
    cap = S_ISREG(sb.st_mode) && sb.st_size > 0 ? (size_t)sb.st_size + 1 : 65536;
    if (max_bytes && cap > max_bytes + 1)
        cap = max_bytes + 1;
    buf = sm_malloc_array(cap, 1);
    if (!buf) {
        st = SM_ENOMEM;
        sm_report_error(r, "out of memory reading '%s' (%zu bytes)", path, cap);
        goto done;
    }
    for (;;) {
        ssize_t k;
        if (n == cap) {
            size_t ncap = cap > SIZE_MAX / 2 ? SIZE_MAX : cap * 2;
            char *nb;
            if (max_bytes && ncap > max_bytes + 1)
                ncap = max_bytes + 1;
            if (ncap == cap) {
                st = SM_ELIMIT;
                sm_report_error(r, "'%s' is larger than the max_bytes limit of %zu", path,
                                max_bytes);
                goto done;
            }
            nb = sm_realloc_array(buf, ncap, 1);
            if (!nb) {
                st = SM_ENOMEM;
                sm_report_error(r, "out of memory reading '%s' (%zu bytes)", path, ncap);
                goto done;
            }
            buf = nb;
            cap = ncap;
        }
        k = read(fd, buf + n, cap - n);
        if (k < 0 && errno == EINTR)
            continue;
        if (k < 0) {
            sm_report_error(r, "cannot read '%s': %s", path,
                            strerror_r(errno, err, sizeof err));
            goto done;
        }
        if (k == 0)
            break;
        n += (size_t)k;
    }
    if (max_bytes && n > max_bytes) {
        st = SM_ELIMIT;
        sm_report_error(r, "'%s' is larger than the max_bytes limit of %zu", path, max_bytes);
        goto done;
    }
    *data = buf;
    *len = n;
    buf = NULL;
    st = SM_OK;
done:
    sm_free(buf);
    close(fd);
    return st;
}

sm_status sm_read_mesh_file(const char *path, const sm_read_limits *lim, sm_mesh **out,
                            sm_report *r)
{
    char *data = NULL;
    size_t n = 0;
    sm_mesh_format f;
    sm_status st;
    *out = NULL;
    if (!path) {
        sm_report_error(r, "read: NULL path");
        return SM_EINVAL;
    }
    st = sm__read_file(path, lim ? lim->max_bytes : 0, &data, &n, r);
    if (st != SM_OK)
        return st;
    f = sm_mesh_format_from_name(path);
    if (f == SM_MESH_UNKNOWN)
        f = sm_mesh_format_sniff(data, n);
    st = sm_read_mesh_memory(data, n, f, lim, out, r);
    sm_free(data);
    return st;
}
