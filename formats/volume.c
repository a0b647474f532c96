/* volume.c - the .kvol container: explicit little-endian bytes, a section table with a
 * CRC-32C per section, strict reading (every byte of a file is covered by a checksum or must
 * be zero padding). Layout: formats/README.md, "GI volume files". */
#include "formats/volume.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "formats/alloc.h"
#include "formats/atomic_write.h"
#include "formats/crc32c.h"
#include "formats/read_file.h"

static const uint8_t kvol_magic[8] = {0xAB, 'K', 'V', 'O', 'L', 0x0D, 0x0A, 0x1A};

enum {
	FILE_HEADER = 32,      /* magic, version, counts, size, table crc */
	TABLE_ENTRY = 32,      /* tag, flags, offset, size, crc, reserved */
	SECTION_ALIGN = 16,    /* every section starts on 16 bytes: SIMD loads, direct upload */
	MAX_SECTIONS = 64,
	HEAD_FIXED = 316,      /* HEAD bytes before the name and wad strings */
	SECTION_REQUIRED = 1,  /* flag: a reader that does not know the tag must refuse the file */
	MAX_DIM = 4096,
};
#define MAX_VOXELS ((uint64_t)1 << 28) /* 2^28 voxels = 4 GiB of float textures: a sanity bound */

/* Section tags as little-endian u32 of their 4 ASCII characters. */
#define TAG(a, b, c, d) ((uint32_t)(a) | (uint32_t)(b) << 8 | (uint32_t)(c) << 16 | (uint32_t)(d) << 24)
#define TAG_HEAD TAG('H', 'E', 'A', 'D')
#define TAG_SHC0 TAG('S', 'H', 'C', '0')
#define TAG_INDR TAG('I', 'N', 'D', 'R')
#define TAG_BLKS TAG('B', 'L', 'K', 'S')

static const char *const tex_names[4] = {
	"band 0", "band 1 y", "band 1 z", "band 1 x",
};

/* ---- little-endian primitives, byte by byte (no struct dumps: padding, host order) ---- */

static void put_u16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
static void put_u32(uint8_t *p, uint32_t v)
{
	for (int i = 0; i < 4; i++)
		p[i] = (uint8_t)(v >> (8 * i));
}
static void put_u64(uint8_t *p, uint64_t v)
{
	for (int i = 0; i < 8; i++)
		p[i] = (uint8_t)(v >> (8 * i));
}
static void put_f32(uint8_t *p, float f) { uint32_t v; memcpy(&v, &f, 4); put_u32(p, v); }
static void put_f64(uint8_t *p, double f) { uint64_t v; memcpy(&v, &f, 8); put_u64(p, v); }
static uint16_t get_u16(const uint8_t *p) { return (uint16_t)(p[0] | p[1] << 8); }
static uint32_t get_u32(const uint8_t *p)
{
	return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}
static uint64_t get_u64(const uint8_t *p) { return (uint64_t)get_u32(p) | (uint64_t)get_u32(p + 4) << 32; }
static float get_f32(const uint8_t *p) { uint32_t v = get_u32(p); float f; memcpy(&f, &v, 4); return f; }
static double get_f64(const uint8_t *p) { uint64_t v = get_u64(p); double f; memcpy(&f, &v, 8); return f; }

static size_t align_up(size_t x, size_t a) { return (x + a - 1) / a * a; }

static void tag_text(uint32_t tag, char out[5])
{
	for (int i = 0; i < 4; i++) {
		char ch = (char)(tag >> (8 * i));
		out[i] = (ch >= 0x20 && ch < 0x7f) ? ch : '?';
	}
	out[4] = 0;
}

/* Human name of a section for messages ("section 'SHC1' (band 1 y)"). */
static void section_name(uint32_t tag, char *buf, size_t cap)
{
	char t[5];
	tag_text(tag, t);
	const char *what = "unknown";
	if (tag == TAG_HEAD)
		what = "header";
	else if (tag == TAG_INDR)
		what = "indirection";
	else if (tag == TAG_BLKS)
		what = "block scale and bias";
	else if (tag >= TAG_SHC0 && tag <= TAG_SHC0 + (3u << 24))
		what = (tag - TAG_SHC0) % (1u << 24) == 0 ? tex_names[(tag - TAG_SHC0) >> 24] : "unknown";
	snprintf(buf, cap, "section '%s' (%s)", t, what);
}

/* ---- writing ---- */

typedef struct section_plan {
	uint32_t tag, flags;
	size_t offset, size;
} section_plan;

static size_t head_size(const kf_volume *v)
{
	return HEAD_FIXED + strlen(v->name ? v->name : "") + strlen(v->wad ? v->wad : "");
}

static int check_volume(const kf_volume *v, kf_error *err)
{
	const char *nm = v->name ? v->name : "";
	if (v->band0 >= KF_BAND0_FORMAT_COUNT || v->band1 >= KF_BAND1_FORMAT_COUNT)
		return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': invalid texture format", nm);
	for (int a = 0; a < 3; a++)
		if (v->dims[a] < 1 || v->dims[a] > MAX_DIM)
			return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': dimension %u out of 1..%d", nm,
				v->dims[a], MAX_DIM);
	if ((uint64_t)kf_volume_voxels(v) > MAX_VOXELS)
		return kf_fail(err, KF_ERR_LIMIT, "volume '%s': too many voxels", nm);
	for (int c = 0; c < 4; c++)
		if (!v->tex[c])
			return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': %s texture missing (not encoded)",
				nm, tex_names[c]);
	if (strlen(nm) > 0xffff || (v->wad && strlen(v->wad) > 0xffff))
		return kf_fail(err, KF_ERR_LIMIT, "volume '%s': name or wad longer than 65535 bytes", nm);
	if (v->indirection) {
		uint64_t cells = (uint64_t)v->indirection_dims[0] * v->indirection_dims[1] *
			v->indirection_dims[2];
		if (cells == 0 || cells > MAX_VOXELS)
			return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': invalid indirection dims", nm);
	}
	if (v->layout > 1 || (v->layout == 1 && !v->indirection) || (v->block_scale_bias &&
		v->layout != 1))
		return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': layout %u without its indirection",
			nm, v->layout);
	if (!(v->inset >= 0 && v->inset < 0.5f) || (v->inset != 0 && v->layout != 1))
		return kf_fail(err, KF_ERR_INTERNAL, "volume '%s': cell inset %g (layout %u)", nm,
			(double)v->inset, v->layout);
	return 0;
}

static uint32_t plan_sections(const kf_volume *v, section_plan *s, size_t *total)
{
	uint32_t n = 0;
	size_t vox = kf_volume_voxels(v);
	s[n++] = (section_plan){TAG_HEAD, SECTION_REQUIRED, 0, head_size(v)};
	for (int c = 0; c < 4; c++)
		s[n++] = (section_plan){TAG_SHC0 + ((uint32_t)c << 24), SECTION_REQUIRED, 0,
			vox * kf_volume_texel_bytes(v, c)};
	if (v->indirection) {
		size_t cells = (size_t)v->indirection_dims[0] * v->indirection_dims[1] *
			v->indirection_dims[2];
		/* required in layout 1: the textures mean nothing without it */
		s[n++] = (section_plan){TAG_INDR, v->layout == 1 ? SECTION_REQUIRED : 0, 0, 12 + cells * 4};
		if (v->block_scale_bias)
			s[n++] = (section_plan){TAG_BLKS, SECTION_REQUIRED, 0, cells * 96};
	}
	size_t off = FILE_HEADER + (size_t)n * TABLE_ENTRY;
	for (uint32_t i = 0; i < n; i++) {
		off = align_up(off, SECTION_ALIGN);
		s[i].offset = off;
		off += s[i].size;
	}
	*total = off;
	return n;
}

size_t kf_volume_serialized_size(const kf_volume *v)
{
	if (check_volume(v, NULL) != 0)
		return 0;
	section_plan s[8];
	size_t total;
	plan_sections(v, s, &total);
	return total;
}

static void write_head(const kf_volume *v, uint8_t *p)
{
	put_u32(p + 0, v->dims[0]);
	put_u32(p + 4, v->dims[1]);
	put_u32(p + 8, v->dims[2]);
	put_u32(p + 12, (uint32_t)v->priority);
	for (int i = 0; i < 16; i++)
		put_f64(p + 16 + 8 * i, v->transform.m[i]);
	put_f64(p + 144, v->voxel_size);
	/* voxel mapping 0: cell-centred (layout 1: cells span the box); 1: layout 1's cells inset
	 * from the box's faces by the f32 at 180 */
	put_u32(p + 152, v->inset != 0 ? 1 : 0);
	put_u32(p + 156, (uint32_t)v->band0);
	put_u32(p + 160, (uint32_t)v->band1);
	put_u32(p + 164, v->layout); /* 0: uniform grid, 1: variable resolution (atlas) */
	for (int a = 0; a < 3; a++) /* atlas dims: the textures' size, = dims in both layouts */
		put_u32(p + 168 + 4 * a, v->dims[a]);
	put_f32(p + 180, v->inset != 0 ? v->inset : 0.0f); /* all bits 0 unless mapping 1 */
	memcpy(p + 184, v->bake_key, 32);
	for (int c = 0; c < 3; c++)
		for (int ch = 0; ch < 4; ch++) {
			put_f32(p + 216 + 16 * c + 4 * ch, v->scale[c][ch]);
			put_f32(p + 264 + 16 * c + 4 * ch, v->bias[c][ch]);
		}
	const char *nm = v->name ? v->name : "", *wad = v->wad ? v->wad : "";
	size_t nl = strlen(nm), wl = strlen(wad);
	put_u16(p + 312, (uint16_t)nl);
	put_u16(p + 314, (uint16_t)wl);
	memcpy(p + HEAD_FIXED, nm, nl);
	memcpy(p + HEAD_FIXED + nl, wad, wl);
}

static void write_texture(const kf_volume *v, int c, uint8_t *p)
{
	size_t n = kf_volume_voxels(v) * 4;
	if (c == 0 && v->band0 == KF_BAND0_HALF) {
		const uint16_t *h = v->tex[0];
		for (size_t i = 0; i < n; i++)
			put_u16(p + 2 * i, h[i]);
	} else if (c > 0 && v->band1 == KF_BAND1_UNORM8) {
		memcpy(p, v->tex[c], n);
	} else {
		const float *f = v->tex[c];
		for (size_t i = 0; i < n; i++)
			put_f32(p + 4 * i, f[i]);
	}
}

int64_t kf_volume_serialize(const kf_volume *v, void *buf, size_t cap, kf_error *err)
{
	if (check_volume(v, err) != 0)
		return -1;
	section_plan s[8];
	size_t total;
	uint32_t n = plan_sections(v, s, &total);
	if (cap < total)
		return kf_fail(err, KF_ERR_LIMIT, "volume '%s': buffer of %zu bytes, file needs %zu",
			v->name ? v->name : "", cap, total);
	uint8_t *p = buf;
	memset(p, 0, total); /* padding and reserved fields are zero; readers check it */
	for (uint32_t i = 0; i < n; i++) {
		uint8_t *d = p + s[i].offset;
		if (s[i].tag == TAG_HEAD) {
			write_head(v, d);
		} else if (s[i].tag == TAG_INDR) {
			for (int a = 0; a < 3; a++)
				put_u32(d + 4 * a, v->indirection_dims[a]);
			for (size_t k = 0; k < (s[i].size - 12) / 4; k++)
				put_u32(d + 12 + 4 * k, v->indirection[k]);
		} else if (s[i].tag == TAG_BLKS) {
			for (size_t k = 0; k < s[i].size / 4; k++)
				put_f32(d + 4 * k, v->block_scale_bias[k]);
		} else {
			write_texture(v, (int)(s[i].tag >> 24) - '0', d);
		}
		uint8_t *e = p + FILE_HEADER + (size_t)i * TABLE_ENTRY;
		put_u32(e + 0, s[i].tag);
		put_u32(e + 4, s[i].flags);
		put_u64(e + 8, s[i].offset);
		put_u64(e + 16, s[i].size);
		put_u32(e + 24, kf_crc32c(0, d, s[i].size));
	}
	memcpy(p, kvol_magic, 8);
	put_u16(p + 8, KF_VOLUME_MAJOR);
	put_u16(p + 10, KF_VOLUME_MINOR);
	put_u32(p + 12, n);
	put_u64(p + 16, total);
	uint32_t crc = kf_crc32c(0, p, 24);
	crc = kf_crc32c(crc, p + FILE_HEADER, (size_t)n * TABLE_ENTRY);
	put_u32(p + 24, crc);
	return (int64_t)total;
}

int64_t kf_volume_write(const char *path, const kf_volume *v, kf_error *err)
{
	size_t size = kf_volume_serialized_size(v);
	if (size == 0) {
		check_volume(v, err);
		kf_error_prefix(err, "%s", path);
		return -1;
	}
	uint8_t *buf = kf_malloc(size);
	if (!buf)
		return kf_nomem(err, "%s: volume file image", path);
	int64_t n = kf_volume_serialize(v, buf, size, err);
	if (n < 0 || kf_write_atomic(path, buf, size, err) != 0) {
		free(buf);
		return -1;
	}
	free(buf);
	return n;
}

/* ---- reading ---- */

void kf_volume_free(kf_volume *v)
{
	if (!v)
		return;
	free(v->name);
	free(v->wad);
	for (int c = 0; c < 4; c++)
		free(v->tex[c]);
	free(v->indirection);
	free(v->block_scale_bias);
	memset(v, 0, sizeof *v);
}

static int parse_head(const uint8_t *p, size_t size, uint16_t minor, const char *what, kf_volume *v,
	kf_error *err)
{
	const char *sec = "section 'HEAD' (header)";
	if (size < HEAD_FIXED)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: %s: %zu bytes, at least %d expected", what, sec,
			size, HEAD_FIXED);
	for (int a = 0; a < 3; a++) {
		v->dims[a] = get_u32(p + 4 * a);
		if (v->dims[a] < 1 || v->dims[a] > MAX_DIM)
			return kf_fail(err, KF_ERR_CORRUPT, "%s: %s: dimension %u out of 1..%d", what, sec,
				v->dims[a], MAX_DIM);
	}
	if ((uint64_t)kf_volume_voxels(v) > MAX_VOXELS)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: %s: too many voxels", what, sec);
	v->priority = (int32_t)get_u32(p + 12);
	for (int i = 0; i < 16; i++)
		v->transform.m[i] = get_f64(p + 16 + 8 * i);
	if (!kf_mat4_valid(&v->transform))
		return kf_fail(err, KF_ERR_CORRUPT, "%s: %s: box transform is not an invertible affine "
			"matrix", what, sec);
	v->voxel_size = get_f64(p + 144);
	uint32_t mapping = get_u32(p + 152), b0 = get_u32(p + 156), b1 = get_u32(p + 160);
	uint32_t layout = get_u32(p + 164);
	if (mapping > 1)
		return kf_fail(err, KF_ERR_VERSION, "%s: %s: voxel mapping %u is unknown to this kiln "
			"(reads 0, cell-centred, and 1, inset cells)", what, sec, mapping);
	if (layout > 1)
		return kf_fail(err, KF_ERR_VERSION, "%s: %s: layout %u is unknown to this kiln (reads 0, "
			"uniform, and 1, variable resolution)", what, sec, layout);
	v->layout = layout;
	if (mapping == 1) {
		float r = get_f32(p + 180);
		if (layout != 1)
			return kf_fail(err, KF_ERR_CORRUPT, "%s: %s: voxel mapping 1 (inset cells) in layout "
				"%u; only layout 1 (variable resolution) has cells", what, sec, layout);
		if (minor < 1)
			return kf_fail(err, KF_ERR_CORRUPT, "%s: %s: voxel mapping 1 (inset cells) in a "
				"version 1.%u file; it came with 1.1", what, sec, minor);
		if (!(r > 0 && r < 0.5f))
			return kf_fail(err, KF_ERR_CORRUPT, "%s: %s: cell inset %g is outside (0, 0.5)", what,
				sec, (double)r);
		v->inset = r;
	} else if (get_u32(p + 180) != 0) {
		return kf_fail(err, KF_ERR_CORRUPT, "%s: %s: reserved field not zero (voxel mapping 0 has "
			"no inset)", what, sec);
	}
	if (b0 >= KF_BAND0_FORMAT_COUNT || b1 >= KF_BAND1_FORMAT_COUNT)
		return kf_fail(err, KF_ERR_VERSION, "%s: %s: texture format %u/%u is unknown to this "
			"kiln", what, sec, b0, b1);
	v->band0 = (kf_band0_format)b0;
	v->band1 = (kf_band1_format)b1;
	for (int a = 0; a < 3; a++)
		if (get_u32(p + 168 + 4 * a) != v->dims[a])
			return kf_fail(err, KF_ERR_CORRUPT, "%s: %s: atlas dims differ from dims", what, sec);
	memcpy(v->bake_key, p + 184, 32);
	for (int c = 0; c < 3; c++)
		for (int ch = 0; ch < 4; ch++) {
			v->scale[c][ch] = get_f32(p + 216 + 16 * c + 4 * ch);
			v->bias[c][ch] = get_f32(p + 264 + 16 * c + 4 * ch);
		}
	size_t nl = get_u16(p + 312), wl = get_u16(p + 314);
	if (HEAD_FIXED + nl + wl != size)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: %s: name lengths %zu + %zu do not match the "
			"section size %zu", what, sec, nl, wl, size);
	if (memchr(p + HEAD_FIXED, 0, nl + wl))
		return kf_fail(err, KF_ERR_CORRUPT, "%s: %s: NUL byte in a name", what, sec);
	/* on failure the caller's kf_volume_free releases whichever was allocated */
	if (!(v->name = kf_malloc(nl + 1)) || !(v->wad = kf_malloc(wl + 1)))
		return kf_nomem(err, "%s: %s: names", what, sec);
	memcpy(v->name, p + HEAD_FIXED, nl);
	v->name[nl] = 0;
	memcpy(v->wad, p + HEAD_FIXED + nl, wl);
	v->wad[wl] = 0;
	return 0;
}

static int parse_texture(const uint8_t *p, size_t size, int c, const char *what,
	kf_volume *v, kf_error *err)
{
	size_t n = kf_volume_voxels(v), tb = kf_volume_texel_bytes(v, c);
	if (size != n * tb)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: section 'SHC%d' (%s): %zu bytes, %zu expected "
			"for %ux%ux%u texels", what, c, tex_names[c], size, n * tb, v->dims[0], v->dims[1],
			v->dims[2]);
	v->tex[c] = kf_malloc(size);
	if (!v->tex[c])
		return kf_nomem(err, "%s: section 'SHC%d' (%s)", what, c, tex_names[c]);
	if (c == 0 && v->band0 == KF_BAND0_HALF) {
		uint16_t *h = v->tex[c];
		for (size_t i = 0; i < n * 4; i++)
			h[i] = get_u16(p + 2 * i);
	} else if (c > 0 && v->band1 == KF_BAND1_UNORM8) {
		memcpy(v->tex[c], p, size);
	} else {
		float *f = v->tex[c];
		for (size_t i = 0; i < n * 4; i++)
			f[i] = get_f32(p + 4 * i);
	}
	return 0;
}

static int parse_indirection(const uint8_t *p, size_t size, const char *what, kf_volume *v,
	kf_error *err)
{
	if (size < 12)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: section 'INDR' (indirection): too short", what);
	uint64_t cells = 1;
	for (int a = 0; a < 3; a++) {
		v->indirection_dims[a] = get_u32(p + 4 * a);
		cells *= v->indirection_dims[a];
	}
	if (cells == 0 || cells > MAX_VOXELS || size != 12 + cells * 4)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: section 'INDR' (indirection): size %zu does not "
			"match its dims", what, size);
	v->indirection = kf_mallocarray((size_t)cells, 4);
	if (!v->indirection)
		return kf_nomem(err, "%s: section 'INDR' (indirection)", what);
	for (size_t k = 0; k < cells; k++)
		v->indirection[k] = get_u32(p + 12 + 4 * k);
	return 0;
}

/* Layout 1: every cell's block lies inside the atlas; reads the per-block scale and bias. */
static int check_atlas(kf_volume *v, const uint8_t *blks, size_t blks_size, const char *what,
	kf_error *err)
{
	if (!v->indirection)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: layout 1 (variable resolution) without section "
			"'INDR' (indirection)", what);
	size_t cells = (size_t)v->indirection_dims[0] * v->indirection_dims[1] * v->indirection_dims[2];
	for (size_t c = 0; c < cells; c++) {
		uint32_t e = v->indirection[c], k = (1u << (e >> 30)) + 1;
		uint32_t o[3] = {e & 1023u, (e >> 10) & 1023u, (e >> 20) & 1023u};
		for (int a = 0; a < 3; a++)
			if (k < 2 || o[a] + k > v->dims[a])
				return kf_fail(err, KF_ERR_CORRUPT, "%s: section 'INDR' (indirection): cell %zu's "
					"block (%u^3 at %u,%u,%u) is outside the %ux%ux%u atlas", what, c, k, o[0],
					o[1], o[2], v->dims[0], v->dims[1], v->dims[2]);
	}
	if (!blks)
		return 0;
	if (blks_size != cells * 96)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: section 'BLKS' (block scale and bias): %zu bytes, "
			"%zu expected for %zu cells", what, blks_size, cells * 96, cells);
	v->block_scale_bias = kf_malloc(blks_size);
	if (!v->block_scale_bias)
		return kf_nomem(err, "%s: section 'BLKS' (block scale and bias)", what);
	for (size_t k = 0; k < cells * 24; k++)
		v->block_scale_bias[k] = get_f32(blks + 4 * k);
	return 0;
}

typedef struct section_entry {
	uint32_t tag, flags, crc;
	uint64_t offset, size;
} section_entry;

static int cmp_offset(const void *a, const void *b)
{
	const section_entry *x = a, *y = b;
	return x->offset < y->offset ? -1 : x->offset > y->offset;
}

static int parse(const uint8_t *p, size_t size, const char *what, kf_volume *v, kf_error *err)
{
	size_t m = size < 8 ? size : 8;
	if (memcmp(p, kvol_magic, m) != 0)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: not a kiln volume file (bad magic)", what);
	if (size < 12)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: truncated file header (%zu bytes)", what, size);
	uint16_t major = get_u16(p + 8), minor = get_u16(p + 10);
	/* the version is checked before anything else: a newer major may lay out the rest anew */
	if (major > KF_VOLUME_MAJOR)
		return kf_fail(err, KF_ERR_VERSION, "%s: volume file version %u.%u is newer than this "
			"kiln reads (%d.x); rebake or update kiln", what, major, minor, KF_VOLUME_MAJOR);
	if (major < 1)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: invalid volume file version %u.%u", what, major,
			minor);
	if (size < FILE_HEADER)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: truncated file header (%zu of %d bytes)", what,
			size, FILE_HEADER);
	uint32_t count = get_u32(p + 12);
	uint64_t file_size = get_u64(p + 16);
	if (file_size != size)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: file is %zu bytes but its header says %llu (%s)",
			what, size, (unsigned long long)file_size, size < file_size ? "truncated" :
			"trailing bytes");
	if (count < 1 || count > MAX_SECTIONS)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: section count %u out of 1..%d", what, count,
			MAX_SECTIONS);
	size_t table_end = FILE_HEADER + (size_t)count * TABLE_ENTRY;
	if (table_end > size)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: truncated section table", what);
	uint32_t crc = kf_crc32c(0, p, 24);
	crc = kf_crc32c(crc, p + FILE_HEADER, (size_t)count * TABLE_ENTRY);
	if (crc != get_u32(p + 24))
		return kf_fail(err, KF_ERR_CORRUPT, "%s: file header checksum mismatch (stored %08x, "
			"computed %08x)", what, get_u32(p + 24), crc);
	if (get_u32(p + 28) != 0)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: file header: reserved field not zero", what);

	section_entry s[MAX_SECTIONS];
	for (uint32_t i = 0; i < count; i++) {
		const uint8_t *e = p + FILE_HEADER + (size_t)i * TABLE_ENTRY;
		s[i] = (section_entry){get_u32(e), get_u32(e + 4), get_u32(e + 24), get_u64(e + 8),
			get_u64(e + 16)};
		char nm[64];
		section_name(s[i].tag, nm, sizeof nm);
		if (get_u32(e + 28) != 0 || (s[i].flags & ~(uint32_t)SECTION_REQUIRED))
			return kf_fail(err, KF_ERR_CORRUPT, "%s: %s: reserved bits not zero", what, nm);
		if (s[i].offset < table_end || s[i].offset % SECTION_ALIGN || s[i].offset > size ||
			s[i].size > size - s[i].offset)
			return kf_fail(err, KF_ERR_CORRUPT, "%s: %s: offset %llu size %llu outside the file",
				what, nm, (unsigned long long)s[i].offset, (unsigned long long)s[i].size);
		for (uint32_t k = 0; k < i; k++)
			if (s[k].tag == s[i].tag)
				return kf_fail(err, KF_ERR_CORRUPT, "%s: %s appears twice", what, nm);
	}
	/* sections must not overlap, and every byte between them must be zero padding, so that
	 * every byte of the file is covered by a checksum or a check */
	section_entry o[MAX_SECTIONS];
	memcpy(o, s, sizeof(section_entry) * count);
	qsort(o, count, sizeof o[0], cmp_offset);
	uint64_t at = table_end;
	for (uint32_t i = 0; i <= count; i++) {
		uint64_t next = i < count ? o[i].offset : size;
		if (next < at) {
			char nm[64];
			section_name(o[i].tag, nm, sizeof nm);
			return kf_fail(err, KF_ERR_CORRUPT, "%s: %s overlaps the previous section", what, nm);
		}
		for (uint64_t b = at; b < next; b++)
			if (p[b])
				return kf_fail(err, KF_ERR_CORRUPT, "%s: non-zero padding byte at offset %llu",
					what, (unsigned long long)b);
		if (i < count)
			at = o[i].offset + o[i].size;
	}
	for (uint32_t i = 0; i < count; i++) {
		char nm[64];
		section_name(s[i].tag, nm, sizeof nm);
		uint32_t c = kf_crc32c(0, p + s[i].offset, (size_t)s[i].size);
		if (c != s[i].crc)
			return kf_fail(err, KF_ERR_CORRUPT, "%s: %s: checksum mismatch (stored %08x, "
				"computed %08x)", what, nm, s[i].crc, c);
	}
	/* HEAD first: the textures' sizes depend on it */
	const section_entry *head = NULL, *tex[4] = {0}, *indr = NULL, *blks = NULL;
	for (uint32_t i = 0; i < count; i++) {
		uint32_t t = s[i].tag;
		if (t == TAG_HEAD)
			head = &s[i];
		else if (t == TAG_INDR)
			indr = &s[i];
		else if (t == TAG_BLKS)
			blks = &s[i];
		else if ((t & 0x00ffffffu) == (TAG_SHC0 & 0x00ffffffu) && (t >> 24) >= '0' && (t >> 24) <= '3')
			tex[(t >> 24) - '0'] = &s[i];
		else if (s[i].flags & SECTION_REQUIRED) {
			char nm[64];
			section_name(t, nm, sizeof nm);
			return kf_fail(err, KF_ERR_VERSION, "%s: %s is required but unknown to this kiln "
				"(file version %u.%u); update kiln", what, nm, major, minor);
		} /* unknown optional sections are skipped: a newer minor version may add them */
	}
	if (!head)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: section 'HEAD' (header) missing", what);
	if (parse_head(p + head->offset, (size_t)head->size, minor, what, v, err) != 0)
		return -1;
	for (int c = 0; c < 4; c++) {
		if (!tex[c])
			return kf_fail(err, KF_ERR_CORRUPT, "%s: section 'SHC%d' (%s) missing", what, c,
				tex_names[c]);
		if (parse_texture(p + tex[c]->offset, (size_t)tex[c]->size, c, what, v, err) != 0)
			return -1;
	}
	if (indr && parse_indirection(p + indr->offset, (size_t)indr->size, what, v, err) != 0)
		return -1;
	if (v->layout == 1 && check_atlas(v, blks ? p + blks->offset : NULL,
		blks ? (size_t)blks->size : 0, what, err) != 0)
		return -1;
	if (v->layout != 1 && blks)
		return kf_fail(err, KF_ERR_CORRUPT, "%s: section 'BLKS' (block scale and bias) in a "
			"uniform volume", what);
	return 0;
}

int kf_volume_parse(const void *data, size_t size, const char *what, kf_volume *out,
	kf_error *err)
{
	memset(out, 0, sizeof *out);
	if (parse(data, size, what ? what : "volume", out, err) != 0) {
		kf_volume_free(out);
		return -1;
	}
	return 0;
}

int kf_volume_load(const char *path, kf_volume *out, kf_error *err)
{
	memset(out, 0, sizeof *out);
	void *buf;
	size_t len;
	if (kf_read_file(path, &buf, &len, err))
		return -1;
	int rc = kf_volume_parse(buf, len, path, out, err);
	free(buf);
	return rc;
}
