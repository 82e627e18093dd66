/* shellmesh: replays inputs through a fuzz harness without libFuzzer (see fuzz.h).
 *   replay_NAME FILE_OR_DIR...   every regular file (directories one level deep), sorted
 * Prints one line per input when SM_REPLAY_VERBOSE is set, then "replayed N inputs". A
 * harness that crashes or trips a sanitizer ends the process with a failure status. */
#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include "fuzz.h"

/* Defined as 1 by harnesses whose daemons keep threads running to the end (fuzz_http): the
 * replay then ends with _exit(), so that no library's static destructor runs under a live
 * thread (Embree's destroyed mutexes throw "pthread_mutex_lock failed" in a worker that is
 * still tracing a job). */
extern const int sm_fuzz_live_threads __attribute__((weak));

static int replay_file(const char *path, int verbose)
{
    FILE *f = fopen(path, "rb");
    unsigned char *buf = NULL;
    size_t n = 0, cap = 0;
    if (!f) {
        fprintf(stderr, "replay: cannot open %s\n", path);
        return -1;
    }
    for (;;) {
        size_t k;
        if (n == cap) {
            unsigned char *nb = realloc(buf, cap ? 2 * cap : 65536);
            if (!nb) {
                fclose(f);
                free(buf);
                return -1;
            }
            buf = nb;
            cap = cap ? 2 * cap : 65536;
        }
        k = fread(buf + n, 1, cap - n, f);
        n += k;
        if (k == 0)
            break;
    }
    fclose(f);
    if (verbose)
        fprintf(stderr, "replay: %s (%zu bytes)\n", path, n);
    LLVMFuzzerTestOneInput(buf, n);
    free(buf);
    return 0;
}

static int by_name(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

int main(int argc, char **argv)
{
    int verbose = getenv("SM_REPLAY_VERBOSE") != NULL;
    size_t count = 0;
    LLVMFuzzerInitialize(&argc, &argv);
    for (int a = 1; a < argc; a++) {
        struct stat sb;
        if (stat(argv[a], &sb) != 0) {
            fprintf(stderr, "replay: %s does not exist\n", argv[a]);
            return 2;
        }
        if (S_ISDIR(sb.st_mode)) {
            DIR *d = opendir(argv[a]);
            struct dirent *e;
            char **names = NULL;
            size_t nn = 0;
            if (!d)
                return 2;
            while ((e = readdir(d)) != NULL) {
                char path[4096];
                char **nx;
                if (e->d_name[0] == '.')
                    continue;
                snprintf(path, sizeof path, "%s/%s", argv[a], e->d_name);
                if (stat(path, &sb) != 0 || !S_ISREG(sb.st_mode))
                    continue;
                nx = realloc(names, (nn + 1) * sizeof *names);
                if (!nx)
                    return 2;
                names = nx;
                names[nn++] = strdup(path);
            }
            closedir(d);
            qsort(names, nn, sizeof *names, by_name);
            for (size_t i = 0; i < nn; i++) {
                if (replay_file(names[i], verbose) != 0)
                    return 2;
                count++;
                free(names[i]);
            }
            free(names);
        } else {
            if (replay_file(argv[a], verbose) != 0)
                return 2;
            count++;
        }
    }
    printf("replayed %zu inputs\n", count);
    fflush(stdout);
    fflush(stderr);
    if (&sm_fuzz_live_threads != NULL && sm_fuzz_live_threads)
        _exit(0);
    return 0;
}
