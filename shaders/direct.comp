#version 450
// direct.comp - irradiance from the analytic lights at every surfel, averaged over its
// footprint, with BVH shadow rays
// (pipeline/bake/direct.c and pipeline/bake/bvh.c kp_bvh_occluded: the host builds the same BVH, the
// traversal and the Moller-Trumbore test are the same float arithmetic).
#extension GL_GOOGLE_include_directive : require
#include "bake_common.glsl"

const float FLT_MAX = 3.402823466e38;

bool hit_box(uint nb, vec3 o, vec3 inv, float tmax)
{
	float t0 = 0.0, t1 = tmax;
	for (uint c = 0u; c < 3u; c++) {
		float lo = uintBitsToFloat(bvh_nodes[nb + c]), hi = uintBitsToFloat(bvh_nodes[nb + 3u + c]);
		float a = (lo - o[c]) * inv[c], b = (hi - o[c]) * inv[c];
		if (a > b) { float t = a; a = b; b = t; }
		// NaN from 0 * inf leaves the bound alone, as on the CPU
		t0 = a > t0 ? a : t0;
		t1 = b < t1 ? b : t1;
		if (t0 > t1)
			return false;
	}
	return true;
}

// Distance to the triangle at tb (either side), -1 on a miss; (u, v) the weights of v1, v2.
float ray_tri(uint tb, vec3 o, vec3 d, out float u, out float v)
{
	u = 0.0;
	v = 0.0;
	vec3 v0 = vec3(bvh_tris[tb], bvh_tris[tb + 1u], bvh_tris[tb + 2u]);
	vec3 e1 = vec3(bvh_tris[tb + 3u], bvh_tris[tb + 4u], bvh_tris[tb + 5u]);
	vec3 e2 = vec3(bvh_tris[tb + 6u], bvh_tris[tb + 7u], bvh_tris[tb + 8u]);
	vec3 p = cross(d, e2);
	float det = dot(e1, p);
	if (abs(det) < 1e-20)
		return -1.0;
	float inv = 1.0 / det;
	vec3 s = o - v0;
	u = dot(s, p) * inv;
	if (u < 0.0 || u > 1.0)
		return -1.0;
	vec3 q = cross(s, e1);
	v = dot(d, q) * inv;
	if (v < 0.0 || u + v > 1.0)
		return -1.0;
	return dot(e2, q) * inv;
}

// Cut-out materials (pipeline/bake/vulkan/bake_vk.c cut_upload): a header of section offsets,
// per BVH triangle 0 or 1 + its record, the records, the materials, the alpha bytes.
layout(std430, binding = 27) readonly buffer Cut { uint cut[]; };

// glTF wrap of texel index i in [0, n) (pipeline/bake/surfel.c wrap_index).
int wrap_index(int i, int n, uint mode)
{
	if (mode == 33071u)
		return clamp(i, 0, n - 1);
	if (mode == 33648u) {
		int p = ((i % (2 * n)) + 2 * n) % (2 * n);
		return p < n ? p : 2 * n - 1 - p;
	}
	return ((i % n) + n) % n;
}

float texel_alpha(uint tex, int w, int x, int y)
{
	uint k = uint(y * w + x);
	return float((cut[tex + (k >> 2u)] >> ((k & 3u) * 8u)) & 255u) / 255.0;
}

// The base texture's alpha at uv, bilinear (pipeline/bake/surfel.c kp_image_sample_wrap).
float tex_alpha(uint mb, dvec2 uv)
{
	uint tex = cut[3] + cut[mb + 3u];
	int w = int(cut[mb + 4u]), h = int(cut[mb + 5u]);
	uint ws = cut[mb + 6u], wt = cut[mb + 7u];
	double u = uv.x, v = uv.y;
	if (ws != 33071u && ws != 33648u)
		u -= floor(u);
	if (wt != 33071u && wt != 33648u)
		v -= floor(v);
	u = clamp(u, -1e9lf, 1e9lf);
	v = clamp(v, -1e9lf, 1e9lf);
	double x = u * double(w) - 0.5lf, y = v * double(h) - 0.5lf;
	double fx0 = floor(x), fy0 = floor(y);
	float fx = float(x - fx0), fy = float(y - fy0);
	int x0 = int(fx0), y0 = int(fy0);
	int xa = wrap_index(x0, w, ws), xb = wrap_index(x0 + 1, w, ws);
	int ya = wrap_index(y0, h, wt), yb = wrap_index(y0 + 1, h, wt);
	return (1.0 - fy) * ((1.0 - fx) * texel_alpha(tex, w, xa, ya) + fx * texel_alpha(tex, w, xb, ya)) +
		fy * ((1.0 - fx) * texel_alpha(tex, w, xa, yb) + fx * texel_alpha(tex, w, xb, yb));
}

// The share of light BVH triangle li stops at its hit (u, v): pipeline/bake/surfel.c
// kp_tri_opacity (1 unless its material is MASK or BLEND).
float cut_opacity(uint li, float u, float v)
{
	uint r = cut[cut[0] + li];
	if (r == 0u)
		return 1.0;
	uint rb = cut[1] + (r - 1u) * 12u;
	float l0 = max(0.0, 1.0 - u - v);
	dvec2 uv = dvec2(l0 * uintBitsToFloat(cut[rb]) + u * uintBitsToFloat(cut[rb + 2u]) + v * uintBitsToFloat(cut[rb + 4u]),
		l0 * uintBitsToFloat(cut[rb + 1u]) + u * uintBitsToFloat(cut[rb + 3u]) + v * uintBitsToFloat(cut[rb + 5u]));
	float a = l0 * uintBitsToFloat(cut[rb + 6u]) + u * uintBitsToFloat(cut[rb + 7u]) + v * uintBitsToFloat(cut[rb + 8u]);
	uint mb = cut[2] + cut[rb + 9u] * 16u;
	a *= uintBitsToFloat(cut[mb + 2u]);
	if (cut[mb + 3u] != 0xffffffffu) {
		if (cut[mb + 8u] != 0u) {
			dvec2 t = uv;
			uv = dvec2(double(uintBitsToFloat(cut[mb + 9u])) * t.x + double(uintBitsToFloat(cut[mb + 10u])) * t.y +
					double(uintBitsToFloat(cut[mb + 11u])),
				double(uintBitsToFloat(cut[mb + 12u])) * t.x + double(uintBitsToFloat(cut[mb + 13u])) * t.y +
					double(uintBitsToFloat(cut[mb + 14u])));
		}
		a *= tex_alpha(mb, uv);
	}
	if (cut[mb] == 1u) // MASK
		return a >= uintBitsToFloat(cut[mb + 1u]) ? 1.0 : 0.0;
	return clamp(a, 0.0, 1.0);
}

// pipeline/bake/bvh.c kp_bvh_transmittance: the share of light the segment carries past the
// triangles it meets. pc.w = BVH node count (0: nothing occludes), pc.pad1 = 1 when a
// material cuts (else every hit stops it).
float transmittance(vec3 o, vec3 d, float tmax)
{
	if (pc.w == 0u)
		return 1.0;
	vec3 inv = 1.0 / d;
	// the host build caps the depth as on the CPU: one pending sibling per level
	uint stack[132];
	int sp = 0;
	stack[sp++] = 0u;
	float T = 1.0;
	while (sp > 0) {
		uint nb = stack[--sp] * 8u;
		if (!hit_box(nb, o, inv, tmax))
			continue;
		uint first = bvh_nodes[nb + 6u], count = bvh_nodes[nb + 7u];
		if (count != 0u) {
			for (uint i = 0u; i < count; i++) {
				float u, v, t = ray_tri((first + i) * 9u, o, d, u, v);
				if (!(t > 0.0 && t < tmax))
					continue;
				T *= pc.pad1 != 0u ? 1.0 - cut_opacity(first + i, u, v) : 0.0;
				if (T <= 0.0)
					return 0.0;
			}
		} else if (sp < 131) {
			stack[sp++] = first;
			stack[sp++] = first + 1u;
		}
	}
	return T;
}

// Light record (16 floats): type (0 directional, 1 point, 2 spot), position, direction,
// colour, intensity, range, cos_inner, cos_outer. pipeline/bake/direct.c kp_light_arrival.
float arrival(uint lb, vec3 p, out vec3 to, out bool finite_dist)
{
	float type = lights[lb];
	vec3 lpos = vec3(lights[lb + 1u], lights[lb + 2u], lights[lb + 3u]);
	vec3 ldir = vec3(lights[lb + 4u], lights[lb + 5u], lights[lb + 6u]);
	float intensity = lights[lb + 10u], range = lights[lb + 11u];
	to = vec3(0.0);
	finite_dist = type != 0.0;
	if (type == 0.0) {
		float n = length(ldir);
		if (!(n > 0.0))
			return 0.0;
		to = -ldir / n;
		return intensity;
	}
	vec3 dd = lpos - p;
	float d2 = dot(dd, dd), dl = sqrt(d2);
	if (!(dl > 0.0))
		return 0.0;
	to = dd / dl;
	float e = intensity / d2;
	if (range > 0.0) {
		float r = dl / range;
		float w = clamp(1.0 - r * r * r * r, 0.0, 1.0);
		e *= w * w;
	}
	if (type == 2.0) {
		float dn = length(ldir);
		if (!(dn > 0.0))
			return 0.0;
		float cd = -dot(to, ldir) / dn;
		float scale = 1.0 / max(0.001, lights[lb + 12u] - lights[lb + 13u]);
		float off = -lights[lb + 13u] * scale;
		float a = clamp(cd * scale + off, 0.0, 1.0);
		e *= a * a;
	}
	return e;
}

// pipeline/bake/direct.c kp_direct_subsamples: the points surfel i's direct light is averaged over
// (its footprint box's 4 x 4 grid, the points off a partial footprint left out), in double as
// on the CPU; returns the mask of those that count.
const uint SUB_EDGE = 4u; // pipeline/bake/direct.h KP_DIRECT_SUBSAMPLE_EDGE
uint subsamples(uint i, out dvec3 q[16])
{
	const uint m = SUB_EDGE;
	vec3 nf = snrm[i].xyz;
	uvec3 ax = surfel_axes(i);
	dvec3 pf = dvec3(spos[i].xyz), ea = dvec3(0.0lf), eb = dvec3(0.0lf);
	double h1 = double(spos[i].w), h2 = double(sorig[i].w), nd = double(nf[ax.x]);
	ea[ax.y] = h1;
	eb[ax.z] = h2;
	if (nd != 0.0lf) {
		ea[ax.x] = -h1 * double(nf[ax.y]) / nd;
		eb[ax.x] = -h2 * double(nf[ax.z]) / nd;
	}
	bool partial = bounded(i);
	uint keep = 0u;
	for (uint y = 0u; y < m; y++)
		for (uint x = 0u; x < m; x++) {
			uint j = y * m + x;
			double fu = (2.0lf * double(x) + 1.0lf) / double(m) - 1.0lf;
			double fv = (2.0lf * double(y) + 1.0lf) / double(m) - 1.0lf;
			q[j] = pf + fu * ea + fv * eb;
			if (partial && !partial_covers(i, fu * h1, fv * h2))
				continue;
			keep |= 1u << j;
		}
	if (keep == 0u) {
		q[0] = dvec3(sorig[i].xyz);
		keep = 1u;
	}
	return keep;
}

void main()
{
	uint i = gindex();
	if (i >= pc.n)
		return;
	vec3 n = snrm[i].xyz, acc = vec3(0.0);
	dvec3 q[16];
	uint keep = subsamples(i, q), kept = 0u;
	for (uint j = 0u; j < 16u; j++) {
		if ((keep >> j & 1u) == 0u)
			continue;
		kept++;
		vec3 p = vec3(q[j]);
		for (uint li = 0u; li < pc.lights; li++) {
			uint lb = li * 16u;
			vec3 to;
			bool fin;
			float arr = arrival(lb, p, to, fin);
			float cosn = dot(n, to);
			if (!(arr > 0.0) || !(cosn > 0.0))
				continue;
			vec3 o = p + n * pc.offset;
			float tmax = FLT_MAX;
			if (fin) {
				// the segment ends just short of the light, re-measured from the offset origin
				vec3 dd = vec3(lights[lb + 1u], lights[lb + 2u], lights[lb + 3u]) - o;
				float len = length(dd);
				tmax = len * (1.0 - 1e-4);
				to = dd / len;
			}
			float T = transmittance(o, to, tmax);
			if (T > 0.0 && pc.pad2 != 0u) // and through the fog (pc.pad2 media)
				T *= fog_transmittance(o, to, 0.0, fin ? tmax : fog_inf());
			if (!(T > 0.0))
				continue;
			acc += arr * cosn * T * vec3(lights[lb + 7u], lights[lb + 8u], lights[lb + 9u]);
		}
	}
	edirect[i] = vec4(acc / float(kept), 0.0);
}
