#version 450
// project.comp - list build step 1 of one direction (pipeline/bake/lists.c kp_lists_build).
// Mode 0, per surfel: its home texel (its ray origin's), the texel box its cell's projection
// touches, its depth extent (slist[8i + 7], rounded up as on the CPU), the entry total by
// atomic add, and the per-texel entry counts over the box unless it is big (box_is_big).
// Mode 1, per row of a big box (items[]: surfel, row; the host lists the rows of every surfel
// whose box can be big, by a bound on its footprint): that row's counts, so no invocation loops over a far surfel's whole box (lavapipe stops an
// invocation after ~65535 loop iterations). Counts do not depend on the order of the atomics.
// The box gets a wider slack than the CPU's (float projections): a box that is a superset
// lists extra candidates, and the exact footprint test at walk time rejects them.
#extension GL_GOOGLE_include_directive : require
#include "bake_common.glsl"

void count_row(uint o, int y)
{
	uint x0 = slist[o + 1u], x1 = slist[o + 3u];
	for (uint x = x0; x <= x1; x++)
		atomicAdd(start[uint(y) * pc.w + x], 1u);
}

void main()
{
	uint it = gindex();
	if (it >= pc.n)
		return;
	if (pc.mode == 1u) {
		uint i = items[it * 2u], o = i * 8u;
		int y = int(slist[o + 2u]) + int(items[it * 2u + 1u]);
		if (box_is_big(o) && y <= int(slist[o + 4u]))
			count_row(o, y);
		return;
	}
	uint i = it;
	vec4 p = spos[i];
	vec3 nr = snrm[i].xyz;
	uvec3 ax = surfel_axes(i);
	// footprint half-edges: its box's along the plane's two axes, lifted onto the surfel's
	// plane
	vec3 ea = vec3(0.0), eb = vec3(0.0);
	float h1 = p.w, h2 = sorig[i].w, nd = nr[ax.x];
	ea[ax.y] = h1;
	eb[ax.z] = h2;
	if (nd != 0.0) {
		ea[ax.x] = -h1 * nr[ax.y] / nd;
		eb[ax.x] = -h2 * nr[ax.z] / nd;
	}
	vec3 u = pc.u.xyz, v = pc.v.xyz, d = pc.d.xyz;
	float ru = abs(dot(ea, u)) + abs(dot(eb, u));
	float rv = abs(dot(ea, v)) + abs(dot(eb, v));
	float rd = abs(dot(ea, d)) + abs(dot(eb, d));
	ru += pc.slack;
	rv += pc.slack;
	// the walk's reach: rounded up (and widened by the slack) so float never under-states it
	rd = rd * (1.0 + 1e-5) + pc.slack;
	int t = texel_at(sorig[i].xyz); // the ray origin's texel, where link_surfels walks
	float pu = dot(p.xyz, u), pv = dot(p.xyz, v), tx = pc.d.w;
	int wm = int(pc.w) - 1, hm = int(pc.h) - 1;
	int x0 = clamp(int(floor((pu - ru - pc.u.w) / tx)), 0, wm);
	int x1 = clamp(int(floor((pu + ru - pc.u.w) / tx)), 0, wm);
	int y0 = clamp(int(floor((pv - rv - pc.v.w) / tx)), 0, hm);
	int y1 = clamp(int(floor((pv + rv - pc.v.w) / tx)), 0, hm);
	uint o = i * 8u;
	slist[o] = t < 0 ? 0u : uint(t); // cannot be outside inside the bounds; keep memory safe
	slist[o + 1u] = uint(x0);
	slist[o + 2u] = uint(y0);
	slist[o + 3u] = uint(x1);
	slist[o + 4u] = uint(y1);
	slist[o + 7u] = floatBitsToUint(rd);
	if (!box_is_big(o))
		for (int y = y0; y <= y1; y++)
			count_row(o, y);
	atomicAdd(start[pc.glob + G_TOTAL], uint((x1 - x0 + 1) * (y1 - y0 + 1)));
}
