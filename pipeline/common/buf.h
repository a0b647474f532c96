/* buf.h - a growing byte buffer for files kiln writes whole (the build log, the plan state, a
 * flattened wad): appends never fail one by one; out of memory sets oom, later appends do
 * nothing, and the writer checks oom once before it writes. */
#ifndef KILN_BUF_H
#define KILN_BUF_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

typedef struct kp_buf {
	char *s;            /* NUL-terminated when not oom (a text can be used as a string) */
	size_t len, cap;
	bool oom;
} kp_buf;

void kp_buf_put(kp_buf *b, const void *data, size_t n);

static inline void kp_buf_puts(kp_buf *b, const char *s) { kp_buf_put(b, s, strlen(s)); }
static inline void kp_buf_put32(kp_buf *b, uint32_t v) { kp_buf_put(b, &v, 4); }

/* Frees the buffer's bytes; b is empty after. */
void kp_buf_free(kp_buf *b);

#endif
