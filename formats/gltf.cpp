/* gltf.cpp - kf_scene_load: glTF 2.0 / GLB into the C structs of scene.h.
 *
 * The one C++ file of kiln (docs/design.md): tinygltf parses the JSON/GLB container and the
 * buffers, libdraco decodes KHR_draco_mesh_compression, stb_image decodes PNG/JPEG. This file
 * only converts and checks; kf_scene_free (scene.c) releases what it allocates.
 *
 * Decisions the rest of kiln relies on:
 * - Node paths are the "/"-joined names from the scene root without a leading "/" ("house/door").
 *   A node without a name is "node<i>" (i = glTF index). When siblings share a name, the first
 *   keeps it and the later ones become "name#2", "name#3", ... (skipping any suffix a sibling
 *   already has literally), so paths are unique and stable while the file order is.
 *   kf_node.name stays the glTF name; only the path carries the suffix.
 * - A primitive's uvs are TEXCOORD_n with n the base colour texture's texCoord; without a base
 *   colour texture, the emissive texture's; else 0. An emissive texture on another set than
 *   the base colour's gets a warning (one uv set is stored).
 * - kf_scene.images holds only the images that base colour and emissive textures sample, in
 *   order of first use; other images (normal, metal-rough maps) are neither read nor decoded.
 * - Meshes, materials and lights keep their glTF indices; skipped primitives (points, lines,
 *   no POSITION) are left out of kf_mesh.primitives with a warning.
 * - A scene file without "scenes" gives all parentless nodes as roots.
 *
 * Draco is decoded by tinygltf (TINYGLTF_ENABLE_DRACO) while it parses the meshes; it ignores
 * a failed decode (the accessors are then left without data) and gives the decoded views the
 * Draco attribute's stride although it writes them tightly in the accessor's type, so
 * check_draco verifies and repairs what it produced before anything reads it. */

#include <algorithm>
#include <cerrno>
#include <cfloat>
#include <climits>
#include <cmath>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <memory>
#include <new>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include "formats/alloc.h"

/* tinygltf: no image decoding (we decode only what materials sample) and no loading of
 * external image files (we read only those). Buffers are still loaded by tinygltf. */
#define TINYGLTF_IMPLEMENTATION
#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#define TINYGLTF_ENABLE_DRACO
#include <tiny_gltf.h>

/* stb_image private to this translation unit so no other module's copy can clash. */
#define STB_IMAGE_IMPLEMENTATION
#define STB_IMAGE_STATIC
#define STBI_ONLY_PNG
#define STBI_ONLY_JPEG
/* its allocations are kiln's (alloc.h); the pixels are still released with free() */
#define STBI_MALLOC(sz) kf_malloc(sz)
#define STBI_REALLOC(p, newsz) kf_realloc(p, newsz)
#define STBI_FREE(p) free(p)
#include <stb/stb_image.h>

#include "formats/scene.h"
#include "formats/suggest.h"

namespace {

using tinygltf::Value;

struct LoadError {}; /* thrown after err is filled; caught at the C boundary */

/* A kf_ allocation failed, so kf_alloc_last_failed() knows its size (a std::bad_alloc from
 * operator new, in tinygltf, Draco or the standard library, does not say). */
struct NoMem : std::bad_alloc {};

struct Ctx {
	const char *path;
	std::string root;             /* realpath of the project root; empty = no restriction */
	std::string outside;          /* a file tinygltf asked for outside the root */
	kf_error *err;
	kf_scene *out;
	std::string basedir;
	tinygltf::Model model;
	std::vector<std::string> warnings;
	std::vector<int> image_map;   /* glTF image -> kf image, -1 unused */
	std::vector<int> image_order; /* kf image -> glTF image */
	std::vector<std::string> sides; /* the files read besides the scene, resolved, in order */
	std::vector<std::string> opened; /* every path they were opened by, once */
	std::vector<uint32_t> opened_side; /* the side each led to */
};

[[noreturn]] __attribute__((format(printf, 3, 4))) void fail(Ctx &c, kf_error_id id,
	const char *fmt, ...)
{
	char buf[1900];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(buf, sizeof buf, fmt, ap);
	va_end(ap);
	kf_fail(c.err, id, "%s: %s", c.path, buf);
	throw LoadError{};
}

__attribute__((format(printf, 2, 3))) void warn(Ctx &c, const char *fmt, ...)
{
	char buf[1024];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(buf, sizeof buf, fmt, ap);
	va_end(ap);
	c.warnings.push_back(std::string(c.path) + ": " + buf);
}

char *dupstr(const std::string &s)
{
	char *p = static_cast<char *>(kf_malloc(s.size() + 1));
	if (!p)
		throw NoMem();
	memcpy(p, s.c_str(), s.size() + 1);
	return p;
}

template <class T> T *alloc_array(size_t n)
{
	/* calloc(0) may return NULL; keep a real allocation so NULL always means "failed" */
	T *p = static_cast<T *>(kf_calloc(n ? n : 1, sizeof(T)));
	if (!p)
		throw NoMem();
	return p;
}

/* Reads a whole file; false with errno set on failure. */
bool read_file(const std::string &path, std::vector<unsigned char> &data)
{
	FILE *f = fopen(path.c_str(), "rb");
	if (!f)
		return false;
	data.clear();
	unsigned char buf[65536];
	size_t n;
	try {
		while ((n = fread(buf, 1, sizeof buf, f)) > 0)
			data.insert(data.end(), buf, buf + n);
	} catch (...) { /* std::bad_alloc: close the file on the way out */
		fclose(f);
		throw;
	}
	int bad = ferror(f);
	fclose(f);
	if (bad) {
		errno = EIO;
		return false;
	}
	return true;
}

std::string percent_decode(const std::string &s)
{
	std::string r;
	for (size_t i = 0; i < s.size(); i++) {
		if (s[i] == '%' && i + 2 < s.size() && isxdigit((unsigned char)s[i + 1]) &&
			isxdigit((unsigned char)s[i + 2])) {
			r += static_cast<char>(strtol(s.substr(i + 1, 2).c_str(), nullptr, 16));
			i += 2;
		} else {
			r += s[i];
		}
	}
	return r;
}

/* ---- accessors ---- */

double component(const unsigned char *p, int type, bool normalized)
{
	switch (type) {
	case TINYGLTF_COMPONENT_TYPE_BYTE: {
		int8_t v;
		memcpy(&v, p, 1);
		return normalized ? std::fmax(v / 127.0, -1.0) : v;
	}
	case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: {
		uint8_t v;
		memcpy(&v, p, 1);
		return normalized ? v / 255.0 : v;
	}
	case TINYGLTF_COMPONENT_TYPE_SHORT: {
		int16_t v;
		memcpy(&v, p, 2);
		return normalized ? std::fmax(v / 32767.0, -1.0) : v;
	}
	case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
		uint16_t v;
		memcpy(&v, p, 2);
		return normalized ? v / 65535.0 : v;
	}
	case TINYGLTF_COMPONENT_TYPE_INT: {
		int32_t v;
		memcpy(&v, p, 4);
		return v;
	}
	case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
		uint32_t v;
		memcpy(&v, p, 4);
		return v;
	}
	case TINYGLTF_COMPONENT_TYPE_FLOAT: {
		float v;
		memcpy(&v, p, 4);
		return v;
	}
	default: {
		double v;
		memcpy(&v, p, 8);
		return v;
	}
	}
}

/* The bytes [offset, offset+need) of bufferView bv, after checking that the view lies in its
 * buffer and the range in the view. */
const unsigned char *view_bytes(Ctx &c, int bv, uint64_t offset, uint64_t need,
	const std::string &what)
{
	const tinygltf::Model &m = c.model;
	if (bv < 0 || size_t(bv) >= m.bufferViews.size())
		fail(c, KF_ERR_MISSING, "%s: bufferView %d does not exist", what.c_str(), bv);
	const tinygltf::BufferView &v = m.bufferViews[size_t(bv)];
	if (v.buffer < 0 || size_t(v.buffer) >= m.buffers.size())
		fail(c, KF_ERR_MISSING, "%s: buffer %d of bufferView %d does not exist", what.c_str(),
			v.buffer, bv);
	const tinygltf::Buffer &b = m.buffers[size_t(v.buffer)];
	if (uint64_t(v.byteOffset) + v.byteLength > b.data.size())
		fail(c, KF_ERR_CORRUPT,
			"%s: bufferView %d (bytes %zu..%zu) lies outside buffer %d (%zu bytes)", what.c_str(),
			bv, v.byteOffset, v.byteOffset + v.byteLength, v.buffer, b.data.size());
	if (offset + need > v.byteLength)
		fail(c, KF_ERR_CORRUPT, "%s: reads bytes %llu..%llu of bufferView %d (%zu bytes)",
			what.c_str(), (unsigned long long)offset, (unsigned long long)(offset + need), bv,
			v.byteLength);
	return b.data.data() + v.byteOffset + offset;
}

const tinygltf::Accessor &get_accessor(Ctx &c, int index, const std::string &what)
{
	if (index < 0 || size_t(index) >= c.model.accessors.size())
		fail(c, KF_ERR_MISSING, "%s: accessor %d does not exist", what.c_str(), index);
	const tinygltf::Accessor &a = c.model.accessors[size_t(index)];
	if (tinygltf::GetNumComponentsInType(uint32_t(a.type)) <= 0 ||
		tinygltf::GetComponentSizeInBytes(uint32_t(a.componentType)) <= 0)
		fail(c, KF_ERR_SCHEMA, "%s: accessor %d has an invalid type", what.c_str(), index);
	/* bounded so that count*components fits every int type downstream */
	if (a.count > (size_t(1) << 28))
		fail(c, KF_ERR_LIMIT, "%s: accessor %d has %zu elements (limit 2^28)", what.c_str(),
			index, a.count);
	return a;
}

/* Calls f(element index, pointer to its first component) for every element, the dense part
 * first (zeros when there is no bufferView) and then the sparse substitutions. */
template <class F> void for_each_element(Ctx &c, int index, const std::string &what_in, F f)
{
	std::string what = what_in + " (accessor " + std::to_string(index) + ")";
	const tinygltf::Accessor &a = get_accessor(c, index, what_in);
	size_t csize = size_t(tinygltf::GetComponentSizeInBytes(uint32_t(a.componentType)));
	size_t elem = csize * size_t(tinygltf::GetNumComponentsInType(uint32_t(a.type)));
	if (a.count == 0)
		return;
	if (a.bufferView < 0) {
		static const unsigned char zeros[64] = {0};
		for (size_t i = 0; i < a.count; i++)
			f(i, zeros);
	} else {
		if (size_t(a.bufferView) >= c.model.bufferViews.size())
			fail(c, KF_ERR_MISSING, "%s: bufferView %d does not exist", what.c_str(),
				a.bufferView);
		size_t stride = c.model.bufferViews[size_t(a.bufferView)].byteStride;
		if (!stride)
			stride = elem;
		if (stride < elem)
			fail(c, KF_ERR_SCHEMA, "%s: byteStride %zu is less than the element size %zu",
				what.c_str(), stride, elem);
		const unsigned char *p = view_bytes(c, a.bufferView, a.byteOffset,
			uint64_t(stride) * (a.count - 1) + elem, what);
		for (size_t i = 0; i < a.count; i++)
			f(i, p + i * stride);
	}
	if (a.sparse.isSparse && a.sparse.count > 0) {
		size_t n = size_t(a.sparse.count);
		int it = a.sparse.indices.componentType;
		int isize = tinygltf::GetComponentSizeInBytes(uint32_t(it));
		if (it != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
			it != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
			it != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
			fail(c, KF_ERR_SCHEMA, "%s: sparse indices must be unsigned", what.c_str());
		const unsigned char *ip = view_bytes(c, a.sparse.indices.bufferView,
			uint64_t(a.sparse.indices.byteOffset), uint64_t(isize) * n, what + " sparse indices");
		const unsigned char *vp = view_bytes(c, a.sparse.values.bufferView,
			uint64_t(a.sparse.values.byteOffset), uint64_t(elem) * n, what + " sparse values");
		for (size_t s = 0; s < n; s++) {
			double di = component(ip + s * size_t(isize), it, false);
			if (di >= double(a.count))
				fail(c, KF_ERR_CORRUPT, "%s: sparse index %.0f is out of range (count %zu)",
					what.c_str(), di, a.count);
			f(size_t(di), vp + s * elem);
		}
	}
}

/* A primitive's attribute: its accessor with the element count and components. */
struct Source {
	int accessor = -1;
	size_t count = 0;
	int comps = 0;
	bool present() const { return accessor >= 0; }
};

/* Writes src's elements as floats, dst_comps per element (missing components = pad). */
void fill(Ctx &c, const Source &src, const std::string &what, float *dst, int dst_comps,
	float pad)
{
	const tinygltf::Accessor &a = c.model.accessors[size_t(src.accessor)];
	int ct = a.componentType, n = src.comps;
	size_t csize = size_t(tinygltf::GetComponentSizeInBytes(uint32_t(ct)));
	bool norm = a.normalized;
	for_each_element(c, src.accessor, what, [&](size_t i, const unsigned char *p) {
		float *d = dst + i * size_t(dst_comps);
		for (int k = 0; k < dst_comps; k++)
			d[k] = k < n ? float(component(p + size_t(k) * csize, ct, norm)) : pad;
	});
}

void read_indices(Ctx &c, int index, const std::string &what, std::vector<uint32_t> &out)
{
	const tinygltf::Accessor &a = get_accessor(c, index, what);
	if (a.type != TINYGLTF_TYPE_SCALAR ||
		(a.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
			a.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
			a.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT))
		fail(c, KF_ERR_SCHEMA, "%s: indices must be unsigned scalars", what.c_str());
	out.assign(a.count, 0);
	int ct = a.componentType;
	for_each_element(c, index, what, [&](size_t i, const unsigned char *p) {
		out[i] = uint32_t(component(p, ct, false));
	});
}

/* ---- materials, textures, images ---- */

const char *mesh_name_of(Ctx &c, size_t i, std::string &tmp)
{
	const std::string &n = c.model.meshes[i].name;
	tmp = n.empty() ? "mesh" + std::to_string(i) : n;
	return tmp.c_str();
}

/* KHR_texture_transform: uv' = T(offset) R(rotation) S(scale) uv, the extension's order and
 * sign (rotation counter-clockwise in uv space: [cos sin; -sin cos]); texCoord replaces the
 * texture's set. Every value checked: numbers of the right count, finite. */
void texture_transform(Ctx &c, const Value &x, const std::string &mat, const char *slot,
	kf_texture_ref *r)
{
	std::string what = "material '" + mat + "': the " + slot + " texture's KHR_texture_transform";
	if (!x.IsObject())
		fail(c, KF_ERR_SCHEMA, "%s must be an object", what.c_str());
	auto vec = [&](const char *key, double def, double out[2]) {
		out[0] = out[1] = def;
		const Value &v = x.Get(key);
		if (v.Type() == tinygltf::NULL_TYPE)
			return;
		if (!v.IsArray() || v.ArrayLen() != 2 || !v.Get(0).IsNumber() || !v.Get(1).IsNumber())
			fail(c, KF_ERR_SCHEMA, "%s: %s must be an array of 2 numbers", what.c_str(), key);
		for (int i = 0; i < 2; i++) {
			out[i] = v.Get(i).GetNumberAsDouble();
			if (!std::isfinite(out[i]) || std::fabs(out[i]) > FLT_MAX)
				fail(c, KF_ERR_SCHEMA, "%s: %s[%d] is %g, not a finite float", what.c_str(), key,
					i, out[i]);
		}
	};
	double off[2], sc[2], rot = 0;
	vec("offset", 0, off);
	vec("scale", 1, sc);
	const Value &rv = x.Get("rotation");
	if (rv.Type() != tinygltf::NULL_TYPE) {
		if (!rv.IsNumber() || !std::isfinite(rv.GetNumberAsDouble()))
			fail(c, KF_ERR_SCHEMA, "%s: rotation must be a finite number", what.c_str());
		rot = rv.GetNumberAsDouble();
	}
	const Value &tc = x.Get("texCoord");
	if (tc.Type() != tinygltf::NULL_TYPE) {
		if (!tc.IsInt() || tc.Get<int>() < 0)
			fail(c, KF_ERR_SCHEMA, "%s: texCoord must be a set index (0, 1, ...)", what.c_str());
		r->texcoord = uint32_t(tc.Get<int>());
	}
	double cr = std::cos(rot), sr = std::sin(rot);
	double m[6] = {cr * sc[0], sr * sc[1], off[0], -sr * sc[0], cr * sc[1], off[1]};
	for (int i = 0; i < 6; i++)
		r->transform[i] = float(m[i]);
	r->has_transform = true;
}

kf_texture_ref texture_ref(Ctx &c, const tinygltf::TextureInfo &ti, const std::string &mat,
	const char *slot)
{
	kf_texture_ref r = {-1, uint32_t(ti.texCoord < 0 ? 0 : ti.texCoord), 10497, 10497, false,
		{1, 0, 0, 0, 1, 0}};
	if (ti.index < 0)
		return r;
	if (size_t(ti.index) >= c.model.textures.size())
		fail(c, KF_ERR_MISSING, "material '%s': %s texture %d does not exist", mat.c_str(), slot,
			ti.index);
	auto xf = ti.extensions.find("KHR_texture_transform");
	if (xf != ti.extensions.end())
		texture_transform(c, xf->second, mat, slot, &r);
	const tinygltf::Texture &t = c.model.textures[size_t(ti.index)];
	if (t.sampler >= 0) {
		if (size_t(t.sampler) >= c.model.samplers.size())
			fail(c, KF_ERR_MISSING, "texture %d: sampler %d does not exist", ti.index, t.sampler);
		r.wrap_s = c.model.samplers[size_t(t.sampler)].wrapS;
		r.wrap_t = c.model.samplers[size_t(t.sampler)].wrapT;
	}
	if (t.source < 0) {
		warn(c, "skipping the %s texture of material '%s': texture %d has no image kiln can "
			"decode (PNG or JPEG)", slot, mat.c_str(), ti.index);
		return r;
	}
	if (size_t(t.source) >= c.model.images.size())
		fail(c, KF_ERR_MISSING, "texture %d: image %d does not exist", ti.index, t.source);
	int &mapped = c.image_map[size_t(t.source)];
	if (mapped < 0) {
		mapped = int(c.image_order.size());
		c.image_order.push_back(t.source);
	}
	r.image = mapped;
	return r;
}

void load_materials(Ctx &c)
{
	const tinygltf::Model &m = c.model;
	c.image_map.assign(m.images.size(), -1);
	c.out->materials = alloc_array<kf_material>(m.materials.size());
	c.out->material_count = uint32_t(m.materials.size());
	for (size_t i = 0; i < m.materials.size(); i++) {
		const tinygltf::Material &g = m.materials[i];
		kf_material *o = &c.out->materials[i];
		std::string name = g.name.empty() ? "material" + std::to_string(i) : g.name;
		o->name = dupstr(name);
		const std::vector<double> &bc = g.pbrMetallicRoughness.baseColorFactor;
		for (int k = 0; k < 4; k++)
			o->base_color[k] = bc.size() == 4 ? float(bc[size_t(k)]) : 1.0f;
		double strength = 1.0;
		auto es = g.extensions.find("KHR_materials_emissive_strength");
		if (es != g.extensions.end()) {
			const Value &s = es->second.Get("emissiveStrength");
			if (s.IsNumber())
				strength = s.GetNumberAsDouble();
			else if (s.Type() != tinygltf::NULL_TYPE)
				fail(c, KF_ERR_SCHEMA, "material '%s': emissiveStrength must be a number",
					name.c_str());
		}
		for (int k = 0; k < 3; k++)
			o->emissive[k] = float((g.emissiveFactor.size() == 3 ? g.emissiveFactor[size_t(k)]
									     : 0.0) * strength);
		o->base_color_texture = texture_ref(c, g.pbrMetallicRoughness.baseColorTexture, name,
			"base colour");
		o->emissive_texture = texture_ref(c, g.emissiveTexture, name, "emissive");
		if (o->base_color_texture.image >= 0 && o->emissive_texture.image >= 0 &&
			o->base_color_texture.texcoord != o->emissive_texture.texcoord)
			warn(c, "material '%s': the emissive texture uses TEXCOORD_%u but kiln reads only "
				"the base colour's TEXCOORD_%u", name.c_str(), o->emissive_texture.texcoord,
				o->base_color_texture.texcoord);
		o->double_sided = g.doubleSided;
		o->alpha_cutoff = float(g.alphaCutoff);
		if (g.alphaMode == "OPAQUE" || g.alphaMode.empty())
			o->alpha_mode = KF_ALPHA_OPAQUE;
		else if (g.alphaMode == "MASK")
			o->alpha_mode = KF_ALPHA_MASK;
		else if (g.alphaMode == "BLEND")
			o->alpha_mode = KF_ALPHA_BLEND;
		else
			fail(c, KF_ERR_SCHEMA, "material '%s': alphaMode \"%s\" is not OPAQUE, MASK or BLEND",
				name.c_str(), g.alphaMode.c_str());
		if (!(g.alphaCutoff >= 0) || !std::isfinite(g.alphaCutoff))
			fail(c, KF_ERR_SCHEMA, "material '%s': alphaCutoff %g must be a number >= 0",
				name.c_str(), g.alphaCutoff);
	}
}

bool read_side(Ctx &c, std::vector<unsigned char> *out, std::string *err, const std::string &path);

/* Decodes the images that materials sample (texture_ref listed them) to RGBA8. */
void load_images(Ctx &c)
{
	const tinygltf::Model &m = c.model;
	c.out->images = alloc_array<kf_image>(c.image_order.size());
	c.out->image_count = uint32_t(c.image_order.size());
	for (size_t k = 0; k < c.image_order.size(); k++) {
		size_t gi = size_t(c.image_order[k]);
		const tinygltf::Image &g = m.images[gi];
		std::string name = !g.name.empty() ? g.name : !g.uri.empty() && g.uri.compare(0, 5, "data:")
			? g.uri : "image" + std::to_string(gi);
		kf_image *o = &c.out->images[k];
		o->name = dupstr(name);
		std::string what = "image " + std::to_string(gi) + " '" + name + "'";
		std::vector<unsigned char> file;
		const unsigned char *bytes;
		size_t size;
		if (g.bufferView >= 0) {
			const tinygltf::BufferView *v = size_t(g.bufferView) < m.bufferViews.size()
				? &m.bufferViews[size_t(g.bufferView)] : nullptr;
			size = v ? v->byteLength : 0;
			bytes = view_bytes(c, g.bufferView, 0, size, what);
		} else if (!g.image.empty()) {
			/* a data URI, decoded from base64 by tinygltf and kept by image_bytes */
			bytes = g.image.data();
			size = g.image.size();
		} else {
			std::string file_path = c.basedir + percent_decode(g.uri);
			errno = 0;
			if (g.uri.empty() || !read_side(c, &file, nullptr, file_path)) {
				if (!c.outside.empty())
					fail(c, KF_ERR_PATH, "%s: '%s' leaves the project root %s", what.c_str(),
						c.outside.c_str(), c.root.c_str());
				fail(c, KF_ERR_MISSING, "%s: cannot read '%s': %s", what.c_str(),
					file_path.c_str(), g.uri.empty() ? "no uri" : errno ? strerror(errno) : "unreadable");
			}
			bytes = file.data();
			size = file.size();
		}
		if (size > size_t(INT32_MAX))
			fail(c, KF_ERR_LIMIT, "%s: %zu bytes is too large", what.c_str(), size);
		int w = 0, h = 0, comp = 0;
		unsigned char *px = stbi_load_from_memory(bytes, int(size), &w, &h, &comp, 4);
		if (!px && stbi_failure_reason() && strcmp(stbi_failure_reason(), "outofmem") == 0) {
			kf_nomem(c.err, "%s: %s: decoding", c.path, what.c_str());
			throw LoadError{};
		}
		if (!px)
			fail(c, KF_ERR_CORRUPT, "%s: cannot decode: %s", what.c_str(),
				stbi_failure_reason());
		/* stb_image allocates with malloc, so kf_scene_free's free() releases it: no copy */
		o->rgba = px;
		o->width = uint32_t(w);
		o->height = uint32_t(h);
	}
}

/* tinygltf's image hook: keep a data URI's decoded bytes for load_images; bufferView images
 * are read there too, with bounds checks, so nothing is done for them here. */
bool image_bytes(tinygltf::Image *image, const int, std::string *, std::string *, int, int,
	const unsigned char *bytes, int size, void *)
{
	if (image->bufferView < 0 && size > 0)
		image->image.assign(bytes, bytes + size);
	return true;
}

/* ---- meshes ---- */

const char *mode_name(int mode)
{
	static const char *names[] = {"POINTS", "LINES", "LINE_LOOP", "LINE_STRIP"};
	return mode >= 0 && mode < 4 ? names[mode] : "unknown";
}

/* Converts one glTF primitive; false (with a warning) when it is skipped. */
bool load_primitive(Ctx &c, size_t mi, size_t pi, kf_primitive *o)
{
	const tinygltf::Model &m = c.model;
	const tinygltf::Primitive &p = m.meshes[mi].primitives[pi];
	std::string tmp;
	const char *mname = mesh_name_of(c, mi, tmp);
	std::string what = "primitive " + std::to_string(pi) + " of mesh '" + mname + "'";
	auto dr = p.extensions.find("KHR_draco_mesh_compression");
	bool is_draco = dr != p.extensions.end();
	int mode = p.mode;
	/* Draco meshes always decode to triangle lists, whatever the mode says */
	if (!is_draco && mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP &&
		mode != TINYGLTF_MODE_TRIANGLE_FAN) {
		warn(c, "skipping %s: mode %s has no surface to bake", what.c_str(), mode_name(mode));
		return false;
	}

	auto source = [&](const std::string &name) {
		Source s;
		auto a = p.attributes.find(name);
		if (a == p.attributes.end())
			return s;
		const tinygltf::Accessor &acc = get_accessor(c, a->second, what + " " + name);
		s.accessor = a->second;
		s.count = acc.count;
		s.comps = tinygltf::GetNumComponentsInType(uint32_t(acc.type));
		return s;
	};

	Source pos = source("POSITION");
	if (!pos.present()) {
		warn(c, "skipping %s: it has no POSITION", what.c_str());
		return false;
	}
	size_t n = pos.count;

	/* triangle corner list */
	std::vector<uint32_t> idx;
	{
		if (p.indices >= 0) {
			read_indices(c, p.indices, what + " indices", idx);
		} else {
			idx.resize(n);
			for (size_t i = 0; i < n; i++)
				idx[i] = uint32_t(i);
		}
		if (!is_draco && mode != TINYGLTF_MODE_TRIANGLES) {
			/* glTF 2.0 3.7.2.1: strip triangle i is (i, i+1+i%2, i+2-i%2), fan triangle i is
			 * (i+1, i+2, 0). Triangles repeating an index are strip restarts: dropped. */
			std::vector<uint32_t> list;
			for (size_t i = 0; i + 2 < idx.size(); i++) {
				uint32_t a, b, d;
				if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
					a = idx[i];
					b = idx[i + 1 + i % 2];
					d = idx[i + 2 - i % 2];
				} else {
					a = idx[i + 1];
					b = idx[i + 2];
					d = idx[0];
				}
				if (a == b || b == d || a == d)
					continue;
				list.push_back(a);
				list.push_back(b);
				list.push_back(d);
			}
			idx.swap(list);
		}
	}
	if (idx.size() % 3) {
		warn(c, "%s: dropping %zu indices after the last whole triangle", what.c_str(),
			idx.size() % 3);
		idx.resize(idx.size() - idx.size() % 3);
	}
	for (size_t i = 0; i < idx.size(); i++)
		if (idx[i] >= n)
			fail(c, KF_ERR_CORRUPT, "%s: index %u at position %zu is out of range (%zu vertices)",
				what.c_str(), idx[i], i, n);

	/* uv set: see the file comment */
	int uv_set = 0;
	if (p.material >= 0) {
		if (size_t(p.material) >= m.materials.size())
			fail(c, KF_ERR_MISSING, "%s: material %d does not exist", what.c_str(), p.material);
		const tinygltf::Material &mat = m.materials[size_t(p.material)];
		if (mat.pbrMetallicRoughness.baseColorTexture.index >= 0)
			uv_set = mat.pbrMetallicRoughness.baseColorTexture.texCoord;
		else if (mat.emissiveTexture.index >= 0)
			uv_set = mat.emissiveTexture.texCoord;
	}
	Source nrm = source("NORMAL");
	Source uv = source("TEXCOORD_" + std::to_string(uv_set));
	Source col = source("COLOR_0");
	struct {
		const Source *s;
		const char *name;
		int lo, hi;
	} checks[] = {{&pos, "POSITION", 3, 3}, {&nrm, "NORMAL", 3, 3}, {&uv, "TEXCOORD", 2, 2},
		{&col, "COLOR_0", 3, 4}};
	for (auto &k : checks) {
		if (!k.s->present())
			continue;
		if (k.s->count != n)
			fail(c, KF_ERR_CORRUPT, "%s: %s has %zu elements but POSITION has %zu",
				what.c_str(), k.name, k.s->count, n);
		if (k.s->comps < k.lo || k.s->comps > k.hi)
			fail(c, KF_ERR_SCHEMA, "%s: %s has %d components", what.c_str(), k.name,
				k.s->comps);
	}

	std::vector<float> P(n * 3), N, U, C;
	fill(c, pos, what + " POSITION", P.data(), 3, 0);
	for (size_t i = 0; i < P.size(); i++)
		if (!std::isfinite(P[i]))
			fail(c, KF_ERR_TRANSFORM, "%s: position of vertex %zu is not finite", what.c_str(),
				i / 3);
	if (uv.present()) {
		U.resize(n * 2);
		fill(c, uv, what + " TEXCOORD", U.data(), 2, 0);
	}
	if (col.present()) {
		C.resize(n * 4);
		fill(c, col, what + " COLOR_0", C.data(), 4, 1.0f);
	}
	if (nrm.present()) {
		N.resize(n * 3);
		fill(c, nrm, what + " NORMAL", N.data(), 3, 0);
		for (size_t i = 0; i < n; i++) {
			float *v = &N[i * 3];
			double l = std::sqrt(double(v[0]) * v[0] + double(v[1]) * v[1] + double(v[2]) * v[2]);
			if (l > 0 && std::isfinite(l))
				for (int k = 0; k < 3; k++)
					v[k] = float(v[k] / l);
		}
	}

	o->material = p.material;
	o->had_normals = nrm.present();
	o->was_draco = is_draco;
	if (idx.size() > UINT32_MAX)
		fail(c, KF_ERR_LIMIT, "%s: too many indices", what.c_str());
	o->index_count = uint32_t(idx.size());
	/* without normals, each triangle gets its own three vertices so a flat normal fits */
	size_t vc = nrm.present() ? n : idx.size();
	o->vertex_count = uint32_t(vc);
	o->positions = alloc_array<float>(vc * 3);
	o->normals = alloc_array<float>(vc * 3);
	o->uvs = alloc_array<float>(vc * 2);
	o->colors = alloc_array<float>(vc * 4);
	o->indices = alloc_array<uint32_t>(idx.size());
	auto copy_vertex = [&](size_t dst, size_t src) {
		memcpy(o->positions + dst * 3, &P[src * 3], sizeof(float) * 3);
		if (!U.empty())
			memcpy(o->uvs + dst * 2, &U[src * 2], sizeof(float) * 2);
		if (!C.empty())
			memcpy(o->colors + dst * 4, &C[src * 4], sizeof(float) * 4);
		else
			for (int k = 0; k < 4; k++)
				o->colors[dst * 4 + size_t(k)] = 1.0f;
	};
	if (nrm.present()) {
		for (size_t i = 0; i < n; i++)
			copy_vertex(i, i);
		memcpy(o->normals, N.data(), sizeof(float) * n * 3);
		memcpy(o->indices, idx.data(), sizeof(uint32_t) * idx.size());
	} else {
		for (size_t i = 0; i < idx.size(); i++) {
			copy_vertex(i, idx[i]);
			o->indices[i] = uint32_t(i);
		}
		for (size_t t = 0; t < idx.size(); t += 3) {
			const float *a = o->positions + t * 3, *b = a + 3, *d = a + 6;
			kf_vec3 e1 = kf_v3(b[0] - a[0], b[1] - a[1], b[2] - a[2]);
			kf_vec3 e2 = kf_v3(d[0] - a[0], d[1] - a[1], d[2] - a[2]);
			kf_vec3 fn = kf_v3_norm(kf_v3_cross(e1, e2));
			if (kf_v3_len(fn) == 0)
				fn = kf_v3(0, 0, 1); /* zero-area triangle: no surfel lands on it */
			for (int k = 0; k < 3; k++) {
				float *dn = o->normals + (t + size_t(k)) * 3;
				dn[0] = float(fn.x);
				dn[1] = float(fn.y);
				dn[2] = float(fn.z);
			}
		}
	}
	return true;
}

void load_meshes(Ctx &c)
{
	const tinygltf::Model &m = c.model;
	c.out->meshes = alloc_array<kf_mesh>(m.meshes.size());
	c.out->mesh_count = uint32_t(m.meshes.size());
	for (size_t i = 0; i < m.meshes.size(); i++) {
		kf_mesh *o = &c.out->meshes[i];
		std::string tmp;
		o->name = dupstr(mesh_name_of(c, i, tmp));
		o->bounds = kf_aabb_empty();
		const std::vector<tinygltf::Primitive> &prims = m.meshes[i].primitives;
		o->primitives = alloc_array<kf_primitive>(prims.size());
		bool targets = false;
		for (size_t p = 0; p < prims.size(); p++) {
			targets = targets || !prims[p].targets.empty();
			kf_primitive *kp = &o->primitives[o->primitive_count];
			/* count it first so a failure inside still frees what it allocated */
			o->primitive_count++;
			if (!load_primitive(c, i, p, kp)) {
				o->primitive_count--;
				continue;
			}
			for (uint32_t v = 0; v < kp->vertex_count; v++) {
				const float *q = kp->positions + size_t(v) * 3;
				kf_aabb_add(&o->bounds, kf_v3(q[0], q[1], q[2]));
			}
		}
		if (targets)
			warn(c, "ignoring the morph targets of mesh '%s': kiln bakes the base shape",
				o->name);
	}
}

/* ---- lights ---- */

void load_lights(Ctx &c)
{
	const tinygltf::Model &m = c.model;
	c.out->lights = alloc_array<kf_light>(m.lights.size());
	c.out->light_count = uint32_t(m.lights.size());
	for (size_t i = 0; i < m.lights.size(); i++) {
		const tinygltf::Light &g = m.lights[i];
		kf_light *o = &c.out->lights[i];
		std::string name = g.name.empty() ? "light" + std::to_string(i) : g.name;
		o->name = dupstr(name);
		if (g.type == "directional")
			o->type = KF_LIGHT_DIRECTIONAL;
		else if (g.type == "point")
			o->type = KF_LIGHT_POINT;
		else if (g.type == "spot")
			o->type = KF_LIGHT_SPOT;
		else
			fail(c, KF_ERR_SCHEMA, "light '%s': unknown type '%s' (directional, point or spot)",
				name.c_str(), g.type.c_str());
		for (int k = 0; k < 3; k++)
			o->color[k] = g.color.size() == 3 ? float(g.color[size_t(k)]) : 1.0f;
		o->intensity = float(g.intensity);
		o->range = float(g.range);
		if (!std::isfinite(g.intensity) || g.intensity < 0 || !std::isfinite(g.range) ||
			g.range < 0)
			fail(c, KF_ERR_SCHEMA, "light '%s': intensity and range must be finite and >= 0",
				name.c_str());
		if (o->type == KF_LIGHT_SPOT) {
			o->inner_cone = float(g.spot.innerConeAngle);
			o->outer_cone = float(g.spot.outerConeAngle);
		}
	}
}

/* ---- cameras (kiln render --camera; no bake reads them) ---- */

void load_cameras(Ctx &c)
{
	const tinygltf::Model &m = c.model;
	c.out->cameras = alloc_array<kf_camera>(m.cameras.size());
	c.out->camera_count = uint32_t(m.cameras.size());
	for (size_t i = 0; i < m.cameras.size(); i++) {
		const tinygltf::Camera &g = m.cameras[i];
		kf_camera *o = &c.out->cameras[i];
		std::string name = g.name.empty() ? "camera" + std::to_string(i) : g.name;
		o->name = dupstr(name);
		o->perspective = g.type == "perspective";
		if (o->perspective) {
			double f = g.perspective.yfov, a = g.perspective.aspectRatio;
			if (!(f > 0 && f < M_PI) || !std::isfinite(a) || a < 0)
				fail(c, KF_ERR_SCHEMA, "camera '%s': yfov must be between 0 and pi radians and "
					"aspectRatio finite and > 0, got %g and %g", name.c_str(), f, a);
			o->yfov = float(f);
			o->aspect = float(a);
		}
	}
}

/* ---- nodes ---- */

/* Reads {"kiln": {...}} from a node's extras (other extras are the DCC's business), from the
 * extras' own JSON text: tinygltf's Value drops empty objects, so a "gi_volume": {} (a volume
 * with every default) would vanish. */
void load_kiln_extras(Ctx &c, const std::string &extras_json, const std::string &node, kf_node_kiln *k)
{
	if (extras_json.empty())
		return;
	nlohmann::json extras = nlohmann::json::parse(extras_json, nullptr, false);
	if (extras.is_discarded() || !extras.is_object() || !extras.contains("kiln"))
		return;
	const nlohmann::json &kv = extras["kiln"];
	if (!kv.is_object())
		fail(c, KF_ERR_SCHEMA, "node '%s': extras.kiln must be an object", node.c_str());
	static const char *keys[] = {"ref", "gi_volume", "reflection_probe", "fog", "exclude_from_bake",
		"two_sided", "bake_only", "do_not_bake", "category"};
	for (auto it = kv.begin(); it != kv.end(); ++it) {
		const std::string &key = it.key();
		const nlohmann::json &v = it.value();
		auto need = [&](bool ok, const char *type) {
			if (!ok)
				fail(c, KF_ERR_SCHEMA, "node '%s': kiln.%s must be %s", node.c_str(),
					key.c_str(), type);
		};
		auto flag = [&](bool *val, bool *has) {
			need(v.is_boolean(), "a boolean");
			*val = v.get<bool>();
			*has = true;
		};
		if (key == "ref") {
			need(v.is_string(), "a string");
			k->ref = dupstr(v.get<std::string>());
		} else if (key == "category") {
			need(v.is_string(), "a string");
			k->category = dupstr(v.get<std::string>());
		} else if (key == "gi_volume") {
			need(v.is_object(), "an object");
			k->gi_volume_json = dupstr(v.dump());
		} else if (key == "reflection_probe") {
			need(v.is_object(), "an object");
			k->reflection_probe_json = dupstr(v.dump());
		} else if (key == "fog") {
			need(v.is_object(), "an object");
			k->fog_json = dupstr(v.dump());
		} else if (key == "exclude_from_bake") {
			flag(&k->exclude_from_bake, &k->has_exclude_from_bake);
		} else if (key == "two_sided") {
			flag(&k->two_sided, &k->has_two_sided);
		} else if (key == "bake_only") {
			flag(&k->bake_only, &k->has_bake_only);
		} else if (key == "do_not_bake") {
			flag(&k->do_not_bake, &k->has_do_not_bake);
		} else {
			const char *best = kf_suggest(key.c_str(), keys, sizeof keys / sizeof *keys);
			fail(c, KF_ERR_SCHEMA, "node '%s': unknown key kiln.%s%s%s%s", node.c_str(),
				key.c_str(), best ? " (did you mean '" : "", best ? best : "", best ? "'?)" : "");
		}
	}
}

void load_instances(Ctx &c, const Value &ext, const std::string &node, kf_node *o)
{
	const Value &attrs = ext.Get("attributes");
	if (!attrs.IsObject())
		fail(c, KF_ERR_SCHEMA, "node '%s': EXT_mesh_gpu_instancing needs attributes",
			node.c_str());
	static const char *names[3] = {"TRANSLATION", "ROTATION", "SCALE"};
	static const int comps[3] = {3, 4, 3};
	std::vector<float> data[3];
	size_t count = 0;
	bool any = false;
	for (int a = 0; a < 3; a++) {
		const Value &v = attrs.Get(names[a]);
		if (v.Type() == tinygltf::NULL_TYPE)
			continue;
		std::string what = "node '" + node + "' instance " + names[a];
		if (!v.IsInt())
			fail(c, KF_ERR_SCHEMA, "%s must be an accessor index", what.c_str());
		Source s;
		s.accessor = v.Get<int>();
		const tinygltf::Accessor &acc = get_accessor(c, s.accessor, what);
		s.count = acc.count;
		s.comps = tinygltf::GetNumComponentsInType(uint32_t(acc.type));
		if (s.comps != comps[a])
			fail(c, KF_ERR_SCHEMA, "%s has %d components, not %d", what.c_str(), s.comps,
				comps[a]);
		if (any && s.count != count)
			fail(c, KF_ERR_CORRUPT, "%s has %zu elements, the other attributes %zu",
				what.c_str(), s.count, count);
		count = s.count;
		any = true;
		data[a].resize(s.count * size_t(comps[a]));
		fill(c, s, what, data[a].data(), comps[a], 0);
	}
	if (!any)
		return;
	o->instances = alloc_array<kf_mat4>(count);
	o->instance_count = uint32_t(count);
	for (size_t i = 0; i < count; i++) {
		double t[3] = {0, 0, 0}, q[4] = {0, 0, 0, 1}, s[3] = {1, 1, 1};
		for (int k = 0; k < 3 && !data[0].empty(); k++)
			t[k] = data[0][i * 3 + size_t(k)];
		for (int k = 0; k < 4 && !data[1].empty(); k++)
			q[k] = data[1][i * 4 + size_t(k)];
		for (int k = 0; k < 3 && !data[2].empty(); k++)
			s[k] = data[2][i * 3 + size_t(k)];
		o->instances[i] = kf_mat4_trs(t, q, s);
		for (int k = 0; k < 16; k++)
			if (!(std::fabs(o->instances[i].m[k]) <= FLT_MAX))
				fail(c, KF_ERR_TRANSFORM, "node '%s': instance %zu transform is not finite as a "
					"32-bit float", node.c_str(), i);
	}
}

/* Unique path segments for a list of sibling nodes: see the file comment. */
std::vector<std::string> sibling_names(Ctx &c, const std::vector<int> &kids)
{
	auto base = [&](int k) {
		const std::string &n = c.model.nodes[size_t(k)].name;
		return n.empty() ? "node" + std::to_string(k) : n;
	};
	std::set<std::string> literal, used;
	for (int k : kids)
		literal.insert(base(k));
	std::vector<std::string> out;
	for (int k : kids) {
		std::string b = base(k), s = b;
		for (int i = 2; used.count(s); i++) {
			s = b + "#" + std::to_string(i);
			if (literal.count(s))
				s = b; /* taken by a sibling's own name: try the next number */
		}
		used.insert(s);
		out.push_back(s);
	}
	return out;
}

void load_nodes(Ctx &c)
{
	const tinygltf::Model &m = c.model;
	size_t nn = m.nodes.size();
	for (size_t i = 0; i < nn; i++)
		for (int ch : m.nodes[i].children)
			if (ch < 0 || size_t(ch) >= nn)
				fail(c, KF_ERR_MISSING, "node %zu: child %d does not exist", i, ch);
	std::vector<int> roots;
	if (!m.scenes.empty()) {
		int si = m.defaultScene >= 0 ? m.defaultScene : 0;
		if (size_t(si) >= m.scenes.size())
			fail(c, KF_ERR_MISSING, "default scene %d does not exist", si);
		roots = m.scenes[size_t(si)].nodes;
		for (int r : roots)
			if (r < 0 || size_t(r) >= nn)
				fail(c, KF_ERR_MISSING, "scene %d: node %d does not exist", si, r);
	} else {
		std::vector<bool> child(nn, false);
		for (size_t i = 0; i < nn; i++)
			for (int ch : m.nodes[i].children)
				child[size_t(ch)] = true;
		for (size_t i = 0; i < nn; i++)
			if (!child[i])
				roots.push_back(int(i));
	}

	c.out->nodes = alloc_array<kf_node>(nn);
	struct Item {
		int node;
		int32_t parent;
		std::string path;
		uint32_t depth; /* 1 for a root */
	};
	std::vector<Item> stack;
	std::vector<bool> seen(nn, false);
	/* Every node keeps its whole path, so a deep chain costs depth^2 bytes: the depth and a
	 * path's length are limited (20,000 levels in a 0.8 MB file took 2.4 GB before). */
	auto push_children = [&](const std::vector<int> &kids, int32_t parent,
				     const std::string &prefix, uint32_t depth) {
		if (!kids.empty() && depth > KF_MAX_NODE_DEPTH)
			fail(c, KF_ERR_LIMIT, "node '%.200s...': the node hierarchy is deeper than %d levels",
				prefix.c_str(), KF_MAX_NODE_DEPTH);
		std::vector<std::string> names = sibling_names(c, kids);
		/* reversed so that the stack pops them in file order */
		for (size_t i = kids.size(); i-- > 0;) {
			std::string path = prefix.empty() ? names[i] : prefix + "/" + names[i];
			if (path.size() > KF_MAX_NODE_PATH)
				fail(c, KF_ERR_LIMIT, "node '%.200s...': its path is %zu bytes, over the %d allowed",
					path.c_str(), path.size(), KF_MAX_NODE_PATH);
			stack.push_back({kids[i], parent, std::move(path), depth});
		}
	};
	push_children(roots, -1, "", 1);
	while (!stack.empty()) {
		Item it = std::move(stack.back());
		stack.pop_back();
		const tinygltf::Node &g = m.nodes[size_t(it.node)];
		if (seen[size_t(it.node)])
			fail(c, KF_ERR_CYCLE, "node %d '%s' is reached twice (glTF nodes form a tree)",
				it.node, g.name.c_str());
		seen[size_t(it.node)] = true;
		int32_t self = int32_t(c.out->node_count++);
		kf_node *o = &c.out->nodes[self];
		o->name = dupstr(g.name.empty() ? "node" + std::to_string(it.node) : g.name);
		o->path = dupstr(it.path);
		o->parent = it.parent;
		o->mesh = g.mesh;
		o->light = -1;
		o->camera = g.camera;
		if (g.camera >= 0 && size_t(g.camera) >= m.cameras.size())
			fail(c, KF_ERR_MISSING, "node '%s': camera %d does not exist", it.path.c_str(), g.camera);
		if (g.camera < 0)
			o->camera = -1;
		if (g.mesh >= 0 && size_t(g.mesh) >= m.meshes.size())
			fail(c, KF_ERR_MISSING, "node '%s': mesh %d does not exist", it.path.c_str(), g.mesh);
		/* kiln's geometry is single precision (the bake's triangles, the runtime's boxes): a
		 * value no float holds would become infinite there, silently */
		auto in_float = [&](const std::vector<double> &vals, const char *what) {
			for (size_t k = 0; k < vals.size(); k++)
				if (!(std::fabs(vals[k]) <= FLT_MAX))
					fail(c, KF_ERR_TRANSFORM, "node '%s': %s[%zu] is %g, beyond a 32-bit float's "
						"range (%g): kiln's geometry is single precision", it.path.c_str(), what, k,
						vals[k], double(FLT_MAX));
		};
		in_float(g.matrix, "matrix");
		in_float(g.translation, "translation");
		in_float(g.rotation, "rotation");
		in_float(g.scale, "scale");
		if (g.matrix.size() == 16) {
			for (int k = 0; k < 16; k++)
				o->local.m[k] = g.matrix[size_t(k)];
		} else {
			double t[3] = {0, 0, 0}, q[4] = {0, 0, 0, 1}, s[3] = {1, 1, 1};
			if (g.translation.size() == 3)
				memcpy(t, g.translation.data(), sizeof t);
			if (g.rotation.size() == 4)
				memcpy(q, g.rotation.data(), sizeof q);
			if (g.scale.size() == 3)
				memcpy(s, g.scale.data(), sizeof s);
			o->local = kf_mat4_trs(t, q, s);
		}
		for (int k = 0; k < 16; k++)
			if (!std::isfinite(o->local.m[k]))
				fail(c, KF_ERR_TRANSFORM, "node '%s': transform is not finite", it.path.c_str());
			else if (!(std::fabs(o->local.m[k]) <= FLT_MAX))
				fail(c, KF_ERR_TRANSFORM, "node '%s': transform element %d (column-major) is %g, "
					"beyond a 32-bit float's range (%g)", it.path.c_str(), k, o->local.m[k],
					double(FLT_MAX));
		auto lp = g.extensions.find("KHR_lights_punctual");
		if (lp != g.extensions.end()) {
			const Value &l = lp->second.Get("light");
			if (!l.IsInt() || l.Get<int>() < 0 || size_t(l.Get<int>()) >= m.lights.size())
				fail(c, KF_ERR_MISSING, "node '%s': KHR_lights_punctual light does not exist",
					it.path.c_str());
			o->light = l.Get<int>();
		}
		auto inst = g.extensions.find("EXT_mesh_gpu_instancing");
		if (inst != g.extensions.end())
			load_instances(c, inst->second, it.path, o);
		load_kiln_extras(c, g.extras_json_string, it.path, &o->kiln);
		/* do_not_bake is for lights (the runtime suns of the seed's workflow): on a mesh with no
		 * light to give it to, it is a mistaken exclude_from_bake, which would bake regardless */
		if (o->kiln.do_not_bake && o->mesh >= 0 && o->light < 0 && g.children.empty())
			warn(c, "node '%s': do_not_bake leaves lights out of the bake, and this node has a mesh "
				"and no light: its mesh still bakes (exclude_from_bake takes a mesh out)",
				it.path.c_str());
		push_children(g.children, self, it.path, it.depth + 1);
	}
}

/* Checks that tinygltf decoded every Draco primitive, and makes its decoded views tight (it
 * writes them tightly but records the Draco attribute's stride). */
void check_draco(Ctx &c)
{
	tinygltf::Model &m = c.model;
	for (size_t mi = 0; mi < m.meshes.size(); mi++)
		for (size_t pi = 0; pi < m.meshes[mi].primitives.size(); pi++) {
			const tinygltf::Primitive &p = m.meshes[mi].primitives[pi];
			auto dr = p.extensions.find("KHR_draco_mesh_compression");
			if (dr == p.extensions.end())
				continue;
			std::string tmp;
			const Value &attrs = dr->second.Get("attributes");
			std::vector<int> decoded;
			if (p.indices >= 0)
				decoded.push_back(p.indices);
			for (const std::string &k : attrs.Keys()) {
				auto a = p.attributes.find(k);
				if (a == p.attributes.end())
					fail(c, KF_ERR_SCHEMA, "primitive %zu of mesh '%s': Draco attribute %s "
						"is not among the primitive's attributes", pi,
						mesh_name_of(c, mi, tmp), k.c_str());
				decoded.push_back(a->second);
			}
			for (int ai : decoded) {
				if (ai < 0 || size_t(ai) >= m.accessors.size() ||
					m.accessors[size_t(ai)].bufferView < 0 ||
					size_t(m.accessors[size_t(ai)].bufferView) >= m.bufferViews.size())
					fail(c, KF_ERR_CORRUPT, "primitive %zu of mesh '%s': Draco decoding "
						"failed (accessor %d has no data)", pi, mesh_name_of(c, mi, tmp), ai);
				m.bufferViews[size_t(m.accessors[size_t(ai)].bufferView)].byteStride = 0;
			}
		}
}

/* ---- the whole file ---- */

void check_extensions(Ctx &c)
{
	static const std::set<std::string> supported = {"KHR_draco_mesh_compression",
		"KHR_lights_punctual", "KHR_materials_emissive_strength", "EXT_mesh_gpu_instancing",
		"KHR_mesh_quantization", "KHR_texture_transform"};
	for (const std::string &e : c.model.extensionsRequired)
		if (!supported.count(e))
			fail(c, KF_ERR_SCHEMA, "requires extension %s, which kiln does not support",
				e.c_str());
	/* what a specular or layered BRDF adds: a diffuse bake of base colour and emission has no
	 * use for it, and exporters (Blender's on every file) write them; a warning every user gets
	 * on every file teaches them to ignore warnings, so these are listed (kf_scene.ignored,
	 * `kiln check --verbose`) instead. Extensions that could change the bake (transmission,
	 * volume, unlit, variants, texture formats kiln cannot decode) still warn. */
	static const std::set<std::string> no_effect = {"KHR_materials_specular",
		"KHR_materials_ior", "KHR_materials_clearcoat", "KHR_materials_sheen",
		"KHR_materials_anisotropy", "KHR_materials_iridescence", "KHR_materials_dispersion"};
	std::vector<std::string> ignored;
	for (const std::string &e : c.model.extensionsUsed) {
		if (supported.count(e))
			continue;
		if (no_effect.count(e))
			ignored.push_back(e);
		else
			warn(c, "ignoring extension %s: it does not change the bake", e.c_str());
	}
	c.out->ignored = alloc_array<char *>(ignored.size());
	for (const std::string &e : ignored)
		c.out->ignored[c.out->ignored_count++] = dupstr(e);
}

void warn_unused(Ctx &c)
{
	const tinygltf::Model &m = c.model;
	for (size_t i = 0; i < m.animations.size(); i++)
		warn(c, "ignoring animation '%s': kiln bakes the rest pose",
			m.animations[i].name.empty() ? ("animation" + std::to_string(i)).c_str()
						     : m.animations[i].name.c_str());
	for (size_t i = 0; i < m.skins.size(); i++)
		warn(c, "ignoring skin '%s': kiln bakes meshes unskinned",
			m.skins[i].name.empty() ? ("skin" + std::to_string(i)).c_str()
						: m.skins[i].name.c_str());
}

/* tinygltf's messages are lines ending in '\n': one line for kf_error. */
std::string one_line(std::string s)
{
	while (!s.empty() && (s.back() == '\n' || s.back() == ' '))
		s.pop_back();
	for (char &ch : s)
		if (ch == '\n')
			ch = ';';
	return s;
}

bool under(const std::string &root, const char *p)
{
	size_t n = root.size();
	return root == "/" || (strncmp(root.c_str(), p, n) == 0 && (p[n] == '/' || p[n] == 0));
}

/* Every file read besides the scene (buffers, images, by tinygltf or load_images): only
 * inside the project root when there is one, where the file really is (symlinks resolved),
 * whatever the URI said (../, percent escapes); recorded in c.sides (kf_scene.files, what the
 * build hashes as the scene's inputs and `kiln query rdeps` answers for). */
bool read_side(Ctx &c, std::vector<unsigned char> *out, std::string *err, const std::string &path)
{
	char real[PATH_MAX];
	bool found = realpath(path.c_str(), real) != nullptr;
	if (found && !c.root.empty() && !under(c.root, real)) {
		c.outside = path;
		if (err)
			*err += "outside the project root";
		return false;
	}
	if (!tinygltf::ReadWholeFile(out, err, path, nullptr))
		return false;
	if (found) {
		auto it = std::find(c.sides.begin(), c.sides.end(), real);
		uint32_t side = (uint32_t)(it - c.sides.begin());
		if (it == c.sides.end())
			c.sides.push_back(real);
		if (std::find(c.opened.begin(), c.opened.end(), path) == c.opened.end()) {
			c.opened.push_back(path);
			c.opened_side.push_back(side);
		}
	}
	return true;
}

/* tinygltf's file reads */
bool read_inside_root(std::vector<unsigned char> *out, std::string *err, const std::string &path,
	void *user)
{
	return read_side(*static_cast<Ctx *>(user), out, err, path);
}

/* The indices tinygltf follows without checking (its Draco path binds a reference to a
 * missing buffer: a crash on "buffers" misspelled): every bufferView's buffer, every
 * accessor's, image's and Draco extension's bufferView, every primitive's accessors, in range.
 * text is the document (a GLB's JSON chunk); a document that does not parse is left to
 * tinygltf, which reports where. */
/* The bytes of bufferView view (checked in range by check_indices), for a Draco check: from
 * the GLB's BIN chunk, a base64 data URI or the file the URI names (inside the root); false
 * when they cannot be had (tinygltf then reports it). */
bool view_bytes_of(Ctx &c, const nlohmann::json &d, size_t view, const unsigned char *bin,
	size_t bin_len, std::vector<unsigned char> &out)
{
	const nlohmann::json &v = d["bufferViews"][view];
	if (!v.is_object() || !v.contains("buffer") || !v["buffer"].is_number_integer())
		return false;
	long long off = v.value("byteOffset", 0LL), len = v.contains("byteLength") &&
		v["byteLength"].is_number_integer() ? v["byteLength"].get<long long>() : -1;
	const nlohmann::json &b = d["buffers"][size_t(v["buffer"].get<long long>())];
	if (off < 0 || len < 0 || !b.is_object())
		return false;
	std::vector<unsigned char> whole;
	const unsigned char *base = nullptr;
	size_t base_len = 0;
	if (!b.contains("uri")) {
		base = bin;
		base_len = bin_len;
	} else if (b["uri"].is_string()) {
		const std::string &uri = b["uri"].get_ref<const std::string &>();
		if (uri.compare(0, 5, "data:") == 0) {
			size_t comma = uri.find(";base64,");
			if (comma == std::string::npos)
				return false;
			std::string raw = tinygltf::base64_decode(uri.substr(comma + 8));
			whole.assign(raw.begin(), raw.end());
		} else if (!read_side(c, &whole, nullptr, c.basedir + percent_decode(uri)))
			return false;
		base = whole.data();
		base_len = whole.size();
	}
	if (!base || (unsigned long long)off > base_len || (unsigned long long)len > base_len - size_t(off))
		return false;
	out.assign(base + off, base + off + len);
	return true;
}

/* tinygltf's Draco path dereferences the Draco attribute each KHR_draco_mesh_compression
 * "attributes" entry names by unique id without checking it exists (a null pointer: a crash
 * on a fuzzed GLB). Decode each Draco primitive's data once here and refuse an id the data
 * does not have, naming the primitive. Data that does not decode is left to tinygltf. */
void check_draco_ids(Ctx &c, const nlohmann::json &d, const unsigned char *bin, size_t bin_len)
{
	auto meshes = d.find("meshes");
	if (meshes == d.end() || !meshes->is_array() || !d.contains("bufferViews") ||
		!d["bufferViews"].is_array() || !d.contains("buffers") || !d["buffers"].is_array())
		return;
	for (size_t mi = 0; mi < meshes->size(); mi++) {
		const nlohmann::json &m = (*meshes)[mi];
		if (!m.is_object() || !m.contains("primitives") || !m["primitives"].is_array())
			continue;
		for (size_t pi = 0; pi < m["primitives"].size(); pi++) {
			const nlohmann::json &p = m["primitives"][pi];
			if (!p.is_object() || !p.contains("extensions") || !p["extensions"].is_object() ||
				!p["extensions"].contains("KHR_draco_mesh_compression"))
				continue;
			const nlohmann::json &e = p["extensions"]["KHR_draco_mesh_compression"];
			if (!e.is_object() || !e.contains("bufferView") || !e["bufferView"].is_number_integer() ||
				!e.contains("attributes") || !e["attributes"].is_object())
				continue;
			std::vector<unsigned char> bytes;
			if (!view_bytes_of(c, d, size_t(e["bufferView"].get<long long>()), bin, bin_len, bytes))
				continue;
			draco::DecoderBuffer db;
			db.Init(reinterpret_cast<const char *>(bytes.data()), bytes.size());
			draco::Decoder dec;
			auto res = dec.DecodeMeshFromBuffer(&db);
			if (!res.ok() || !res.value())
				continue;
			const draco::Mesh &dm = *res.value();
			/* what tinygltf will expand it to: every point's value of every attribute at its
			 * accessor's component size, and the indices; Draco shares values between points,
			 * so a few kilobytes can claim gigabytes (a decompression bomb fuzzing found) */
			auto csize = [](long long ct) -> uint64_t {
				return ct == 5120 || ct == 5121 ? 1 : ct == 5122 || ct == 5123 ? 2 : ct == 5125 || ct == 5126 ? 4 : 8;
			};
			uint64_t expanded = uint64_t(dm.num_faces()) * 3 * 4;
			for (auto a = e["attributes"].begin(); a != e["attributes"].end(); ++a) {
				const draco::PointAttribute *pa = nullptr;
				if (a->is_number_integer() && a->get<long long>() >= 0 &&
					a->get<long long>() <= (long long)UINT32_MAX)
					pa = dm.GetAttributeByUniqueId(uint32_t(a->get<long long>()));
				if (!pa)
					fail(c, KF_ERR_CORRUPT, "meshes[%zu].primitives[%zu].extensions."
						"KHR_draco_mesh_compression.attributes.%s is %s, which is no attribute "
						"id of its Draco data", mi, pi, a.key().c_str(), a->dump().c_str());
				long long ct = 5126;
				if (p.contains("attributes") && p["attributes"].is_object() &&
					p["attributes"].contains(a.key()) && p["attributes"][a.key()].is_number_integer()) {
					const nlohmann::json &acc = d["accessors"][size_t(p["attributes"][a.key()].get<long long>())];
					if (acc.is_object() && acc.contains("componentType") && acc["componentType"].is_number_integer())
						ct = acc["componentType"].get<long long>();
				}
				expanded += uint64_t(dm.num_points()) * uint64_t(pa->num_components()) * csize(ct);
			}
			if (expanded > KF_MAX_DECODED_MESH_BYTES)
				fail(c, KF_ERR_LIMIT, "meshes[%zu].primitives[%zu]: its Draco data decodes to %llu "
					"bytes (%u points, %u faces), over the %llu kiln reads of one primitive", mi, pi,
					(unsigned long long)expanded, unsigned(dm.num_points()), unsigned(dm.num_faces()),
					(unsigned long long)KF_MAX_DECODED_MESH_BYTES);
		}
	}
}

void check_indices(Ctx &c, const char *text, size_t n, const unsigned char *bin, size_t bin_len)
{
	nlohmann::json d = nlohmann::json::parse(text, text + n, nullptr, false);
	if (d.is_discarded() || !d.is_object())
		return;
	auto count = [&](const char *k) -> size_t {
		auto it = d.find(k);
		return it != d.end() && it->is_array() ? it->size() : 0;
	};
	auto check = [&](const nlohmann::json &o, const char *key, size_t limit, const char *what,
		const std::string &where) {
		if (!o.is_object())
			return;
		auto it = o.find(key);
		if (it == o.end())
			return;
		if (!it->is_number_integer() || it->get<long long>() < 0 || (size_t)it->get<long long>() >= limit)
			fail(c, KF_ERR_SCHEMA, "%s.%s is %s, but there %s %zu %s", where.c_str(), key,
				it->dump().c_str(), limit == 1 ? "is" : "are", limit, what);
	};
	size_t nbuf = count("buffers"), nview = count("bufferViews"), nacc = count("accessors");
	auto each = [&](const char *k, auto fn) {
		auto it = d.find(k);
		if (it == d.end() || !it->is_array())
			return;
		for (size_t i = 0; i < it->size(); i++)
			fn((*it)[i], std::string(k) + "[" + std::to_string(i) + "]");
	};
	each("bufferViews", [&](const nlohmann::json &o, const std::string &w) { check(o, "buffer", nbuf, "buffers", w); });
	each("accessors", [&](const nlohmann::json &o, const std::string &w) {
		check(o, "bufferView", nview, "bufferViews", w);
		/* tinygltf sizes buffers by it (its size of an unknown type is -1: a Draco primitive's
		 * decoded buffer became gigabytes) */
		if (o.is_object() && o.contains("componentType")) {
			const nlohmann::json &ct = o["componentType"];
			long long v = ct.is_number_integer() ? ct.get<long long>() : -1;
			if (v != 5120 && v != 5121 && v != 5122 && v != 5123 && v != 5125 && v != 5126)
				fail(c, KF_ERR_SCHEMA, "%s.componentType is %s, not a glTF component type (5120 "
					"byte, 5121 unsigned byte, 5122 short, 5123 unsigned short, 5125 unsigned int, "
					"5126 float)", w.c_str(), ct.dump().c_str());
		}
	});
	each("images", [&](const nlohmann::json &o, const std::string &w) { check(o, "bufferView", nview, "bufferViews", w); });
	each("meshes", [&](const nlohmann::json &m, const std::string &w) {
		if (!m.is_object() || !m.contains("primitives") || !m["primitives"].is_array())
			return;
		const nlohmann::json &prims = m["primitives"];
		for (size_t i = 0; i < prims.size(); i++) {
			const nlohmann::json &p = prims[i];
			std::string pw = w + ".primitives[" + std::to_string(i) + "]";
			check(p, "indices", nacc, "accessors", pw);
			if (p.is_object() && p.contains("attributes") && p["attributes"].is_object())
				for (auto a = p["attributes"].begin(); a != p["attributes"].end(); ++a)
					check(p["attributes"], a.key().c_str(), nacc, "accessors", pw + ".attributes");
			if (p.is_object() && p.contains("extensions") && p["extensions"].is_object() &&
				p["extensions"].contains("KHR_draco_mesh_compression"))
				check(p["extensions"]["KHR_draco_mesh_compression"], "bufferView", nview, "bufferViews",
					pw + ".extensions.KHR_draco_mesh_compression");
		}
	});
	check_draco_ids(c, d, bin, bin_len);
}

void load(Ctx &c)
{
	c.out->path = dupstr(c.path);
	std::string p(c.path);
	size_t slash = p.rfind('/');
	c.basedir = slash == std::string::npos ? "" : p.substr(0, slash + 1);

	std::vector<unsigned char> data;
	if (!read_file(p, data))
		fail(c, errno == ENOENT ? KF_ERR_MISSING : KF_ERR_IO, "cannot read: %s", strerror(errno));
	if (data.size() > UINT32_MAX)
		fail(c, KF_ERR_LIMIT, "%zu bytes is too large for glTF", data.size());

	/* the JSON: the whole file, or a GLB's first chunk */
	if (data.size() >= 20 && memcmp(data.data(), "glTF", 4) == 0) {
		uint32_t jl;
		memcpy(&jl, data.data() + 12, 4);
		if (memcmp(data.data() + 16, "JSON", 4) == 0 && jl <= data.size() - 20) {
			/* the BIN chunk after it, when there is a whole one */
			const unsigned char *bin = nullptr;
			size_t bl = 0, at = 20 + size_t(jl);
			uint32_t cl;
			if (data.size() - at >= 8 && memcmp(data.data() + at + 4, "BIN\0", 4) == 0) {
				memcpy(&cl, data.data() + at, 4);
				if (cl <= data.size() - at - 8) {
					bin = data.data() + at + 8;
					bl = cl;
				}
			}
			check_indices(c, reinterpret_cast<const char *>(data.data()) + 20, jl, bin, bl);
		}
	} else {
		check_indices(c, reinterpret_cast<const char *>(data.data()), data.size(), nullptr, 0);
	}
	tinygltf::TinyGLTF loader;
	loader.SetImageLoader(image_bytes, nullptr);
	loader.SetStoreOriginalJSONForExtrasAndExtensions(true); /* node extras: load_kiln_extras */
	{
		tinygltf::FsCallbacks fs = {&tinygltf::FileExists, &tinygltf::ExpandFilePath, &read_inside_root,
			&tinygltf::WriteWholeFile, &c};
		loader.SetFsCallbacks(fs);
	}
	std::string terr, twarn;
	/* GLB by its magic, not by the file name */
	bool glb = data.size() >= 4 && memcmp(data.data(), "glTF", 4) == 0;
	bool ok = glb
		? loader.LoadBinaryFromMemory(&c.model, &terr, &twarn, data.data(),
			  unsigned(data.size()), c.basedir)
		: loader.LoadASCIIFromString(&c.model, &terr, &twarn,
			  reinterpret_cast<const char *>(data.data()), unsigned(data.size()), c.basedir);
	std::vector<unsigned char>().swap(data);
	if (!ok && !c.outside.empty())
		fail(c, KF_ERR_PATH, "'%s', a buffer or image it names, leaves the project root %s",
			c.outside.c_str(), c.root.c_str());
	/* tinygltf turns an exception of its JSON parse into its message: bad_alloc's */
	if (!ok && terr.find("std::bad_alloc") != std::string::npos)
		throw std::bad_alloc();
	if (!ok) {
		std::string e = one_line(terr);
		int line = 0, col = 0;
		const char *at = strstr(e.c_str(), "at line ");
		if (e.find("parse_error") != std::string::npos && at &&
			sscanf(at, "at line %d, column %d", &line, &col) == 2) {
			kf_fail_at(c.err, KF_ERR_SYNTAX, c.path, line, col, "malformed JSON: %s", e.c_str());
			throw LoadError{};
		}
		bool missing = e.find("File not found") != std::string::npos ||
			e.find("Failed to load external") != std::string::npos;
		fail(c, missing ? KF_ERR_MISSING : KF_ERR_SYNTAX, "%s",
			e.empty() ? "not a glTF file" : e.c_str());
	}
	check_extensions(c);
	check_draco(c);
	load_materials(c);
	load_meshes(c);
	load_images(c);
	load_lights(c);
	load_cameras(c);
	load_nodes(c);
	warn_unused(c);
	c.out->files = alloc_array<char *>(c.sides.size());
	for (const std::string &f : c.sides)
		c.out->files[c.out->file_count++] = dupstr(f);
	c.out->opened_file = alloc_array<uint32_t>(c.opened.size());
	c.out->opened = alloc_array<char *>(c.opened.size());
	for (size_t i = 0; i < c.opened.size(); i++) {
		c.out->opened_file[i] = c.opened_side[i];
		c.out->opened[c.out->opened_count++] = dupstr(c.opened[i]);
	}
}

} // namespace

extern "C" int kf_scene_load(const char *path, kf_scene *out, kf_error *err)
{
	return kf_scene_load_in(path, NULL, out, err);
}

extern "C" int kf_scene_load_in(const char *path, const char *root, kf_scene *out, kf_error *err)
{
	memset(out, 0, sizeof *out);
	if (!path) {
		kf_fail(err, KF_ERR_INTERNAL, "kf_scene_load: no path");
		return -1;
	}
	try {
		Ctx c;
		c.path = path;
		if (root) {
			char r[PATH_MAX];
			c.root = realpath(root, r) ? r : root;
		}
		c.err = err;
		c.out = out;
		load(c);
		out->warnings = alloc_array<char *>(c.warnings.size());
		for (const std::string &w : c.warnings)
			out->warnings[out->warning_count++] = dupstr(w);
		return 0;
	} catch (const LoadError &) {
	} catch (const NoMem &) {
		kf_nomem(err, "%s: glTF scene", path);
	} catch (const std::bad_alloc &) {
		/* operator new's failure does not say its size: not kf_nomem's message */
		kf_fail(err, KF_ERR_NOMEM, "%s: glTF scene: out of memory (inside tinygltf, Draco or "
			"the C++ library)", path);
	} catch (const std::length_error &) {
		kf_fail(err, KF_ERR_NOMEM, "%s: glTF scene: out of memory (a container would exceed "
			"its maximum size)", path);
	} catch (const std::exception &e) {
		kf_fail(err, KF_ERR_INTERNAL, "%s: %s", path, e.what());
	} catch (...) {
		kf_fail(err, KF_ERR_INTERNAL, "%s: unexpected exception", path);
	}
	kf_scene_free(out);
	return -1;
}
