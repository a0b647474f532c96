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

bool hit_tri(uint tb, vec3 o, vec3 d, float tmax)
{
	vec3 v0 = vec3(bvh_tris[tb], bvh_tris[tb + 1u], bvh_tris[tb + 2u]);
	vec3 e1 = vec3(bvh_tris[tb + 3u], bvh_tris[tb + 4u], bvh_tris[tb + 5u]);
	vec3 e2 = vec3(bvh_tris[tb + 6u], bvh_tris[tb + 7u], bvh_tris[tb + 8u]);
	vec3 p = cross(d, e2);
	float det = dot(e1, p);
	if (abs(det) < 1e-20)
		return false;
	float inv = 1.0 / det;
	vec3 s = o - v0;
	float u = dot(s, p) * inv;
	if (u < 0.0 || u > 1.0)
		return false;
	vec3 q = cross(s, e1);
	float v = dot(d, q) * inv;
	if (v < 0.0 || u + v > 1.0)
		return false;
	float t = dot(e2, q) * inv;
	return t > 0.0 && t < tmax;
}

// pc.w = BVH node count (0: nothing occludes).
bool occluded(vec3 o, vec3 d, float tmax)
{
	if (pc.w == 0u)
		return false;
	vec3 inv = 1.0 / d;
	// the host build caps the depth as on the CPU: one pending sibling per level
	uint stack[132];
	int sp = 0;
	stack[sp++] = 0u;
	while (sp > 0) {
		uint nb = stack[--sp] * 8u;
		if (!hit_box(nb, o, inv, tmax))
			continue;
		uint first = bvh_nodes[nb + 6u], count = bvh_nodes[nb + 7u];
		if (count != 0u) {
			for (uint i = 0u; i < count; i++)
				if (hit_tri((first + i) * 9u, o, d, tmax))
					return true;
		} else if (sp < 131) {
			stack[sp++] = first;
			stack[sp++] = first + 1u;
		}
	}
	return false;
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
	bool partial = sfoot[i].z != 0u;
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
			if (occluded(o, to, tmax))
				continue;
			acc += arr * cosn * vec3(lights[lb + 7u], lights[lb + 8u], lights[lb + 9u]);
		}
	}
	edirect[i] = vec4(acc / float(kept), 0.0);
}
