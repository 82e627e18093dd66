/* shelld: one line per event on stderr: "TIME LEVEL job=ID message". Levels are ordered;
 * lines above the configured level are dropped. Thread-safe (each line is one write). */
#ifndef SM_LOG_H
#define SM_LOG_H

typedef enum sm_log_level { SM_LOG_ERROR, SM_LOG_WARN, SM_LOG_INFO, SM_LOG_DEBUG } sm_log_level;

void sm_log_set_level(sm_log_level l);
int sm_log_enabled(sm_log_level l);
/* "error" "warn" "info" "debug" -> level; -1 when unknown. */
int sm_log_level_from_name(const char *name, sm_log_level *out);
/* job may be NULL ("-" is written). */
void sm_log(sm_log_level l, const char *job, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

#define SM_LOGE(job, ...) sm_log(SM_LOG_ERROR, job, __VA_ARGS__)
#define SM_LOGW(job, ...) sm_log(SM_LOG_WARN, job, __VA_ARGS__)
#define SM_LOGI(job, ...) sm_log(SM_LOG_INFO, job, __VA_ARGS__)
#define SM_LOGD(job, ...) \
    do { if (sm_log_enabled(SM_LOG_DEBUG)) sm_log(SM_LOG_DEBUG, job, __VA_ARGS__); } while (0)

#endif
