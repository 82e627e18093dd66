/* Tests of server/framing.c: 400 / 411 / 413 from the headers alone. */
#include <string.h>
#include "check.h"
#include "server/framing.h"

static int check(const char *cl1, const char *cl2, const char *te, int body, size_t max,
                 size_t *len, char *detail)
{
    sm_framing f;
    memset(&f, 0, sizeof f);
    if (cl1)
        f.content_length[f.n_content_length++] = cl1;
    if (cl2)
        f.content_length[f.n_content_length++] = cl2;
    if (te)
        f.transfer_encoding[f.n_transfer_encoding++] = te;
    return sm_framing_check(&f, body, max, len, detail, 256);
}

static void cases(void)
{
    char d[256];
    size_t len = 99;
    CHECK_EQ(check("1234", NULL, NULL, 1, 2000, &len, d), 0);
    CHECK_EQ(len, 1234);
    CHECK_EQ(check(NULL, NULL, NULL, 0, 2000, &len, d), 0);
    CHECK_EQ(len, 0);
    CHECK_EQ(check(NULL, NULL, NULL, 1, 2000, &len, d), 411);
    CHECK_STR(d, "a Content-Length header is required");
    CHECK_EQ(check(NULL, NULL, "chunked", 1, 2000, &len, d), 411);
    CHECK(strstr(d, "chunked") != NULL);
    CHECK_EQ(check(NULL, NULL, "Chunked", 0, 2000, &len, d), 0);
    CHECK_EQ(check("5", "5", NULL, 1, 2000, &len, d), 400);
    CHECK_STR(d, "2 Content-Length headers");
    CHECK_EQ(check("5", NULL, "chunked", 1, 2000, &len, d), 400);
    CHECK_STR(d, "both Content-Length and Transfer-Encoding are present");
    CHECK_EQ(check(NULL, NULL, "gzip", 1, 2000, &len, d), 400);
    CHECK(strstr(d, "'gzip'") != NULL);
    CHECK_EQ(check(NULL, NULL, "gzip, chunked", 0, 2000, &len, d), 400);
    CHECK_EQ(check("5, 5", NULL, NULL, 1, 2000, &len, d), 400);
    CHECK_EQ(check("+5", NULL, NULL, 1, 2000, &len, d), 400);
    CHECK_EQ(check("", NULL, NULL, 1, 2000, &len, d), 400);
    CHECK_EQ(check("2001", NULL, NULL, 1, 2000, &len, d), 413);
    CHECK_STR(d, "Content-Length 2001 exceeds the limit of 2000 bytes");
    CHECK_EQ(check("2000", NULL, NULL, 1, 2000, &len, d), 0);
    CHECK_EQ(check("99999999999999999999999999", NULL, NULL, 1, 2000, &len, d), 413);
    CHECK_EQ(check("0", NULL, NULL, 1, 2000, &len, d), 400);
    CHECK_EQ(check("0", NULL, NULL, 0, 2000, &len, d), 0);
}

static void many_headers_counted(void)
{
    sm_framing f;
    char d[256];
    size_t len;
    memset(&f, 0, sizeof f);
    f.n_transfer_encoding = 2;
    f.transfer_encoding[0] = "chunked";
    f.transfer_encoding[1] = "chunked";
    CHECK_EQ(sm_framing_check(&f, 0, 10, &len, d, sizeof d), 400);
    memset(&f, 0, sizeof f);
    f.n_content_length = 9;   /* more than the 4 values kept */
    for (int i = 0; i < 4; i++)
        f.content_length[i] = "1";
    CHECK_EQ(sm_framing_check(&f, 0, 10, &len, d, sizeof d), 400);
    CHECK_STR(d, "9 Content-Length headers");
}

TEST_MAIN("framing", T(cases), T(many_headers_counted))
