/* buf.c - see buf.h. */
#include "pipeline/common/buf.h"

#include <stdlib.h>

#include "formats/alloc.h"

void kp_buf_put(kp_buf *b, const void *data, size_t n)
{
	if (b->oom)
		return;
	if (b->len + n + 1 > b->cap) {
		size_t cap = b->cap;
		while (b->len + n + 1 > cap)
			cap = cap ? cap * 2 : 1 << 16;
		char *ns = kf_realloc(b->s, cap);
		if (!ns) {
			b->oom = true;
			return;
		}
		b->s = ns;
		b->cap = cap;
	}
	memcpy(b->s + b->len, data, n);
	b->len += n;
	b->s[b->len] = 0;
}

void kp_buf_free(kp_buf *b)
{
	free(b->s);
	b->s = NULL;
	b->len = b->cap = 0;
	b->oom = false;
}
