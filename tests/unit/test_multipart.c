/* Tests of server/multipart.c: curl-style bodies, binary parts kept byte for byte, quoting,
 * preamble and epilogue, and every malformed shape refused with a reason. */
#include <string.h>
#include "check.h"
#include "server/multipart.h"

static size_t build(char *out, const char *boundary, const unsigned char *bin, size_t bn)
{
    size_t n = 0;
    n += (size_t)sprintf(out + n, "--%s\r\nContent-Disposition: form-data; name=\"mesh\"; "
                         "filename=\"bunny.drc\"\r\nContent-Type: application/octet-stream"
                         "\r\n\r\n", boundary);
    memcpy(out + n, bin, bn);
    n += bn;
    n += (size_t)sprintf(out + n, "\r\n--%s\r\nContent-Disposition: form-data; name=params\r\n"
                         "Content-Type: application/json\r\n\r\n{\"layers\":2}\r\n--%s--\r\n",
                         boundary, boundary);
    return n;
}

static void binary_part_intact(void)
{
    unsigned char bin[1024];
    static char body[4096];
    sm_mp_part parts[4];
    size_t np = 0, n;
    sm_report r;
    /* every byte value, plus sequences that look like line breaks and near-delimiters */
    for (int i = 0; i < 256; i++)
        bin[i] = (unsigned char)i;
    memcpy(bin + 256, "\r\n--XYZ\r\n--X\r\n\r\n\0\0--", 20);
    for (int i = 276; i < 1024; i++)
        bin[i] = (unsigned char)(i * 7);
    n = build(body, "------------------------d74496d66958873e", bin, sizeof bin);
    sm_report_init(&r);
    CHECK_EQ(sm_multipart_parse(body, n, "------------------------d74496d66958873e", parts, 4, &np,
                                &r), SM_OK);
    CHECK_STR(r.error, "");
    REQUIRE(np == 2);
    CHECK_STR(parts[0].name, "mesh");
    CHECK_STR(parts[0].filename, "bunny.drc");
    CHECK_STR(parts[0].content_type, "application/octet-stream");
    CHECK_EQ(parts[0].len, sizeof bin);
    CHECK(memcmp(parts[0].data, bin, sizeof bin) == 0);
    CHECK_STR(parts[1].name, "params");
    CHECK_EQ(parts[1].len, 12);
    CHECK(memcmp(parts[1].data, "{\"layers\":2}", 12) == 0);
}

static void boundary_from_content_type(void)
{
    char b[SM_MP_MAX_BOUNDARY + 1];
    sm_report r;
    sm_report_init(&r);
    CHECK(sm_multipart_is_form("multipart/form-data; boundary=abc"));
    CHECK(sm_multipart_is_form("Multipart/Form-Data;boundary=abc"));
    CHECK(!sm_multipart_is_form("multipart/form-database"));
    CHECK(!sm_multipart_is_form("application/x-draco"));
    CHECK(!sm_multipart_is_form(NULL));
    CHECK_EQ(sm_multipart_boundary("multipart/form-data; boundary=abc", b, &r), SM_OK);
    CHECK_STR(b, "abc");
    CHECK_EQ(sm_multipart_boundary("multipart/form-data; charset=utf-8; boundary=\"a b;c\"", b,
                                   &r), SM_OK);
    CHECK_STR(b, "a b;c");
    CHECK_EQ(sm_multipart_boundary("multipart/form-data;BOUNDARY=Q", b, &r), SM_OK);
    CHECK_STR(b, "Q");
    CHECK_EQ(sm_multipart_boundary("multipart/form-data", b, &r), SM_EPARSE);
    CHECK_STR(r.error, "Content-Type: multipart/form-data without a boundary parameter");
    sm_report_init(&r);
    CHECK_EQ(sm_multipart_boundary("multipart/form-data; boundary=", b, &r), SM_EPARSE);
    sm_report_init(&r);
    CHECK_EQ(sm_multipart_boundary("multipart/form-data; boundary=\"abc", b, &r), SM_EPARSE);
    sm_report_init(&r);
    CHECK_EQ(sm_multipart_boundary("multipart/form-data; boundary=aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa"
                                   "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa", b, &r),
             SM_EPARSE);
    CHECK(strstr(r.error, "1..70") != NULL);
}

static void preamble_epilogue_and_empty_part(void)
{
    const char *body = "This is a preamble.\r\n--B\r\nContent-Disposition: form-data; name=\"a\""
                       "\r\n\r\n\r\n--B\r\nContent-Disposition: form-data; name=\"b\"\r\n\r\nxy"
                       "\r\n--B--\r\nepilogue bytes --B\r\n";
    sm_mp_part parts[4];
    size_t np = 0;
    sm_report r;
    sm_report_init(&r);
    CHECK_EQ(sm_multipart_parse(body, strlen(body), "B", parts, 4, &np, &r), SM_OK);
    REQUIRE(np == 2);
    CHECK_STR(parts[0].name, "a");
    CHECK_EQ(parts[0].len, 0);
    CHECK_STR(parts[1].name, "b");
    CHECK_EQ(parts[1].len, 2);
}

static sm_status parse(const char *body, sm_report *r, size_t max)
{
    sm_mp_part parts[4];
    size_t np = 0;
    sm_report_init(r);
    return sm_multipart_parse(body, strlen(body), "B", parts, max, &np, r);
}

static void malformed_bodies(void)
{
    sm_report r;
    CHECK_EQ(parse("no delimiter at all", &r, 4), SM_EPARSE);
    CHECK_STR(r.error, "multipart: boundary 'B' not found in the body");
    CHECK_EQ(parse("--B\r\nContent-Disposition: form-data; name=\"a\"\r\n\r\ndata without end",
                   &r, 4), SM_EPARSE);
    CHECK(strstr(r.error, "no closing boundary") != NULL);
    CHECK_EQ(parse("--B\r\nContent-Disposition: form-data; name=\"a\"\r\n", &r, 4), SM_EPARSE);
    CHECK(strstr(r.error, "unterminated part headers") != NULL);
    CHECK_EQ(parse("--B\r\nContent-Type: text/plain\r\n\r\nx\r\n--B--", &r, 4), SM_EPARSE);
    CHECK(strstr(r.error, "no Content-Disposition name") != NULL);
    CHECK_EQ(parse("--B\r\nContent-Disposition: attachment; name=a\r\n\r\nx\r\n--B--", &r, 4),
             SM_EPARSE);
    CHECK(strstr(r.error, "not form-data") != NULL);
    CHECK_EQ(parse("--B\r\nno colon here\r\n\r\nx\r\n--B--", &r, 4), SM_EPARSE);
    CHECK_EQ(parse("--Bjunk\r\n", &r, 4), SM_EPARSE);
    CHECK(strstr(r.error, "expected CRLF") != NULL);
    CHECK_EQ(parse("--B\nContent-Disposition: form-data; name=a\n\nx\n--B--", &r, 4), SM_EPARSE);
    CHECK_EQ(parse("--B\r\nContent-Disposition: form-data; name=\"a\r\n\r\nx\r\n--B--", &r, 4),
             SM_EPARSE);
    CHECK_EQ(parse("--B\r\nContent-Disposition: form-data; name=a\r\n\r\n1\r\n"
                   "--B\r\nContent-Disposition: form-data; name=b\r\n\r\n2\r\n--B--", &r, 1),
             SM_ELIMIT);
    CHECK_STR(r.error, "multipart: more than 1 parts");
}

static void huge_header_block_is_elimit(void)
{
    static char body[20000];
    sm_report r;
    strcpy(body, "--B\r\nContent-Disposition: form-data; name=a\r\nX-Pad: ");
    memset(body + strlen(body), 'p', 10000);
    strcat(body, "\r\n\r\nx\r\n--B--");
    CHECK_EQ(parse(body, &r, 4), SM_ELIMIT);
    CHECK(strstr(r.error, "exceed 8192 bytes") != NULL);
}

static void every_truncation_is_refused(void)
{
    unsigned char bin[64];
    static char body[1024];
    size_t n;
    for (int i = 0; i < 64; i++)
        bin[i] = (unsigned char)(255 - i);
    n = build(body, "B", bin, sizeof bin);
    /* Every cut before the close delimiter "\r\n--B--" must fail cleanly: an error with a
     * reason, no crash, no part reaching past the cut. */
    for (size_t cut = 0; cut + 9 < n; cut++) {
        sm_mp_part parts[4];
        size_t np = 0;
        sm_report r;
        sm_status st;
        sm_report_init(&r);
        st = sm_multipart_parse(body, cut, "B", parts, 4, &np, &r);
        for (size_t k = 0; k < np; k++)
            CHECK((const char *)parts[k].data + parts[k].len <= body + cut);
        CHECK(st != SM_OK);
        CHECK(r.error[0] != '\0');
    }
}

TEST_MAIN("multipart", T(binary_part_intact), T(boundary_from_content_type),
          T(preamble_epilogue_and_empty_part), T(malformed_bodies), T(huge_header_block_is_elimit),
          T(every_truncation_is_refused))
