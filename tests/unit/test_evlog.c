/* Tests of server/evlog.c: SSE frames, multi-line data, Last-Event-ID, chunked reading. */
#include <string.h>
#include "check.h"
#include "server/evlog.h"

static void frames_are_sse(void)
{
    sm_evlog l;
    size_t n;
    sm_evlog_init(&l);
    CHECK_EQ(sm_evlog_append(&l, "queued", "{\"id\":1}"), SM_OK);
    CHECK_EQ(sm_evlog_append(&l, "progress", "a\nb\r\nc"), SM_OK);
    CHECK_EQ(l.n, 2);
    CHECK_EQ(l.lens[0], strlen("id: 1\nevent: queued\ndata: {\"id\":1}\n\n"));
    CHECK(memcmp(l.frames[0], "id: 1\nevent: queued\ndata: {\"id\":1}\n\n", l.lens[0]) == 0);
    n = l.lens[1];
    CHECK(n == strlen("id: 2\nevent: progress\ndata: a\ndata: b\ndata: c\n\n"));
    CHECK(memcmp(l.frames[1], "id: 2\nevent: progress\ndata: a\ndata: b\ndata: c\n\n", n) == 0);
    CHECK_EQ(sm_evlog_append(&l, "Bad", "x"), SM_EINVAL);
    CHECK_EQ(sm_evlog_append(&l, "", "x"), SM_EINVAL);
    CHECK_EQ(sm_evlog_append(&l, "a\nb", "x"), SM_EINVAL);
    CHECK_EQ(l.n, 2);
    sm_evlog_free(&l);
    CHECK_EQ(l.n, 0);
}

static void resume_index(void)
{
    CHECK_EQ(sm_evlog_resume_index(NULL, 5), 0);
    CHECK_EQ(sm_evlog_resume_index("", 5), 0);
    CHECK_EQ(sm_evlog_resume_index("3", 5), 3);
    CHECK_EQ(sm_evlog_resume_index("3 ", 5), 3);
    CHECK_EQ(sm_evlog_resume_index("99", 5), 5);
    CHECK_EQ(sm_evlog_resume_index("-1", 5), 0);
    CHECK_EQ(sm_evlog_resume_index("2x", 5), 0);
    CHECK_EQ(sm_evlog_resume_index("99999999999999999999999", 5), 5);
}

static void read_in_small_pieces(void)
{
    sm_evlog l;
    char whole[4096], buf[7];
    size_t wn = 0, idx = 0, off = 0, k, got = 0;
    char out[4096];
    sm_evlog_init(&l);
    for (int i = 0; i < 40; i++) {   /* also grows the arrays past their first capacity */
        char d[32];
        snprintf(d, sizeof d, "{\"k\":%d}", i);
        REQUIRE(sm_evlog_append(&l, "progress", d) == SM_OK);
    }
    for (size_t i = 0; i < l.n; i++) {
        memcpy(whole + wn, l.frames[i], l.lens[i]);
        wn += l.lens[i];
    }
    while ((k = sm_evlog_read(&l, &idx, &off, buf, sizeof buf)) > 0) {
        memcpy(out + got, buf, k);
        got += k;
    }
    CHECK_EQ(got, wn);
    CHECK(memcmp(out, whole, wn) == 0);
    CHECK_EQ(idx, 40);
    CHECK_EQ(off, 0);
    /* resume from the middle: exactly the later frames */
    idx = sm_evlog_resume_index("38", l.n);
    off = 0;
    k = sm_evlog_read(&l, &idx, &off, out, sizeof out);
    CHECK_EQ(k, l.lens[38] + l.lens[39]);
    CHECK(strncmp(out, "id: 39\n", 7) == 0);
    sm_evlog_free(&l);
}

TEST_MAIN("evlog", T(frames_are_sse), T(resume_index), T(read_in_small_pieces))
