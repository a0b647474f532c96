/* fuzz_kvol.c - libFuzzer harness for .kvol volume files (formats/volume.c), the files a
 * build reads back from OUT and from the cache.
 *
 * Every input is parsed twice: as it is, and "fixed up": the header's file size set to the
 * input's, and every section's CRC-32C and the table's recomputed, so that mutations get past
 * the checksums into the section parsers (a random mutation almost never keeps a CRC right).
 * A volume that parses must serialize, and its bytes must parse back to a volume that
 * serializes to the same bytes (what kiln accepts it can write, and rewriting is stable). */
#include "formats/volume.h"
#include "formats/crc32c.h"
#include "fuzz_file.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static uint32_t get_u32(const uint8_t *p) { return p[0] | p[1] << 8 | p[2] << 16 | (uint32_t)p[3] << 24; }
static uint64_t get_u64(const uint8_t *p) { return get_u32(p) | (uint64_t)get_u32(p + 4) << 32; }
static void put_u32(uint8_t *p, uint32_t v) { for (int i = 0; i < 4; i++) p[i] = (uint8_t)(v >> 8 * i); }
static void put_u64(uint8_t *p, uint64_t v) { for (int i = 0; i < 8; i++) p[i] = (uint8_t)(v >> 8 * i); }

enum { HEADER = 32, ENTRY = 32 };

static void fix_up(uint8_t *p, size_t size)
{
	if (size < HEADER)
		return;
	put_u64(p + 16, size);
	uint32_t count = get_u32(p + 12);
	if (count > 64 || HEADER + (size_t)count * ENTRY > size)
		return;
	for (uint32_t i = 0; i < count; i++) {
		uint8_t *e = p + HEADER + (size_t)i * ENTRY;
		uint64_t off = get_u64(e + 8), sz = get_u64(e + 16);
		if (off <= size && sz <= size - off)
			put_u32(e + 24, kf_crc32c(0, p + off, (size_t)sz));
	}
	uint32_t crc = kf_crc32c(0, p, 24);
	put_u32(p + 24, kf_crc32c(crc, p + HEADER, (size_t)count * ENTRY));
}

/* The bytes kiln writes for v (malloc'd, size in *n); aborts if it cannot write what it read. */
static uint8_t *write_again(const kf_volume *v, size_t *n)
{
	kf_error err = {0};
	*n = kf_volume_serialized_size(v);
	uint8_t *p = *n ? malloc(*n) : NULL;
	if (!p || kf_volume_serialize(v, p, *n, &err) != (int64_t)*n)
		abort(); /* accepted but not writable: the reader let through an inconsistent volume */
	return p;
}

static void parse(const uint8_t *p, size_t size)
{
	kf_volume v;
	kf_error err = {0};
	if (kf_volume_parse(p, size, "fuzz.kvol", &v, &err) != 0) {
		FUZZ_EXPECT_REASON(err);
		kf_volume_free(&v);
		return;
	}
	/* what kiln accepted it can write, and what it writes reads back to the same bytes */
	size_t n, n2;
	uint8_t *again = write_again(&v, &n);
	kf_volume_free(&v);
	if (kf_volume_parse(again, n, "fuzz.kvol (written again)", &v, &err) != 0)
		abort();
	uint8_t *twice = write_again(&v, &n2);
	if (n2 != n || memcmp(again, twice, n) != 0)
		abort();
	free(again);
	free(twice);
	kf_volume_free(&v);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	parse(data, size);
	uint8_t *copy = malloc(size ? size : 1);
	if (!copy)
		return 0;
	memcpy(copy, data, size);
	fix_up(copy, size);
	parse(copy, size);
	free(copy);
	return 0;
}
