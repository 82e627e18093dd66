/* shelld: the Redis store's result bytes (see redis_int.h): the shell binary
 * (proto/shellbin.h) of attempt A in chunks P res:ID:A:K of CHUNK bytes, written while the
 * runner writes it; a download reads them back, decodes the shell and writes the asked
 * format or renders the cut view from it, as the in-process store does from its result; the
 * tick drops results past --result-ttl and evicts the oldest while the store holds more
 * than --max-results-bytes. */
#include "redis_int.h"
#include "../core/alloc.h"
#include "../proto/shellbin.h"
#include "log.h"

/* KEYS results rsize rbytes queue; ARGV now ttl cap prefix keep group sweep: drops results
 * past the TTL, then the oldest while the store holds more than cap bytes (never keep), and
 * when sweep is 1 the consumers of nodes gone for an hour that hold no entry (a live node
 * reads every second). Returns "xID" for each expired and "eID" for each evicted job. */
static const char lua_tick[] = LUA_DROP
    "local out = {}\n"
    "if ARGV[7] == '1' then\n"
    "  local ok, cs = pcall(redis.call, 'XINFO', 'CONSUMERS', KEYS[4], ARGV[6])\n"
    "  if ok then for _, c in ipairs(cs) do\n"
    "    local f = {}\n"
    "    for i = 1, #c, 2 do f[c[i]] = c[i + 1] end\n"
    "    if f['pending'] == 0 and f['idle'] and f['idle'] > 3600000 then\n"
    "      redis.call('XGROUP', 'DELCONSUMER', KEYS[4], ARGV[6], f['name']) end\n"
    "  end end\n"
    "end\n"
    "local old = redis.call('ZRANGEBYSCORE', KEYS[1], '-inf',\n"
    "  tonumber(ARGV[1]) - tonumber(ARGV[2]),\n"
    "  'LIMIT', 0, 100)\n"
    "for _, id in ipairs(old) do drop(ARGV[4], id, KEYS[1], KEYS[2], KEYS[3])\n"
    "  table.insert(out, 'x' .. id) end\n"
    "while tonumber(redis.call('GET', KEYS[3]) or '0') > tonumber(ARGV[3]) do\n"
    "  local ids = redis.call('ZRANGE', KEYS[1], 0, 1)\n"
    "  local v = ids[1]\n"
    "  if v == ARGV[5] then v = ids[2] end\n"
    "  if not v then break end\n"
    "  drop(ARGV[4], v, KEYS[1], KEYS[2], KEYS[3]) table.insert(out, 'e' .. v)\n"
    "end\n"
    "return out\n";

/* The job's shell binary read back from its chunks into one buffer (*buf, sm_free()), each
 * step checked against the job's record: a chunk evicted or expired meanwhile, or chunks
 * that do not add up to result_bytes, fail with the reason in rep. */
static sm_status shell_load(sm_redis *b, redisContext **c, const char *id, unsigned char **buf,
                            size_t *n, sm_report *rep)
{
    char kj[KEYLEN], kc[KEYLEN + 64], attempt[24] = "";
    long long chunks = 0, bytes = 0;
    size_t got = 0;
    args a = {0};
    redisReply *r;
    sm_status st = SM_OK;
    *buf = NULL;
    *n = 0;
    key(b, kj, "job:", id);
    a_str(&a, "HMGET");
    a_str(&a, kj);
    a_str(&a, "result_chunks");
    a_str(&a, "result_attempt");
    a_str(&a, "result_bytes");
    r = sm__redis_ccmd(c, &a);
    if (is_err(r) || r->type != REDIS_REPLY_ARRAY || r->elements != 3 ||
        r->element[1]->type != REDIS_REPLY_STRING) {
        sm_report_error(rep, "the job's result record could not be read from redis");
        st = SM_EIO;
    } else {
        chunks = r_int(r->element[0]);
        bytes = r_int(r->element[2]);
        snprintf(attempt, sizeof attempt, "%s", r->element[1]->str);
        if (chunks < 0 || bytes < 0 || (unsigned long long)bytes > SIZE_MAX - 1) {
            sm_report_error(rep, "the job's result record says %lld bytes in %lld chunks",
                            bytes, chunks);
            st = SM_EPARSE;
        }
    }
    if (r)
        freeReplyObject(r);
    if (st == SM_OK && !(*buf = sm_malloc_array((size_t)bytes + 1, 1))) {
        sm_report_error(rep, "out of memory for the %lld-byte result", bytes);
        st = SM_ENOMEM;
    }
    for (long long k = 0; st == SM_OK && k < chunks; k++) {
        snprintf(kc, sizeof kc, "%sres:%s:%s:%lld", b->cfg->queue_prefix, id, attempt, k);
        a.n = 0;
        a_str(&a, "GET");
        a_str(&a, kc);
        r = sm__redis_ccmd(c, &a);
        if (is_err(r) || r->type != REDIS_REPLY_STRING) {
            sm_report_error(rep, "chunk %lld of %lld is gone (the result was evicted or "
                            "expired meanwhile, or redis is unreachable)", k, chunks);
            st = SM_EIO;
        } else if (r->len > (size_t)bytes - got) {
            sm_report_error(rep, "the chunks hold more than the %lld bytes recorded", bytes);
            st = SM_EPARSE;
        } else {
            memcpy(*buf + got, r->str, r->len);
            got += r->len;
        }
        if (r)
            freeReplyObject(r);
    }
    if (st == SM_OK && got != (size_t)bytes) {
        sm_report_error(rep, "the chunks hold %zu of the %lld bytes recorded", got, bytes);
        st = SM_EPARSE;
    }
    if (st != SM_OK) {
        sm_free(*buf);
        *buf = NULL;
        return st;
    }
    *n = got;
    return SM_OK;
}

/* Load, decode, then the producer the in-process store runs on its result (pview.h). The
 * connection goes back to the pool before the first byte is written, so a slow client holds
 * none; the binary is freed before the writing, the shell right after it. */
static sm_status shell_produce(void *ctx, const sm_sink *sink)
{
    stream_ctx *x = ctx;
    sm_pview *v = x->arg;
    redisContext *c = sm__redis_pool_live(x->b);
    unsigned char *buf = NULL;
    size_t n = 0;
    sm_mesh *surface = NULL;
    sm_tetmesh *tets = NULL;
    sm_status st;
    if (!c) {
        sm_report_error(&v->rep, "redis is unreachable");
        st = SM_EIO;
    } else {
        st = shell_load(x->b, &c, x->id, &buf, &n, &v->rep);
        if (c)
            sm__redis_pool_put(x->b, c);
    }
    if (st == SM_OK)
        st = sm_shellbin_read(buf, n, &surface, &tets, &v->rep);
    sm_free(buf);
    if (st == SM_OK) {
        v->surface = surface;
        v->tets = tets;
        st = sm_pview_produce(v, sink);
        v->surface = NULL;
        v->tets = NULL;
    }
    sm_mesh_destroy(surface);
    sm_tetmesh_destroy(tets);
    sm_free(x);
    return st;
}

sm_status sm__redis_stream_start(sm_redis *b, const char *id, unsigned long long after,
                                 void *arg, sm_rstream_produce_fn fn,
                                 const sm_rstream_hooks *hooks, sm_rstream **out)
{
    stream_ctx *sc = sm_calloc_array(1, sizeof *sc);
    sm_status st;
    *out = NULL;
    if (!sc)
        return SM_ENOMEM;
    sc->b = b;
    snprintf(sc->id, sizeof sc->id, "%s", id);
    sc->after = after;
    sc->arg = arg;
    st = sm_rstream_start_fn(fn, sc, 256 * 1024, hooks, out);
    if (st != SM_OK)
        sm_free(sc);
    return st;
}

sm_status sm_redis_shell_start(sm_redis *b, const char *id, sm_pview *v,
                               const sm_rstream_hooks *hooks, sm_rstream **out)
{
    return sm__redis_stream_start(b, id, 0, v, shell_produce, hooks, out);
}

int sm__redis_chunks_flush(sm__redis_chunks *cs)
{
    char kc[KEYLEN + 64];
    args a = {0};
    redisReply *r;
    if (cs->n == 0)
        return 0;
    snprintf(kc, sizeof kc, "%sres:%s:%s:%zu", cs->b->cfg->queue_prefix, cs->id, cs->attempt,
             cs->k);
    a_str(&a, "SET");
    a_str(&a, kc);
    a_bin(&a, cs->buf, cs->n);
    a_str(&a, "EX");
    a_int(&a, cs->b->cfg->result_ttl + 60);
    r = sm__redis_ccmd(cs->c, &a);
    if (is_err(r)) {
        cs->failed = 1;
        if (r)
            freeReplyObject(r);
        return -1;
    }
    freeReplyObject(r);
    cs->k++;
    cs->n = 0;
    return 0;
}

static int chunks_write(void *ud, const void *p, size_t n)
{
    sm__redis_chunks *cs = ud;
    const unsigned char *q = p;
    cs->total += n;
    if (cs->total > cs->cap) {
        cs->over = 1;
        return -1;
    }
    while (n > 0) {
        size_t k = CHUNK - cs->n < n ? CHUNK - cs->n : n;
        memcpy(cs->buf + cs->n, q, k);
        cs->n += k;
        q += k;
        n -= k;
        if (cs->n == CHUNK && sm__redis_chunks_flush(cs) != 0)
            return -1;
    }
    return 0;
}

sm_status sm__redis_chunks_open(sm__redis_chunks *cs, sm_redis *b, redisContext **c,
                                const char *id, const char *attempt)
{
    memset(cs, 0, sizeof *cs);
    cs->b = b;
    cs->c = c;
    cs->id = id;
    cs->attempt = attempt;
    cs->cap = b->cfg->max_results_bytes;
    cs->sink.write = chunks_write;
    cs->sink.ud = cs;
    cs->buf = sm_malloc_array(CHUNK, 1);
    return cs->buf ? SM_OK : SM_ENOMEM;
}

void sm__redis_chunks_close(sm__redis_chunks *cs, int drop)
{
    sm_free(cs->buf);
    cs->buf = NULL;
    for (size_t i = 0; drop && i < cs->k && *cs->c; i++) {
        char kc[KEYLEN + 64];
        args a = {0};
        redisReply *r;
        snprintf(kc, sizeof kc, "%sres:%s:%s:%zu", cs->b->cfg->queue_prefix, cs->id,
                 cs->attempt, i);
        a_str(&a, "DEL");
        a_str(&a, kc);
        r = sm__redis_ccmd(cs->c, &a);
        if (r)
            freeReplyObject(r);
    }
}

void sm__redis_tick(sm_redis *b, redisContext **c, const char *keep, int sweep)
{
    char kr[KEYLEN], ks[KEYLEN], kb[KEYLEN], kq[KEYLEN];
    args a;
    redisReply *r;
    key(b, kr, "results", NULL);
    key(b, ks, "rsize", NULL);
    key(b, kb, "rbytes", NULL);
    key(b, kq, "queue", NULL);
    a_eval(&a, lua_tick, 4);
    a_str(&a, kr);
    a_str(&a, ks);
    a_str(&a, kb);
    a_str(&a, kq);
    a_dbl(&a, sm_util_wall());
    a_int(&a, b->cfg->result_ttl);
    a_int(&a, (double)b->cfg->max_results_bytes);
    a_str(&a, b->cfg->queue_prefix);
    a_str(&a, keep);
    a_str(&a, GROUP);
    a_str(&a, sweep ? "1" : "0");
    r = sm__redis_ccmd(c, &a);
    if (r && r->type == REDIS_REPLY_ARRAY)
        for (size_t i = 0; i < r->elements; i++)
            if (r->element[i]->type == REDIS_REPLY_STRING && r->element[i]->len > 1) {
                if (r->element[i]->str[0] == 'e')
                    SM_LOGI(r->element[i]->str + 1, "evicted (shared result store over %zu "
                            "bytes)", b->cfg->max_results_bytes);
                else
                    SM_LOGI(r->element[i]->str + 1, "expired after %.0f s", b->cfg->result_ttl);
            }
    if (r)
        freeReplyObject(r);
}


sm_rb_code sm_redis_stored(sm_redis *b, size_t *succeeded, size_t *bytes)
{
    static const char lua[] =
        "return {redis.call('ZCARD', KEYS[1]), tonumber(redis.call('GET', KEYS[2]) or '0')}\n";
    char kr[KEYLEN], kb[KEYLEN];
    args a;
    redisReply *r;
    *succeeded = *bytes = 0;
    key(b, kr, "results", NULL);
    key(b, kb, "rbytes", NULL);
    a_eval(&a, lua, 2);
    a_str(&a, kr);
    a_str(&a, kb);
    r = sm__redis_pcmd(b, &a);
    if (is_err(r) || r->type != REDIS_REPLY_ARRAY || r->elements != 2) {
        if (r)
            freeReplyObject(r);
        return SM_RB_DOWN;
    }
    *succeeded = r_int(r->element[0]) > 0 ? (size_t)r_int(r->element[0]) : 0;
    *bytes = r_int(r->element[1]) > 0 ? (size_t)r_int(r->element[1]) : 0;
    freeReplyObject(r);
    return SM_RB_OK;
}
