#version 450
// surfel_raster.comp - triangles to surfels, one invocation per raster item.
//
// A compute rasterizer instead of the seed's hijacked hardware rasterizer: it visits exactly
// the grid points of pipeline/surfel.c (world-aligned cell centres on the dominant-axis
// plane, the snapped fixed-point vertices and exact int64 edge functions with the top-left
// rule of the host's kp_tri_prepare, the CPU's own setup), so both backends start from the
// same surfel set, which hardware rasterization (its own snapping, sub-pixel precision and
// fill rules per vendor) cannot promise.
//
// Far surfels (kp_surfelize_far): the grid has levels L = 0..8 of cells 2^L spacings wide;
// which cells are leaves of the cell tree is decided on the host by the CPU's own test
// (kp_surfel_cell_is_leaf), as runs of columns per row, so an item is a run of at most 1024
// leaf columns of one row of one level of one triangle (8 uints: triangle, level, row,
// first and last column, count or offset, inside count, 0). No invocation loops long
// (lavapipe caps an invocation at 65535 loop iterations) and big triangles spread over many
// invocations. Barycentrics and positions are in double with `precise` (no contraction), as
// the CPU computes them, so the keep-box test (the region grown for far geometry) decides
// alike. Mode 0 counts each item's surfels and grid points inside; the host turns counts into
// offsets in (triangle, level, row, column) order and adds a centroid item (level 0xffffffff)
// for a triangle that held no grid point; mode 1 writes the surfels. The order is the CPU's
// by construction: no atomics, no sort.
#extension GL_GOOGLE_include_directive : require
#include "bake_common.glsl"

const int64_t SUBPIX = 256;

// pipeline/surfel.c in_region on the keep box (6 doubles after the triangle records)
bool in_keep(dvec3 q)
{
	uint k = pc.w * REC_I;
	for (uint c = 0u; c < 3u; c++)
		if (!(q[c] >= int64BitsToDouble(tri_i[k + c]) && q[c] <= int64BitsToDouble(tri_i[k + 3u + c])))
			return false;
	return true;
}

// pipeline/surfel.c kp_image_sample: bilinear, repeat wrap, sRGB decoded before filtering.
vec4 sample_tex(uint off, uint w, uint h, vec2 uv)
{
	if (off == 0xffffffffu || w == 0u || h == 0u || any(isnan(uv)) || any(isinf(uv)))
		return vec4(1.0);
	float x = (uv.x - floor(uv.x)) * float(w) - 0.5, y = (uv.y - floor(uv.y)) * float(h) - 0.5;
	float fx0 = floor(x), fy0 = floor(y);
	float fx = x - fx0, fy = y - fy0;
	int x0 = int(fx0), y0 = int(fy0);
	uint xs[2], ys[2];
	xs[0] = x0 < 0 ? w - 1u : min(uint(x0), w - 1u);
	xs[1] = x0 + 1 >= int(w) ? 0u : uint(x0 + 1);
	ys[0] = y0 < 0 ? h - 1u : min(uint(y0), h - 1u);
	ys[1] = y0 + 1 >= int(h) ? 0u : uint(y0 + 1);
	float wx[2] = float[2](1.0 - fx, fx), wy[2] = float[2](1.0 - fy, fy);
	vec4 acc = vec4(0.0);
	for (int j = 0; j < 2; j++)
		for (int i = 0; i < 2; i++) {
			uint t = texels[off + ys[j] * w + xs[i]];
			float k = wx[i] * wy[j];
			acc += k * vec4(uintBitsToFloat(texels[t & 255u]), uintBitsToFloat(texels[(t >> 8) & 255u]),
				uintBitsToFloat(texels[(t >> 16) & 255u]), float(t >> 24) / 255.0);
		}
	return acc;
}

void emit(uint t, uint k, float lam[3], vec3 q, float half_size, float area, bool two_sided)
{
	uint f = t * REC_F, m = uint(tri_i[t * REC_I + 15u]) * 16u;
	vec2 uv = vec2(0.0);
	vec4 col = vec4(0.0);
	for (uint vtx = 0u; vtx < 3u; vtx++) {
		uv += lam[vtx] * vec2(tri_f[f + 12u + vtx * 2u], tri_f[f + 13u + vtx * 2u]);
		uint c = f + 18u + vtx * 4u;
		col += lam[vtx] * vec4(tri_f[c], tri_f[c + 1u], tri_f[c + 2u], tri_f[c + 3u]);
	}
	vec4 tex = sample_tex(mats[m + 8u], mats[m + 9u], mats[m + 10u], uv);
	vec4 etex = sample_tex(mats[m + 11u], mats[m + 12u], mats[m + 13u], uv);
	vec3 base = vec3(uintBitsToFloat(mats[m]), uintBitsToFloat(mats[m + 1u]), uintBitsToFloat(mats[m + 2u]));
	vec3 emis = vec3(uintBitsToFloat(mats[m + 4u]), uintBitsToFloat(mats[m + 5u]), uintBitsToFloat(mats[m + 6u]));
	vec3 ng = vec3(tri_f[f + 9u], tri_f[f + 10u], tri_f[f + 11u]);
	vec3 al = base * col.rgb * tex.rgb;
	float lum = 0.2126 * al.r + 0.7152 * al.g + 0.0722 * al.b;
	uint sides = two_sided ? 2u : 1u;
	for (uint sd = 0u; sd < sides; sd++) {
		uint i = k + sd;
		spos[i] = vec4(q, half_size);
		snrm[i] = vec4(sd == 1u ? -ng : ng, area);
		salb[i] = vec4(al, lum);
		semi[i] = vec4(emis * etex.rgb, float((uint(tri_i[t * REC_I + 14u]) >> 8) & 3u));
		slist[i * 8u + 7u] = t; // for direct.comp, before project.comp reuses the word
	}
}

void main()
{
	uint it = gindex();
	if (it >= pc.n)
		return;
	uint ib = it * 8u;
	uint t = items[ib], level = items[ib + 1u];
	uint b = t * REC_I, f = t * REC_F;
	uint packed = uint(tri_i[b + 14u]);
	uint vi[3] = uint[3](packed & 3u, (packed >> 2) & 3u, (packed >> 4) & 3u);
	bool two_sided = (packed & 64u) != 0u;
	uint sides = two_sided ? 2u : 1u;
	dvec3 P[3];
	for (uint k = 0u; k < 3u; k++)
		P[k] = dvec3(tri_f[f + k * 3u], tri_f[f + k * 3u + 1u], tri_f[f + k * 3u + 2u]);
	bool fill = pc.mode == 1u;
	if (level == 0xffffffffu) {
		// smaller than a cell: one surfel at the centroid so thin geometry still occludes
		// (the host made the keep-box test in double, as on the CPU)
		float lam[3] = float[3](1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0);
		precise dvec3 q = (P[0] + P[1] + P[2]) / 3.0lf;
		// its footprint is the triangle: the host put the corners in scorner[] and their
		// bound, the half size, in item word 6 (pipeline/bake_vk.c centroid_corners)
		emit(t, items[ib + 5u], lam, vec3(q), uintBitsToFloat(items[ib + 6u]), tri_f[f + 31u], two_sided);
		return;
	}
	int64_t X[3] = int64_t[3](tri_i[b], tri_i[b + 1u], tri_i[b + 2u]);
	int64_t Y[3] = int64_t[3](tri_i[b + 3u], tri_i[b + 4u], tri_i[b + 5u]);
	int64_t B[3] = int64_t[3](tri_i[b + 6u], tri_i[b + 7u], tri_i[b + 8u]);
	double inv = int64BitsToDouble(tri_i[b + 16u]);
	float half_size = tri_f[f + 41u + level], area = tri_f[f + 32u + level];
	int64_t step = SUBPIX << level;
	uint base = fill ? items[ib + 5u] : 0u;
	uint n = 0u, inside = 0u;
	int64_t py = int64_t(int(items[ib + 2u])) * step + step / 2;
	int ixb = int(items[ib + 4u]);
	for (int ix = int(items[ib + 3u]); ix <= ixb; ix++) {
		int64_t px = int64_t(ix) * step + step / 2;
		int64_t e[3];
		for (int k = 0; k < 3; k++) {
			int j = (k + 1) % 3;
			e[k] = (X[j] - X[k]) * (py - Y[k]) - (Y[j] - Y[k]) * (px - X[k]);
		}
		if (e[0] + B[0] < 0 || e[1] + B[1] < 0 || e[2] + B[2] < 0)
			continue;
		inside++;
		// pipeline/surfel.c tri_raster: barycentric of setup vertex k = edge function of the
		// opposite edge, in double and in the CPU's order of operations
		precise double lam[3];
		lam[vi[0]] = double(e[1]) * inv;
		lam[vi[1]] = double(e[2]) * inv;
		lam[vi[2]] = double(e[0]) * inv;
		precise dvec3 q = lam[0] * P[0] + lam[1] * P[1] + lam[2] * P[2];
		if (!in_keep(q))
			continue;
		if (fill) {
			// pipeline/surfel.c tri_raster: an edge surfel unless its cell and the eight
			// around it lie wholly inside the triangle
			bool edge = false;
			for (int k = 0; k < 3; k++) {
				int j = (k + 1) % 3;
				int64_t ext = (abs(X[j] - X[k]) + abs(Y[j] - Y[k])) * step;
				edge = edge || e[k] - ext + B[k] < 0;
			}
			float lf[3] = float[3](float(lam[0]), float(lam[1]), float(lam[2]));
			vec3 qf = vec3(q);
			emit(t, base + n, lf, qf, edge ? 2.0 * half_size : half_size, area, two_sided);
			if (edge) {
				// its triangle's corners in the sampling plane relative to its float position,
				// as the host's centroid_corners does, then 2 (an edge surfel)
				uint dom = (uint(tri_i[b + 14u]) >> 8) & 3u, a1 = (dom + 1u) % 3u, a2 = (dom + 2u) % 3u;
				float cr[6];
				for (uint v = 0u; v < 3u; v++) {
					cr[v * 2u] = float(P[v][a1] - double(qf[a1]));
					cr[v * 2u + 1u] = float(P[v][a2] - double(qf[a2]));
				}
				for (uint sd = 0u; sd < sides; sd++) {
					scorner[(base + n + sd) * 2u] = vec4(cr[0], cr[1], cr[2], cr[3]);
					scorner[(base + n + sd) * 2u + 1u] = vec4(cr[4], cr[5], 2.0, 0.0);
				}
			}
		}
		n += sides;
	}
	if (!fill) {
		items[ib + 5u] = n;
		items[ib + 6u] = inside;
	}
}
