#version 450
// link_surfels.comp - per surfel: what the ray from its centroid along the way its normal
// faces hits first in the list of the texel the ray runs through (pipeline/bake/lists.c
// kp_lists_link_surfels and first_hit), written to slinks[slot * S + surfel].
#extension GL_GOOGLE_include_directive : require
#include "bake_common.glsl"

void main()
{
	uint i = gindex();
	if (i >= pc.n)
		return;
	uint t = slist[i * 8u]; // project.comp: the texel of the ray origin
	vec3 x = sorig[i].xyz, d = pc.d.xyz;
	float nd = dot(snrm[i].xyz, d);
	int link = LINK_BLACK;
	if (nd != 0.0) {
		float od = dot(x, d);
		uint64_t pk = (uint64_t(depth_key(od)) << 32) | uint64_t(0xffffffffu);
		uint lo = start[t], hi = start[t + 1u], b = lo, e = hi;
		while (lo < hi) { // first key above the origin's depth
			uint mid = lo + (hi - lo) / 2u;
			if (keys[mid] <= pk)
				lo = mid + 1u;
			else
				hi = mid;
		}
		link = LINK_SKY;
		if (b < e) {
			if (nd > 0.0)
				link = first_hit(x, d, od, 1, t, int(lo < e ? lo : e - 1u), i, sfoot[i].x);
			else
				link = first_hit(x, -d, -od, -1, t, int(lo > b ? lo - 1u : lo), i, sfoot[i].x);
		}
	}
	slinks[pc.slot * pc.S + i] = link;
}
