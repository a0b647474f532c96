#version 450
// project.comp - list build step 1 of one direction (pipeline/lists.c kp_lists_build): each
// surfel's home texel (its centre's) and the texel box its footprint's projection touches,
// the per-texel entry counts and the entry total by atomic add, and the reach (largest depth
// extent of a footprint) by atomic max: counts and a max do not depend on the order of the
// atomics. The box gets a wider slack than the CPU's (float projections): a box that is a
// superset lists extra candidates, and the exact footprint test at walk time rejects them.
#extension GL_GOOGLE_include_directive : require
#include "bake_common.glsl"

void main()
{
	uint i = gindex();
	if (i >= pc.n)
		return;
	vec4 p = spos[i];
	vec3 nr = snrm[i].xyz;
	uvec3 ax = surfel_axes(i);
	// footprint half-edges: the sampling cell's along the plane's two axes, lifted onto the
	// surfel's plane
	vec3 ea = vec3(0.0), eb = vec3(0.0);
	float h = p.w, nd = nr[ax.x];
	ea[ax.y] = h;
	eb[ax.z] = h;
	if (nd != 0.0) {
		ea[ax.x] = -h * nr[ax.y] / nd;
		eb[ax.x] = -h * nr[ax.z] / nd;
	}
	vec3 u = pc.u.xyz, v = pc.v.xyz, d = pc.d.xyz;
	float ru = abs(dot(ea, u)) + abs(dot(eb, u)) + pc.slack;
	float rv = abs(dot(ea, v)) + abs(dot(eb, v)) + pc.slack;
	float rd = abs(dot(ea, d)) + abs(dot(eb, d));
	atomicMax(start[pc.glob + G_REACH], floatBitsToUint(rd));
	int t = texel_at(p.xyz);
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
	for (int y = y0; y <= y1; y++)
		for (int x = x0; x <= x1; x++)
			atomicAdd(start[uint(y) * pc.w + uint(x)], 1u);
	atomicAdd(start[pc.glob + G_TOTAL], uint((x1 - x0 + 1) * (y1 - y0 + 1)));
}
